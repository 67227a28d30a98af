//! A task planned ([`crate::planner::plan_task`]) and its plan flown by a tracking
//! controller (TVLQR by default) in the hybrid simulator, checked against the task's environment; and the benchmark: every
//! task of a directory, one row each.

use super::{PipelineError, PlanTrack};
use crate::planner::{LocalPlan, PlanError, PlanSettings, TaskPlan, plan_task};
use crate::registry::ControllerKind;
use crate::sim::Trace;
use crate::world::Task;

/// How close to the goal the load must end a tracked flight (m): the benchmark's
/// criterion.
pub const GOAL_TOLERANCE: f64 = 0.05;

/// A task planned and, when asked, flown.
#[derive(Clone, Debug)]
pub struct TaskRun {
    /// The plan and its summary.
    pub plan: TaskPlan,
    /// The tracked flight (the plan, then a second holding its end), checked against the
    /// environment: `None` when not asked or when the plan was not solved.
    pub flight: Option<TaskFlight>,
}

/// A plan's tracked flight.
#[derive(Clone, Debug)]
pub struct TaskFlight {
    /// The controller flown.
    pub controller: ControllerKind,
    /// The run, with its clearances and contacts.
    pub trace: Trace,
    /// The load's planned position at every sample of the trace (m), 3 per sample.
    pub reference: Vec<f64>,
    /// RMS of the load's distance from the plan's (m).
    pub rms_load_error: f64,
    /// The load's distance from the task's goal at the end (m).
    pub goal_error: f64,
}

impl TaskRun {
    /// Whether the task is solved: the plan solved and, when flown, the flight free of
    /// contacts with the load within [`GOAL_TOLERANCE`] of the goal at the end.
    pub fn solved(&self) -> bool {
        self.plan.summary.solved
            && self
                .flight
                .as_ref()
                .is_none_or(|f| f.trace.contacts.is_empty() && f.goal_error <= GOAL_TOLERANCE)
    }

    /// Why it is not solved (none when it is).
    pub fn failure(&self) -> Option<String> {
        if let Some(f) = &self.plan.summary.failure {
            return Some(format!("plan: {f}"));
        }
        let f = self.flight.as_ref()?;
        if let Some(c) = f.trace.contacts.first() {
            return Some(format!("flight: {c}"));
        }
        (f.goal_error > GOAL_TOLERANCE).then(|| {
            format!(
                "flight: the load ends {:.3} m from the goal (at most {GOAL_TOLERANCE} m)",
                f.goal_error
            )
        })
    }
}

/// Plans `task` and, with `track`, flies a solved plan by that controller of the
/// registry (one that tracks: TVLQR, geometric, decoupled; dlqr and nmpc when the
/// scenario's flight conditions give a control rate) in the scenario's flight
/// conditions (the ideal simulator without them).
pub fn run_task(
    task: &Task,
    settings: &PlanSettings,
    track: Option<ControllerKind>,
    progress: Option<crate::opt::Progress>,
) -> Result<TaskRun, TaskError> {
    let plan = plan_task(task, settings, progress)?;
    let flight = if let Some(controller) = track.filter(|_| plan.summary.solved) {
        // TVLQR keeps its gains every 10 ms; a long plan of a large team keeps them
        // further apart so that they fit the stored-values limit (30 s per 10 ms).
        let flight = task
            .flight
            .as_ref()
            .map(|spec| crate::flight::Flight::new(spec, &task.team))
            .transpose()
            .map_err(|e| PipelineError::Settings(format!("the scenario's flight conditions: {e}")))?;
        let mut tracker = PlanTrack {
            controller,
            flight,
            ..PlanTrack::default()
        };
        let t = plan.summary.duration + tracker.settle;
        tracker.riccati.knot_dt *= (t / 30.0).ceil().max(1.0);
        let run = match &plan.local {
            LocalPlan::Flat(p) => tracker.run(&task.team, p.as_ref(), None)?,
            LocalPlan::Collocation(s) => tracker.run(&task.team, &s.trajectory, None)?,
        };
        let mut trace = run.trace;
        trace.check_world(&task.team, &task.environment);
        let lay = task.team.layout();
        let last = trace.state(trace.len() - 1);
        let at = &last[lay.load_position()];
        let goal_error = (0..3)
            .map(|k| (at[k] - task.goal.load[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        Some(TaskFlight {
            controller,
            trace,
            reference: run.reference,
            rms_load_error: run.rms_load_error,
            goal_error,
        })
    } else {
        None
    };
    Ok(TaskRun { plan, flight })
}

/// Why a task run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// Planning failed (no path, or no transcription).
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// Tracking failed.
    #[error(transparent)]
    Track(#[from] PipelineError),
}

/// The benchmark table's header.
pub const TASK_TABLE_HEADER: &str =
    "task,n,solved,search_s,local_s,duration_s,least_clearance,tracking_rms,goal_error,energy,failure";

/// A task's name in the benchmark table: its file name without `.task.toml`.
pub fn task_name(path: &std::path::Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".task.toml").to_string())
        .unwrap_or_default()
}

/// One row of the benchmark table (a task that could not be planned has its error as
/// the failure, the other fields empty).
pub fn task_row(name: &str, n: usize, run: &Result<TaskRun, TaskError>) -> String {
    let num = |v: f64| crate::numfmt::Num(v).to_string();
    match run {
        Ok(r) => {
            let s = &r.plan.summary;
            let flight = r.flight.as_ref();
            [
                name.to_string(),
                n.to_string(),
                r.solved().to_string(),
                num(s.search_time),
                num(s.local_time),
                num(s.duration),
                s.tightest.map_or(String::new(), |t| num(t.clearance.value)),
                flight.map_or(String::new(), |f| num(f.rms_load_error)),
                flight.map_or(String::new(), |f| num(f.goal_error)),
                num(s.energy),
                csv_text(&r.failure().unwrap_or_default()),
            ]
            .join(",")
        }
        Err(e) => format!("{name},{n},false,,,,,,,,{}", csv_text(&e.to_string())),
    }
}

/// A text field of a CSV row, quoted.
fn csv_text(s: &str) -> String {
    if s.is_empty() {
        return String::new();
    }
    format!("\"{}\"", s.replace('"', "\"\""))
}
