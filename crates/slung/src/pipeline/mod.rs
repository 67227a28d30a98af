//! The paper's experiments and those beyond it as reusable runs, each with its settings
//! and a result type (the CLI's `demo` only prints and reports them; the Python binding
//! runs them too), and the sweeps: `catches` (drops and catches, seeded catches under
//! flight conditions, a rigid load's catch, the outdoor catch), `tracking` (a plan
//! tracked, a rigid load carried), `recovery` (the supervisor after a lost vehicle and
//! that experiment), `tasks` (a task planned and flown, the benchmark's rows), `sweep` and `recipe` (Monte Carlo sweeps as `slung sweep` describes
//! them).

use crate::control::LqrError;
use crate::equilibrium::FormationError;
use crate::registry::RegistryError;
use crate::sim::SimError;

mod catches;
mod recipe;
mod recovery;
mod sweep;
mod tasks;
mod tracking;
pub use catches::{
    LqrCatch, LqrCatchRun, OutdoorCatch, OutdoorCatchRun, RigidCatch, RigidCatchRun, SeededCatch, SlackDrop,
    SlackDropRun, perturb, taut_times,
};
pub use recipe::{SweepRecipe, replay_design, run_design};
pub use recovery::{LostVehicle, LostVehicleRun, RecoveryReport, Supervisor};
pub use sweep::{
    MAX_RUNS, Perturbation, RunOutcome, SWEEP_HEADER, Sizes, SweepSettings, SweepSummary, merge_sweep_csv,
    perturbed_start, replay, run_seed, settling_time, shard_runs, sweep, sweep_csv, sweep_rows,
};
pub use tasks::{
    GOAL_TOLERANCE, TASK_TABLE_HEADER, TaskError, TaskFlight, TaskRun, run_task, task_name, task_row,
};
pub(crate) use tracking::Shifted;
pub use tracking::{PlanTrack, PlanTrackRun, RigidCarry, RigidCarryRun, SlackInterval, slack_intervals};

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The formation could not be built.
    #[error(transparent)]
    Formation(#[from] FormationError),
    /// The simulation failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The controller could not be designed.
    #[error(transparent)]
    Lqr(#[from] LqrError),
    /// The equilibrium program found no equilibrium.
    #[error(transparent)]
    Equilibrium(#[from] crate::equilibrium::EquilibriumError),
    /// No plan through the waypoints.
    #[error(transparent)]
    Plan(#[from] crate::flatness::FlatError),
    /// The registry refused the controller or its settings.
    #[error(transparent)]
    Design(#[from] RegistryError),
    /// A setting that breaks a rule (named in the message).
    #[error("{0}")]
    Settings(String),
    /// [`crate::limits::interrupt`] was called during the sweep.
    #[error("the sweep was interrupted")]
    Interrupted,
}
