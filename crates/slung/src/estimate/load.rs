//! The load's filter: position, velocity and the wind, propagated by the cable forces
//! the team feels (the sum of `T_i q_i`, each from a quadrotor's accelerometer, attitude,
//! thrust and the drag of the estimated wind on it), the load's own drag and gravity, and
//! corrected by where the taut cables put the load (each quadrotor's position estimate
//! minus the cable's stretched length along its direction), by a slack-judged cable's
//! length when the estimate has strayed beyond it, and by the load's own sensors when it
//! carries any. An extended Kalman filter: drag is quadratic in the airspeed.
//!
//! The quadrotors' estimation errors enter both the felt forces and the cables'
//! measurements, and they change slowly (a quadrotor's filter corrects them at its fix
//! rate), so successive updates share them. The filter may carry them as consider states
//! (Schmidt's filter, [`LoadFilter::with_consider`]): its cross-covariance with each
//! quadrotor's 15-entry error state is propagated with that filter's transition and
//! corrected with its fixes, and every update accounts for it, but the quadrotors'
//! errors themselves are never estimated here (their own filters own them). The consider
//! blocks' covariances are the quadrotors' filters'. Without consider blocks it is a
//! plain extended Kalman filter, and the caller counts the shared errors in the
//! measurements' noise.

use super::quad::{Pattern, QUAD_ERROR_LEN, cholesky_solve, innovation, nees, selection, symmetrize, update};

/// Length of the load filter's state: position, velocity, wind.
pub const LOAD_STATE_LEN: usize = 9;
const N: usize = LOAD_STATE_LEN;
const B: usize = QUAD_ERROR_LEN;

/// A consider block's part in a propagation or a measurement: which block, its
/// covariance (15 x 15, row-major; its own filter's), and the Jacobian (`rows x 15`,
/// row-major) of the propagated acceleration (3 rows) or of the measurement in it.
#[derive(Clone, Copy, Debug)]
pub struct Consider<'a> {
    /// The block (the quadrotor).
    pub block: usize,
    /// Its covariance.
    pub cov: &'a [f64],
    /// The Jacobian in it.
    pub jac: &'a [f64],
}

/// An extended Kalman filter on the load's position and velocity and the wind, with
/// consider blocks (see the module's text).
#[derive(Clone, Debug)]
pub struct LoadFilter {
    x: [f64; N],
    cov: Vec<f64>,
    /// Per consider block, its cross-covariance with the state (9 x 15, row-major).
    cross: Vec<[f64; N * B]>,
    history: std::collections::VecDeque<(f64, [f64; N])>,
    t: f64,
    keep: f64,
}

impl LoadFilter {
    /// A filter at `t` with position `p`, velocity `v`, still air, and diagonal prior
    /// standard deviations (position, velocity, horizontal wind, vertical wind); `keep`
    /// (s): how far back late fixes may reach. It has no consider blocks.
    pub fn new(t: f64, p: [f64; 3], v: [f64; 3], prior: [f64; 4], keep: f64) -> Self {
        let mut cov = vec![0.0; N * N];
        for k in 0..N {
            let s = if k == 8 { prior[3] } else { prior[k / 3] };
            cov[k * N + k] = s * s;
        }
        Self {
            x: [p[0], p[1], p[2], v[0], v[1], v[2], 0.0, 0.0, 0.0],
            cov,
            cross: Vec::new(),
            history: std::collections::VecDeque::new(),
            t,
            keep,
        }
    }

    /// The filter with `blocks` consider blocks, each uncorrelated with the state.
    pub fn with_consider(mut self, blocks: usize) -> Self {
        self.cross = vec![[0.0; N * B]; blocks];
        self
    }

    /// The filter with its wind estimate set to `w`.
    pub fn with_wind(mut self, w: [f64; 3]) -> Self {
        self.x[6..].copy_from_slice(&w);
        self
    }

    /// How far back (s) late fixes may reach.
    pub fn keep(&self) -> f64 {
        self.keep
    }

    /// Position, velocity and wind.
    pub fn state(&self) -> [f64; N] {
        self.x
    }

    /// The covariance (9 x 9, row-major).
    pub fn covariance(&self) -> &[f64] {
        &self.cov
    }

    /// Consider block `b`'s cross-covariance with the state (9 x 15, row-major): what
    /// its own filter's updates of that block must carry. Empty when the filter carries
    /// no consider blocks.
    pub fn cross_mut(&mut self, b: usize) -> &mut [f64] {
        match self.cross.get_mut(b) {
            Some(x) => x,
            None => &mut [],
        }
    }

    /// Consider block `b`'s cross-covariance with the state.
    pub fn cross(&self, b: usize) -> &[f64] {
        &self.cross[b]
    }

    /// Propagates over `h` with the acceleration `a` held, its Jacobians in the
    /// velocity `a_v`, the wind `a_w` (3 x 3, row-major) and the consider blocks
    /// `consider` (their covariances at the step's start), white acceleration noise of
    /// variance `var` per axis (over the step) and a wind random walk of variance
    /// `wind_var` per axis. The consider blocks' own transitions follow with [`carry`].
    ///
    /// [`carry`]: LoadFilter::carry
    #[allow(clippy::too_many_arguments)]
    pub fn propagate(
        &mut self,
        h: f64,
        a: [f64; 3],
        a_v: &[f64; 9],
        a_w: &[f64; 9],
        var: f64,
        wind_var: f64,
        consider: &[Consider],
    ) {
        for (k, ak) in a.iter().enumerate() {
            self.x[k] += self.x[3 + k] * h + 0.5 * ak * h * h;
            self.x[3 + k] += ak * h;
        }
        // Phi = I + F h, F = [0 I 0; 0 A_v A_w; 0 0 0].
        let mut phi = [0.0; N * N];
        for k in 0..N {
            phi[k * N + k] = 1.0;
        }
        for i in 0..3 {
            phi[i * N + 3 + i] = h;
            for j in 0..3 {
                phi[(3 + i) * N + 3 + j] += h * a_v[i * 3 + j];
                phi[(3 + i) * N + 6 + j] = h * a_w[i * 3 + j];
                phi[i * N + 3 + j] += 0.5 * h * h * a_v[i * 3 + j];
                phi[i * N + 6 + j] = 0.5 * h * h * a_w[i * 3 + j];
            }
        }
        let pp = Pattern::of(&phi, N, N);
        let mut tmp = [0.0; N * N];
        for i in 0..N {
            for j in 0..N {
                tmp[i * N + j] = pp
                    .row(i)
                    .iter()
                    .map(|&k| phi[i * N + k as usize] * self.cov[k as usize * N + j])
                    .sum();
            }
        }
        for i in 0..N {
            for j in 0..N {
                self.cov[i * N + j] = pp
                    .row(j)
                    .iter()
                    .map(|&k| tmp[i * N + k as usize] * phi[j * N + k as usize])
                    .sum();
            }
        }
        // Every block's cross-covariance moves with Phi; a block that drives the
        // acceleration adds G (the state's step in the block: its Jacobian over
        // (h^2/2, h) on the position and velocity rows) as the joint transition
        // [Phi G; 0 Phi_c] says: P += A G^T + G A^T + G C G^T, X = A + G C, A = Phi X.
        let (gp, gv) = (0.5 * h * h, h);
        for x in self.cross.iter_mut() {
            let mut moved = [0.0; N * B];
            pp.product::<B>(&phi, N, x, &mut moved);
            *x = moved;
        }
        for c in consider {
            let x = &mut self.cross[c.block];
            let mut g = [0.0; N * B];
            for r in 0..3 {
                for j in 0..B {
                    g[r * B + j] = gp * c.jac[r * B + j];
                    g[(3 + r) * B + j] = gv * c.jac[r * B + j];
                }
            }
            // The columns of the block the acceleration reads (the rest of G is zero).
            let read: Vec<usize> = (0..B)
                .filter(|&k| (0..3).any(|r| c.jac[r * B + k] != 0.0))
                .collect();
            // G C (9 x 15).
            let mut gc = [0.0; N * B];
            for i in 0..6 {
                let row = &mut gc[i * B..(i + 1) * B];
                for &k in &read {
                    let gik = g[i * B + k];
                    for (v, ckj) in row.iter_mut().zip(&c.cov[k * B..(k + 1) * B]) {
                        *v += gik * ckj;
                    }
                }
            }
            for i in 0..6 {
                for j in 0..N {
                    let mut acc = 0.0;
                    for &k in &read {
                        acc += x[j * B + k] * g[i * B + k] + 0.5 * gc[i * B + k] * g[j * B + k];
                    }
                    // A G^T + G A^T + G C G^T, symmetric by construction below.
                    self.cov[i * N + j] += acc;
                    self.cov[j * N + i] += acc;
                }
            }
            for (xv, v) in x.iter_mut().zip(&gc) {
                *xv += v;
            }
        }
        for k in 0..3 {
            self.cov[k * N + k] += gp * gp * var;
            self.cov[k * N + 3 + k] += gp * gv * var;
            self.cov[(3 + k) * N + k] += gp * gv * var;
            self.cov[(3 + k) * N + 3 + k] += gv * gv * var;
            self.cov[(6 + k) * N + 6 + k] += wind_var;
        }
        symmetrize(&mut self.cov, N);
        self.t += h;
        self.history.push_back((self.t, self.x));
        while self.history.front().is_some_and(|e| e.0 < self.t - self.keep) && self.history.len() > 1 {
            self.history.pop_front();
        }
    }

    /// Consider block `b`'s own step, its transition `phi` (15 x 15, row-major): the
    /// cross-covariance becomes `X Phi^T` (nothing when the filter carries no consider
    /// blocks).
    pub fn carry(&mut self, b: usize, phi: &[f64]) {
        let Some(x) = self.cross.get_mut(b) else {
            return;
        };
        // X Phi^T = (Phi X^T)^T over Phi's rows.
        let pp = Pattern::of(phi, B, B);
        let mut x_t = [0.0; N * B];
        for i in 0..N {
            for k in 0..B {
                x_t[k * N + i] = x[i * B + k];
            }
        }
        let mut moved_t = [0.0; N * B];
        pp.product::<N>(phi, B, &x_t, &mut moved_t);
        for i in 0..N {
            for j in 0..B {
                x[i * B + j] = moved_t[j * N + i];
            }
        }
    }

    /// The position at `t_taken` (from the history when earlier than now).
    fn position_at(&self, t: f64) -> [f64; 3] {
        let x = if t >= self.t {
            self.x
        } else {
            self.history
                .iter()
                .rev()
                .find(|e| e.0 <= t)
                .or(self.history.front())
                .map_or(self.x, |e| e.1)
        };
        [x[0], x[1], x[2]]
    }

    fn correct(&mut self, dx: &[f64]) {
        for (x, d) in self.x.iter_mut().zip(dx) {
            *x += d;
        }
        for e in self.history.iter_mut() {
            for (x, d) in e.1.iter_mut().zip(dx) {
                *x += d;
            }
        }
    }

    /// Schmidt's update by a measurement with residual `r = H dx + J c + v` (`H`:
    /// `m x 9`; `J` the Jacobian in one consider block `c`, if any; `v` white of
    /// covariance `noise`, `m x m`): the state and its covariance and cross-covariances
    /// corrected, the consider blocks left to their filters. Returns the NIS, or `None`
    /// (nothing changed) when it exceeds `gate` or the innovation covariance is not
    /// positive definite.
    fn update(
        &mut self,
        h: &[f64],
        r: &[f64],
        noise: &[f64],
        gate: f64,
        consider: Option<Consider>,
    ) -> Option<f64> {
        if self.cross.is_empty() {
            debug_assert!(consider.is_none(), "a consider block the filter does not carry");
            let (dx, nis) = update(&mut self.cov, N, h, r, noise, gate, &mut [])?;
            self.correct(&dx);
            return Some(nis);
        }
        let m = r.len();
        debug_assert!(m <= B, "a measurement of at most 15 entries");
        let hp = Pattern::of(h, m, N);
        let hk = |a: usize| hp.row(a).iter().map(|&k| k as usize);
        // U = cov(dx, r) = P H^T + X_c J^T (9 x m); V = cov(c, r)^T = H X_c + J C (m x 15).
        let mut u = vec![0.0; N * m];
        for i in 0..N {
            for a in 0..m {
                u[i * m + a] = hk(a).map(|k| self.cov[i * N + k] * h[a * N + k]).sum();
            }
        }
        let mut v = vec![0.0; m * B];
        let jp = consider.map(|c| Pattern::of(c.jac, m, B));
        if let (Some(c), Some(jp)) = (consider, &jp) {
            let jk = |a: usize| jp.row(a).iter().map(|&k| k as usize);
            let x = &self.cross[c.block];
            for i in 0..N {
                for a in 0..m {
                    u[i * m + a] += jk(a).map(|k| x[i * B + k] * c.jac[a * B + k]).sum::<f64>();
                }
            }
            for a in 0..m {
                for j in 0..B {
                    v[a * B + j] = hk(a).map(|k| h[a * N + k] * x[k * B + j]).sum::<f64>()
                        + jk(a).map(|k| c.jac[a * B + k] * c.cov[k * B + j]).sum::<f64>();
                }
            }
        }
        // S = H U + J V^T + R.
        let mut s = noise.to_vec();
        for a in 0..m {
            for b in 0..m {
                s[a * m + b] += hk(a).map(|k| h[a * N + k] * u[k * m + b]).sum::<f64>();
                if let (Some(c), Some(jp)) = (consider, &jp) {
                    s[a * m + b] += jp
                        .row(a)
                        .iter()
                        .map(|&k| c.jac[a * B + k as usize] * v[b * B + k as usize])
                        .sum::<f64>();
                }
            }
        }
        let (nis, _) = innovation(&mut s, m, r, gate)?;
        // K = U S^-1 (9 x m).
        let mut k = vec![0.0; N * m];
        for i in 0..N {
            let mut row: Vec<f64> = u[i * m..(i + 1) * m].to_vec();
            cholesky_solve(&s, m, &mut row);
            k[i * m..(i + 1) * m].copy_from_slice(&row);
        }
        let dx: Vec<f64> = (0..N)
            .map(|i| (0..m).map(|a| k[i * m + a] * r[a]).sum())
            .collect();
        // P -= K U^T; every X_b -= K cov(r, c_b), which is H X_b for a block the
        // measurement does not read and V for the one it does.
        for i in 0..N {
            for j in 0..N {
                self.cov[i * N + j] -= (0..m).map(|a| k[i * m + a] * u[j * m + a]).sum::<f64>();
            }
        }
        symmetrize(&mut self.cov, N);
        let read = consider.map(|c| c.block);
        for (b, x) in self.cross.iter_mut().enumerate() {
            let w: Vec<f64> = if read == Some(b) {
                v.clone()
            } else {
                (0..m * B)
                    .map(|e| hk(e / B).map(|l| h[(e / B) * N + l] * x[l * B + e % B]).sum())
                    .collect()
            };
            for i in 0..N {
                for j in 0..B {
                    x[i * B + j] -= (0..m).map(|a| k[i * m + a] * w[a * B + j]).sum::<f64>();
                }
            }
        }
        self.correct(&dx);
        Some(nis)
    }

    /// A fix of the position taken at `t_taken`, `z` with noise covariance `noise`
    /// (3 x 3): the NIS, or `None` when refused (NIS above `gate`, or an innovation
    /// covariance that is not positive definite).
    pub fn position(&mut self, t_taken: f64, z: [f64; 3], noise: &[f64; 9], gate: f64) -> Option<f64> {
        let p = self.position_at(t_taken);
        let r: Vec<f64> = (0..3).map(|k| z[k] - p[k]).collect();
        self.update(&selection(&[0, 1, 2], N), &r, noise, gate, None)
    }

    /// A cable's measurement of the position now: `z` (computed with the wind
    /// estimate) minus the position estimate, with `dz/dw` = `z_w` (3 x 3), its error in
    /// a consider block `consider` (its Jacobian 3 x 15) and white noise of covariance
    /// `noise`; the NIS, or `None` when refused.
    pub fn cable(
        &mut self,
        z: [f64; 3],
        z_w: &[f64; 9],
        noise: &[f64; 9],
        gate: f64,
        consider: Option<Consider>,
    ) -> Option<f64> {
        let r: Vec<f64> = (0..3).map(|k| z[k] - self.x[k]).collect();
        // r = dp - z_w dw + J c + noise.
        let mut h = selection(&[0, 1, 2], N);
        for a in 0..3 {
            for b in 0..3 {
                h[a * N + 6 + b] = -z_w[a * 3 + b];
            }
        }
        self.update(&h, &r, noise, gate, consider)
    }

    /// A cable's length as a measurement of the distance from `anchor` (the
    /// quadrotor's position estimate) to the load: `length` with variance `var`, the
    /// anchor's error a consider block when given (its Jacobian 1 x 15 comes from here:
    /// minus the line's direction on the position); the NIS, or `None` when refused.
    pub fn range(
        &mut self,
        anchor: [f64; 3],
        length: f64,
        var: f64,
        gate: f64,
        consider: Option<(usize, &[f64])>,
    ) -> Option<f64> {
        let d = [0, 1, 2].map(|k| self.x[k] - anchor[k]);
        let dist = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        if dist < 1e-9 {
            return None;
        }
        let mut h = vec![0.0; N];
        let mut jac = [0.0; B];
        for k in 0..3 {
            h[k] = d[k] / dist;
            jac[k] = -d[k] / dist;
        }
        let c = consider.map(|(block, cov)| Consider {
            block,
            cov,
            jac: &jac,
        });
        self.update(&h, &[length - dist], &[var], gate, c)
    }

    /// `e^T P^-1 e` of the position and velocity against the truth `(p, v)` (6 degrees
    /// of freedom, the marginal covariance).
    pub fn nees(&self, p: &[f64], v: &[f64]) -> f64 {
        let e: Vec<f64> = (0..3)
            .map(|k| p[k] - self.x[k])
            .chain((0..3).map(|k| v[k] - self.x[3 + k]))
            .collect();
        let marginal: Vec<f64> = (0..6)
            .flat_map(|i| (0..6).map(move |j| (i, j)))
            .map(|(i, j)| self.cov[i * N + j])
            .collect();
        nees(&marginal, 6, &e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Repeated measurements of the position that share one consider error `c` (`r =
    /// dp + J c + v`) cannot take the covariance below that error's share: Schmidt's
    /// covariance tends to `J C J^T` (here 4e-4 on the x axis, C = 1e-4, J = 2 on c_0),
    /// where an update that ignored the sharing would shrink it to nothing.
    #[test]
    fn a_shared_consider_error_bounds_the_covariance() {
        let mut f = LoadFilter::new(0.0, [0.0; 3], [0.0; 3], [0.1, 0.1, 1.0, 1.0], 0.1).with_consider(1);
        let mut cov = [0.0; B * B];
        for k in 0..B {
            cov[k * B + k] = 1e-4;
        }
        let mut jac = [0.0; 3 * B];
        jac[0] = 2.0;
        let noise = [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4];
        for _ in 0..2000 {
            let c = Consider {
                block: 0,
                cov: &cov,
                jac: &jac,
            };
            f.update(
                &selection(&[0, 1, 2], N),
                &[0.0; 3],
                &noise,
                f64::INFINITY,
                Some(c),
            )
            .unwrap();
        }
        let p = f.covariance();
        assert!((p[0] - 4e-4).abs() < 1e-6, "x: {}", p[0]);
        assert!(p[N + 1] < 1e-6, "y: {}", p[N + 1]);
        // The state's error is then that of the consider error, -J C on its block.
        assert!((f.cross(0)[0] + 2e-4).abs() < 1e-6, "{}", f.cross(0)[0]);
    }

    /// A linear world the filter's model describes exactly: three constant consider
    /// blocks (drawn from their covariance) shift the measurements and drive the
    /// acceleration; over 400 seeded runs the state's NEES averages its 6 degrees of
    /// freedom at every step (measured 5.87-6.02; the 95 % band of the mean of 400 is
    /// 5.67-6.35).
    #[test]
    fn the_filter_is_consistent_in_a_linear_world_of_shared_errors() {
        use crate::math::{SplitMix64, normal};
        let runs = 400;
        let steps = 150;
        let h = 0.002;
        let mut cov = [0.0; B * B];
        for k in 0..B {
            cov[k * B + k] = if (9..12).contains(&k) { 0.0025 } else { 1e-6 };
        }
        // Measurement: the position plus J c (0.43 on the bias, -1 on the position);
        // acceleration: 1.55 on the bias.
        let mut jac = [0.0; 3 * B];
        let mut acc = [0.0; 3 * B];
        for a in 0..3 {
            jac[a * B + a] = -1.0;
            jac[a * B + 9 + a] = 0.43;
            acc[a * B + 9 + a] = 1.55;
        }
        let noise: [f64; 9] = [1.4e-4, 0.0, 0.0, 0.0, 1.4e-4, 0.0, 0.0, 0.0, 1.4e-4];
        let mut nees_at = vec![0.0; steps];
        for seed in 0..runs {
            let mut rng = SplitMix64(seed);
            let c: Vec<[f64; B]> = (0..3)
                .map(|_| {
                    let mut v = [0.0; B];
                    for k in 0..B {
                        v[k] = f64::sqrt(cov[k * B + k]) * normal(&mut rng);
                    }
                    v
                })
                .collect();
            let (p, v) = ([0.0; 3], [0.0; 3]);
            let x0 = [
                0.01 * normal(&mut rng),
                0.01 * normal(&mut rng),
                0.01 * normal(&mut rng),
            ];
            let v0 = [
                0.05 * normal(&mut rng),
                0.05 * normal(&mut rng),
                0.05 * normal(&mut rng),
            ];
            let mut f = LoadFilter::new(0.0, x0, v0, [0.01, 0.05, 0.0, 0.0], 0.1).with_consider(3);
            for nees in nees_at.iter_mut() {
                // Truth at rest; the filter's acceleration input off by -G c.
                let mut a = [0.0; 3];
                for cb in &c {
                    for (ax, a) in a.iter_mut().enumerate() {
                        *a -= (0..B).map(|j| acc[ax * B + j] * cb[j]).sum::<f64>();
                    }
                }
                let consider: Vec<Consider> = (0..3)
                    .map(|b| Consider {
                        block: b,
                        cov: &cov,
                        jac: &acc,
                    })
                    .collect();
                f.propagate(h, a, &[0.0; 9], &[0.0; 9], 1e-8, 0.0, &consider);
                for (b, cb) in c.iter().enumerate() {
                    let z: Vec<f64> = (0..3)
                        .map(|ax| {
                            p[ax]
                                + (0..B).map(|j| jac[ax * B + j] * cb[j]).sum::<f64>()
                                + noise[ax * 4].sqrt() * normal(&mut rng)
                        })
                        .collect();
                    let r: Vec<f64> = (0..3).map(|ax| z[ax] - f.x[ax]).collect();
                    let cc = Consider {
                        block: b,
                        cov: &cov,
                        jac: &jac,
                    };
                    f.update(&selection(&[0, 1, 2], N), &r, &noise, f64::INFINITY, Some(cc))
                        .unwrap();
                }
                *nees += f.nees(&p, &v) / runs as f64;
            }
        }
        for (k, nees) in nees_at.iter().enumerate() {
            assert!((5.67..6.35).contains(nees), "step {k}: NEES {nees}");
        }
    }

    /// The filter's state covariance and cross-covariances against the whole joint
    /// covariance of the state and two consider blocks (9 + 30 entries) carried by its
    /// definitions: the joint transition `[Phi G; 0 Phi_c]`, the blocks' own updates
    /// `X (I - K H)^T` and Schmidt's update with the consider blocks' gain zero. A seeded
    /// sequence of steps, carries and updates of random matrices; agreement to rounding.
    #[test]
    fn the_consider_blocks_follow_the_joint_covariance() {
        use crate::math::{SplitMix64, normal};
        let mut rng = SplitMix64(7);
        let mut draw = |n: usize, s: f64| -> Vec<f64> { (0..n).map(|_| s * normal(&mut rng)).collect() };
        let d = N + 2 * B;
        let mul = |a: &[f64], b: &[f64], n: usize, k: usize, m: usize| -> Vec<f64> {
            (0..n * m)
                .map(|e| (0..k).map(|l| a[(e / m) * k + l] * b[l * m + e % m]).sum())
                .collect()
        };
        let tr = |a: &[f64], n: usize, m: usize| -> Vec<f64> {
            (0..n * m).map(|e| a[(e % n) * m + e / n]).collect()
        };
        // A random joint covariance: L L^T.
        let l = draw(d * d, 0.1);
        let mut joint = mul(&l, &tr(&l, d, d), d, d, d);
        for k in 0..d {
            joint[k * d + k] += 0.5;
        }
        // The blocks are independent of each other (each quadrotor's filter its own).
        for i in 0..B {
            for j in 0..B {
                joint[(N + i) * d + N + B + j] = 0.0;
                joint[(N + B + j) * d + N + i] = 0.0;
            }
        }
        let mut f = LoadFilter::new(0.0, [0.0; 3], [0.0; 3], [0.1, 0.1, 1.0, 1.0], 1.0).with_consider(2);
        for i in 0..N {
            for j in 0..N {
                f.cov[i * N + j] = joint[i * d + j];
            }
            for b in 0..2 {
                for j in 0..B {
                    f.cross[b][i * B + j] = joint[i * d + N + b * B + j];
                }
            }
        }
        let block = |joint: &[f64], b: usize| -> Vec<f64> {
            (0..B * B)
                .map(|e| joint[(N + b * B + e / B) * d + N + b * B + e % B])
                .collect()
        };
        let compare = |f: &LoadFilter, joint: &[f64]| -> f64 {
            let mut worst: f64 = 0.0;
            for i in 0..N {
                for j in 0..N {
                    worst = worst.max((f.cov[i * N + j] - joint[i * d + j]).abs());
                }
                for bb in 0..2 {
                    for j in 0..B {
                        worst = worst.max((f.cross[bb][i * B + j] - joint[i * d + N + bb * B + j]).abs());
                    }
                }
            }
            worst
        };
        for step in 0..6 {
            // A step: the state's transition from propagate's Phi, block 0 driving it.
            let (h, a_v, a_w) = (0.01, draw(9, 1.0), draw(9, 1.0));
            let jac = draw(3 * B, 1.0);
            let c0 = block(&joint, 0);
            f.propagate(
                h,
                [0.0; 3],
                &a_v.clone().try_into().unwrap(),
                &a_w.clone().try_into().unwrap(),
                0.0,
                0.0,
                &[Consider {
                    block: 0,
                    cov: &c0,
                    jac: &jac,
                }],
            );
            let mut phi = vec![0.0; d * d];
            for k in 0..d {
                phi[k * d + k] = 1.0;
            }
            for i in 0..3 {
                phi[i * d + 3 + i] = h;
                for j in 0..3 {
                    phi[(3 + i) * d + 3 + j] += h * a_v[i * 3 + j];
                    phi[(3 + i) * d + 6 + j] = h * a_w[i * 3 + j];
                    phi[i * d + 3 + j] += 0.5 * h * h * a_v[i * 3 + j];
                    phi[i * d + 6 + j] = 0.5 * h * h * a_w[i * 3 + j];
                }
                for j in 0..B {
                    phi[i * d + N + j] = 0.5 * h * h * jac[i * B + j];
                    phi[(3 + i) * d + N + j] = h * jac[i * B + j];
                }
            }
            // The blocks' own transitions.
            for b in 0..2 {
                let mut p = draw(B * B, 0.1);
                for k in 0..B {
                    p[k * B + k] += 1.0;
                }
                f.carry(b, &p);
                for i in 0..B {
                    for j in 0..B {
                        phi[(N + b * B + i) * d + N + b * B + j] = p[i * B + j];
                    }
                }
            }
            joint = mul(&mul(&phi, &joint, d, d, d), &tr(&phi, d, d), d, d, d);
            assert!(
                compare(&f, &joint) < 1e-12,
                "step {step} propagated: {}",
                compare(&f, &joint)
            );
            // Block 1's own fix: X (I - K H)^T with its gain from its covariance.
            let c1 = block(&joint, 1);
            let hq = draw(2 * B, 1.0);
            let mut sq = mul(&mul(&hq, &c1, 2, B, B), &tr(&hq, 2, B), 2, B, 2);
            sq[0] += 0.01;
            sq[3] += 0.01;
            let det = sq[0] * sq[3] - sq[1] * sq[2];
            let sinv = [sq[3] / det, -sq[1] / det, -sq[2] / det, sq[0] / det];
            let kq = mul(&mul(&c1, &tr(&hq, 2, B), B, B, 2), &sinv, B, 2, 2);
            let mut ikh = vec![0.0; d * d];
            for k in 0..d {
                ikh[k * d + k] = 1.0;
            }
            let kh = mul(&kq, &hq, B, 2, B);
            for i in 0..B {
                for j in 0..B {
                    ikh[(N + B + i) * d + N + B + j] -= kh[i * B + j];
                }
            }
            let mut carried = f.cross(1).to_vec();
            let mut c1m = c1.clone();
            update(
                &mut c1m,
                B,
                &hq,
                &[0.0, 0.0],
                &[0.01, 0.0, 0.0, 0.01],
                f64::INFINITY,
                &mut carried,
            )
            .unwrap();
            f.cross_mut(1).copy_from_slice(&carried);
            let mut kn = vec![0.0; d * 2];
            for i in 0..B {
                for a in 0..2 {
                    kn[(N + B + i) * 2 + a] = kq[i * 2 + a];
                }
            }
            joint = mul(&mul(&ikh, &joint, d, d, d), &tr(&ikh, d, d), d, d, d);
            let knr = mul(
                &mul(&kn, &[0.01, 0.0, 0.0, 0.01], d, 2, 2),
                &tr(&kn, d, 2),
                d,
                2,
                d,
            );
            for (j, v) in joint.iter_mut().zip(&knr) {
                *j += v;
            }
            assert!(
                compare(&f, &joint) < 1e-12,
                "step {step} fixed: {}",
                compare(&f, &joint)
            );
            // Schmidt's update reading block (step % 2).
            let b = step % 2;
            let hx = draw(3 * N, 1.0);
            let jx = draw(3 * B, 1.0);
            let noise = [0.02, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 0.02];
            let cb = block(&joint, b);
            f.update(
                &hx,
                &[0.0; 3],
                &noise,
                f64::INFINITY,
                Some(Consider {
                    block: b,
                    cov: &cb,
                    jac: &jx,
                }),
            )
            .unwrap();
            let mut hj = vec![0.0; 3 * d];
            for a in 0..3 {
                for k in 0..N {
                    hj[a * d + k] = hx[a * N + k];
                }
                for k in 0..B {
                    hj[a * d + N + b * B + k] = jx[a * B + k];
                }
            }
            let mut sj = mul(&mul(&hj, &joint, 3, d, d), &tr(&hj, 3, d), 3, d, 3);
            for k in 0..3 {
                sj[k * 4] += 0.02;
            }
            let mut sl = sj.clone();
            assert!(super::super::quad::cholesky(&mut sl, 3));
            let pht = mul(&joint, &tr(&hj, 3, d), d, d, 3);
            let mut kj = vec![0.0; d * 3];
            for i in 0..N {
                let mut row = pht[i * 3..i * 3 + 3].to_vec();
                cholesky_solve(&sl, 3, &mut row);
                kj[i * 3..i * 3 + 3].copy_from_slice(&row);
            }
            let mut ikh = vec![0.0; d * d];
            for k in 0..d {
                ikh[k * d + k] = 1.0;
            }
            let kh = mul(&kj, &hj, d, 3, d);
            for (e, v) in ikh.iter_mut().zip(&kh) {
                *e -= v;
            }
            joint = mul(&mul(&ikh, &joint, d, d, d), &tr(&ikh, d, d), d, d, d);
            let knr = mul(&mul(&kj, &noise, d, 3, 3), &tr(&kj, d, 3), d, 3, d);
            for (j, v) in joint.iter_mut().zip(&knr) {
                *j += v;
            }
            let mut worst: f64 = 0.0;
            for i in 0..N {
                for j in 0..N {
                    worst = worst.max((f.cov[i * N + j] - joint[i * d + j]).abs());
                }
                for bb in 0..2 {
                    for j in 0..B {
                        worst = worst.max((f.cross[bb][i * B + j] - joint[i * d + N + bb * B + j]).abs());
                    }
                }
            }
            assert!(worst < 1e-12, "step {step}: {worst}");
        }
    }
}
