//! Nominal trajectories: states and inputs as functions of time, which planners produce
//! and time-varying LQR tracks.

use crate::dynamics::Layout;
use crate::math::{quat_conj, quat_exp, quat_log, quat_mul, quat_normalize};

/// A nominal trajectory `t -> (x(t), u(t))` on `[start, end]` in MODEL.md's layouts.
pub trait Trajectory: std::fmt::Debug {
    /// The layout of its states and inputs.
    fn layout(&self) -> Layout;
    /// First time (s).
    fn start(&self) -> f64;
    /// Last time (s).
    fn end(&self) -> f64;
    /// State at `t` (clamped to `[start, end]`), into `out` (the layout's state length).
    fn state(&self, t: f64, out: &mut [f64]);
    /// Input at `t` (clamped to `[start, end]`), into `out` (`4 n`).
    fn input(&self, t: f64, out: &mut [f64]);
    /// State and input at `t` together (override when they share work).
    fn state_input(&self, t: f64, x: &mut [f64], u: &mut [f64]) {
        self.state(t, x);
        self.input(t, u);
    }
}

impl<T: Trajectory + ?Sized> Trajectory for std::sync::Arc<T> {
    fn layout(&self) -> Layout {
        (**self).layout()
    }
    fn start(&self) -> f64 {
        (**self).start()
    }
    fn end(&self) -> f64 {
        (**self).end()
    }
    fn state(&self, t: f64, out: &mut [f64]) {
        (**self).state(t, out);
    }
    fn input(&self, t: f64, out: &mut [f64]) {
        (**self).input(t, out);
    }
    fn state_input(&self, t: f64, x: &mut [f64], u: &mut [f64]) {
        (**self).state_input(t, x, u);
    }
}

/// A trajectory given at knots and interpolated between them: linearly for positions,
/// velocities, rates and inputs, along the geodesic (slerp) for each quaternion.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledTrajectory {
    layout: Layout,
    times: Vec<f64>,
    states: Vec<f64>,
    inputs: Vec<f64>,
}

/// Why knots were refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TrajectoryError {
    /// Fewer than one knot, or lengths that do not match the layout.
    #[error("trajectory: {0}")]
    Shape(String),
    /// Times must increase strictly and be finite.
    #[error("trajectory times must be finite and strictly increasing (knot {index})")]
    Times {
        /// The first offending knot.
        index: usize,
    },
}

impl SampledTrajectory {
    /// Knots at `times` with states (row-major, the layout's state length each) and inputs (`4 n` each).
    pub fn new(
        layout: Layout,
        times: Vec<f64>,
        states: Vec<f64>,
        inputs: Vec<f64>,
    ) -> Result<Self, TrajectoryError> {
        let k = times.len();
        if k == 0 {
            return Err(TrajectoryError::Shape("at least one knot is needed".into()));
        }
        if states.len() != k * layout.state_len() || inputs.len() != k * layout.input_len() {
            return Err(TrajectoryError::Shape(format!(
                "{k} knots need {} state and {} input numbers, got {} and {}",
                k * layout.state_len(),
                k * layout.input_len(),
                states.len(),
                inputs.len()
            )));
        }
        if let Some(index) = (0..k).find(|&i| !times[i].is_finite() || (i > 0 && times[i] <= times[i - 1])) {
            return Err(TrajectoryError::Times { index });
        }
        Ok(Self {
            layout,
            times,
            states,
            inputs,
        })
    }

    /// A constant trajectory: the state and input held from `start` to `end`.
    pub fn constant(
        layout: Layout,
        x: &[f64],
        u: &[f64],
        start: f64,
        end: f64,
    ) -> Result<Self, TrajectoryError> {
        let mut states = x.to_vec();
        states.extend_from_slice(x);
        let mut inputs = u.to_vec();
        inputs.extend_from_slice(u);
        Self::new(layout, vec![start, end], states, inputs)
    }

    /// The state and input held: a constant trajectory over `[0, 1]` (its value is the
    /// same at every time, so the interval only has to be valid).
    pub fn hold(layout: Layout, x: &[f64], u: &[f64]) -> Result<Self, TrajectoryError> {
        Self::constant(layout, x, u, 0.0, 1.0)
    }

    /// Knot times.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Segment index and fraction for time `t`.
    fn locate(&self, t: f64) -> (usize, f64) {
        let k = self.times.len();
        if k == 1 {
            return (0, 0.0);
        }
        segment(&self.times, t)
    }
}

/// Sample times `start, start + dt, ...` and `end` (each `start + k dt` from its integer,
/// so nothing accumulates), for a positive `dt`: how plans and traces are sampled.
pub fn sample_times(start: f64, end: f64, dt: f64) -> Vec<f64> {
    let count = (((end - start) / dt) - 1e-9).ceil().max(1.0) as usize;
    (0..=count)
        .map(|k| if k == count { end } else { start + k as f64 * dt })
        .collect()
}

/// The interval `i` of increasing `times` (at least two) that holds `t`, clamped to the
/// first and last, and the fraction `s` in `[0, 1]` of the way through it.
pub fn segment(times: &[f64], t: f64) -> (usize, f64) {
    let last = times.len() - 1;
    let t = t.clamp(times[0], times[last]);
    let i = (times.partition_point(|v| *v <= t).max(1) - 1).min(last - 1);
    (i, (t - times[i]) / (times[i + 1] - times[i]))
}

impl Trajectory for SampledTrajectory {
    fn layout(&self) -> Layout {
        self.layout
    }
    fn start(&self) -> f64 {
        self.times[0]
    }
    fn end(&self) -> f64 {
        self.times[self.times.len() - 1]
    }
    fn state(&self, t: f64, out: &mut [f64]) {
        let d = self.layout.state_len();
        if self.times.len() == 1 {
            out.copy_from_slice(&self.states[..d]);
            return;
        }
        let (i, s) = self.locate(t);
        let (a, b) = (
            &self.states[i * d..(i + 1) * d],
            &self.states[(i + 1) * d..(i + 2) * d],
        );
        for j in 0..d {
            out[j] = a[j] + s * (b[j] - a[j]);
        }
        for q in 0..self.layout.n() {
            let r = self.layout.quad_quaternion(q);
            let qa: [f64; 4] = a[r.clone()].try_into().expect("quaternion");
            let qb: [f64; 4] = b[r.clone()].try_into().expect("quaternion");
            let rel = quat_log(quat_mul(quat_conj(qa), qb));
            let qs = quat_normalize(quat_mul(qa, quat_exp(rel.map(|v| v * s))));
            out[r].copy_from_slice(&qs);
        }
    }
    fn input(&self, t: f64, out: &mut [f64]) {
        let m = self.layout.input_len();
        if self.times.len() == 1 {
            out.copy_from_slice(&self.inputs[..m]);
            return;
        }
        let (i, s) = self.locate(t);
        let (a, b) = (
            &self.inputs[i * m..(i + 1) * m],
            &self.inputs[(i + 1) * m..(i + 2) * m],
        );
        for j in 0..m {
            out[j] = a[j] + s * (b[j] - a[j]);
        }
    }
}
