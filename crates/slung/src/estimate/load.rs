//! The load's filter: position and velocity, propagated by the cable forces the team
//! feels (the sum of `T_i q_i`, each from a quadrotor's accelerometer, attitude and
//! thrust) and gravity, and corrected by where the taut cables put the load (each
//! quadrotor's position estimate minus the cable's stretched length along its
//! direction) and by the load's own sensors when it carries any.

use super::quad::{nees, symmetrize, update};

const N: usize = 6;

/// A Kalman filter on the load's position and velocity.
#[derive(Clone, Debug)]
pub struct LoadFilter {
    x: [f64; N],
    cov: Vec<f64>,
    history: std::collections::VecDeque<(f64, [f64; N])>,
    t: f64,
    keep: f64,
}

impl LoadFilter {
    /// A filter at `t` with position `p`, velocity `v` and diagonal prior standard
    /// deviations; `keep` (s): how far back late fixes may reach.
    pub fn new(t: f64, p: [f64; 3], v: [f64; 3], prior: [f64; 2], keep: f64) -> Self {
        let mut cov = vec![0.0; N * N];
        for k in 0..N {
            cov[k * N + k] = prior[k / 3] * prior[k / 3];
        }
        Self {
            x: [p[0], p[1], p[2], v[0], v[1], v[2]],
            cov,
            history: std::collections::VecDeque::new(),
            t,
            keep,
        }
    }

    /// Position and velocity.
    pub fn state(&self) -> [f64; N] {
        self.x
    }

    /// The covariance (6 x 6, row-major).
    pub fn covariance(&self) -> &[f64] {
        &self.cov
    }

    /// Propagates over `h` with the acceleration `a` held and white acceleration noise
    /// of variance `var` per axis (m^2/s^4, over the step).
    pub fn propagate(&mut self, h: f64, a: [f64; 3], var: f64) {
        for k in 0..3 {
            self.x[k] += self.x[3 + k] * h + 0.5 * a[k] * h * h;
            self.x[3 + k] += a[k] * h;
        }
        // P = Phi P Phi^T with Phi = [I hI; 0 I], then the noise through [h^2/2; h].
        let mut p = self.cov.clone();
        for i in 0..3 {
            for j in 0..N {
                p[i * N + j] += h * self.cov[(3 + i) * N + j];
            }
        }
        let q = p.clone();
        for i in 0..N {
            for j in 0..3 {
                p[i * N + j] += h * q[i * N + 3 + j];
            }
        }
        for k in 0..3 {
            let (gp, gv) = (0.5 * h * h, h);
            p[k * N + k] += gp * gp * var;
            p[k * N + 3 + k] += gp * gv * var;
            p[(3 + k) * N + k] += gp * gv * var;
            p[(3 + k) * N + 3 + k] += gv * gv * var;
        }
        self.cov = p;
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

    /// A measurement of the position taken at `t_taken`, `z` with noise covariance
    /// `noise` (3 x 3): the NIS, or `None` when refused.
    pub fn position(&mut self, t_taken: f64, z: [f64; 3], noise: &[f64; 9]) -> Option<f64> {
        let p = self.position_at(t_taken);
        let r: Vec<f64> = (0..3).map(|k| z[k] - p[k]).collect();
        let (dx, nis) = update(&mut self.cov, N, &[0, 1, 2], &r, noise)?;
        for (x, d) in self.x.iter_mut().zip(&dx) {
            *x += d;
        }
        for e in self.history.iter_mut() {
            for (x, d) in e.1.iter_mut().zip(&dx) {
                *x += d;
            }
        }
        Some(nis)
    }

    /// `e^T P^-1 e` for the truth `(p, v)`.
    pub fn nees(&self, p: &[f64], v: &[f64]) -> f64 {
        let e: Vec<f64> = (0..3)
            .map(|k| p[k] - self.x[k])
            .chain((0..3).map(|k| v[k] - self.x[3 + k]))
            .collect();
        nees(&self.cov, N, &e)
    }
}
