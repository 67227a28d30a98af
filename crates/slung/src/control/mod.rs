//! Controllers: the [`Controller`] trait the simulator closes the loop with, thrust
//! saturation, and the open-loop controllers of the foundation (zero, constant, hover
//! feedforward).

use crate::model::Team;

pub mod discrete;
pub mod geometric;
pub mod loopmodel;
pub mod lqr;
pub mod riccati;

pub use lqr::{
    FiniteHorizonStart, Lqr, LqrController, LqrWeights, RiccatiMethod, RiccatiSettings, RiccatiStats,
    TimeVaryingLqr, TvlqrController, finite_horizon_lqr, finite_horizon_lqr_start, lqr, tvlqr, tvlqr_to_rest,
};
pub use riccati::{CareSolution, LqrError, care_residual, solve_care, solve_lyapunov};

/// A feedback law `u = k(t, x)` giving the 4n rotor thrusts (N, MODEL.md input layout).
///
/// The simulator evaluates it at every right-hand-side evaluation (a continuous-time
/// controller) and saturates the result to `[0, u_max]` itself (see [`saturate`]).
pub trait Controller {
    /// Writes the rotor thrusts for time `t` (s) and state `x` into `u`.
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]);
    /// A short description for summaries and reports.
    fn name(&self) -> String;
    /// What the controller counted during a run, for its summary (e.g. the geometric
    /// controller's allocation fallbacks); `None` by default.
    fn report(&self) -> Option<String> {
        None
    }
    /// `Err(what failed)` when the controller did not do its job over the run so far
    /// (an NMPC whose programs found no answer and that flew its previous plan instead):
    /// the run's figures are then not the controller's, and a run reports it as failed.
    fn verdict(&self) -> Result<(), String> {
        Ok(())
    }
}

impl<C: Controller + ?Sized> Controller for Box<C> {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        (**self).control(t, x, u);
    }
    fn name(&self) -> String {
        (**self).name()
    }
    fn report(&self) -> Option<String> {
        (**self).report()
    }
    fn verdict(&self) -> Result<(), String> {
        (**self).verdict()
    }
}

/// Clamps every rotor thrust to `[0, u_max]` of its quadrotor; returns how many
/// rotors sit at a limit afterwards (0 or `u_max`), whether this call clamped them or
/// the controller did (the LQR designs, the allocations and the NMPC's bounds all clamp
/// inside themselves). A NaN thrust stays NaN (the simulator reports it).
pub fn saturate(team: &Team, u: &mut [f64]) -> usize {
    let mut at_limit = 0;
    for (quad, ui) in team.quads.iter().zip(u.chunks_exact_mut(4)) {
        for v in ui {
            if *v <= 0.0 {
                *v = 0.0;
                at_limit += 1;
            } else if *v >= quad.max_rotor_thrust {
                *v = quad.max_rotor_thrust;
                at_limit += 1;
            }
        }
    }
    at_limit
}

/// All rotors off.
#[derive(Clone, Copy, Debug, Default)]
pub struct ZeroController;

impl Controller for ZeroController {
    fn control(&self, _t: f64, _x: &[f64], u: &mut [f64]) {
        u.fill(0.0);
    }
    fn name(&self) -> String {
        "zero".into()
    }
}

/// Fixed rotor thrusts.
#[derive(Clone, Debug)]
pub struct ConstantController {
    /// The thrusts (4n, N).
    pub thrusts: Vec<f64>,
}

impl Controller for ConstantController {
    fn control(&self, _t: f64, _x: &[f64], u: &mut [f64]) {
        u.copy_from_slice(&self.thrusts);
    }
    fn name(&self) -> String {
        "constant".into()
    }
}

/// Hover feedforward: the rotor thrusts that hold an equilibrium, applied open loop
/// (build it with `Equilibrium::hover`). At that equilibrium the team stays put;
/// anywhere else nothing corrects it.
#[derive(Clone, Debug)]
pub struct HoverController {
    /// The equilibrium thrusts (4n, N).
    pub thrusts: Vec<f64>,
}

impl Controller for HoverController {
    fn control(&self, _t: f64, _x: &[f64], u: &mut [f64]) {
        u.copy_from_slice(&self.thrusts);
    }
    fn name(&self) -> String {
        "hover feedforward".into()
    }
}
