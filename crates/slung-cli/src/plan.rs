//! `slung plan`: a flatness plan through waypoints, its margins, and optionally its
//! TVLQR tracking in the hybrid simulator; or a task planned through its world.

use crate::inputs::{equilibrium, finite, non_negative, positive};
use crate::paths::{InFile, OutFile, Spec};
use crate::runs::write_trace;
use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use serde_json::json;
use slung::Team;
use slung::flatness::{FlatPlan, FlatSettings, Limits, TensionMode, plan_flat};
use slung::pipeline::{PlanTrack, PlanTrackRun};
use slung::poly::{Objective, PlanSettings};

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum TensionArg {
    /// Each cable keeps its equilibrium tension and takes its share of the load's
    /// acceleration force.
    Share,
    /// The paper's: F_1..F_{n-1} held at the equilibrium, cable 0 takes the rest.
    Hold,
    /// Planned through the `tensions` (point load) or `cable_forces` (rigid load) given
    /// at every waypoint.
    Waypoints,
    /// Rigid load: every tension within --band MIN MAX by the least internal force.
    Band,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum ObjectiveArg {
    /// Integral of the squared snap (4th derivative).
    Snap,
    /// Integral of the squared jerk (3rd derivative).
    Jerk,
    /// The paper's sum of squared global-time coefficients (for comparison).
    Paper,
}

#[derive(clap::Args)]
pub struct PlanArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// Waypoint TOML (MODEL.md format); absent: a built-in 4 s example.
    #[arg(long)]
    waypoints: Option<InFile>,
    /// The equilibrium whose tensions and yaws the plan starts from: `solve` (the
    /// equilibrium program), `formation` (closed form, see --cable-angle) or a JSON file.
    #[arg(long, default_value = "solve")]
    equilibrium: Spec,
    /// Cable angle from vertical of the closed-form formation (degrees; default 30,
    /// with `--equilibrium formation` only).
    #[arg(long)]
    cable_angle: Option<f64>,
    /// How the tension paths (point load) or internal forces (rigid load; `share` and
    /// `hold` both hold the equilibrium's) are chosen.
    #[arg(long, value_enum, default_value_t = TensionArg::Share)]
    tensions: TensionArg,
    /// With --tensions band: the tension band (N).
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"])]
    band: Option<Vec<f64>>,
    /// With --tensions band: the barrier's smoothing mu (N^2; default 0.05).
    #[arg(long)]
    band_smoothing: Option<f64>,
    /// What the load path minimises.
    #[arg(long, value_enum, default_value_t = ObjectiveArg::Snap)]
    objective: ObjectiveArg,
    /// Polynomial degree of every segment.
    #[arg(long, default_value_t = 13)]
    degree: usize,
    /// Continuous derivatives at interior waypoints (the flat map needs 6).
    #[arg(long, default_value_t = 6)]
    continuity: usize,
    /// Smallest allowed cable tension (N).
    #[arg(long, default_value_t = 0.0)]
    min_tension: f64,
    /// Largest allowed tilt from vertical (degrees).
    #[arg(long, default_value_t = 60.0)]
    max_tilt: f64,
    /// Smallest allowed distance between quadrotors (m).
    #[arg(long, default_value_t = 0.5)]
    min_separation: f64,
    /// Rigid load: largest allowed tilt of the load from level (degrees; default 90).
    #[arg(long)]
    max_load_tilt: Option<f64>,
    #[command(flatten)]
    world: crate::inputs::WorldArgs,
    /// A task file (MODEL.md "Obstacles, clearance and tasks"). Without --waypoints: the
    /// task planned from its start to a rest at its goal through its world (a seeded
    /// search over the load's position and the formation's heading and stretch, then
    /// collocation with the clearance rows; exit 3 when not planned). With --waypoints:
    /// its scenario, environment and margin, and its start as the equilibrium the
    /// flatness plan starts from, in place of --scenario, --env, --margin, --equilibrium
    /// and --cable-angle.
    #[arg(long, conflicts_with_all = ["scenario", "env", "margin", "equilibrium", "cable_angle"])]
    task: Option<InFile>,

    /// Report broken limits but still write the plan and exit 0.
    #[arg(long)]
    warn_only: bool,
    /// Sample interval of the plan CSV (s); the margins are checked every 1 ms.
    #[arg(long, default_value_t = 0.01)]
    sample: f64,
    /// Where to write the plan (MODEL.md trajectory CSV).
    #[arg(long)]
    out: Option<OutFile>,
    /// Track the plan with TVLQR in the hybrid simulator and report the load error.
    #[arg(long)]
    track: bool,
    /// With --track: a load offset at the start (m, x y z).
    #[arg(long, num_args = 3, value_names = ["DX", "DY", "DZ"])]
    offset: Option<Vec<f64>>,
    /// With --track, rigid load: the load's attitude at the start turned by this rotation
    /// vector (degrees, body frame).
    #[arg(long, num_args = 3, value_names = ["RX", "RY", "RZ"])]
    attitude_offset: Option<Vec<f64>>,
    /// With --track: where to write the simulated run (CSV).
    #[arg(long)]
    trace_out: Option<OutFile>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
    /// With --task and no --waypoints: the planner through the task's world.
    #[command(flatten)]
    planner: crate::tasks::PlannerArgs,
}

/// What `slung plan` reports.
pub fn plan_cmd(a: &PlanArgs) -> Result<()> {
    if let (Some(file), None) = (&a.task, &a.waypoints) {
        return task_plan(a, file);
    }
    if a.planner.changed() {
        bail!(
            "--seed, --max-samples, --speed, --motion-duration and --knots-per-second set the planner through a task's world: give --task FILE without --waypoints"
        );
    }
    let task = crate::inputs::task_run(a.task.as_ref())?;
    let (team, world) = match &task {
        Some(t) => (t.team.clone(), t.world.clone()),
        None => (crate::inputs::team(&a.scenario)?, a.world.load()?),
    };
    positive("--sample", a.sample)?;
    if !(a.max_tilt > 0.0 && a.max_tilt < 90.0) {
        bail!(
            "--max-tilt must be between 0 and 90 degrees, got {}",
            slung::numfmt::Num(a.max_tilt)
        );
    }
    non_negative("--min-tension", a.min_tension)?;
    non_negative("--min-separation", a.min_separation)?;
    if !a.track && (a.offset.is_some() || a.attitude_offset.is_some() || a.trace_out.is_some()) {
        bail!("--offset, --attitude-offset and --trace-out need --track");
    }
    if let Some(d) = &a.offset {
        finite("--offset", d)?;
    }
    if let Some(d) = &a.attitude_offset {
        finite("--attitude-offset", d)?;
        if team.rigid_body().is_none() {
            bail!("--attitude-offset turns a rigid load; this scenario's load is a point");
        }
    }
    if a.max_load_tilt.is_some() && team.rigid_body().is_none() {
        bail!("--max-load-tilt limits a rigid load's tilt; this scenario's load is a point");
    }
    let max_load_tilt = a.max_load_tilt.unwrap_or(90.0);
    if !(max_load_tilt > 0.0 && max_load_tilt <= 180.0) {
        bail!(
            "--max-load-tilt must be in (0, 180] degrees, got {}",
            slung::numfmt::Num(max_load_tilt)
        );
    }
    if a.band_smoothing.is_some() && a.tensions != TensionArg::Band {
        bail!("--band-smoothing is for --tensions band");
    }
    let band = match (a.tensions, &a.band) {
        (TensionArg::Band, Some(b)) => {
            finite("--band", b)?;
            let band = slung::flatness::rigid::TensionBand {
                min: b[0],
                max: b[1],
                smoothing: a
                    .band_smoothing
                    .unwrap_or(slung::flatness::rigid::TensionBand::DEFAULT_SMOOTHING),
            };
            band.validate().context("--band")?;
            Some(band)
        }
        (TensionArg::Band, None) => bail!("--tensions band needs --band MIN MAX (N)"),
        (_, Some(_)) => bail!("--band needs --tensions band"),
        (_, None) => None,
    };
    let (waypoints, source) = crate::inputs::load_waypoints(&team, a.waypoints.as_ref())?;
    if let Some(t) = &task {
        let at = &t.start.state[team.layout().load_position()];
        let first = waypoints.load[0];
        if (0..3).any(|k| (first[k] - at[k]).abs() > 1e-3) {
            bail!(
                "--waypoints: the first waypoint's load {:?} is not the task's start {:?} (within 1 mm); a plan for the task starts where its load rests",
                first,
                at
            );
        }
    }
    let eq = match &task {
        Some(t) => t.start.clone(),
        None => equilibrium(&team, "--equilibrium", &a.equilibrium, a.cable_angle)?,
    };
    let settings = FlatSettings {
        poly: PlanSettings {
            degree: a.degree,
            continuity: a.continuity,
            objective: match a.objective {
                ObjectiveArg::Snap => Objective::Derivative(4),
                ObjectiveArg::Jerk => Objective::Derivative(3),
                ObjectiveArg::Paper => Objective::GlobalCoefficients,
            },
            ..PlanSettings::default()
        },
        tensions: match a.tensions {
            TensionArg::Share => TensionMode::Share,
            TensionArg::Hold => TensionMode::Hold,
            TensionArg::Waypoints => TensionMode::Waypoints,
            TensionArg::Band => TensionMode::Band(band.expect("checked above")),
        },
        limits: Limits {
            min_tension: a.min_tension,
            max_tilt: a.max_tilt.to_radians(),
            min_separation: a.min_separation,
            max_load_tilt: max_load_tilt.to_radians(),
        },
        sample_dt: 1e-3,
    };
    let clock = std::time::Instant::now();
    let plan = {
        let _busy = crate::progress::busy("planning and checking the margins every 1 ms");
        plan_flat(&team, &eq, &waypoints, &settings).context("planning")?
    };
    let plan_time = clock.elapsed().as_secs_f64();
    // The plan CSV's size, checked before tracking spends any time.
    if a.out.is_some() {
        plan.sample_times(a.sample).context("--sample")?;
    }
    let mut violations = plan.margins().violations(&settings.limits);
    // The clearances, checked at the margins' 1 ms.
    let tightest = match &world {
        Some((env, margin)) => {
            let t = plan
                .tightest(env, settings.sample_dt)
                .context("checking the clearances")?;
            if t.is_some_and(|t| t.clearance.value < *margin) {
                violations.push(slung::world::margin_line(t.as_ref(), *margin));
            }
            Some((t, *margin))
        }
        None => None,
    };
    let tracked = if a.track {
        let _busy = crate::progress::busy("designing TVLQR and tracking the plan");
        let at = |v: &Option<Vec<f64>>| v.as_deref().map(|d| [d[0], d[1], d[2]]);
        Some(
            PlanTrack::default()
                .run_offset(
                    &team,
                    &plan,
                    at(&a.offset).as_ref(),
                    at(&a.attitude_offset).as_ref(),
                )
                .context("tracking the plan")?,
        )
    } else {
        None
    };
    let mut summary = summary(&team, &plan, &violations, plan_time, &source, a, tracked.as_ref());
    if let Some((t, margin)) = &tightest {
        summary["clearance"] = crate::inputs::clearance_json(t.as_ref(), *margin);
    }
    if a.json {
        say!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
        // Below the margin, the line is among the broken limits printed above.
        if let Some((t, margin)) = &tightest
            && t.is_none_or(|t| t.clearance.value >= *margin)
        {
            say!("  {}", slung::world::margin_line(t.as_ref(), *margin));
        }
    }
    if !violations.is_empty() && !a.warn_only {
        bail!(
            "the plan breaks {} limit(s); nothing written. Slow the plan down, change --tensions, or pass --warn-only",
            violations.len()
        );
    }
    if let Some(path) = &a.out {
        let env = world.as_ref().map(|(e, _)| e);
        path.write(|w| Ok(plan.write_csv_in(w, a.sample, env)?))?;
        if !a.json {
            say!("  plan written to {path}");
        }
    }
    if let (Some(run), Some(path)) = (&tracked, &a.trace_out) {
        write_trace(&run.trace, path)?;
        if !a.json {
            say!("  tracking run written to {path}");
        }
    }
    Ok(())
}

fn summary(
    team: &Team,
    plan: &FlatPlan,
    violations: &[String],
    plan_time: f64,
    source: &str,
    a: &PlanArgs,
    tracked: Option<&PlanTrackRun>,
) -> serde_json::Value {
    let m = plan.margins();
    let ext = |e: &slung::flatness::Extreme| json!({"value": e.value, "t": e.t, "index": e.index, "other": e.other});
    let mut s = json!({
        "scenario": team.name(),
        "n": team.n(),
        "waypoints": source,
        "equilibrium": a.equilibrium.0,
        "tensions": format!("{:?}", a.tensions).to_lowercase(),
        "duration": plan.load_path().end() - plan.load_path().start(),
        "segments": plan.load_path().segments(),
        "degree": plan.load_path().degree(),
        "margin_samples": m.samples,
        "min_tension": ext(&m.min_tension),
        "max_rotor": ext(&m.max_rotor),
        "min_rotor": ext(&m.min_rotor),
        "max_tilt_deg": ext(&slung::flatness::Extreme { value: m.max_tilt.value.to_degrees(), ..m.max_tilt }),
        "min_separation": ext(&m.min_separation),
        "max_dynamics_residual": m.max_residual,
        "load": if team.rigid_body().is_some() { "rigid" } else { "point" },
        "violations": violations,
        "plan_time_s": plan_time,
    });
    if team.rigid_body().is_some() {
        s["max_load_tilt_deg"] = ext(&slung::flatness::Extreme {
            value: m.max_load_tilt.value.to_degrees(),
            ..m.max_load_tilt
        });
        s["load_attitude_error_rad"] = json!(m.load_attitude_error);
        if let Some(b) = &a.band {
            s["band"] = json!({"min": b[0], "max": b[1], "smoothing": a.band_smoothing.unwrap_or(slung::flatness::rigid::TensionBand::DEFAULT_SMOOTHING)});
        }
    }
    if let Some(r) = tracked {
        s["tracking"] = json!({
            "rms_attitude_error_rad": r.attitude_error[0],
            "max_attitude_error_rad": r.attitude_error[1],
            "final_attitude_error_rad": r.attitude_error[2],
            "rms_load_error": r.rms_load_error,
            "max_load_error": r.max_load_error,
            "final_load_error": r.final_load_error,
            "slack_intervals": r.slack.iter().map(|i| json!({"cable": i.cable, "from": i.from, "to": i.to})).collect::<Vec<_>>(),
            "riccati_steps": r.design.stats.steps,
            "design_time_s": r.design.stats.wall_time,
            "sim_time_s": r.trace.stats.wall_time,
        });
    }
    s
}

fn print_summary(s: &serde_json::Value) {
    let v = |k: &str| s[k]["value"].as_f64().unwrap_or(f64::NAN);
    let t = |k: &str| s[k]["t"].as_f64().unwrap_or(f64::NAN);
    say!(
        "{} (n = {}): {} s plan through {} ({} segments, degree {}, tensions: {}), {:.1} ms",
        s["scenario"].as_str().unwrap_or("?"),
        s["n"],
        s["duration"],
        s["waypoints"].as_str().unwrap_or("?"),
        s["segments"],
        s["degree"],
        s["tensions"].as_str().unwrap_or("?"),
        s["plan_time_s"].as_f64().unwrap_or(0.0) * 1e3
    );
    say!("  margins at {} samples (every 1 ms):", s["margin_samples"]);
    say!(
        "    min tension     {:9.4} N   at t = {:.3} s",
        v("min_tension"),
        t("min_tension")
    );
    say!(
        "    rotor thrust    {:9.4} .. {:.4} N",
        v("min_rotor"),
        v("max_rotor")
    );
    say!(
        "    max tilt        {:9.2} deg at t = {:.3} s",
        v("max_tilt_deg"),
        t("max_tilt_deg")
    );
    say!(
        "    min separation  {:9.4} m   at t = {:.3} s",
        v("min_separation"),
        t("min_separation")
    );
    if !s["max_load_tilt_deg"].is_null() {
        say!(
            "    load tilt       {:9.2} deg at t = {:.3} s; attitude at the waypoints within {:.1e} rad",
            v("max_load_tilt_deg"),
            t("max_load_tilt_deg"),
            s["load_attitude_error_rad"].as_f64().unwrap_or(f64::NAN)
        );
    }
    say!(
        "    dynamics residual {:.1e} (|dx/dt - f(x, u)|, relative)",
        s["max_dynamics_residual"].as_f64().unwrap_or(f64::NAN)
    );
    if let Some(list) = s["violations"].as_array() {
        for item in list {
            say!("  LIMIT: {}", item.as_str().unwrap_or("?"));
        }
    }
    let tr = &s["tracking"];
    if !tr.is_null() {
        say!(
            "  TVLQR tracking: load error RMS {:.2e} m, max {:.2e} m, final {:.2e} m, {} slack interval(s)",
            tr["rms_load_error"].as_f64().unwrap_or(f64::NAN),
            tr["max_load_error"].as_f64().unwrap_or(f64::NAN),
            tr["final_load_error"].as_f64().unwrap_or(f64::NAN),
            tr["slack_intervals"].as_array().map_or(0, |a| a.len())
        );
        if s["load"] == "rigid" {
            say!(
                "  load attitude error RMS {:.2e} rad, max {:.2e} rad, final {:.2e} rad",
                tr["rms_attitude_error_rad"].as_f64().unwrap_or(f64::NAN),
                tr["max_attitude_error_rad"].as_f64().unwrap_or(f64::NAN),
                tr["final_attitude_error_rad"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
}

/// `slung plan --task FILE` without waypoints: the task planned through its world (a
/// global search, then the collocation), optionally flown by TVLQR.
fn task_plan(a: &PlanArgs, file: &InFile) -> Result<()> {
    let flat = [
        ("--tensions", a.tensions != TensionArg::Share),
        ("--band", a.band.is_some()),
        ("--band-smoothing", a.band_smoothing.is_some()),
        ("--objective", a.objective != ObjectiveArg::Snap),
        ("--degree", a.degree != 13),
        ("--continuity", a.continuity != 6),
        ("--min-tension", a.min_tension != 0.0),
        ("--max-tilt", a.max_tilt != 60.0),
        ("--min-separation", a.min_separation != 0.5),
        ("--max-load-tilt", a.max_load_tilt.is_some()),
        ("--offset", a.offset.is_some()),
        ("--attitude-offset", a.attitude_offset.is_some()),
        ("--warn-only", a.warn_only),
    ];
    if let Some((flag, _)) = flat.iter().find(|(_, set)| *set) {
        bail!(
            "{flag} is a setting of the flatness plan through --waypoints; a task planned through its world (--task without --waypoints) takes the planner's flags (--seed, --max-samples, --speed, --motion-duration, --knots-per-second)"
        );
    }
    if !a.track && a.trace_out.is_some() {
        bail!("--trace-out needs --track");
    }
    positive("--sample", a.sample)?;
    let settings = a.planner.settings()?;
    let tracker = a.planner.tracker(a.track)?;
    let task = crate::inputs::task(file)?;
    let run = {
        let _busy = crate::progress::busy("searching the world, then optimising the path by collocation");
        slung::pipeline::run_task(&task, &settings, tracker, None)
            .with_context(|| format!("--task {file}"))?
    };
    if a.json {
        say!(
            "{}",
            serde_json::to_string_pretty(&crate::tasks::summary(&task, &run))?
        );
    } else {
        crate::tasks::print(&task, &run);
    }
    if run.plan.summary.solved {
        if let Some(path) = &a.out {
            let env = (!task.environment.is_empty()).then_some(&task.environment);
            match &run.plan.local {
                slung::planner::LocalPlan::Flat(f) => {
                    path.write(|w| Ok(f.write_csv_in(w, a.sample, env)?))?
                }
                slung::planner::LocalPlan::Collocation(c) => {
                    crate::runs::write_dircol(&task.team, c, path, a.sample, env)?
                }
            }
            if !a.json {
                say!("  plan written to {path}");
            }
        }
        if let (Some(f), Some(path)) = (&run.flight, &a.trace_out) {
            write_trace(&f.trace, path)?;
            if !a.json {
                say!("  tracking run written to {path}");
            }
        }
    }
    match run.failure() {
        Some(why) => Err(crate::RunFailed(why).into()),
        None => Ok(()),
    }
}
