//! `slung dircol`: a move between equilibria by direct collocation, judged on its
//! spline, optionally tracked by TVLQR; `--study K` reruns the paper's comparison.

use crate::inputs::{equilibrium, finite, positive};
use crate::paths::{InFile, OutFile, Spec};
use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use serde_json::json;
use slung::Team;
use slung::equilibrium::Equilibrium;
use slung::opt::Progress;
use slung::pipeline::PlanTrack;
use slung::trajectory::Trajectory;
use slung::trajopt::{Cost, DircolSettings, DircolSolution, Duration, Guess, dircol, moved};
use std::io::{IsTerminal, Write};

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum CostArg {
    /// No cost (feasibility only; the paper's solvable case).
    None,
    /// Input effort, integral of |u|^2.
    Effort,
    /// Deviation from the goal's hover thrusts, integral of |u - u_goal|^2.
    Hover,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum GuessArg {
    /// The paper's: states interpolated, inputs held at the start's.
    Paper,
    /// A flatness plan between the load positions.
    Flatness,
}

#[derive(clap::Args)]
pub struct DircolArgs {
    /// Built-in scenario name or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// The start: `solve` (the equilibrium program), `formation` or an equilibrium JSON.
    #[arg(long, default_value = "solve")]
    from: Spec,
    /// The goal equilibrium (JSON), or use --move.
    #[arg(long, conflicts_with = "move_by")]
    to: Option<Spec>,
    /// The goal as the start moved by DX DY DZ (m).
    #[arg(long = "move", num_args = 3, value_names = ["DX", "DY", "DZ"])]
    move_by: Option<Vec<f64>>,
    /// With --move: the goal also turned by this yaw about the vertical through the load
    /// (degrees, |yaw| < 180, flown as written; the whole formation turns, so a rigid
    /// load's goal attitude turns too).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    yaw: f64,
    /// Duration of the move (s).
    #[arg(long, default_value_t = 3.0)]
    duration: f64,
    /// Knots (6 to 500).
    #[arg(long, default_value_t = 21)]
    knots: usize,
    /// The largest dynamics mismatch on the spline between the knots (relative,
    /// `|dx/dt - f| / max(1, |f|)`) a solved program may have and still be called a
    /// trajectory; beyond it the command exits with status 3. 21 knots give 0.04 to 0.06
    /// for 1 m moves of paper2 .. paper4 and box4; 9 knots give 0.14 (paper3) to 0.78
    /// (triangle3).
    #[arg(long, default_value_t = 0.1)]
    max_mismatch: f64,
    /// Wall-time limit of the solve, all restarts together (s).
    #[arg(long, default_value_t = 60.0)]
    max_time: f64,
    /// Let interval lengths vary within this factor of uniform (1: uniform steps).
    #[arg(long, default_value_t = 1.0)]
    step_ratio: f64,
    /// Running cost.
    #[arg(long, value_enum, default_value_t = CostArg::Effort)]
    cost: CostArg,
    /// Keep every cable taut with margin (--taut-margin) at every knot and midpoint.
    #[arg(long)]
    taut: bool,
    /// Tautness margin (m).
    #[arg(long, default_value_t = 0.002)]
    taut_margin: f64,
    /// Minimum quadrotor spacing at every knot and midpoint (m).
    #[arg(long)]
    min_spacing: Option<f64>,
    /// Initial guess.
    #[arg(long, value_enum, default_value_t = GuessArg::Paper)]
    guess: GuessArg,
    /// Perturb the guess (positions up to 5 cm, inputs up to 10 %) with this seed.
    #[arg(long)]
    seed: Option<u64>,
    #[command(flatten)]
    world: crate::inputs::WorldArgs,
    /// A task file (MODEL.md "Obstacles, clearance and tasks"): its scenario, start, goal,
    /// environment and margin, in place of --scenario, --from, --to, --env and --margin
    /// (--move still gives the goal, from the task's start).
    #[arg(long, conflicts_with_all = ["scenario", "from", "to", "env", "margin"])]
    task: Option<InFile>,
    /// The guess through formations on the way (around an obstacle, narrowed for a gap):
    /// TOML with a `[[via]]` table per rest state, each with a task start's keys (`load`,
    /// `quadrotors`, optionally `load_attitude`, `yaw`); each leg's time in proportion to
    /// the farthest a body moves on it. In place of --guess.
    #[arg(long, conflicts_with = "guess")]
    via: Option<InFile>,
    /// Where to write the trajectory (MODEL.md CSV, sampled every --sample s).
    #[arg(long)]
    out: Option<OutFile>,
    /// Sample interval of --out (s).
    #[arg(long, default_value_t = 0.01)]
    sample: f64,
    /// Track the solution with TVLQR in the hybrid simulator and report the load error.
    #[arg(long)]
    track: bool,
    /// Rerun the paper's comparison: no cost and --cost, each from seeds 0..K.
    #[arg(long, value_name = "K")]
    study: Option<u64>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

fn goal(team: &Team, start: &Equilibrium, a: &DircolArgs) -> Result<Equilibrium> {
    match (&a.to, &a.move_by) {
        (Some(spec), _) => {
            if a.yaw != 0.0 {
                bail!("--yaw turns the --move goal; with --to the goal file gives the attitude");
            }
            equilibrium(team, "--to", spec, None)
        }
        (None, Some(d)) => {
            finite("--move", d)?;
            let reach = slung::limits::MAX_POSITION;
            if d.iter().any(|v| v.abs() > reach) {
                bail!(
                    "--move must stay within {} m, got {:?}",
                    slung::numfmt::Num(reach),
                    d
                );
            }
            finite("--yaw", &[a.yaw])?;
            // A goal attitude is met by a quaternion up to its sign, so the solve finds
            // the shortest turn to it: that is the written turn only below 180 degrees.
            if !(a.yaw.abs() < 180.0) {
                bail!(
                    "--yaw {} degrees: the collocation meets the goal attitude by the shortest turn, which is the turn written only for |yaw| < 180 degrees; solve a larger turn as moves of less than 180 degrees each (the next from the last one's goal, --from/--to)",
                    slung::numfmt::Num(a.yaw)
                );
            }
            Ok(moved(team, start, [d[0], d[1], d[2]], a.yaw.to_radians()))
        }
        (None, None) => bail!("give the goal: --to eq.json or --move DX DY DZ"),
    }
}

/// What `--env` adds to the quadrotor spacing it keeps at the knots and midpoints, for
/// the spline between them (m).
const SPLINE_ALLOWANCE: f64 = 0.01;

/// What `--env` adds to the margin its obstacle rows keep at the knots and midpoints
/// (m): on a 2 m move past a thin post at 21 knots, the spline between two points cut
/// 1.6 cm deeper than the rows.
const OBSTACLE_ALLOWANCE: f64 = 0.03;

fn settings(a: &DircolArgs, cost: CostArg) -> DircolSettings {
    DircolSettings {
        knots: a.knots,
        duration: Duration::Fixed(a.duration),
        cost: match cost {
            CostArg::None => Cost::none(),
            CostArg::Effort => Cost::effort(),
            CostArg::Hover => Cost::hover(),
        },
        taut_margin: a.taut.then_some(a.taut_margin),
        min_spacing: a.min_spacing,
        step_ratio: a.step_ratio,
        solver: slung::opt::SolverSettings {
            max_wall_time: a.max_time,
            ..DircolSettings::default().solver
        },
        ..DircolSettings::default()
    }
}

fn guess(a: &DircolArgs, via: &Option<Vec<Equilibrium>>, seed: Option<u64>) -> Guess {
    match (via, a.guess) {
        (Some(via), _) => Guess::Through {
            via: via.clone(),
            seed,
        },
        (None, GuessArg::Paper) => Guess::Paper { seed },
        (None, GuessArg::Flatness) => Guess::Flatness { seed },
    }
}

/// The team, start, goal and environment: from `--task`, or from the separate flags.
type Problem = (
    Team,
    Equilibrium,
    Equilibrium,
    Option<(slung::world::Environment, f64)>,
);

fn problem(a: &DircolArgs) -> Result<Problem> {
    let Some(file) = &a.task else {
        let team = crate::inputs::team(&a.scenario)?;
        let world = a.world.load()?;
        let start = equilibrium(&team, "--from", &a.from, None)?;
        let goal = goal(&team, &start, a)?;
        return Ok((team, start, goal, world));
    };
    let task = crate::inputs::task(file)?;
    let goal = match (&a.move_by, &task.goal.formation, task.goal.load_attitude) {
        (Some(_), _, _) => goal(&task.team, &task.start, a)?,
        (None, Some(f), _) => f.clone(),
        (None, None, Some(_)) => bail!(
            "--task {file}: its goal turns the load but gives no quadrotors; dircol needs the goal's formation (give goal.quadrotors) or --move"
        ),
        (None, None, None) => {
            let lay = task.team.layout();
            let from = &task.start.state[lay.load_position()];
            let d: [f64; 3] = std::array::from_fn(|k| task.goal.load[k] - from[k]);
            moved(&task.team, &task.start, d, 0.0)
        }
    };
    let world = (!task.environment.is_empty()).then(|| (task.environment.clone(), task.margin));
    Ok((task.team, task.start, goal, world))
}

/// A progress line per iteration on a terminal.
fn progress() -> Option<Progress> {
    if !std::io::stderr().is_terminal() {
        return None;
    }
    Some(Box::new(|it: &slung::opt::Iteration| {
        eprint!(
            "\r  iteration {:4}: objective {:12.6e}, constraint violation {:8.2e}, dual {:8.2e}   ",
            it.iter, it.objective, it.primal_infeasibility, it.dual_infeasibility
        );
        let _ = std::io::stderr().flush();
    }))
}

fn summary(sol: &DircolSolution) -> serde_json::Value {
    let q = &sol.quality;
    json!({
        "status": format!("{:?}", sol.info.status),
        "kkt_error": sol.info.kkt_error,
        "iterations": sol.info.iterations,
        "solve_time_s": sol.wall_time,
        "attempts": sol.attempts,
        "cost": sol.cost,
        "constraint_violation": sol.info.constraint_violation,
        "max_dynamics_mismatch": q.max_defect,
        "rms_dynamics_mismatch": q.rms_defect,
        "min_tension": q.min_tension,
        "slack": q.slack,
        "quaternion_norm_error": q.quaternion_error,
        "duration": sol.trajectory.end() - sol.trajectory.start(),
    })
}

pub fn dircol_cmd(a: &DircolArgs) -> Result<()> {
    positive("--duration", a.duration)?;
    positive("--max-mismatch", a.max_mismatch)?;
    positive("--max-time", a.max_time)?;
    positive("--sample", a.sample)?;
    if let Some(m) = a.min_spacing {
        positive("--min-spacing", m)?;
    }
    if a.study == Some(0) {
        bail!("--study needs at least 1 seed, for example --study 10");
    }
    settings(a, a.cost)
        .validate()
        .context("--knots, --duration, --step-ratio, --taut-margin or --min-spacing")?;
    if a.out.is_some() {
        let samples = slung::limits::count(a.duration, a.sample);
        slung::limits::check(
            format!(
                "--sample {} s over --duration {} s",
                slung::numfmt::Num(a.sample),
                slung::numfmt::Num(a.duration)
            ),
            samples,
            slung::limits::MAX_SAMPLES,
            "samples",
        )?;
    }
    let (team, start, goal, world) = problem(a)?;
    let via = match &a.via {
        Some(file) => {
            let text = crate::paths::read_text("--via", file.path(), slung::limits::MAX_TEXT_BYTES)?;
            Some(slung::world::parse_via(&team, &text).with_context(|| format!("--via {file}"))?)
        }
        None => None,
    };
    if let Some(k) = a.study {
        if world.is_some() {
            bail!(
                "--study reruns the paper's comparison in empty space: drop --env (or the task's environment)"
            );
        }
        return study(&team, &start, &goal, a, k, &via);
    }
    if let Some((env, margin)) = &world {
        for (name, end) in [("start (--from)", &start), ("goal", &goal)] {
            if let Some(c) = slung::world::least_clearance(&team, env, &end.state)
                && c.value < *margin
            {
                bail!(
                    "the {name} is not clear of the environment: {c}, below the margin {} m; move it, or the obstacle",
                    slung::numfmt::Num(*margin)
                );
            }
        }
    }
    let mut s = settings(a, a.cost);
    // With an environment the quadrotors' spheres must stay apart too: without
    // --min-spacing, the spacing that keeps every pair clear by the margin at the knots
    // and midpoints, and a centimetre more for the spline between them.
    if let (Some((_, margin)), None) = (&world, a.min_spacing) {
        let r = team
            .quads()
            .iter()
            .map(|q| q.collision_radius)
            .fold(0.0, f64::max);
        s.min_spacing = Some(2.0 * r + margin + SPLINE_ALLOWANCE);
    }
    // ... and every quadrotor, the load (a rigid load's box) and every cable clear of the obstacles at
    // every knot and midpoint, by 3 cm more than the margin for the spline between them.
    if let Some((env, margin)) = &world {
        s.clearance = Some(slung::world::ClearanceRows::new(
            std::sync::Arc::new(env.clone()),
            margin + OBSTACLE_ALLOWANCE,
        ));
    }
    let sol = dircol(&team, &start, &goal, &s, &guess(a, &via, a.seed), progress())?;
    if std::io::stderr().is_terminal() {
        eprintln!();
    }
    let mut out = summary(&sol);
    out["scenario"] = json!(team.name());
    out["knots"] = json!(a.knots);
    out["cost_kind"] = json!(format!("{:?}", a.cost).to_lowercase());
    out["taut"] = json!(a.taut);
    out["min_spacing"] = json!(s.min_spacing);
    let converged = sol.info.status.converged();
    let mismatched = converged && !(sol.quality.max_defect <= a.max_mismatch);
    // The solution's clearances, checked every 1 ms.
    let tightest = match (&world, converged) {
        (Some((env, margin)), true) => {
            let t = &sol.trajectory;
            let (mut x, mut u) = (
                vec![0.0; team.layout().state_len()],
                vec![0.0; team.layout().input_len()],
            );
            let steps = ((t.end() - t.start()) / 1e-3).ceil().max(1.0) as usize;
            let mut best: Option<slung::world::Tightest> = None;
            for k in 0..=steps {
                let time = (t.start() + k as f64 * 1e-3).min(t.end());
                t.state_input(time, &mut x, &mut u);
                if let Some(c) = slung::world::least_clearance(&team, env, &x)
                    && best.is_none_or(|b| c.value < b.clearance.value)
                {
                    best = Some(slung::world::Tightest {
                        t: time,
                        clearance: c,
                    });
                }
            }
            out["clearance"] = crate::inputs::clearance_json(best.as_ref(), *margin);
            Some((best, *margin))
        }
        _ => None,
    };
    let unclear = tightest.as_ref().and_then(|(t, m)| {
        t.filter(|t| t.clearance.value < *m)
            .map(|_| slung::world::margin_line(t.as_ref(), *m))
    });
    let reasons: Vec<String> = mismatched
        .then(|| mismatch_failure(sol.quality.max_defect, a.max_mismatch))
        .into_iter()
        .chain(unclear)
        .collect();
    let failure = (!reasons.is_empty()).then(|| reasons.join("; and "));
    out["failure"] = json!(failure);
    if a.track && converged {
        let run = PlanTrack::default()
            .run(&team, &sol.trajectory, None)
            .context("tracking the solution")?;
        out["tracking"] = json!({
            "rms_load_error": run.rms_load_error,
            "max_load_error": run.max_load_error,
            "final_load_error": run.final_load_error,
            "slack_intervals": run.slack.len(),
        });
    }
    if let (Some(path), true) = (&a.out, converged) {
        crate::runs::write_dircol(&team, &sol, path, a.sample, world.as_ref().map(|(e, _)| e))?;
        out["out"] = json!(path.to_string());
    }
    if a.json {
        say!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        let q = &sol.quality;
        say!(
            "{} (n = {}), {} knots, cost {:?}{}: {:?} (KKT error {:.1e}) in {} iterations ({} attempt(s)), {:.2} s; objective {:.6}",
            team.name(),
            team.n(),
            a.knots,
            a.cost,
            if a.taut { ", cables taut" } else { "" },
            sol.info.status,
            sol.info.kkt_error,
            sol.info.iterations,
            sol.attempts,
            sol.wall_time,
            sol.cost
        );
        say!(
            "  on the spline: dynamics mismatch max {:.2e}, RMS {:.2e} (relative); min tension {:.3} N; {}",
            q.max_defect,
            q.rms_defect,
            q.min_tension,
            if q.slack {
                "SOME CABLE GOES SLACK"
            } else {
                "no cable slack"
            }
        );
        if let Some(t) = out.get("tracking") {
            say!(
                "  TVLQR tracking: load error RMS {:.2e} m, max {:.2e} m, final {:.2e} m",
                t["rms_load_error"].as_f64().unwrap_or(f64::NAN),
                t["max_load_error"].as_f64().unwrap_or(f64::NAN),
                t["final_load_error"].as_f64().unwrap_or(f64::NAN)
            );
        }
        if let Some((t, margin)) = &tightest {
            say!("  {}", slung::world::margin_line(t.as_ref(), *margin));
        }
        if let Some(p) = &a.out
            && converged
        {
            say!("  trajectory written to {p}");
        }
    }
    if let Some(why) = failure {
        return Err(crate::RunFailed(why).into());
    }
    if sol.info.status == slung::opt::SolveStatus::MaxTime {
        bail!(
            "the solver stopped at its time limit, --max-time {} s, after {} iterations (constraint violation {:.1e}); nothing written. Give a longer --max-time, or make the problem smaller (fewer --knots, a shorter move)",
            slung::numfmt::Num(a.max_time),
            sol.info.iterations,
            sol.info.constraint_violation
        );
    }
    if !converged {
        bail!(
            "the solver did not converge ({:?} after {} iterations, constraint violation {:.1e}); nothing written. Try --guess flatness, another --seed, more --knots or a longer --duration",
            sol.info.status,
            sol.info.iterations,
            sol.info.constraint_violation
        );
    }
    Ok(())
}

/// What a solved program whose spline misses the dynamics failed at.
fn mismatch_failure(mismatch: f64, max: f64) -> String {
    format!(
        "the knots were solved, but between them the spline misses the dynamics by {:.2e} (relative), more than --max-mismatch {}: it is no trajectory of the team; give more --knots",
        mismatch,
        slung::numfmt::Num(max)
    )
}

/// The paper's comparison: no cost and `--cost`, from seeds `0..k`.
fn study(
    team: &Team,
    start: &Equilibrium,
    goal: &Equilibrium,
    a: &DircolArgs,
    k: u64,
    via: &Option<Vec<Equilibrium>>,
) -> Result<()> {
    say!(
        "{} (n = {}): {} knots, {} s, cables {}; guesses `{:?}` seeds 0..{k}",
        team.name(),
        team.n(),
        a.knots,
        a.duration,
        if a.taut { "taut" } else { "free" },
        a.guess
    );
    let mut rows = Vec::new();
    for cost in [CostArg::None, a.cost] {
        let s = settings(a, cost);
        let mut times = Vec::new();
        let (mut solved, mut clean) = (0, 0);
        let mut worst_defect = 0.0f64;
        for seed in 0..k {
            let sol = dircol(team, start, goal, &s, &guess(a, via, Some(seed)), None)?;
            // Solved means a trajectory: converged, and the spline within --max-mismatch.
            let ok = sol.info.status.converged() && sol.quality.max_defect <= a.max_mismatch;
            if ok {
                solved += 1;
                times.push(sol.wall_time);
                worst_defect = worst_defect.max(sol.quality.max_defect);
                clean += usize::from(!sol.quality.slack);
            }
            say!(
                "  {:?} seed {seed}: {:?}, {} iterations, {} attempt(s), {:.2} s, objective {:.4}, mismatch {:.1e}, {}",
                cost,
                sol.info.status,
                sol.info.iterations,
                sol.attempts,
                sol.wall_time,
                sol.cost,
                sol.quality.max_defect,
                if sol.quality.slack { "slack" } else { "taut" }
            );
        }
        times.sort_by(f64::total_cmp);
        let median = times.get(times.len() / 2).copied();
        let max = times.last().copied();
        rows.push(
            json!({"cost": format!("{cost:?}").to_lowercase(), "solved": solved, "of": k, "no_slack": clean,
            "median_time_s": median, "max_time_s": max, "max_mismatch": (solved > 0).then_some(worst_defect)}),
        );
        match (median, max) {
            (Some(median), Some(max)) => say!(
                "  => {:?}: solved {solved} / {k}, without slack {clean}, median {median:.2} s, slowest {max:.2} s",
                cost
            ),
            _ => say!("  => {cost:?}: solved 0 / {k}: no time to report"),
        }
    }
    if a.json {
        say!("{}", serde_json::to_string_pretty(&rows)?);
    }
    Ok(())
}
