//! The NMPC's settings, errors and step-time breakdown.

use crate::control::LqrWeights;
use crate::opt::ocp::QpSettings;
pub use crate::world::ClearanceRows;

/// Settings of [`super::Nmpc`].
#[derive(Clone, Debug)]
pub struct NmpcSettings {
    /// Horizon (s). Default 1.
    pub horizon: f64,
    /// Intervals of the horizon. Default 20.
    pub nodes: usize,
    /// Weights (default: the paper's LQR weights).
    pub weights: Option<LqrWeights>,
    /// The QP solver's settings (default tolerance 1e-8, 30 iterations).
    pub qp: QpSettings,
    /// Gauss-Newton iterations per control step (1: real-time iterations). Default 1.
    pub iterations: usize,
    /// With more than one iteration, stop once a QP step's largest entry (error state
    /// and inputs) is below this. Default 1e-10.
    pub step_tol: f64,
    /// Longest RK4 step inside an interval (s): each interval takes
    /// `ceil(interval / max_step)` steps. Default 0.02: the cables' stretch mode (about
    /// 26 rad/s for paper3) is then integrated to a few parts in 1e4 per step; at one
    /// 50 ms step the predictor's error left centimetre oscillations in the loop.
    pub max_step: f64,
    /// Every cable's tension at every predicted node from 1 on is kept within this band
    /// (N) on the taut branch of the law, so the predictor's taut model stays true. `None`
    /// (the default): from a twentieth of the smallest tension at the reference's start
    /// up, no upper side. A step with a cable slack at the measurement, or at the last
    /// step's, is solved without it at once; one whose QP finds no point inside the band
    /// within `band_iterations` is solved again without it; both are counted
    /// ([`Nmpc::relaxed_steps`](crate::mpc::Nmpc::relaxed_steps)).
    pub tension_band: Option<[f64; 2]>,
    /// Keep the tension band (default true).
    pub tension_constraints: bool,
    /// Keep every pair of quadrotors at least this far apart (m) at every predicted node
    /// from 1 on (each pair's distance, linearised at the node). Default `None`. Kept
    /// when a step is solved again without the tension band.
    pub separation: Option<f64>,
    /// Keep clear of obstacles (default none). Kept when a step is solved again without
    /// the tension band.
    pub clearance: Option<ClearanceRows>,
    /// The QP iterations a step with the tension band may take: the real-time budget
    /// of its binding steps. An iterate at the limit inside every row (the band met,
    /// optimality not yet at the tolerance) is applied and counted
    /// ([`Nmpc::budget_steps`](crate::mpc::Nmpc::budget_steps)); one still outside the
    /// band is solved again without it. Default 5: a binding band converges in 8-11
    /// iterations at the default tolerance, and the outdoor catch's iterates at 5 command
    /// the rotors within 4.9e-4 N (median; 1.6e-2 N worst) of the converged QP's. Most
    /// infeasible bands (a cable going slack at the first nodes whatever the rotors do)
    /// are named by the QP at once ([`crate::opt::ocp::QpMethod::Unreachable`]).
    pub band_iterations: usize,
    /// The measurement's latency (s, default 0): each step predicts the state at its
    /// instant from the measurement across the commands already sent. The registry
    /// sets it (and the motor lag) from the flight conditions.
    pub latency: f64,
    /// The motors' time constant (s, default none) in that prediction: the thrusts lag
    /// the commands.
    pub motor_time_constant: Option<f64>,
    /// Integral action on the load's position (1/s, default none): the whole reference
    /// is shifted by `-integral ξ`, `ξ` the integral of the load's position error, so a
    /// steady push (wind, a wrong mass) leaves no offset.
    pub integral: Option<f64>,
    /// The integral grows only while the load is within this distance of its reference
    /// (m, default 0.5).
    pub integral_zone: f64,
    /// A disturbance observer of this time constant (s, default none): the accelerations
    /// the model misses on every body, estimated from how the measurements depart from
    /// the model's prediction ([`crate::control::loopmodel`]), are added to the
    /// predictor's model.
    pub observer: Option<f64>,
}

impl Default for NmpcSettings {
    fn default() -> Self {
        Self {
            horizon: 1.0,
            nodes: 20,
            weights: None,
            qp: QpSettings {
                tol: 1e-8,
                max_iterations: 30,
            },
            iterations: 1,
            step_tol: 1e-10,
            max_step: 0.02,
            tension_band: None,
            tension_constraints: true,
            band_iterations: 5,
            separation: None,
            clearance: None,
            latency: 0.0,
            motor_time_constant: None,
            integral: None,
            integral_zone: 0.5,
            observer: None,
        }
    }
}

/// Why an NMPC could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum NmpcError {
    /// A setting breaks a rule.
    #[error("NMPC setting {0}")]
    Settings(String),
    /// The terminal cost's CARE failed.
    #[error(transparent)]
    Lqr(#[from] crate::control::LqrError),
}

/// Where one control step's wall time went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTime {
    /// The whole step (s).
    pub total: f64,
    /// Shooting and sensitivities of every interval (s).
    pub linearize: f64,
    /// The QP solves (s).
    pub qp: f64,
    /// Iterations of the QPs: the interior point's, or Riccati passes (1: the QP's
    /// unconstrained answer met every bound; 1 + the active set's passes where only the
    /// rotor boxes bind).
    pub qp_iterations: usize,
    /// Gauss-Newton iterations taken (at most [`NmpcSettings::iterations`]; fewer when a
    /// step falls below [`NmpcSettings::step_tol`]).
    pub sqp_iterations: usize,
    /// The largest entry of the last iteration's QP step (error state and inputs).
    pub last_step: f64,
}
