//! Integrators for hybrid ODEs whose right-hand side switches where a guard function
//! changes sign (here: a cable going slack or taut where `len_i - L_i = 0`).
//!
//! - [`Integrator::Rk4`]: classical fixed-step Runge–Kutta 4. The cable law is applied
//!   at every stage as MODEL.md states it; switches are logged at the time where the
//!   guard, interpolated linearly between steps, crosses zero (accurate to O(dt^2)).
//! - [`Integrator::Adaptive`]: Dormand–Prince 5(4) with error control
//!   (`|e_k| <= atol + rtol max(|y_k|, |y_new_k|)` in the RMS norm) and event location.
//!   Within a step every mode is frozen, so each stage sees one smooth right-hand side;
//!   after an accepted step the guards are checked at the step's end and at two interior
//!   points of the dense output, and a sign change is located by the Illinois method on
//!   `s -> g(Φ(y, s))`, where `Φ(y, s)` is the 5th-order step of length `s` itself (not
//!   an interpolant), until the bracket is narrower than `event_time_tol`
//!   (default 1e-12 s). The step is cut at the bracket's far end, the mode flips and
//!   integration restarts there with a fresh derivative.
//!
//! After every accepted step the system's [`HybridOde::project`] runs (the team
//! renormalises its quaternions there).

use crate::numfmt::Num;

/// A hybrid ODE `dy/dt = F(t, y, modes)` with guards `g_i(y)`; mode `i` is "on" where
/// `g_i > 0`.
pub trait HybridOde {
    /// Dimension of `y`.
    fn dim(&self) -> usize;
    /// Number of guards (and modes).
    fn num_guards(&self) -> usize;
    /// Right-hand side. `modes = None`: each mode follows its guard's sign at `y`;
    /// `Some(m)`: mode `i` is `m[i]` whatever `y` (used inside adaptive steps).
    fn rhs(&mut self, t: f64, y: &[f64], modes: Option<&[bool]>, dy: &mut [f64]);
    /// Guard `i` at `y`.
    fn guard(&self, i: usize, y: &[f64]) -> f64;
    /// Called on the state after every accepted step (for example to renormalise).
    fn project(&self, _y: &mut [f64]) {}
}

/// Settings of the adaptive integrator.
#[derive(Clone, Debug, PartialEq)]
pub struct AdaptiveSettings {
    /// Relative tolerance (default 1e-8).
    pub rtol: f64,
    /// Absolute tolerance (default 1e-8).
    pub atol: f64,
    /// Largest step (s, default 0.05): also bounds how short a slack or taut phase
    /// can be and still be seen by the interior guard checks.
    pub h_max: f64,
    /// Smallest step before the run fails (s, default 1e-14).
    pub h_min: f64,
    /// Width of the bracket in which a switch time is located (s, default 1e-12).
    pub event_time_tol: f64,
    /// Most accepted steps of the whole integration, over every `advance` call
    /// (default 10,000,000).
    pub max_steps: u64,
}

impl Default for AdaptiveSettings {
    fn default() -> Self {
        Self {
            rtol: 1e-8,
            atol: 1e-8,
            h_max: 0.05,
            h_min: 1e-14,
            event_time_tol: 1e-12,
            max_steps: 10_000_000,
        }
    }
}

/// Which integrator to use (a setting of every simulation).
#[derive(Clone, Debug, PartialEq)]
pub enum Integrator {
    /// Fixed-step RK4 with step `dt` (s).
    Rk4 {
        /// Step (s).
        dt: f64,
    },
    /// Dormand–Prince 5(4) with event location.
    Adaptive(AdaptiveSettings),
}

impl Default for Integrator {
    /// Adaptive at rtol = atol = 1e-8.
    fn default() -> Self {
        Integrator::Adaptive(AdaptiveSettings::default())
    }
}

impl Integrator {
    /// The adaptive integrator at the given tolerances, other settings at their defaults.
    pub fn adaptive(rtol: f64, atol: f64) -> Self {
        Integrator::Adaptive(AdaptiveSettings {
            rtol,
            atol,
            ..AdaptiveSettings::default()
        })
    }

    /// Checks the settings, naming the field and the rule broken.
    pub fn validate(&self) -> Result<(), OdeError> {
        let bad = |field: &'static str, reason: String| Err(OdeError::Settings { field, reason });
        let pos = |v: f64| v.is_finite() && v > 0.0;
        match self {
            Integrator::Rk4 { dt } if !pos(*dt) => bad(
                "dt",
                format!("is {}; use a positive step such as 1e-3 s", Num(*dt)),
            ),
            Integrator::Rk4 { .. } => Ok(()),
            Integrator::Adaptive(s) => {
                if !(s.rtol.is_finite() && s.rtol >= 1e-15 && s.rtol < 1.0) {
                    return bad(
                        "rtol",
                        format!("is {}; use a value in [1e-15, 1), such as 1e-8", Num(s.rtol)),
                    );
                }
                if !(s.atol.is_finite() && s.atol >= 1e-15) {
                    return bad(
                        "atol",
                        format!("is {}; use a value of at least 1e-15, such as 1e-8", Num(s.atol)),
                    );
                }
                if !pos(s.h_max) {
                    return bad("h_max", format!("is {}; it must be positive", Num(s.h_max)));
                }
                if !(pos(s.h_min) && s.h_min < s.h_max) {
                    return bad(
                        "h_min",
                        format!("is {}; it must be positive and below h_max", Num(s.h_min)),
                    );
                }
                if !pos(s.event_time_tol) {
                    return bad(
                        "event_time_tol",
                        format!("is {}; it must be positive", Num(s.event_time_tol)),
                    );
                }
                Ok(())
            }
        }
    }
}

/// A guard sign change: mode `guard` became `on` at time `t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Switch {
    /// Time of the switch (s).
    pub t: f64,
    /// How well `t` is known (s): the width of the bracket the adaptive integrator
    /// located the sign change in (at most `event_time_tol`), RK4's step (its linear
    /// interpolation between steps), or 0 for a start whose mode disagreed with its guard.
    pub uncertainty: f64,
    /// Which guard (cable).
    pub guard: usize,
    /// The new mode (`true`: taut).
    pub on: bool,
}

/// Counters of an integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OdeStats {
    /// Accepted steps (including steps cut at a switch).
    pub steps: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub evals: u64,
    /// Located switches.
    pub switches: u64,
    /// Iterations spent locating them (Illinois steps, one dense-output step each).
    pub event_iterations: u64,
}

/// Why an integration stopped.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum OdeError {
    /// The state or its derivative stopped being finite.
    #[error("non-finite value at t = {} s in state entry {index}", Num(*t))]
    NonFinite {
        /// Time (s).
        t: f64,
        /// Entry of `y` (or of `dy/dt`) that is NaN or infinite.
        index: usize,
    },
    /// The error control asked for a step below `h_min`.
    #[error("step size {h:e} s fell below h_min at t = {} s: the problem is too stiff or singular there", Num(*t))]
    StepTooSmall {
        /// Time (s).
        t: f64,
        /// The step asked for.
        h: f64,
    },
    /// More than `max_steps` accepted steps.
    #[error("the step limit ({max_steps} steps) was reached at t = {} s: the run is too long for its step, or too stiff", Num(*t))]
    MaxSteps {
        /// Time reached.
        t: f64,
        /// The limit.
        max_steps: u64,
    },
    /// The event locator did not narrow a switch to `event_time_tol` (the guard is
    /// not continuous along the step, or not monotone enough for the iteration).
    #[error(
        "a cable switch near t = {} s could not be located: the bracket is still {:e} s wide after {iterations} iterations (tolerance {tolerance:e} s)",
        Num(*t),
        width
    )]
    EventNotLocated {
        /// Time of the bracket's near end (s).
        t: f64,
        /// Its width (s).
        width: f64,
        /// Iterations spent.
        iterations: usize,
        /// The tolerance asked for.
        tolerance: f64,
    },
    /// A setting breaks a rule.
    #[error("invalid integrator setting `{field}`: {reason}")]
    Settings {
        /// The setting.
        field: &'static str,
        /// The rule and a fix.
        reason: String,
    },
}

/// Iterations the event locator may spend narrowing one switch (the Illinois method
/// gains a factor of about 1.4 in digits per iteration on a smooth guard; bisection
/// alone would need about 60 from 0.05 s to 1e-12 s).
pub const MAX_EVENT_ITERATIONS: usize = 200;

// Dormand–Prince 5(4) tableau.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Error coefficients: b - b_hat.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output (Hairer's DOPRI5 contd5).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// A running integration: time, state, modes and the integrator's memory.
///
/// ```
/// use slung::ode::{HybridOde, Integrator, Solver};
/// // dy/dt = -y: no guards.
/// struct Decay;
/// impl HybridOde for Decay {
///     fn dim(&self) -> usize { 1 }
///     fn num_guards(&self) -> usize { 0 }
///     fn rhs(&mut self, _t: f64, y: &[f64], _m: Option<&[bool]>, dy: &mut [f64]) { dy[0] = -y[0]; }
///     fn guard(&self, _i: usize, _y: &[f64]) -> f64 { 0.0 }
/// }
/// let mut s = Solver::new(Integrator::default(), &Decay, 0.0, &[1.0]).unwrap();
/// s.advance(&mut Decay, 1.0, &mut Vec::new()).unwrap();
/// assert!((s.y()[0] - (-1.0f64).exp()).abs() < 1e-8);
/// ```
pub struct Solver {
    method: Integrator,
    t: f64,
    y: Vec<f64>,
    modes: Vec<bool>,
    guard_prev: Vec<f64>,
    k: [Vec<f64>; 7],
    ytmp: Vec<f64>,
    ynew: Vec<f64>,
    yerr: Vec<f64>,
    h: f64,
    k1_valid: bool,
    /// Width of the last located switch's bracket (s).
    bracket: f64,
    stats: OdeStats,
}

impl Solver {
    /// Starts an integration at `(t0, y0)`; modes start from the guards' signs.
    pub fn new(method: Integrator, sys: &impl HybridOde, t0: f64, y0: &[f64]) -> Result<Self, OdeError> {
        method.validate()?;
        assert_eq!(y0.len(), sys.dim(), "initial state length");
        if let Some(index) = y0.iter().position(|v| !v.is_finite()) {
            return Err(OdeError::NonFinite { t: t0, index });
        }
        let d = sys.dim();
        let guard_prev: Vec<f64> = (0..sys.num_guards()).map(|i| sys.guard(i, y0)).collect();
        let modes = guard_prev.iter().map(|g| *g > 0.0).collect();
        let h = match &method {
            Integrator::Rk4 { dt } => *dt,
            Integrator::Adaptive(_) => 0.0,
        };
        Ok(Self {
            method,
            t: t0,
            y: y0.to_vec(),
            modes,
            guard_prev,
            k: std::array::from_fn(|_| vec![0.0; d]),
            ytmp: vec![0.0; d],
            ynew: vec![0.0; d],
            yerr: vec![0.0; d],
            h,
            k1_valid: false,
            bracket: 0.0,
            stats: OdeStats::default(),
        })
    }

    /// Current time (s).
    pub fn t(&self) -> f64 {
        self.t
    }
    /// Current state.
    pub fn y(&self) -> &[f64] {
        &self.y
    }
    /// Current modes (`true`: guard positive, cable taut).
    pub fn modes(&self) -> &[bool] {
        &self.modes
    }
    /// Counters so far.
    pub fn stats(&self) -> OdeStats {
        self.stats
    }

    /// Restarts the integration at the current point after the system's right-hand side
    /// changed there (a held input that jumps, a cable that breaks): the next step
    /// evaluates it afresh instead of reusing the last stage, and every mode that now
    /// disagrees with its guard flips at the current time (appended to `switches`).
    pub fn restart(&mut self, sys: &impl HybridOde, switches: &mut Vec<Switch>) {
        self.k1_valid = false;
        self.flip_inconsistent(sys, switches);
        for (i, g) in self.guard_prev.iter_mut().enumerate() {
            *g = sys.guard(i, &self.y);
        }
    }

    /// Integrates to exactly `t_end`, appending every switch to `switches`.
    pub fn advance(
        &mut self,
        sys: &mut impl HybridOde,
        t_end: f64,
        switches: &mut Vec<Switch>,
    ) -> Result<(), OdeError> {
        match self.method.clone() {
            Integrator::Rk4 { dt } => self.advance_rk4(sys, dt, t_end, switches),
            Integrator::Adaptive(s) => self.advance_adaptive(sys, &s, t_end, switches),
        }
    }

    fn check_finite(&self) -> Result<(), OdeError> {
        // Any NaN or infinity makes `v * 0` NaN, and the sum with it; four independent
        // sums keep this off the critical path.
        let mut acc = [0.0f64; 4];
        let chunks = self.y.chunks_exact(4);
        let rest: f64 = chunks.remainder().iter().map(|v| v * 0.0).sum();
        for c in chunks {
            for k in 0..4 {
                acc[k] += c[k] * 0.0;
            }
        }
        if (acc[0] + acc[1] + acc[2] + acc[3] + rest) == 0.0 {
            return Ok(());
        }
        let index = self.y.iter().position(|v| !v.is_finite()).unwrap_or(0);
        Err(OdeError::NonFinite { t: self.t, index })
    }

    fn advance_rk4(
        &mut self,
        sys: &mut impl HybridOde,
        dt: f64,
        t_end: f64,
        switches: &mut Vec<Switch>,
    ) -> Result<(), OdeError> {
        let d = self.y.len();
        // Equal steps of at most `dt` (to within 1e-9 dt) that land exactly on `t_end`.
        let span = t_end - self.t;
        let count = if span > 0.0 {
            (span / dt - 1e-9).ceil().max(1.0) as u64
        } else {
            0
        };
        let h = span / count.max(1) as f64;
        let cap = crate::limits::MAX_STEPS as u64;
        if self.stats.steps.saturating_add(count) > cap {
            return Err(OdeError::MaxSteps {
                t: self.t,
                max_steps: cap,
            });
        }
        for step in 0..count {
            let t = self.t;
            // Slices of one length: no bounds checks in the loops below.
            let [k1, k2, k3, k4, ..] = &mut self.k;
            let (k1, k2, k3, k4) = (&mut k1[..d], &mut k2[..d], &mut k3[..d], &mut k4[..d]);
            let (y, yt) = (&mut self.y[..d], &mut self.ytmp[..d]);
            sys.rhs(t, y, None, k1);
            for j in 0..d {
                yt[j] = y[j] + 0.5 * h * k1[j];
            }
            sys.rhs(t + 0.5 * h, yt, None, k2);
            for j in 0..d {
                yt[j] = y[j] + 0.5 * h * k2[j];
            }
            sys.rhs(t + 0.5 * h, yt, None, k3);
            for j in 0..d {
                yt[j] = y[j] + h * k3[j];
            }
            sys.rhs(t + h, yt, None, k4);
            let h6 = h / 6.0;
            for j in 0..d {
                y[j] += h6 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]);
            }
            sys.project(y);
            self.t = if step + 1 == count { t_end } else { t + h };
            self.stats.steps += 1;
            self.stats.evals += 4;
            self.check_finite()?;
            for (i, gp) in self.guard_prev.iter_mut().enumerate() {
                let g = sys.guard(i, &self.y);
                if (g > 0.0) != self.modes[i] {
                    // Linear interpolation of the guard between the two steps.
                    let frac = if g != *gp { *gp / (*gp - g) } else { 1.0 };
                    let on = g > 0.0;
                    self.modes[i] = on;
                    switches.push(Switch {
                        t: t + frac.clamp(0.0, 1.0) * h,
                        uncertainty: h,
                        guard: i,
                        on,
                    });
                    self.stats.switches += 1;
                }
                *gp = g;
            }
        }
        Ok(())
    }

    /// Sets `ynew = Φ(y, h)` (5th order) and `yerr`, from `k[0]` (valid at `(t, y)`).
    /// Evaluates stages 2..6, and stage 7 (at the new point) when `with_k7`.
    fn dp_step(&mut self, sys: &mut impl HybridOde, h: f64, with_k7: bool) {
        let d = self.y.len();
        let t = self.t;
        let modes = &self.modes[..];
        // Slices of one length: no bounds checks in the loops below.
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        let (k1, k2, k3, k4, k5, k6, k7) = (
            &mut k1[..d],
            &mut k2[..d],
            &mut k3[..d],
            &mut k4[..d],
            &mut k5[..d],
            &mut k6[..d],
            &mut k7[..d],
        );
        let (y, yt, yn, ye) = (
            &self.y[..d],
            &mut self.ytmp[..d],
            &mut self.ynew[..d],
            &mut self.yerr[..d],
        );
        for j in 0..d {
            yt[j] = y[j] + h * A21 * k1[j];
        }
        sys.rhs(t + C2 * h, yt, Some(modes), k2);
        for j in 0..d {
            yt[j] = y[j] + h * (A31 * k1[j] + A32 * k2[j]);
        }
        sys.rhs(t + C3 * h, yt, Some(modes), k3);
        for j in 0..d {
            yt[j] = y[j] + h * (A41 * k1[j] + A42 * k2[j] + A43 * k3[j]);
        }
        sys.rhs(t + C4 * h, yt, Some(modes), k4);
        for j in 0..d {
            yt[j] = y[j] + h * (A51 * k1[j] + A52 * k2[j] + A53 * k3[j] + A54 * k4[j]);
        }
        sys.rhs(t + C5 * h, yt, Some(modes), k5);
        for j in 0..d {
            yt[j] = y[j] + h * (A61 * k1[j] + A62 * k2[j] + A63 * k3[j] + A64 * k4[j] + A65 * k5[j]);
        }
        sys.rhs(t + h, yt, Some(modes), k6);
        for j in 0..d {
            yn[j] = y[j] + h * (B1 * k1[j] + B3 * k3[j] + B4 * k4[j] + B5 * k5[j] + B6 * k6[j]);
        }
        self.stats.evals += 5;
        if with_k7 {
            sys.rhs(t + h, yn, Some(modes), k7);
            self.stats.evals += 1;
            for j in 0..d {
                ye[j] = h * (E1 * k1[j] + E3 * k3[j] + E4 * k4[j] + E5 * k5[j] + E6 * k6[j] + E7 * k7[j]);
            }
        }
    }

    /// Dense output at `theta` in [0, 1] of the step `h` just computed, into `ytmp`.
    fn dense(&mut self, h: f64, theta: f64) {
        let d = self.y.len();
        let [k1, _, k3, k4, k5, k6, k7] = &self.k;
        let (k1, k3, k4, k5, k6, k7) = (&k1[..d], &k3[..d], &k4[..d], &k5[..d], &k6[..d], &k7[..d]);
        let (y, yn, out) = (&self.y[..d], &self.ynew[..d], &mut self.ytmp[..d]);
        let t1 = 1.0 - theta;
        for j in 0..d {
            let ydiff = yn[j] - y[j];
            let bspl = h * k1[j] - ydiff;
            let r4 = ydiff - h * k7[j] - bspl;
            let r5 = h * (D1 * k1[j] + D3 * k3[j] + D4 * k4[j] + D5 * k5[j] + D6 * k6[j] + D7 * k7[j]);
            out[j] = y[j] + theta * (ydiff + t1 * (bspl + theta * (r4 + t1 * r5)));
        }
    }

    fn inconsistent(&self, sys: &impl HybridOde, y: &[f64]) -> Option<usize> {
        (0..self.modes.len()).find(|&i| (sys.guard(i, y) > 0.0) != self.modes[i])
    }

    /// Hairer's starting step heuristic.
    fn initial_step(&mut self, sys: &mut impl HybridOde, s: &AdaptiveSettings) -> f64 {
        let d = self.y.len();
        let sc = |y: f64| s.atol + s.rtol * y.abs();
        let rms = |v: &[f64], y: &[f64]| {
            (v.iter().zip(y).map(|(a, b)| (a / sc(*b)).powi(2)).sum::<f64>() / d as f64).sqrt()
        };
        let d0 = rms(&self.y, &self.y);
        let d1 = rms(&self.k[0], &self.y);
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        };
        let h0 = h0.min(s.h_max);
        for j in 0..d {
            self.ytmp[j] = self.y[j] + h0 * self.k[0][j];
        }
        let [k1, k2, ..] = &mut self.k;
        sys.rhs(self.t + h0, &self.ytmp, Some(&self.modes), k2);
        self.stats.evals += 1;
        let diff: Vec<f64> = k2.iter().zip(k1.iter()).map(|(a, b)| a - b).collect();
        let d2 = rms(&diff, &self.y) / h0;
        let h1 = if d1.max(d2) <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d1.max(d2)).powf(0.2)
        };
        (100.0 * h0).min(h1).min(s.h_max)
    }

    fn advance_adaptive(
        &mut self,
        sys: &mut impl HybridOde,
        s: &AdaptiveSettings,
        t_end: f64,
        switches: &mut Vec<Switch>,
    ) -> Result<(), OdeError> {
        let d = self.y.len();
        while self.t < t_end {
            if !self.k1_valid {
                self.flip_inconsistent(sys, switches);
                self.rhs_at_start(sys);
                if let Some(index) = self.k[0].iter().position(|v| !v.is_finite()) {
                    return Err(OdeError::NonFinite { t: self.t, index });
                }
                self.k1_valid = true;
                if self.h == 0.0 {
                    self.h = self.initial_step(sys, s);
                }
            }
            let mut h = self.h.min(s.h_max);
            let to_end = t_end - self.t;
            let clipped = h >= to_end * (1.0 - 1e-12);
            if clipped {
                h = to_end;
            }
            self.dp_step(sys, h, true);
            let mut err = 0.0;
            for j in 0..d {
                let sc = s.atol + s.rtol * self.y[j].abs().max(self.ynew[j].abs());
                err += (self.yerr[j] / sc).powi(2);
            }
            let err = (err / d as f64).sqrt();
            if !err.is_finite() || err > 1.0 {
                self.stats.rejected += 1;
                let factor = if err.is_finite() {
                    (0.9 * err.powf(-0.2)).max(0.2)
                } else {
                    0.2
                };
                self.h = h * factor;
                if self.h < s.h_min {
                    if let Some(index) = self.ynew.iter().position(|v| !v.is_finite()) {
                        return Err(OdeError::NonFinite { t: self.t, index });
                    }
                    return Err(OdeError::StepTooSmall { t: self.t, h: self.h });
                }
                continue;
            }
            if self.stats.steps >= s.max_steps {
                return Err(OdeError::MaxSteps {
                    t: self.t,
                    max_steps: s.max_steps,
                });
            }
            let grow = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            let h_next = if clipped { self.h.max(h) } else { h * grow };

            // Events: guards at the step's end and at interior points of the dense output.
            let mut hit = None;
            let mut lo = 0.0;
            let interior: &[f64] = if self.modes.is_empty() {
                &[]
            } else {
                &[1.0 / 3.0, 2.0 / 3.0]
            };
            for &theta in interior {
                self.dense(h, theta);
                if self.inconsistent(sys, &self.ytmp).is_some() {
                    hit = Some(theta * h);
                    break;
                }
                lo = theta * h;
            }
            if hit.is_none() && self.inconsistent(sys, &self.ynew).is_some() {
                hit = Some(h);
            }
            // A switch located by the step map itself, or `None` (no switch, or the
            // dense output raised a false alarm and the full step is recomputed).
            let event = match hit {
                None => None,
                Some(hi) => {
                    let b = self.locate(sys, s, lo, hi, h)?;
                    if b.is_none() {
                        self.dp_step(sys, h, true);
                    }
                    b
                }
            };
            match event {
                None => {
                    std::mem::swap(&mut self.y, &mut self.ynew);
                    self.t = if clipped { t_end } else { self.t + h };
                    sys.project(&mut self.y);
                    let [k1, .., k7] = &mut self.k;
                    std::mem::swap(k1, k7); // first same as last
                }
                Some(b) => {
                    self.dp_step(sys, b, false);
                    std::mem::swap(&mut self.y, &mut self.ynew);
                    self.t = if clipped && b == h { t_end } else { self.t + b };
                    sys.project(&mut self.y);
                    self.k1_valid = false;
                }
            }
            self.h = h_next;
            self.stats.steps += 1;
            self.check_finite()?;
            if !self.k1_valid {
                self.flip_inconsistent(sys, switches);
            }
        }
        Ok(())
    }

    /// Evaluates `k1` at the current state with the current modes.
    fn rhs_at_start(&mut self, sys: &mut impl HybridOde) {
        let [k1, ..] = &mut self.k;
        sys.rhs(self.t, &self.y, Some(&self.modes), k1);
        self.stats.evals += 1;
    }

    /// Flips every mode that disagrees with its guard at the current state, each a
    /// switch known to the last bracket's width (which is then spent).
    fn flip_inconsistent(&mut self, sys: &impl HybridOde, switches: &mut Vec<Switch>) {
        for i in 0..self.modes.len() {
            let on = sys.guard(i, &self.y) > 0.0;
            if on != self.modes[i] {
                self.modes[i] = on;
                switches.push(Switch {
                    t: self.t,
                    uncertainty: self.bracket,
                    guard: i,
                    on,
                });
                self.stats.switches += 1;
            }
        }
        self.bracket = 0.0;
    }

    /// The earliest switch in the step of length `h` from the current state, given a
    /// hint from the dense output that it lies in `(lo, hi]`. Returns the far end `b`
    /// of a bracket `[a, b]`, `b - a <= event_time_tol`, with every mode consistent at
    /// `a` and some mode inconsistent at `b`; `None` when the step map itself shows no
    /// switch (the interpolant raised a false alarm).
    fn locate(
        &mut self,
        sys: &mut impl HybridOde,
        s: &AdaptiveSettings,
        lo: f64,
        hi: f64,
        h: f64,
    ) -> Result<Option<f64>, OdeError> {
        let (mut a, mut b) = (0.0, hi);
        if lo > 0.0 {
            self.dp_step(sys, lo, false);
            if self.inconsistent(sys, &self.ynew).is_none() {
                a = lo;
            } else {
                b = lo;
            }
        }
        self.dp_step(sys, b, false);
        let mut guard = match self.inconsistent(sys, &self.ynew) {
            Some(g) => g,
            None if b < h => {
                a = b;
                b = h;
                self.dp_step(sys, b, false);
                match self.inconsistent(sys, &self.ynew) {
                    Some(g) => g,
                    None => return Ok(None),
                }
            }
            None => return Ok(None),
        };
        loop {
            let ga = self.guard_at(sys, guard, a);
            let gb = self.guard_at(sys, guard, b);
            let (na, nb) = self.illinois(sys, s, guard, a, b, ga, gb)?;
            // Every guard consistent at the near end: the switch (and any other within
            // the bracket) happens at `nb`. Otherwise another guard switched earlier.
            if na == a {
                self.bracket = nb - na;
                return Ok(Some(nb));
            }
            self.dp_step(sys, na, false);
            match self.inconsistent(sys, &self.ynew) {
                Some(g) => {
                    guard = g;
                    b = na;
                }
                None => {
                    self.bracket = nb - na;
                    return Ok(Some(nb));
                }
            }
        }
    }

    /// Guard `guard` at `Φ(y, s)` (at `y` itself for `s = 0`).
    fn guard_at(&mut self, sys: &mut impl HybridOde, guard: usize, s: f64) -> f64 {
        if s == 0.0 {
            sys.guard(guard, &self.y)
        } else {
            self.dp_step(sys, s, false);
            sys.guard(guard, &self.ynew)
        }
    }

    /// Illinois iteration on `s -> g_guard(Φ(y, s))` over `[a, b]` with `g(a)` on the
    /// mode's side and `g(b)` across it, until `b - a <= event_time_tol`; fails with
    /// [`OdeError::EventNotLocated`] after [`MAX_EVENT_ITERATIONS`].
    fn illinois(
        &mut self,
        sys: &mut impl HybridOde,
        s: &AdaptiveSettings,
        guard: usize,
        mut a: f64,
        mut b: f64,
        mut ga: f64,
        mut gb: f64,
    ) -> Result<(f64, f64), OdeError> {
        let mode = self.modes[guard];
        let crossed = |g: f64| (g > 0.0) != mode;
        let mut side = 0i8;
        let mut iterations = 0;
        while b - a > s.event_time_tol {
            if iterations == MAX_EVENT_ITERATIONS {
                return Err(OdeError::EventNotLocated {
                    t: self.t + a,
                    width: b - a,
                    iterations,
                    tolerance: s.event_time_tol,
                });
            }
            iterations += 1;
            self.stats.event_iterations += 1;
            let mut m = if gb != ga {
                b - gb * (b - a) / (gb - ga)
            } else {
                0.5 * (a + b)
            };
            if !(m > a && m < b) {
                m = 0.5 * (a + b);
            }
            self.dp_step(sys, m, false);
            let gm = sys.guard(guard, &self.ynew);
            if crossed(gm) {
                b = m;
                gb = gm;
                if side == 1 {
                    ga *= 0.5;
                }
                side = 1;
            } else {
                a = m;
                ga = gm;
                if side == -1 {
                    gb *= 0.5;
                }
                side = -1;
            }
        }
        Ok((a, b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y'' = -y as a first-order system.
    struct Oscillator;
    impl HybridOde for Oscillator {
        fn dim(&self) -> usize {
            2
        }
        fn num_guards(&self) -> usize {
            0
        }
        fn rhs(&mut self, _t: f64, y: &[f64], _m: Option<&[bool]>, dy: &mut [f64]) {
            dy[0] = y[1];
            dy[1] = -y[0];
        }
        fn guard(&self, _i: usize, _y: &[f64]) -> f64 {
            0.0
        }
    }

    /// Error of the dense output at the middle of one step of length `h`.
    fn dense_error(h: f64) -> f64 {
        let mut s = Solver::new(Integrator::default(), &Oscillator, 0.0, &[1.0, 0.0]).unwrap();
        s.rhs_at_start(&mut Oscillator);
        s.dp_step(&mut Oscillator, h, true);
        s.dense(h, 0.5);
        let t = 0.5 * h;
        (s.ytmp[0] - t.cos()).abs().max((s.ytmp[1] + t.sin()).abs())
    }

    #[test]
    fn dense_output_is_accurate_to_fifth_order_locally() {
        let (e1, e2) = (dense_error(0.2), dense_error(0.1));
        assert!(e1 < 1e-6, "{e1:e}");
        // A 4th-order interpolant: local error O(h^5), so halving h divides it by ~32.
        assert!(e1 / e2 > 24.0 && e1 / e2 < 40.0, "ratio {}", e1 / e2);
    }

    #[test]
    fn rk4_lands_on_the_target_with_equal_steps() {
        let mut s = Solver::new(Integrator::Rk4 { dt: 0.03 }, &Oscillator, 0.0, &[1.0, 0.0]).unwrap();
        s.advance(&mut Oscillator, 0.1, &mut Vec::new()).unwrap();
        assert_eq!(s.t(), 0.1);
        assert_eq!(s.stats().steps, 4);
    }
}
