//! The paper's experiments as reusable runs, shared by the CLI's `demo`, the examples
//! and the tests.

use crate::control::HoverController;
use crate::equilibrium::{FormationError, symmetric_formation};
use crate::model::Team;
use crate::sim::{CableState, SimError, SimSettings, Trace, simulate};

/// The slack-start drop: the closed-form formation with the load raised by `rise` (m),
/// every cable slack, the hover thrusts held open loop. The load falls, the cables
/// catch it, and it bounces on them (nothing damps it unless the cables are damped).
#[derive(Clone, Debug)]
pub struct SlackDrop {
    /// Cable angle from vertical of the formation (rad, default 30 degrees).
    pub cable_angle: f64,
    /// How far the load starts above its equilibrium (m, default 0.3).
    pub rise: f64,
    /// Simulation settings (default 5 s, adaptive at 1e-10, samples every 0.01 s).
    pub settings: SimSettings,
}

impl Default for SlackDrop {
    fn default() -> Self {
        Self {
            cable_angle: 30f64.to_radians(),
            rise: 0.3,
            settings: SimSettings {
                t_final: 5.0,
                integrator: crate::ode::Integrator::Adaptive(crate::ode::AdaptiveSettings {
                    rtol: 1e-10,
                    atol: 1e-10,
                    ..Default::default()
                }),
                sample_dt: 0.01,
            },
        }
    }
}

/// What a slack drop did.
#[derive(Clone, Debug)]
pub struct SlackDropRun {
    /// The sampled run.
    pub trace: Trace,
    /// When every cable was first taut at once (s), if ever.
    pub first_all_taut: Option<f64>,
    /// Largest tension seen at a sample (N), and the equilibrium tension for scale.
    pub max_tension: f64,
    /// The formation's tension (N).
    pub equilibrium_tension: f64,
}

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The formation could not be built.
    #[error(transparent)]
    Formation(#[from] FormationError),
    /// The simulation failed.
    #[error(transparent)]
    Sim(#[from] SimError),
}

impl SlackDrop {
    /// The start state and the hover controller.
    pub fn start(&self, team: &Team) -> Result<(Vec<f64>, HoverController), PipelineError> {
        let eq = symmetric_formation(team, self.cable_angle, [0.0; 3], 0.0)?;
        let mut x0 = eq.state.clone();
        x0[team.layout().load_position().start + 2] += self.rise;
        Ok((x0, eq.hover()))
    }

    /// Runs the drop.
    pub fn run(
        &self,
        team: &Team,
        progress: Option<&mut dyn FnMut(f64)>,
    ) -> Result<SlackDropRun, PipelineError> {
        let (x0, hover) = self.start(team)?;
        let trace = simulate(team, &hover, &x0, &self.settings, progress)?;
        let n = team.n();
        let mut taut = team.modes(&x0);
        let mut first_all_taut = taut.iter().all(|m| *m).then_some(0.0);
        for s in &trace.switches {
            taut[s.cable] = s.to == CableState::Taut;
            if first_all_taut.is_none() && taut.iter().all(|m| *m) {
                first_all_taut = Some(s.t);
            }
        }
        let max_tension = trace.tensions.iter().fold(0.0f64, |a, t| a.max(*t));
        let equilibrium_tension = team.load.mass * team.gravity / (n as f64 * self.cable_angle.cos());
        Ok(SlackDropRun {
            trace,
            first_all_taut,
            max_tension,
            equilibrium_tension,
        })
    }
}
