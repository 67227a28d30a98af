//! The loop around a sampled controller, modelled from what the controller knows: the
//! commands it sent, the measurement's latency and the motors' lag. From a measurement
//! of `s = t - latency` it predicts the state at the control instant `t` across the
//! commands already sent (the rotor thrusts following them as `dw/dt = (v - w) / T`,
//! modelled from the commands alone), and, with a disturbance observer, estimates the
//! accelerations the model misses (wind, drag, a wrong mass) on every quadrotor and on
//! the load.
//!
//! The prediction is the hybrid model's (each cable taut when stretched), in RK4 steps
//! of at most [`MAX_STEP`] within each piece of held command, the lagged thrusts in
//! closed form at every stage (`w(τ) = v + (w_a - v) e^{-(τ - a) / T}` over a piece
//! from `a` with command `v`), the estimated accelerations added to the velocities'.
//!
//! The observer: from the last measurement `z_{k-1}` the model predicts `ẑ_k` at the
//! new measurement's time; the velocity residual over the time between,
//! `r = (v(z_k) - v(ẑ_k)) / Δs`, is what the estimate missed, and the estimate moves
//! towards it as a first-order filter of time constant `T_d`:
//! `d ← d + Δs / (T_d + Δs) r`. A steady push is taken up fully (the estimate's fixed
//! point is the acceleration the model misses); the filter passes what varies slower
//! than `T_d` and averages the measurement noise over it.
//!
//! ```
//! use slung::control::loopmodel::LoopModel;
//! let team = slung::Team::open("paper3").unwrap();
//! let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let mut m = LoopModel::new(&team, 0.01, Some(0.02), Some(0.5)).unwrap();
//! // At rest under the hover thrusts the prediction stays at the equilibrium.
//! for k in 0..5 {
//!     let t = k as f64 * 0.01;
//!     let x = m.measured(t, &eq.state);
//!     m.sent(t, &eq.input);
//!     assert!((x[0] - eq.state[0]).abs() < 1e-9);
//! }
//! assert!(m.disturbance().iter().all(|d| d.abs() < 1e-6));
//! ```

use crate::dynamics::CableModes;
use crate::model::Team;
use std::collections::VecDeque;

/// The longest RK4 step of a prediction (s): the cables' stretch mode (about 26 rad/s
/// for paper3) and a 20 ms motor lag are integrated to a few parts in 1e5 per step.
pub const MAX_STEP: f64 = 0.005;

/// The longest latency modelled (s).
pub const MAX_LATENCY: f64 = 1.0;

/// Why a loop model cannot be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LoopModelError {
    /// A setting out of its range, named.
    #[error("{field} must be {rule}, got {value}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        rule: &'static str,
    },
}

/// The model of the loop (see the module documentation).
#[derive(Clone, Debug)]
pub struct LoopModel {
    team: Team,
    latency: f64,
    motor: Option<f64>,
    observer: Option<f64>,
    /// Commands sent, with their instants (oldest first; only those a later
    /// prediction can still need).
    sent: VecDeque<(f64, Vec<f64>)>,
    /// The last measurement `(s, z)` and the modelled rotor thrusts at `s`.
    last: Option<(f64, Vec<f64>, Option<Vec<f64>>)>,
    /// Estimated accelerations the model misses (m/s^2, world frame): every
    /// quadrotor's, then the load's.
    disturbance: Vec<f64>,
}

impl LoopModel {
    /// A loop with `latency` (s), motors of time constant `motor` (s, none: the thrust
    /// follows the command at once), and a disturbance observer of time constant
    /// `observer` (s) if given.
    pub fn new(
        team: &Team,
        latency: f64,
        motor: Option<f64>,
        observer: Option<f64>,
    ) -> Result<Self, LoopModelError> {
        let check = |field, value: f64, ok: bool, rule| {
            if ok {
                Ok(())
            } else {
                Err(LoopModelError::Setting { field, value, rule })
            }
        };
        check(
            "latency",
            latency,
            latency.is_finite() && (0.0..=MAX_LATENCY).contains(&latency),
            "from 0 to 1 s",
        )?;
        if let Some(t) = motor {
            check(
                "motor_time_constant",
                t,
                t.is_finite() && t > 0.0 && t <= 1.0,
                "above 0 and at most 1 s",
            )?;
        }
        if let Some(t) = observer {
            check(
                "observer",
                t,
                t.is_finite() && t > 0.0 && t <= 100.0,
                "a time constant above 0 and at most 100 s",
            )?;
        }
        Ok(Self {
            team: team.clone(),
            latency,
            motor,
            observer,
            sent: VecDeque::new(),
            last: None,
            disturbance: vec![0.0; 3 * (team.n() + 1)],
        })
    }

    /// The estimated accelerations the model misses (m/s^2, world frame): quadrotor
    /// `i`'s at `3 i..3 i + 3`, the load's last; zero without an observer.
    pub fn disturbance(&self) -> &[f64] {
        &self.disturbance
    }

    /// Takes the measurement `z` of `max(t - latency, 0)`: updates the observer and
    /// returns the state predicted at `t`.
    pub fn measured(&mut self, t: f64, z: &[f64]) -> Vec<f64> {
        let s = (t - self.latency).max(0.0);
        let Some(first) = self.sent.front().map(|(_, u)| u.clone()) else {
            self.last = Some((s, z.to_vec(), None));
            return z.to_vec();
        };
        let (s_prev, z_prev, w_prev) = self.last.take().unwrap_or((s, z.to_vec(), None));
        let w_prev = w_prev.unwrap_or(first);
        // The rotors at this measurement, and (with the observer) the model's
        // prediction of it from the last one.
        let mut w = w_prev.clone();
        if let Some(td) = self.observer
            && s > s_prev
        {
            let mut x = z_prev;
            self.carry_over(&mut x, &mut w, s_prev, s);
            let ds = s - s_prev;
            let alpha = ds / (td + ds);
            let lay = self.team.layout();
            let n = self.team.n();
            for b in 0..=n {
                let v = if b < n {
                    lay.quad_velocity(b)
                } else {
                    lay.load_velocity()
                };
                for j in 0..3 {
                    let r = (z[v.start + j] - x[v.start + j]) / ds;
                    self.disturbance[3 * b + j] += alpha * r;
                }
            }
        } else {
            for (b, v) in self.pieces(s_prev, s) {
                lag(&mut w, &v, b.1 - b.0, self.motor);
            }
        }
        let w_s = w.clone();
        let mut x = z.to_vec();
        self.carry_over(&mut x, &mut w, s, t);
        // What is older than this measurement no later prediction needs.
        while self.sent.len() > 1 && self.sent[1].0 <= s + 1e-12 {
            self.sent.pop_front();
        }
        self.last = Some((s, z.to_vec(), Some(w_s)));
        x
    }

    /// Records the command sent at `t` (held from `t` until the next).
    pub fn sent(&mut self, t: f64, u: &[f64]) {
        if self.sent.back().is_some_and(|(tb, _)| *tb >= t) {
            self.sent.pop_back();
        }
        self.sent.push_back((t, u.to_vec()));
        // The rotors start at the first command.
        if let Some((_, _, w @ None)) = &mut self.last {
            *w = Some(u.to_vec());
        }
    }

    /// Adds the estimated accelerations to the velocities' derivatives in `dx`.
    pub fn add_disturbance<T: crate::math::Scalar>(team: &Team, d: &[f64], dx: &mut [T]) {
        let lay = team.layout();
        let n = team.n();
        for b in 0..=n {
            let v = if b < n {
                lay.quad_velocity(b)
            } else {
                lay.load_velocity()
            };
            for j in 0..3 {
                dx[v.start + j] += T::from(d[3 * b + j]);
            }
        }
    }

    /// The command held at `tau` (the first sent before any).
    fn command_at(&self, tau: f64) -> &[f64] {
        self.sent
            .iter()
            .rev()
            .find(|(t, _)| *t <= tau + 1e-12)
            .or(self.sent.front())
            .map(|(_, u)| &u[..])
            .expect("a command was sent")
    }

    /// The pieces of held command over `[a, b]`: `((start, end), command)`.
    fn pieces(&self, a: f64, b: f64) -> Vec<((f64, f64), Vec<f64>)> {
        let mut out = Vec::new();
        if b <= a {
            return out;
        }
        let mut at = a;
        for (ti, _) in self
            .sent
            .iter()
            .filter(|(ti, _)| *ti > a + 1e-12 && *ti < b - 1e-12)
        {
            out.push(((at, *ti), self.command_at(at).to_vec()));
            at = *ti;
        }
        out.push(((at, b), self.command_at(at).to_vec()));
        out
    }

    /// `x` and the rotor thrusts `w` carried from `a` to `b` over the commands held.
    fn carry_over(&self, x: &mut [f64], w: &mut [f64], a: f64, b: f64) {
        for ((p0, p1), v) in self.pieces(a, b) {
            self.carry(x, w, &v, p1 - p0);
        }
        self.team.layout().normalize_quaternions(x);
    }

    /// `x` and `w` over `dt` with the command `v` held: RK4 steps of at most
    /// [`MAX_STEP`], the thrusts in closed form at each stage.
    fn carry(&self, x: &mut [f64], w: &mut [f64], v: &[f64], dt: f64) {
        let steps = (dt / MAX_STEP - 1e-9).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        let d = x.len();
        let (mut k, mut acc, mut at) = (vec![0.0; d], vec![0.0; d], vec![0.0; d]);
        let mut half = w.to_vec();
        let f = |y: &[f64], u: &[f64], out: &mut [f64]| {
            self.team.f_modes(y, u, CableModes::Geometric, out);
            Self::add_disturbance(&self.team, &self.disturbance, out);
        };
        for _ in 0..steps {
            f(x, w, &mut k);
            for i in 0..d {
                acc[i] = k[i];
                at[i] = x[i] + 0.5 * h * k[i];
            }
            half.copy_from_slice(w);
            lag(&mut half, v, 0.5 * h, self.motor);
            f(&at, &half, &mut k);
            for i in 0..d {
                acc[i] += 2.0 * k[i];
                at[i] = x[i] + 0.5 * h * k[i];
            }
            f(&at, &half, &mut k);
            for i in 0..d {
                acc[i] += 2.0 * k[i];
                at[i] = x[i] + h * k[i];
            }
            lag(w, v, h, self.motor);
            f(&at, w, &mut k);
            for i in 0..d {
                x[i] += h / 6.0 * (acc[i] + k[i]);
            }
        }
    }
}

/// `w` after `dt` of first-order lag `tau` towards `v` (at once without a lag).
fn lag(w: &mut [f64], v: &[f64], dt: f64, tau: Option<f64>) {
    let decay = tau.map_or(0.0, |tau| (-dt / tau).exp());
    for (w, v) in w.iter_mut().zip(v) {
        *w = v + (*w - v) * decay;
    }
}

/// The integral of the load's position error summed at control instants, with
/// conditional integration: each instant adds the last instant's error times the time
/// since, while that error is within `zone` (m) of the reference, so that a catch from
/// slack cables does not wind it up.
#[derive(Clone, Copy, Debug, Default)]
pub struct LoadIntegral {
    sum: [f64; 3],
    last: Option<(f64, [f64; 3])>,
}

impl LoadIntegral {
    /// Takes the error `e` (m) at `t` (s) and returns the integral (m s) the command at
    /// `t` acts on. A call at the same or an earlier time adds nothing.
    pub fn update(&mut self, t: f64, e: [f64; 3], zone: f64) -> [f64; 3] {
        if let Some((t0, e0)) = self.last
            && t > t0
            && crate::math::norm(e0) < zone
        {
            for (s, e) in self.sum.iter_mut().zip(e0) {
                *s += e * (t - t0);
            }
        }
        if self.last.is_none_or(|(t0, _)| t >= t0) {
            self.last = Some((t, e));
        }
        self.sum
    }

    /// The integral so far (m s).
    pub fn value(&self) -> [f64; 3] {
        self.sum
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each instant adds the last instant's error times the time since, nothing at the
    /// same instant, nothing for an error outside the zone.
    #[test]
    fn the_integral_sums_the_last_error_while_it_is_near() {
        let mut i = LoadIntegral::default();
        assert_eq!(i.update(0.0, [0.1, 0.0, 0.0], 0.5), [0.0; 3]);
        assert_eq!(i.update(0.0, [0.2, 0.0, 0.0], 0.5), [0.0; 3]);
        let v = i.update(0.01, [0.0, 0.3, 0.0], 0.5);
        assert!((v[0] - 0.2 * 0.01).abs() < 1e-15 && v[1] == 0.0, "{v:?}");
        let v = i.update(0.03, [0.0, 0.0, 0.6], 0.5);
        assert!((v[1] - 0.3 * 0.02).abs() < 1e-15, "{v:?}");
        // 0.6 m is outside the zone: the next instant adds nothing.
        assert_eq!(i.update(0.04, [0.0; 3], 0.5), v);
        // An earlier time adds nothing and is not kept.
        assert_eq!(i.update(0.02, [1.0, 0.0, 0.0], 0.5), v);
        assert_eq!(i.value(), v);
    }

    /// Settings out of range are refused by name.
    #[test]
    fn bad_loop_settings_are_refused_by_name() {
        let team = Team::open("paper3").unwrap();
        for (latency, motor, observer, field) in [
            (-0.01, None, None, "latency"),
            (2.0, None, None, "latency"),
            (f64::NAN, None, None, "latency"),
            (0.0, Some(0.0), None, "motor_time_constant"),
            (0.0, None, Some(-1.0), "observer"),
        ] {
            let e = LoopModel::new(&team, latency, motor, observer).unwrap_err();
            assert!(e.to_string().starts_with(field), "{e}");
        }
    }

    /// The rotors' lag in closed form: after one time constant a step has come
    /// `1 - 1/e` of the way; without a lag, at once.
    #[test]
    fn the_lag_is_first_order() {
        let mut w = vec![0.0, 2.0];
        lag(&mut w, &[1.0, 1.0], 0.02, Some(0.02));
        let k = 1.0 - (-1.0f64).exp();
        assert!(
            (w[0] - k).abs() < 1e-15 && (w[1] - (2.0 - k)).abs() < 1e-15,
            "{w:?}"
        );
        lag(&mut w, &[3.0, 3.0], 0.02, None);
        assert_eq!(w, vec![3.0, 3.0]);
    }
}
