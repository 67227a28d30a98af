//! `slung sweep`: Monte Carlo robustness from seeded random perturbations, in shards
//! that `slung sweep merge` combines byte for byte.

use crate::inputs::{equilibrium, positive};
use crate::paths::{InFile, OutFile, Spec, read_text};
use anyhow::{Context, Result, bail};
use clap::Subcommand;
use serde_json::json;
use slung::ControllerKind;
use slung::pipeline::{
    Perturbation, Sizes, SweepRecipe, SweepSettings, SweepSummary, merge_sweep_csv, shard_runs, sweep_csv,
};
use std::time::Instant;

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    action: Option<SweepAction>,
    #[command(flatten)]
    run: SweepRunArgs,
}

#[derive(Subcommand)]
enum SweepAction {
    /// Combine the CSVs of every shard of one sweep into the file a single run writes.
    Merge {
        /// The shard CSVs, in any order.
        #[arg(required = true)]
        parts: Vec<InFile>,
        /// The merged CSV.
        #[arg(long)]
        out: OutFile,
    },
}

#[derive(clap::Args)]
struct SweepRunArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// The equilibrium: `solve`, `formation` (see --cable-angle) or a JSON file.
    #[arg(long, default_value = "solve")]
    equilibrium: Spec,
    /// Cable angle from vertical of the closed-form formation (degrees; default 30,
    /// with `--equilibrium formation` only).
    #[arg(long)]
    cable_angle: Option<f64>,
    /// Controller.
    #[arg(long, value_parser = crate::inputs::controller_kind(), default_value = "lqr")]
    controller: ControllerKind,
    /// Waypoints of the plan TVLQR tracks (default: the built-in example).
    #[arg(long)]
    waypoints: Option<InFile>,
    /// Number of runs.
    #[arg(long, default_value_t = 100)]
    runs: usize,
    /// Seed of the sweep (run i's perturbation depends only on it and i).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Largest quadrotor position offset (m).
    #[arg(long, default_value_t = 0.0)]
    position: f64,
    /// Largest velocity of quadrotors and load (m/s).
    #[arg(long, default_value_t = 0.0)]
    velocity: f64,
    /// Largest attitude error (degrees).
    #[arg(long, default_value_t = 0.0)]
    attitude: f64,
    /// Largest body rate (rad/s).
    #[arg(long, default_value_t = 0.0)]
    rate: f64,
    /// Largest load offset (m).
    #[arg(long, default_value_t = 0.0)]
    load_offset: f64,
    /// Raise the load by this much first (m; 0.3 makes every cable slack).
    #[arg(long, default_value_t = 0.0)]
    slack_rise: f64,
    /// Largest attitude error of a rigid load (degrees).
    #[arg(long, default_value_t = 0.0)]
    load_attitude: f64,
    /// A rigid load's attitude must settle within this of the reference's (degrees).
    #[arg(long, default_value_t = 1.0)]
    attitude_tolerance: f64,
    /// Every size exactly its maximum (random directions only), instead of uniform.
    #[arg(long)]
    exact: bool,
    /// Simulated time per run (s).
    #[arg(long, default_value_t = 10.0)]
    t_final: f64,
    /// Convergence tolerance on load and quadrotor position errors (m).
    #[arg(long, default_value_t = 0.01)]
    tolerance: f64,
    /// Time a run must stay within tolerance before its end (s).
    #[arg(long, default_value_t = 1.0)]
    hold: f64,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Run only part K of N of the sweep (e.g. 2/4) and write its own CSV.
    #[arg(long, allow_hyphen_values = true)]
    shard: Option<String>,
    /// Flight conditions for every run (MODEL.md "Flight conditions"); overrides the
    /// scenario's `[flight]`. Run i draws its noise and gusts from its own seed.
    #[arg(long)]
    flight: Option<InFile>,
    #[command(flatten)]
    sensing: crate::inputs::SensorArgs,
    /// Environment TOML (MODEL.md "Obstacles, clearance and tasks"): a run in which any
    /// body touches an obstacle, leaves the bounds or touches another body fails.
    #[arg(long = "env")]
    env: Option<InFile>,
    #[command(flatten)]
    design: crate::inputs::DesignArgs,
    /// Judge the load alone, not every quadrotor too (wind moves the quadrotors of a
    /// controller whose integral action is on the load).
    #[arg(long)]
    load_only: bool,
    /// Judge settling against where each run ends, not the reference: "comes to rest",
    /// for a steady wind or a wrong model that moves the rest point (final errors are
    /// still against the reference).
    #[arg(long)]
    settle_at_end: bool,
    /// Fly the controllers designed on --scenario against this team (same n and load kind).
    #[arg(long)]
    truth: Option<Spec>,
    /// Fly run I of this sweep alone, exactly as the sweep flies it, and write its trace
    /// to --out (simulate's CSV; with sensors, the estimate's columns too) instead of the
    /// table: a row of the table replayed to be looked at. Prints the run's verdict, the
    /// same as its row's.
    #[arg(long, value_name = "I", conflicts_with = "shard", requires = "out")]
    replay: Option<usize>,
    /// Where to write the CSV (one row per run; with --replay, the run's trace).
    #[arg(long)]
    out: Option<OutFile>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

fn parse_shard(spec: &str) -> Result<(usize, usize)> {
    let parse = |s: &str| s.trim().parse::<usize>().ok();
    match spec.split_once('/').map(|(a, b)| (parse(a), parse(b))) {
        Some((Some(k), Some(n))) if k >= 1 && k <= n => Ok((k, n)),
        _ => bail!("--shard {spec}: expected K/N with 1 <= K <= N, for example --shard 2/4"),
    }
}

pub fn sweep_cmd(a: &SweepArgs) -> Result<()> {
    match &a.action {
        Some(SweepAction::Merge { parts, out }) => merge_cmd(parts, out),
        None => run_cmd(&a.run),
    }
}

fn merge_cmd(parts: &[InFile], out: &OutFile) -> Result<()> {
    let texts: Vec<String> = parts
        .iter()
        .map(|p| read_text("sweep merge", p.path(), slung::limits::MAX_TABLE_BYTES))
        .collect::<Result<_>>()?;
    let merged = merge_sweep_csv(&texts)?;
    out.write_str(&merged)?;
    say!(
        "merged {} parts ({} runs) into {out}",
        parts.len(),
        merged.lines().filter(|l| !l.starts_with('#')).count() - 1,
    );
    Ok(())
}

fn run_cmd(a: &SweepRunArgs) -> Result<()> {
    let team = crate::inputs::team(&a.scenario)?;
    positive("--t-final", a.t_final)?;
    if let Some(spec) = &a.shard {
        parse_shard(spec)?;
    }
    let settings = SweepSettings {
        runs: a.runs,
        seed: a.seed,
        perturbation: Perturbation {
            position: a.position,
            velocity: a.velocity,
            attitude: a.attitude.to_radians(),
            rate: a.rate,
            load_offset: a.load_offset,
            slack_rise: a.slack_rise,
            load_attitude: a.load_attitude.to_radians(),
        },
        sizes: if a.exact { Sizes::Exact } else { Sizes::Uniform },
        sim: slung::sim::SimSettings {
            t_final: a.t_final,
            ..SweepSettings::default().sim
        },
        tolerance: a.tolerance,
        hold: a.hold,
        attitude_tolerance: a.attitude_tolerance.to_radians(),
        flight: crate::inputs::sensed(
            crate::inputs::flight(&a.scenario, a.flight.as_ref(), &team)?,
            &a.sensing,
            &team,
        )?,
        settle_at_end: a.settle_at_end,
        load_only: a.load_only,
        environment: crate::inputs::WorldArgs {
            env: a.env.clone(),
            margin: None,
        }
        .load()?
        .map(|(e, _)| e),
    };
    let truth = crate::inputs::truth(a.truth.as_ref(), &team)?;
    settings
        .check(&team)
        .context("the perturbation, --runs, --t-final, --tolerance or --hold")?;
    if a.controller != ControllerKind::Tvlqr && a.waypoints.is_some() {
        bail!("--waypoints is for --controller tvlqr");
    }
    let design_settings = a.design.settings(a.controller, &team, settings.flight.as_ref())?;
    let eq = equilibrium(&team, "--equilibrium", &a.equilibrium, a.cable_angle)?;
    let waypoints = match (a.controller, &a.waypoints) {
        (ControllerKind::Tvlqr, Some(_)) => {
            Some(crate::inputs::load_waypoints(&team, a.waypoints.as_ref())?.0)
        }
        _ => None,
    };
    let recipe = SweepRecipe {
        team: team.clone(),
        truth: truth.clone(),
        equilibrium: eq.clone(),
        equilibrium_label: a.equilibrium.0.clone(),
        controller: a.controller,
        waypoints,
        integral: design_settings.integral,
        gains: design_settings.gains,
        nmpc: design_settings.nmpc,
        settings: settings.clone(),
        attitude_deg: a.attitude,
        load_attitude_deg: a.load_attitude,
        attitude_tolerance_deg: a.attitude_tolerance,
    };
    let (reference, design) = recipe.design().context("designing the sweep's controller")?;
    if recipe.settings.flight.is_some() {
        crate::inputs::warn_if_unstable(
            "sweep",
            recipe.controller,
            &recipe.team,
            &reference,
            &recipe.design_settings(),
        );
    }
    if let Some(run) = a.replay {
        return replay_cmd(a, truth.as_ref(), &reference, &design, &settings, run);
    }
    let (runs, shard) = match &a.shard {
        Some(spec) => {
            let (k, n) = parse_shard(spec)?;
            (shard_runs(a.runs, k, n)?, Some(format!("shard {k}/{n}")))
        }
        None => ((0..a.runs).collect(), None),
    };
    if let Some(d) = design.time_varying()
        && a.controller == ControllerKind::Fhlqr
        && !d.propagated
        && !a.json
    {
        say!(
            "fhlqr: the default final cost S(T) = S_inf solves the Riccati equation exactly, so the gain is K_inf throughout (nothing propagated)"
        );
    }
    let clock = Instant::now();
    let (outcomes, _) = crate::runs::run_sweep(
        truth.as_ref(),
        &reference,
        &design,
        &settings,
        &runs,
        a.threads,
        "sweep",
    )?;
    let wall = clock.elapsed().as_secs_f64();
    let comments = recipe.comments(a.shard.as_deref().map(parse_shard).transpose()?);
    if let Some(path) = &a.out {
        path.write_str(&sweep_csv(&comments, &outcomes))?;
    }
    let s = SweepSummary::of(&outcomes);
    let summary = json!({
        "scenario": team.name(),
        "controller": format!("{:?}", a.controller).to_lowercase(),
        "runs": s.runs,
        "shard": shard,
        "successes": s.successes,
        "success_rate": s.rate(),
        "settling_time_s": {"median": s.settling[0], "p90": s.settling[1], "max": s.settling[2]},
        "final_load_error_m": {"median": s.final_error[0], "p90": s.final_error[1], "max": s.final_error[2]},
        "min_tension_n": {"min": s.min_tension[0], "median": s.min_tension[1]},
        "failures": outcomes.iter().filter(|o| o.failure.is_some()).count(),
        "wall_time_s": wall,
        "out": a.out.as_ref().map(|p| p.to_string()),
    });
    if a.json {
        say!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        say!(
            "{} (n = {}), {:?}: {} of {} runs succeeded ({:.1} %) in {:.2} s{}",
            team.name(),
            team.n(),
            a.controller,
            s.successes,
            s.runs,
            100.0 * s.rate(),
            wall,
            shard.map_or(String::new(), |s| format!(" [{s}]"))
        );
        say!(
            "  settling time (successes): median {:.2} s, 90 % {:.2} s, max {:.2} s",
            s.settling[0],
            s.settling[1],
            s.settling[2]
        );
        say!(
            "  final load error: median {:.2e} m, 90 % {:.2e} m, max {:.2e} m",
            s.final_error[0],
            s.final_error[1],
            s.final_error[2]
        );
        say!(
            "  smallest tension: min {:.3} N, median {:.3} N",
            s.min_tension[0],
            s.min_tension[1]
        );
        if let Some(p) = &a.out {
            say!("  one row per run: {p}");
        }
    }
    Ok(())
}

/// `--replay I`: run I of the sweep flown alone, its trace written to `--out`.
fn replay_cmd(
    a: &SweepRunArgs,
    truth: Option<&slung::Team>,
    reference: &slung::Reference,
    design: &slung::Design,
    settings: &SweepSettings,
    run: usize,
) -> Result<()> {
    let out = a
        .out
        .as_ref()
        .context("--replay writes the run's trace to --out")?;
    let (trace, o) = slung::pipeline::replay_design(truth, reference, design, settings, run)
        .with_context(|| format!("--replay {run}"))?;
    let Some(trace) = trace else {
        bail!(
            "--replay {run}: the simulation failed, so there is no trace: {}",
            o.failure.as_deref().unwrap_or("no reason given")
        );
    };
    crate::runs::write_trace(&trace, out)?;
    let verdict = if o.success { "succeeded" } else { "failed" };
    if a.json {
        let summary = json!({
            "run": o.run,
            "seed": o.seed,
            "success": o.success,
            "settling_time_s": o.settling_time,
            "final_load_error_m": o.final_load_error,
            "max_load_error_m": o.max_load_error,
            "switches": o.switches,
            "failure": o.failure,
            "out": out.to_string(),
        });
        say!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        say!(
            "run {} (seed {}) {verdict}: settling time {}, final load error {:.2e} m (largest {:.2e} m), {} cable switches{}",
            o.run,
            o.seed,
            o.settling_time
                .map_or("none".to_string(), |t| format!("{t:.2} s")),
            o.final_load_error,
            o.max_load_error,
            o.switches,
            o.failure.as_deref().map_or(String::new(), |f| format!("; {f}"))
        );
        say!("  trace written to {out}");
    }
    Ok(())
}
