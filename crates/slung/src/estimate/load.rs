//! The load's filter: position, velocity and the wind, propagated by the cable forces
//! the team feels (the sum of `T_i q_i`, each from a quadrotor's accelerometer, attitude,
//! thrust and the drag of the estimated wind on it), the load's own drag and gravity, and
//! corrected by where the taut cables put the load (each quadrotor's position estimate
//! minus the cable's stretched length along its direction), by a slack-judged cable's
//! length when the estimate has strayed beyond it, and by the load's own sensors when it
//! carries any. An extended Kalman filter: drag is quadratic in the
//! airspeed.

use super::quad::{nees, selection, symmetrize, update};

/// Length of the load filter's state: position, velocity, wind.
pub const LOAD_STATE_LEN: usize = 9;
const N: usize = LOAD_STATE_LEN;

/// An extended Kalman filter on the load's position and velocity and the wind.
#[derive(Clone, Debug)]
pub struct LoadFilter {
    x: [f64; N],
    cov: Vec<f64>,
    history: std::collections::VecDeque<(f64, [f64; N])>,
    t: f64,
    keep: f64,
}

impl LoadFilter {
    /// A filter at `t` with position `p`, velocity `v`, still air, and diagonal prior
    /// standard deviations (position, velocity, horizontal wind, vertical wind); `keep`
    /// (s): how far back late fixes may reach.
    pub fn new(t: f64, p: [f64; 3], v: [f64; 3], prior: [f64; 4], keep: f64) -> Self {
        let mut cov = vec![0.0; N * N];
        for k in 0..N {
            let s = if k == 8 { prior[3] } else { prior[k / 3] };
            cov[k * N + k] = s * s;
        }
        Self {
            x: [p[0], p[1], p[2], v[0], v[1], v[2], 0.0, 0.0, 0.0],
            cov,
            history: std::collections::VecDeque::new(),
            t,
            keep,
        }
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

    /// Propagates over `h` with the acceleration `a` held, its Jacobians in the
    /// velocity `a_v` and the wind `a_w` (3 x 3, row-major), white acceleration noise of
    /// variance `var` per axis (over the step) and a wind random walk of variance
    /// `wind_var` per axis.
    pub fn propagate(
        &mut self,
        h: f64,
        a: [f64; 3],
        a_v: &[f64; 9],
        a_w: &[f64; 9],
        var: f64,
        wind_var: f64,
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
        let mut tmp = [0.0; N * N];
        for i in 0..N {
            for j in 0..N {
                tmp[i * N + j] = (0..N).map(|k| phi[i * N + k] * self.cov[k * N + j]).sum();
            }
        }
        for i in 0..N {
            for j in 0..N {
                self.cov[i * N + j] = (0..N).map(|k| tmp[i * N + k] * phi[j * N + k]).sum();
            }
        }
        let (gp, gv) = (0.5 * h * h, h);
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

    /// A fix of the position taken at `t_taken`, `z` with noise covariance `noise`
    /// (3 x 3): the NIS, or `None` when refused (NIS above `gate`, or an innovation
    /// covariance that is not positive definite).
    pub fn position(&mut self, t_taken: f64, z: [f64; 3], noise: &[f64; 9], gate: f64) -> Option<f64> {
        let p = self.position_at(t_taken);
        let r: Vec<f64> = (0..3).map(|k| z[k] - p[k]).collect();
        let (dx, nis) = update(&mut self.cov, N, &selection(&[0, 1, 2], N), &r, noise, gate)?;
        self.correct(&dx);
        Some(nis)
    }

    /// A cable's measurement of the position now: `z` (computed with the wind
    /// estimate) minus the position estimate, with `dz/dw` = `z_w` (3 x 3) and noise
    /// covariance `noise`; the NIS, or `None` when refused.
    pub fn cable(&mut self, z: [f64; 3], z_w: &[f64; 9], noise: &[f64; 9], gate: f64) -> Option<f64> {
        let r: Vec<f64> = (0..3).map(|k| z[k] - self.x[k]).collect();
        // r = dp - z_w dw + noise.
        let mut h = selection(&[0, 1, 2], N);
        for a in 0..3 {
            for b in 0..3 {
                h[a * N + 6 + b] = -z_w[a * 3 + b];
            }
        }
        let (dx, nis) = update(&mut self.cov, N, &h, &r, noise, gate)?;
        self.correct(&dx);
        Some(nis)
    }

    /// A cable's length as a measurement of the distance from `anchor` (the
    /// quadrotor's position estimate) to the load: `length` with variance `var`; the
    /// NIS, or `None` when refused.
    pub fn range(&mut self, anchor: [f64; 3], length: f64, var: f64, gate: f64) -> Option<f64> {
        let d = [0, 1, 2].map(|k| self.x[k] - anchor[k]);
        let dist = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        if dist < 1e-9 {
            return None;
        }
        let mut h = vec![0.0; N];
        for k in 0..3 {
            h[k] = d[k] / dist;
        }
        let (dx, nis) = update(&mut self.cov, N, &h, &[length - dist], &[var], gate)?;
        self.correct(&dx);
        Some(nis)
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
