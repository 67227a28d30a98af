//! A quadrotor's error-state (multiplicative) Kalman filter: the nominal state
//! (position, velocity, attitude, accelerometer and gyroscope biases) propagated by the
//! IMU at its rate, the error state `dp, dv, dtheta, db_a, db_g` (the attitude error in
//! the body frame, as MODEL.md's error state) carrying the covariance, and the position
//! fixes as updates, each against the estimate at the instant the fix was taken.

use super::{Fix, ImuSample};
use crate::math::{cross, quat_conj, quat_exp, quat_log, quat_mul, quat_normalize, quat_to_matrix};
use std::collections::VecDeque;

/// Length of a quadrotor filter's error state.
pub const QUAD_ERROR_LEN: usize = 15;
const N: usize = QUAD_ERROR_LEN;

/// The IMU's noise as the filter models it (MODEL.md's keys).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuNoise {
    /// m/s^2 per sample.
    pub accel: f64,
    /// rad/s per sample.
    pub gyro: f64,
    /// m/s^2 per sqrt(s).
    pub accel_walk: f64,
    /// rad/s per sqrt(s).
    pub gyro_walk: f64,
}

/// Cholesky factor of the `n x n` row-major `a` in place (lower triangle); `false` when
/// it is not positive definite.
pub(super) fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solves `L L^T y = b` in place for a factor from [`cholesky`].
pub(super) fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// The innovation covariance `s` (`m x m`) symmetrized and factored in place (its
/// Cholesky factor after), the NIS `r^T S^-1 r` and `S^-1 r`; `None` when `s` is not
/// positive definite or the NIS exceeds `gate` (or is not finite).
pub(super) fn innovation(s: &mut [f64], m: usize, r: &[f64], gate: f64) -> Option<(f64, Vec<f64>)> {
    symmetrize(s, m);
    if !cholesky(s, m) {
        return None;
    }
    let mut y = r.to_vec();
    cholesky_solve(s, m, &mut y);
    let nis: f64 = r.iter().zip(&y).map(|(a, b)| a * b).sum();
    (nis <= gate && nis.is_finite()).then_some((nis, y))
}

/// A Kalman update of a covariance `p` (`dim x dim`, row-major) by a measurement with
/// Jacobian `h` (`m x dim`), residual `r` and noise covariance `noise` (`m x m`):
/// returns the correction and the NIS `r^T S^-1 r`, or `None` when `S` is not positive
/// definite or the NIS exceeds `gate` (the measurement is then refused as an outlier
/// and `p` is unchanged). `carried` (`k x dim`, row-major): another filter's
/// cross-covariance with this state, which the correction moves as it moves the error,
/// `X (I - K H)^T`.
pub(super) fn update(
    p: &mut [f64],
    dim: usize,
    h: &[f64],
    r: &[f64],
    noise: &[f64],
    gate: f64,
    carried: &mut [f64],
) -> Option<(Vec<f64>, f64)> {
    let m = r.len();
    // PH^T (dim x m), then S = H P H^T + R.
    let mut pht = vec![0.0; dim * m];
    for i in 0..dim {
        for a in 0..m {
            let mut acc = 0.0;
            for k in 0..dim {
                acc += p[i * dim + k] * h[a * dim + k];
            }
            pht[i * m + a] = acc;
        }
    }
    let mut s = noise.to_vec();
    for a in 0..m {
        for b in 0..m {
            let mut acc = 0.0;
            for k in 0..dim {
                acc += h[a * dim + k] * pht[k * m + b];
            }
            s[a * m + b] += acc;
        }
    }
    let (nis, y) = innovation(&mut s, m, r, gate)?;
    let dx: Vec<f64> = (0..dim)
        .map(|i| (0..m).map(|a| pht[i * m + a] * y[a]).sum())
        .collect();
    // P -= PH^T S^-1 H P, with H P = (P H^T)^T.
    let mut w = vec![0.0; m * dim];
    for j in 0..dim {
        let mut col: Vec<f64> = (0..m).map(|a| pht[j * m + a]).collect();
        cholesky_solve(&s, m, &mut col);
        for a in 0..m {
            w[a * dim + j] = col[a];
        }
    }
    for i in 0..dim {
        for j in 0..dim {
            let mut acc = 0.0;
            for a in 0..m {
                acc += pht[i * m + a] * w[a * dim + j];
            }
            p[i * dim + j] -= acc;
        }
    }
    symmetrize(p, dim);
    // X (I - K H)^T = X - (X H^T) S^-1 H P, with S^-1 H P = w.
    for row in carried.chunks_mut(dim) {
        let xh: Vec<f64> = (0..m)
            .map(|a| (0..dim).map(|k| row[k] * h[a * dim + k]).sum())
            .collect();
        for (j, x) in row.iter_mut().enumerate() {
            *x -= (0..m).map(|a| xh[a] * w[a * dim + j]).sum::<f64>();
        }
    }
    Some((dx, nis))
}

/// The Jacobian (`rows.len() x dim`) that picks the entries `rows` of the error state.
pub(super) fn selection(rows: &[usize], dim: usize) -> Vec<f64> {
    let mut h = vec![0.0; rows.len() * dim];
    for (a, &c) in rows.iter().enumerate() {
        h[a * dim + c] = 1.0;
    }
    h
}

pub(super) fn symmetrize(p: &mut [f64], dim: usize) {
    for i in 0..dim {
        for j in i + 1..dim {
            let v = 0.5 * (p[i * dim + j] + p[j * dim + i]);
            p[i * dim + j] = v;
            p[j * dim + i] = v;
        }
    }
}

/// Where a matrix of at most 15 x 15 (row-major) is not zero: each row's nonzero
/// columns in order. A product that runs over them adds the same terms in the same
/// order as the dense one, less the zeros, so it gives the same numbers; a quadrotor's
/// transition is block triangular, 87 of its 225 entries at most.
pub(super) struct Pattern {
    cols: [[u8; N]; N],
    len: [u8; N],
}

impl Pattern {
    /// The pattern of the `rows x cols` row-major `a`.
    pub(super) fn of(a: &[f64], rows: usize, cols: usize) -> Self {
        debug_assert!(rows <= N && cols <= N && a.len() >= rows * cols);
        let mut p = Self {
            cols: [[0; N]; N],
            len: [0; N],
        };
        for i in 0..rows {
            for j in 0..cols {
                if a[i * cols + j] != 0.0 {
                    p.cols[i][p.len[i] as usize] = j as u8;
                    p.len[i] += 1;
                }
            }
        }
        p
    }

    /// Where a quadrotor's error-state Jacobian `F` and its transition
    /// `Phi = I + F h + (F h)^2 / 2` can be nonzero (see [`QuadFilter`]'s propagation),
    /// whatever the sample: a superset of either's nonzero entries, so products over
    /// them give the dense ones' numbers.
    fn quadrotor() -> &'static (Self, Self) {
        static PATTERNS: std::sync::OnceLock<(Pattern, Pattern)> = std::sync::OnceLock::new();
        PATTERNS.get_or_init(|| {
            // Ones where F may be nonzero: dp' = dv; dv' in dtheta, db_a; dtheta' in
            // dtheta, db_g (its own axis).
            let mut f = [0.0; N * N];
            for i in 0..3 {
                f[i * N + 3 + i] = 1.0;
                f[(6 + i) * N + 12 + i] = 1.0;
                for j in 0..3 {
                    f[(3 + i) * N + 6 + j] = 1.0;
                    f[(3 + i) * N + 9 + j] = 1.0;
                    f[(6 + i) * N + 6 + j] = 1.0;
                }
            }
            // Nonnegative entries: I + F + F^2 has no cancellation, so it is nonzero
            // wherever Phi may be.
            let mut phi = [0.0; N * N];
            for i in 0..N {
                for j in 0..N {
                    let f2: f64 = (0..N).map(|k| f[i * N + k] * f[k * N + j]).sum();
                    phi[i * N + j] = f[i * N + j] + f2 + if i == j { 1.0 } else { 0.0 };
                }
            }
            (Pattern::of(&f, N, N), Pattern::of(&phi, N, N))
        })
    }

    /// Row `i`'s nonzero columns.
    pub(super) fn row(&self, i: usize) -> &[u8] {
        &self.cols[i][..self.len[i] as usize]
    }

    /// `out = A B` over this pattern of `A` (row-major, `out.len() / C` rows of
    /// `a_cols`), `B` row-major with `C` columns: each row of `out` the sum, in column
    /// order, of `B`'s rows that the row of `A` reaches.
    pub(super) fn product<const C: usize>(&self, a: &[f64], a_cols: usize, b: &[f64], out: &mut [f64]) {
        for (i, row) in out.chunks_exact_mut(C).enumerate() {
            let mut acc = [0.0; C];
            for &k in self.row(i) {
                let aik = a[i * a_cols + k as usize];
                let bk: &[f64; C] = b[k as usize * C..(k as usize + 1) * C]
                    .try_into()
                    .expect("a row of C");
                for (x, bkj) in acc.iter_mut().zip(bk) {
                    *x += aik * bkj;
                }
            }
            row.copy_from_slice(&acc);
        }
    }
}

fn mat_vec(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|k| r[k][0] * v[0] + r[k][1] * v[1] + r[k][2] * v[2])
}

/// The nominal state at an IMU instant, kept for fixes that arrive late.
#[derive(Clone, Copy, Debug)]
struct Past {
    t: f64,
    p: [f64; 3],
    v: [f64; 3],
    q: [f64; 4],
}

/// One quadrotor's error-state Kalman filter.
#[derive(Clone, Debug)]
pub struct QuadFilter {
    t: f64,
    p: [f64; 3],
    v: [f64; 3],
    q: [f64; 4],
    ba: [f64; 3],
    bg: [f64; 3],
    cov: Vec<f64>,
    held: Option<ImuSample>,
    noise: ImuNoise,
    gravity: f64,
    history: VecDeque<Past>,
    keep: f64,
}

impl QuadFilter {
    /// A filter at `t` with the nominal state `p, v, q`, zero biases, and a diagonal
    /// prior of these standard deviations (`[position, velocity, attitude, accel bias,
    /// gyro bias]`); `keep` (s): how far back late fixes may reach.
    pub fn new(
        t: f64,
        (p, v, q): ([f64; 3], [f64; 3], [f64; 4]),
        prior: [f64; 5],
        noise: ImuNoise,
        gravity: f64,
        keep: f64,
    ) -> Self {
        let mut cov = vec![0.0; N * N];
        for k in 0..N {
            cov[k * N + k] = prior[k / 3] * prior[k / 3];
        }
        Self {
            t,
            p,
            v,
            q: quat_normalize(q),
            ba: [0.0; 3],
            bg: [0.0; 3],
            cov,
            held: None,
            noise,
            gravity,
            history: VecDeque::new(),
            keep,
        }
    }

    /// The covariance (15 x 15, row-major, error-state order `dp, dv, dtheta, db_a,
    /// db_g`).
    pub fn covariance(&self) -> &[f64] {
        &self.cov
    }

    /// The estimated biases `(b_a, b_g)`.
    pub fn biases(&self) -> ([f64; 3], [f64; 3]) {
        (self.ba, self.bg)
    }

    /// The time of the last IMU sample.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The held sample's bias-corrected specific force (body) and rate.
    pub fn corrected(&self) -> ([f64; 3], [f64; 3]) {
        let s = self.held.unwrap_or_default();
        (
            [0, 1, 2].map(|k| s.accel[k] - self.ba[k]),
            [0, 1, 2].map(|k| s.gyro[k] - self.bg[k]),
        )
    }

    /// The attitude estimate as a rotation matrix (body to world).
    pub fn rotation(&self) -> [[f64; 3]; 3] {
        quat_to_matrix(self.q)
    }

    /// The IMU sample at `t`: the filter is first propagated from its last sample's
    /// time to `t` with that sample held, then holds this one. Returns the error state's
    /// transition over the step (15 x 15, row-major; the identity when it did not move).
    pub fn imu(&mut self, t: f64, sample: ImuSample) -> [f64; N * N] {
        let mut phi = [0.0; N * N];
        for k in 0..N {
            phi[k * N + k] = 1.0;
        }
        if let Some(s) = self.held {
            let h = t - self.t;
            if h > 0.0 {
                // The mean of the interval's two samples: second order in the step.
                let mean = ImuSample {
                    accel: [0, 1, 2].map(|k| 0.5 * (s.accel[k] + sample.accel[k])),
                    gyro: [0, 1, 2].map(|k| 0.5 * (s.gyro[k] + sample.gyro[k])),
                };
                phi = self.propagate(h, mean);
            }
        }
        self.t = t;
        self.held = Some(sample);
        self.history.push_back(Past {
            t,
            p: self.p,
            v: self.v,
            q: self.q,
        });
        while self.history.front().is_some_and(|e| e.t < t - self.keep) && self.history.len() > 1 {
            self.history.pop_front();
        }
        phi
    }

    fn propagate(&mut self, h: f64, s: ImuSample) -> [f64; N * N] {
        let ab = [0, 1, 2].map(|k| s.accel[k] - self.ba[k]);
        let w = [0, 1, 2].map(|k| s.gyro[k] - self.bg[k]);
        let r = quat_to_matrix(self.q);
        let aw = mat_vec(&r, ab);
        let a = [aw[0], aw[1], aw[2] - self.gravity];
        for (k, ak) in a.iter().enumerate() {
            self.p[k] += self.v[k] * h + 0.5 * ak * h * h;
            self.v[k] += ak * h;
        }
        self.q = quat_normalize(quat_mul(self.q, quat_exp(w.map(|c| c * h))));
        // F (continuous): dp' = dv; dv' = -R [a_b]x dtheta - R db_a;
        // dtheta' = -[w]x dtheta - db_g. Phi = I + F h + (F h)^2 / 2.
        let mut f = [0.0; N * N];
        for k in 0..3 {
            f[k * N + 3 + k] = 1.0;
            f[(6 + k) * N + 12 + k] = -1.0;
        }
        for i in 0..3 {
            for j in 0..3 {
                // (R [a]x)_{ij} = sum_k R_ik [a]x_kj, [a]x e_j = a x e_j.
                let mut e = [0.0; 3];
                e[j] = 1.0;
                let c = cross(ab, e);
                f[(3 + i) * N + 6 + j] = -(r[i][0] * c[0] + r[i][1] * c[1] + r[i][2] * c[2]);
                f[(3 + i) * N + 9 + j] = -r[i][j];
                let cw = cross(w, e);
                f[(6 + i) * N + 6 + j] = -cw[i];
            }
        }
        let (fp, pp) = Pattern::quadrotor();
        let mut phi = [0.0; N * N];
        for i in 0..N {
            let mut f2 = [0.0; N];
            for &k in fp.row(i) {
                let fik = f[i * N + k as usize];
                for (x, fkj) in f2.iter_mut().zip(&f[k as usize * N..(k as usize + 1) * N]) {
                    *x += fik * fkj;
                }
            }
            for j in 0..N {
                phi[i * N + j] = f[i * N + j] * h + 0.5 * f2[j] * h * h + if i == j { 1.0 } else { 0.0 };
            }
        }
        // P = Phi P Phi^T over Phi's nonzero entries.
        let mut tmp = [0.0; N * N];
        pp.product::<N>(&phi, N, &self.cov, &mut tmp);
        // (Phi P) Phi^T = (Phi (Phi P)^T)^T, both products over Phi's rows.
        let mut tmp_t = [0.0; N * N];
        for i in 0..N {
            for j in 0..N {
                tmp_t[j * N + i] = tmp[i * N + j];
            }
        }
        let mut out_t = [0.0; N * N];
        pp.product::<N>(&phi, N, &tmp_t, &mut out_t);
        for i in 0..N {
            for j in 0..N {
                self.cov[i * N + j] = out_t[j * N + i];
            }
        }
        let nz = &self.noise;
        for k in 0..3 {
            self.cov[(3 + k) * N + 3 + k] += (nz.accel * h).powi(2);
            self.cov[(6 + k) * N + 6 + k] += (nz.gyro * h).powi(2);
            self.cov[(9 + k) * N + 9 + k] += nz.accel_walk * nz.accel_walk * h;
            self.cov[(12 + k) * N + 12 + k] += nz.gyro_walk * nz.gyro_walk * h;
        }
        symmetrize(&mut self.cov, N);
        phi
    }

    /// The nominal state at `t` (at most the latest sample's time: an older instant is
    /// read from the history, a later one extrapolated with the held sample):
    /// position, velocity, attitude and body rate.
    pub fn state_at(&self, t: f64) -> ([f64; 3], [f64; 3], [f64; 4], [f64; 3]) {
        let (ab, w) = self.corrected();
        let (base, dt) = if t >= self.t {
            (
                Past {
                    t: self.t,
                    p: self.p,
                    v: self.v,
                    q: self.q,
                },
                t - self.t,
            )
        } else {
            let e = self
                .history
                .iter()
                .rev()
                .find(|e| e.t <= t)
                .or(self.history.front())
                .copied()
                .unwrap_or(Past {
                    t: self.t,
                    p: self.p,
                    v: self.v,
                    q: self.q,
                });
            (e, t - e.t)
        };
        let r = quat_to_matrix(base.q);
        let aw = mat_vec(&r, ab);
        let a = [aw[0], aw[1], aw[2] - self.gravity];
        let p = [0, 1, 2].map(|k| base.p[k] + base.v[k] * dt + 0.5 * a[k] * dt * dt);
        let v = [0, 1, 2].map(|k| base.v[k] + a[k] * dt);
        let q = quat_normalize(quat_mul(base.q, quat_exp(w.map(|c| c * dt))));
        (p, v, q, w)
    }

    /// A fix taken at `t_taken` with the given noise standard deviations (position,
    /// attitude, velocity): its residual is against the estimate at `t_taken`, the
    /// correction applied now. `carried`: another filter's cross-covariance with this
    /// one's error state (`k x 15`), moved by the correction. Returns the NIS and its
    /// degrees of freedom, or `None` when the update was refused (innovation covariance
    /// not positive definite).
    pub fn fix(
        &mut self,
        t_taken: f64,
        fix: &Fix,
        sigma: [f64; 3],
        carried: &mut [f64],
    ) -> Option<(f64, usize)> {
        let (p, v, q, _) = self.state_at(t_taken);
        let (rows, r, var): (Vec<usize>, Vec<f64>, Vec<f64>) = match fix {
            Fix::Mocap { position, attitude } => {
                let e = quat_log(quat_mul(quat_conj(q), *attitude));
                (
                    (0..3).chain(6..9).collect(),
                    (0..3).map(|k| position[k] - p[k]).chain(e).collect(),
                    [sigma[0]; 3].into_iter().chain([sigma[1]; 3]).collect(),
                )
            }
            Fix::Gnss { position, velocity } => (
                (0..6).collect(),
                (0..3)
                    .map(|k| position[k] - p[k])
                    .chain((0..3).map(|k| velocity[k] - v[k]))
                    .collect(),
                [sigma[0]; 3].into_iter().chain([sigma[2]; 3]).collect(),
            ),
        };
        let m = rows.len();
        let mut noise = vec![0.0; m * m];
        for k in 0..m {
            noise[k * m + k] = var[k] * var[k];
        }
        let (dx, nis) = update(
            &mut self.cov,
            N,
            &selection(&rows, N),
            &r,
            &noise,
            f64::INFINITY,
            carried,
        )?;
        self.inject(&dx);
        Some((nis, m))
    }

    fn inject(&mut self, dx: &[f64]) {
        for k in 0..3 {
            self.p[k] += dx[k];
            self.v[k] += dx[3 + k];
            self.ba[k] += dx[9 + k];
            self.bg[k] += dx[12 + k];
        }
        self.q = quat_normalize(quat_mul(self.q, quat_exp([dx[6], dx[7], dx[8]])));
        // The history moves with the estimate, so a later late fix compares against
        // the corrected path.
        for e in self.history.iter_mut() {
            for k in 0..3 {
                e.p[k] += dx[k];
                e.v[k] += dx[3 + k];
            }
            e.q = quat_normalize(quat_mul(e.q, quat_exp([dx[6], dx[7], dx[8]])));
        }
    }

    /// The error state of the truth against the estimate at the last IMU instant,
    /// `dp, dv, dtheta, db_a, db_g`.
    pub fn error(&self, p: &[f64], v: &[f64], q: [f64; 4], ba: [f64; 3], bg: [f64; 3]) -> [f64; N] {
        let mut e = [0.0; N];
        let th = quat_log(quat_mul(quat_conj(self.q), q));
        for k in 0..3 {
            e[k] = p[k] - self.p[k];
            e[3 + k] = v[k] - self.v[k];
            e[6 + k] = th[k];
            e[9 + k] = ba[k] - self.ba[k];
            e[12 + k] = bg[k] - self.bg[k];
        }
        e
    }

    /// The normalised estimation error squared `e^T P^-1 e` of an error state.
    pub fn nees(&self, e: &[f64; N]) -> f64 {
        nees(&self.cov, N, e)
    }
}

/// `e^T P^-1 e` (NaN when `P` is not positive definite).
pub(super) fn nees(cov: &[f64], dim: usize, e: &[f64]) -> f64 {
    let mut l = cov.to_vec();
    if !cholesky(&mut l, dim) {
        return f64::NAN;
    }
    let mut y = e.to_vec();
    cholesky_solve(&l, dim, &mut y);
    e.iter().zip(&y).map(|(a, b)| a * b).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The propagation over Phi's pattern gives the dense `Phi P Phi^T` (to rounding:
    /// the reference sums in another order), for a tilted, spinning, accelerating quadrotor with biases and a full
    /// covariance: the pattern holds every entry of Phi that is not zero.
    #[test]
    fn the_sparse_propagation_is_the_dense_one() {
        let noise = ImuNoise {
            accel: 0.0,
            gyro: 0.0,
            accel_walk: 0.0,
            gyro_walk: 0.0,
        };
        let q = quat_normalize([0.9, 0.2, -0.3, 0.1]);
        let mut f = QuadFilter::new(
            0.0,
            ([1.0, 2.0, 3.0], [0.3, -0.2, 0.1], q),
            [0.1; 5],
            noise,
            9.81,
            0.1,
        );
        f.ba = [0.02, -0.01, 0.03];
        f.bg = [0.001, 0.002, -0.003];
        // A full covariance: L L^T of a dense lower triangle.
        let l: Vec<f64> = (0..N * N)
            .map(|e| {
                if e % N <= e / N {
                    0.1 + 0.01 * ((e * 7919) % 13) as f64
                } else {
                    0.0
                }
            })
            .collect();
        for i in 0..N {
            for j in 0..N {
                f.cov[i * N + j] = (0..N).map(|k| l[i * N + k] * l[j * N + k]).sum();
            }
        }
        let before = f.cov.clone();
        let s = ImuSample {
            accel: [0.4, -0.7, 9.9],
            gyro: [0.3, -0.5, 0.8],
        };
        let phi = f.propagate(0.002, s);
        let (_, pattern) = Pattern::quadrotor();
        for i in 0..N {
            for j in 0..N {
                if phi[i * N + j] != 0.0 {
                    assert!(
                        pattern.row(i).contains(&(j as u8)),
                        "Phi[{i}][{j}] outside the pattern"
                    );
                }
            }
        }
        let mut dense = vec![0.0; N * N];
        for i in 0..N {
            for j in 0..N {
                let mut acc = 0.0;
                for a in 0..N {
                    for b in 0..N {
                        acc += phi[i * N + a] * before[a * N + b] * phi[j * N + b];
                    }
                }
                dense[i * N + j] = acc;
            }
        }
        let worst = dense
            .iter()
            .zip(&f.cov)
            .map(|(d, c)| (d - c).abs() / d.abs().max(1e-300))
            .fold(0.0, f64::max);
        // A different order of the same sums: a few rounding errors of 225 terms.
        assert!(
            worst < 1e-12,
            "sparse and dense Phi P Phi^T differ by {worst:e} (relative)"
        );
    }
}
