//! Tasks planned through clutter (`slung plan --task FILE` without waypoints, and
//! `slung bench-tasks`): the planner's settings as flags, a run's JSON summary and its
//! printed lines.

use anyhow::{Result, bail};
use serde_json::json;
use slung::pipeline::TaskRun;
use slung::planner::{LocalPlan, PlanSettings};
use slung::world::Task;

/// The planner's flags.
#[derive(clap::Args, Clone, Debug)]
pub struct PlannerArgs {
    /// Seed of the global search (same seed, same plan).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Samples the global search draws before it gives up.
    #[arg(long, default_value_t = 100_000)]
    pub max_samples: usize,
    /// The farthest body's mean speed the motion's duration is chosen for (m/s).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// The motion's duration (s); default: the farthest body's path over --speed, plus
    /// a second to start and stop.
    #[arg(long)]
    pub motion_duration: Option<f64>,
    /// Collocation knots per second of motion.
    #[arg(long, default_value_t = 8.0)]
    pub knots_per_second: f64,
    /// With --track: the controller that flies the plan, one of the registry's that
    /// track (tvlqr, geometric, decoupled; dlqr and nmpc need the scenario's flight
    /// conditions with a control rate).
    #[arg(long, value_parser = crate::inputs::controller_kind())]
    pub controller: Option<slung::ControllerKind>,
}

impl PlannerArgs {
    /// Whether any flag differs from its default.
    pub fn changed(&self) -> bool {
        self.seed != 1
            || self.max_samples != 100_000
            || self.speed != 1.0
            || self.motion_duration.is_some()
            || self.knots_per_second != 8.0
            || self.controller.is_some()
    }

    /// The controller that flies the plan with `track` (TVLQR by default); `--controller`
    /// without `--track` is refused.
    pub fn tracker(&self, track: bool) -> Result<Option<slung::ControllerKind>> {
        match (track, self.controller) {
            (false, Some(_)) => bail!("--controller picks the controller of --track: give --track too"),
            (false, None) => Ok(None),
            (true, c) => Ok(Some(c.unwrap_or(slung::ControllerKind::Tvlqr))),
        }
    }

    /// The planner's settings, checked.
    pub fn settings(&self) -> Result<PlanSettings> {
        let mut s = PlanSettings::default();
        s.search.seed = self.seed;
        s.search.max_samples = self.max_samples;
        s.speed = self.speed;
        s.duration = self.motion_duration;
        s.knots_per_second = self.knots_per_second;
        if let Err(e) = s.validate() {
            bail!("{e} (--max-samples, --speed, --motion-duration, --knots-per-second)");
        }
        Ok(s)
    }
}

/// A run's JSON summary.
pub fn summary(task: &Task, run: &TaskRun) -> serde_json::Value {
    let s = &run.plan.summary;
    let p = &run.plan.path;
    let mut out = json!({
        "scenario": task.team.name(),
        "n": task.team.n(),
        "solved": run.solved(),
        "failure": run.failure(),
        "duration": s.duration,
        "planning_time_s": {"search": s.search_time, "local": s.local_time},
        "search": {"samples": p.samples, "nodes": p.nodes, "configurations": p.configurations.len(), "shortcut": p.shortcut, "via": run.plan.via.len()},
        "local": local_json(run),
        "clearance": crate::inputs::clearance_json(s.tightest.as_ref(), s.margin),
        "min_rotor_thrust": s.rotor_margins[0],
        "rotor_headroom": s.rotor_margins[1],
        "min_tension": s.min_tension,
        "energy": s.energy,
    });
    if let Some(f) = &run.flight {
        out["tracking"] = json!({
            "controller": f.controller.name(),
            "rms_load_error": f.rms_load_error,
            "goal_error": f.goal_error,
            "contacts": f.trace.contacts.iter().map(|c| c.to_string()).collect::<Vec<_>>(),
            "least_clearance": f.trace.tightest.map(|t| t.clearance.value),
        });
    }
    out
}

/// The local stage's part of the summary.
fn local_json(run: &TaskRun) -> serde_json::Value {
    let mut out = match &run.plan.local {
        LocalPlan::Flat(f) => json!({
            "stage": "flatness",
            "segments": f.load_path().segments(),
        }),
        LocalPlan::Collocation(c) => json!({
            "stage": "collocation",
            "status": format!("{:?}", c.info.status),
            "iterations": c.info.iterations,
            "knots": c.trajectory.times.len(),
        }),
    };
    out["max_mismatch"] = json!(run.plan.summary.max_mismatch);
    out["flatness_failure"] = json!(run.plan.flat_failure);
    out
}

/// The summary's lines for a terminal.
pub fn print(task: &Task, run: &TaskRun) {
    let s = &run.plan.summary;
    let p = &run.plan.path;
    let local = match &run.plan.local {
        LocalPlan::Flat(f) => format!(
            "flatness plan {:.3} s: {} segments",
            s.local_time,
            f.load_path().segments()
        ),
        LocalPlan::Collocation(c) => format!(
            "collocation {:.2} s: {} iterations, {} knots",
            s.local_time,
            c.info.iterations,
            c.trajectory.times.len()
        ),
    };
    say!(
        "{} (n = {}): {} in {:.2} s (search {:.3} s: {} samples, {} configurations after {} shortcuts; {local})",
        task.team.name(),
        task.team.n(),
        if s.solved { "planned" } else { "NOT PLANNED" },
        s.search_time + s.local_time,
        s.search_time,
        p.samples,
        p.configurations.len(),
        p.shortcut,
    );
    if let Some(why) = &run.plan.flat_failure {
        say!("  (flatness was not enough: {why})");
    }
    say!(
        "  motion {:.2} s; energy {:.3} N s; rotor thrust from {:.4} N, {:.4} N below u_max at the least; min tension {:.4} N; mismatch {:.2e}",
        s.duration,
        s.energy,
        s.rotor_margins[0],
        s.rotor_margins[1],
        s.min_tension,
        s.max_mismatch
    );
    say!("  {}", slung::world::margin_line(s.tightest.as_ref(), s.margin));
    if let Some(f) = &run.flight {
        say!(
            "  {} tracking: load error RMS {:.2e} m, {:.3} m from the goal at the end, {} contact(s)",
            f.controller.name(),
            f.rms_load_error,
            f.goal_error,
            f.trace.contacts.len()
        );
        for c in &f.trace.contacts {
            say!("  CONTACT: {c}");
        }
    }
    if let Some(why) = run.failure() {
        say!("  FAILED: {why}");
    }
}
