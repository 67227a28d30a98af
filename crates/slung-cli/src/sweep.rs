//! `slung sweep` (Monte Carlo robustness, sharding and merging), `slung roa` (success
//! rate against perturbation size or plan speed) and `slung scaling` (cost against team
//! size).

use anyhow::{Context, Result, bail};
use clap::{Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;
use slung::Team;
use slung::control::{
    LqrController, LqrWeights, RiccatiSettings, TimeVaryingLqr, TvlqrController, finite_horizon_lqr, lqr,
};
use slung::flatness::{FlatPlan, FlatSettings, Waypoints, plan_flat};
use slung::pipeline::{
    Perturbation, RunOutcome, Sizes, SweepSettings, SweepSummary, merge_sweep_csv, shard_runs, sweep,
    sweep_csv, tvlqr_to_rest,
};
use slung::trajectory::SampledTrajectory;
use slung_report::{Axes, Curve, write_curves};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum SweepController {
    /// Infinite-horizon LQR about the equilibrium.
    Lqr,
    /// Finite-horizon LQR about the equilibrium over the run (S(T) = S_inf).
    Fhlqr,
    /// TVLQR about a flatness plan through --waypoints (or the built-in example).
    Tvlqr,
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, allow_negative_numbers = true)]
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
        parts: Vec<PathBuf>,
        /// The merged CSV.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(clap::Args)]
struct SweepRunArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: String,
    /// The equilibrium: `solve`, `formation` (see --cable-angle) or a JSON file.
    #[arg(long, default_value = "solve")]
    equilibrium: String,
    /// Cable angle from vertical of the closed-form formation (degrees).
    #[arg(long, default_value_t = 30.0)]
    cable_angle: f64,
    /// Controller.
    #[arg(long, value_enum, default_value_t = SweepController::Lqr)]
    controller: SweepController,
    /// Waypoints of the plan TVLQR tracks (default: the built-in example).
    #[arg(long)]
    waypoints: Option<PathBuf>,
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
    #[arg(long)]
    shard: Option<String>,
    /// Where to write the CSV (one row per run).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

/// The reference and the controller factory of a sweep.
enum Design {
    Lqr(slung::control::Lqr),
    TimeVarying(TimeVaryingLqr),
}

/// What the runs track: the equilibrium (held) or the plan.
enum Reference {
    Hold(SampledTrajectory),
    Plan(Box<FlatPlan>),
}

impl Reference {
    fn as_dyn(&self) -> &(dyn slung::trajectory::Trajectory + Sync) {
        match self {
            Reference::Hold(r) => r,
            Reference::Plan(p) => p.as_ref(),
        }
    }
}

fn parse_shard(spec: &str) -> Result<(usize, usize)> {
    let parse = |s: &str| s.trim().parse::<usize>().ok();
    match spec.split_once('/').map(|(a, b)| (parse(a), parse(b))) {
        Some((Some(k), Some(n))) if k >= 1 && k <= n => Ok((k, n)),
        _ => bail!("--shard {spec}: expected K/N with 1 <= K <= N, for example --shard 2/4"),
    }
}

fn load_waypoints(team: &Team, path: Option<&Path>) -> Result<Waypoints> {
    let text = match path {
        Some(p) => std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
        None => crate::plan::EXAMPLE_WAYPOINTS.to_string(),
    };
    Waypoints::parse(&text, team.n()).context("--waypoints")
}

/// Runs the sweep's runs on a pool of `threads` (all cores when `None`), with a progress
/// bar on a terminal.
fn run_sweep(
    team: &Team,
    reference: &Reference,
    design: &Design,
    settings: &SweepSettings,
    runs: &[usize],
    threads: Option<usize>,
    label: &str,
) -> Result<Vec<RunOutcome>> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        if t == 0 {
            bail!("--threads must be at least 1");
        }
        builder = builder.num_threads(t);
    }
    let pool = builder.build().context("thread pool")?;
    let bar = ProgressBar::with_draw_target(Some(runs.len() as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(label.to_string());
    let done = AtomicU64::new(0);
    let tick = || {
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        bar.set_position(d);
    };
    let r = reference.as_dyn();
    let out = pool.install(|| match design {
        Design::Lqr(d) => sweep(
            team,
            r,
            || LqrController::new(d, team),
            settings,
            runs,
            Some(&tick),
        ),
        Design::TimeVarying(d) => sweep(
            team,
            r,
            || TvlqrController::new(d, team),
            settings,
            runs,
            Some(&tick),
        ),
    })?;
    bar.finish_and_clear();
    Ok(out)
}

pub fn sweep_cmd(a: &SweepArgs) -> Result<()> {
    match &a.action {
        Some(SweepAction::Merge { parts, out }) => merge_cmd(parts, out),
        None => run_cmd(&a.run),
    }
}

fn merge_cmd(parts: &[PathBuf], out: &Path) -> Result<()> {
    let texts: Vec<String> = parts
        .iter()
        .map(|p| std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display())))
        .collect::<Result<_>>()?;
    let merged = merge_sweep_csv(&texts)?;
    std::fs::write(out, &merged).with_context(|| format!("cannot write {}", out.display()))?;
    println!(
        "merged {} parts ({} runs) into {}",
        parts.len(),
        merged.lines().filter(|l| !l.starts_with('#')).count() - 1,
        out.display()
    );
    Ok(())
}

fn run_cmd(a: &SweepRunArgs) -> Result<()> {
    let team = Team::open(&a.scenario).with_context(|| format!("scenario `{}`", a.scenario))?;
    let eq = crate::equilibrium(&team, &a.equilibrium, a.cable_angle)?;
    crate::positive("--t-final", a.t_final)?;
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
        },
        sizes: if a.exact { Sizes::Exact } else { Sizes::Uniform },
        sim: slung::sim::SimSettings {
            t_final: a.t_final,
            ..SweepSettings::default().sim
        },
        tolerance: a.tolerance,
        hold: a.hold,
    };
    settings.validate()?;
    if a.controller != SweepController::Tvlqr && a.waypoints.is_some() {
        bail!("--waypoints is for --controller tvlqr");
    }
    let lay = team.layout();
    let w = LqrWeights::paper(lay);
    let (reference, design) = match a.controller {
        SweepController::Lqr => (
            Reference::Hold(SampledTrajectory::constant(lay, &eq.state, &eq.input, 0.0, 1.0)?),
            Design::Lqr(lqr(&team, &eq.state, &eq.input, &w).context("LQR design")?),
        ),
        SweepController::Fhlqr => (
            Reference::Hold(SampledTrajectory::constant(lay, &eq.state, &eq.input, 0.0, 1.0)?),
            Design::TimeVarying(
                finite_horizon_lqr(
                    &team,
                    &eq.state,
                    &eq.input,
                    &w,
                    None,
                    a.t_final,
                    &RiccatiSettings::default(),
                )
                .context("finite-horizon LQR design")?,
            ),
        ),
        SweepController::Tvlqr => {
            let waypoints = load_waypoints(&team, a.waypoints.as_deref())?;
            let plan = plan_flat(&team, &eq, &waypoints, &FlatSettings::default()).context("planning")?;
            let design =
                tvlqr_to_rest(&team, &plan, &w, &RiccatiSettings::default()).context("TVLQR design")?;
            (Reference::Plan(Box::new(plan)), Design::TimeVarying(design))
        }
    };
    let (runs, shard) = match &a.shard {
        Some(spec) => {
            let (k, n) = parse_shard(spec)?;
            (shard_runs(a.runs, k, n)?, Some(format!("shard {k}/{n}")))
        }
        None => ((0..a.runs).collect(), None),
    };
    let clock = Instant::now();
    let outcomes = run_sweep(&team, &reference, &design, &settings, &runs, a.threads, "sweep")?;
    let wall = clock.elapsed().as_secs_f64();
    let p = &settings.perturbation;
    let mut comments = vec![format!(
        "slung sweep scenario={} n={} equilibrium={} controller={:?} runs={} seed={} sizes={} position={} velocity={} attitude_deg={} rate={} load_offset={} slack_rise={} t_final={} tolerance={} hold={}",
        team.name(),
        team.n(),
        a.equilibrium,
        a.controller,
        a.runs,
        a.seed,
        if a.exact { "exact" } else { "uniform" },
        p.position,
        p.velocity,
        a.attitude,
        p.rate,
        p.load_offset,
        p.slack_rise,
        a.t_final,
        a.tolerance,
        a.hold
    )];
    comments.push(
        "success = finite states and load and every quadrotor within tolerance of the reference at every sample from settling_time to the end, for at least hold s".into(),
    );
    if let Some(s) = &shard {
        comments.insert(0, s.clone());
    }
    if let Some(path) = &a.out {
        std::fs::write(path, sweep_csv(&comments, &outcomes))
            .with_context(|| format!("cannot write {}", path.display()))?;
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
        "out": a.out.as_ref().map(|p| p.display().to_string()),
    });
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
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
        println!(
            "  settling time (successes): median {:.2} s, 90 % {:.2} s, max {:.2} s",
            s.settling[0], s.settling[1], s.settling[2]
        );
        println!(
            "  final load error: median {:.2e} m, 90 % {:.2e} m, max {:.2e} m",
            s.final_error[0], s.final_error[1], s.final_error[2]
        );
        println!(
            "  smallest tension: min {:.3} N, median {:.3} N",
            s.min_tension[0], s.min_tension[1]
        );
        if let Some(p) = &a.out {
            println!("  one row per run: {}", p.display());
        }
    }
    Ok(())
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum RoaKind {
    /// LQR about the equilibrium; the load moved by LEVEL m in a random direction.
    LoadOffset,
    /// LQR about the equilibrium; every quadrotor turned LEVEL degrees about a random axis.
    Attitude,
    /// TVLQR tracking the flatness plan run LEVEL times faster, from a 5 cm load offset.
    PlanSpeed,
}

#[derive(clap::Args)]
pub struct RoaArgs {
    /// Built-in scenario name or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: String,
    /// What is varied.
    #[arg(long, value_enum)]
    kind: RoaKind,
    /// The levels (m, degrees or speed factors), comma-separated; defaults per kind.
    #[arg(long, value_delimiter = ',')]
    levels: Option<Vec<f64>>,
    /// Runs per level.
    #[arg(long, default_value_t = 40)]
    runs: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Directory for roa_<kind>.csv and its plot.
    #[arg(long)]
    out: PathBuf,
}

pub fn roa_cmd(a: &RoaArgs) -> Result<()> {
    let team = Team::open(&a.scenario).with_context(|| format!("scenario `{}`", a.scenario))?;
    let eq = crate::equilibrium(&team, "solve", 30.0)?;
    let lay = team.layout();
    let w = LqrWeights::paper(lay);
    let levels = a.levels.clone().unwrap_or_else(|| match a.kind {
        RoaKind::LoadOffset => (0..=12).map(|k| k as f64 / 10.0).collect(),
        RoaKind::Attitude => (0..=12).map(|k| 15.0 * k as f64).collect(),
        RoaKind::PlanSpeed => (0..=8).map(|k| 1.0 + k as f64 / 10.0).collect(),
    });
    if levels.is_empty() || levels.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        bail!("--levels must be finite, non-negative numbers");
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let name = a
        .kind
        .to_possible_value()
        .map_or("roa".to_string(), |v| v.get_name().to_string());
    let mut csv =
        "level,runs,successes,success_rate,median_settling_time,median_final_load_error,note\n".to_string();
    let mut curve = Vec::new();
    println!(
        "{} (n = {}): region of attraction, {name}, {} runs per level",
        team.name(),
        team.n(),
        a.runs
    );
    let design_lqr = lqr(&team, &eq.state, &eq.input, &w).context("LQR design")?;
    for &level in &levels {
        let mut settings = SweepSettings {
            runs: a.runs,
            seed: a.seed,
            sizes: Sizes::Exact,
            ..SweepSettings::default()
        };
        let (reference, design, note) = match a.kind {
            RoaKind::LoadOffset | RoaKind::Attitude => {
                if a.kind == RoaKind::LoadOffset {
                    settings.perturbation.load_offset = level;
                } else {
                    settings.perturbation.attitude = level.to_radians();
                }
                (
                    Reference::Hold(SampledTrajectory::constant(lay, &eq.state, &eq.input, 0.0, 1.0)?),
                    Design::Lqr(design_lqr.clone()),
                    String::new(),
                )
            }
            RoaKind::PlanSpeed => {
                if level <= 0.0 {
                    bail!("plan-speed levels are speed factors above 0");
                }
                let mut waypoints = load_waypoints(&team, None)?;
                waypoints.times.iter_mut().for_each(|t| *t /= level);
                settings.perturbation.load_offset = 0.05;
                let planned = plan_flat(&team, &eq, &waypoints, &FlatSettings::default());
                let limits = FlatSettings::default().limits;
                let checked = planned.map_err(|e| format!("no plan: {e}")).and_then(|p| {
                    let broken = p.margins().violations(&limits);
                    if broken.is_empty() {
                        Ok(p)
                    } else {
                        Err(format!("plan breaks limits: {}", broken.join("; ")))
                    }
                });
                let plan = match checked {
                    Ok(p) => p,
                    Err(why) => {
                        record(&mut csv, &mut curve, level, a.runs, 0, None, None, &why);
                        continue;
                    }
                };
                settings.sim.t_final = waypoints.times[waypoints.times.len() - 1] + 5.0;
                let design =
                    tvlqr_to_rest(&team, &plan, &w, &RiccatiSettings::default()).context("TVLQR design")?;
                (
                    Reference::Plan(Box::new(plan)),
                    Design::TimeVarying(design),
                    String::new(),
                )
            }
        };
        let runs: Vec<usize> = (0..a.runs).collect();
        let out = run_sweep(
            &team,
            &reference,
            &design,
            &settings,
            &runs,
            a.threads,
            &format!("level {level}"),
        )?;
        let s = SweepSummary::of(&out);
        record(
            &mut csv,
            &mut curve,
            level,
            s.runs,
            s.successes,
            Some(s.settling[0]),
            Some(s.final_error[0]),
            &note,
        );
    }
    let path = a.out.join(format!("roa_{name}.csv"));
    std::fs::write(&path, &csv).with_context(|| format!("cannot write {}", path.display()))?;
    let x = match a.kind {
        RoaKind::LoadOffset => "load offset (m)",
        RoaKind::Attitude => "attitude error of every quadrotor (degrees)",
        RoaKind::PlanSpeed => "plan speed (x the 4 s example)",
    };
    let plot = write_curves(
        &a.out,
        &format!("roa_{name}"),
        &Axes {
            title: format!("{}: success rate against {name}", team.name()),
            x: x.into(),
            y: "success rate (%)".into(),
            log_log: false,
        },
        &[Curve {
            label: format!("{} runs per level", a.runs),
            points: curve,
        }],
    )?;
    println!("  table: {}\n  plot: {}", path.display(), plot.png.display());
    Ok(())
}

/// One level's row: into the CSV, the plot, and the terminal.
fn record(
    csv: &mut String,
    curve: &mut Vec<(f64, f64)>,
    level: f64,
    runs: usize,
    successes: usize,
    settle: Option<f64>,
    error: Option<f64>,
    note: &str,
) {
    let rate = successes as f64 / runs.max(1) as f64;
    let f = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    csv.push_str(&format!(
        "{level},{runs},{successes},{rate},{},{},{}\n",
        f(settle),
        f(error),
        note.replace(',', ";")
    ));
    curve.push((level, 100.0 * rate));
    println!(
        "  level {level:>6}: {successes:>4} / {runs} ({:5.1} %){}",
        100.0 * rate,
        if note.is_empty() {
            String::new()
        } else {
            format!("  {note}")
        }
    );
}

#[derive(clap::Args)]
pub struct ScalingArgs {
    /// Team sizes.
    #[arg(long, value_delimiter = ',', default_value = "2,3,4,6,8,12,16")]
    sizes: Vec<usize>,
    /// Repeats per measurement (the median is kept).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Directory for scaling.csv, scaling.md and the log-log plot.
    #[arg(long)]
    out: PathBuf,
}

/// Median wall time (s) of `repeats` calls.
fn median_time(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut t = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let c = Instant::now();
        f()?;
        t.push(c.elapsed().as_secs_f64());
    }
    t.sort_by(f64::total_cmp);
    Ok(t[t.len() / 2])
}

/// Least-squares slope of `ln y` against `ln x`.
fn exponent(points: &[(f64, f64)]) -> f64 {
    let m = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|p| (p.0.ln(), p.1.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / m, ly.iter().sum::<f64>() / m);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

pub fn scaling_cmd(a: &ScalingArgs) -> Result<()> {
    use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
    use slung::ode::Integrator;
    use slung::sim::{SimSettings, simulate};
    if a.sizes.len() < 2 || a.sizes.iter().any(|n| *n < 2) || a.repeats == 0 {
        bail!("--sizes needs at least two team sizes of 2 or more, and --repeats at least 1");
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let names = [
        "equilibrium solve",
        "LQR synthesis",
        "10 s simulation (RK4 1 kHz, hover)",
        "10 s closed loop (RK4 1 kHz, LQR)",
        "flatness plan (4 s, margins every 1 ms)",
    ];
    let mut table: Vec<Vec<(f64, f64)>> = vec![Vec::new(); names.len()];
    let mut csv = "n,equilibrium_s,lqr_s,sim_hover_s,sim_lqr_s,flat_plan_s\n".to_string();
    println!("scaling with team size, median of {} repeats each", a.repeats);
    for &n in &a.sizes {
        let team = slung::Scenario::parse(&format!("[team]\ncount = {n}\n"))?.team()?;
        let lay = team.layout();
        let settings = EquilibriumSettings::default();
        let mut eq = None;
        let t_eq = median_time(a.repeats, || {
            eq = Some(find_equilibrium(&team, &settings)?.equilibrium);
            Ok(())
        })?;
        let eq = eq.expect("solved");
        let w = LqrWeights::paper(lay);
        let mut design = None;
        let t_lqr = median_time(a.repeats, || {
            design = Some(lqr(&team, &eq.state, &eq.input, &w)?);
            Ok(())
        })?;
        let design = design.expect("designed");
        let sim = SimSettings {
            t_final: 10.0,
            integrator: Integrator::Rk4 { dt: 1e-3 },
            sample_dt: 0.01,
        };
        let t_hover = median_time(a.repeats, || {
            simulate(&team, &eq.hover(), &eq.state, &sim, None)?;
            Ok(())
        })?;
        let x0 = slung::pipeline::perturb(&team, &eq, 1, 0.05, 5f64.to_radians());
        let controller = LqrController::new(&design, &team);
        let t_lqr_sim = median_time(a.repeats, || {
            simulate(&team, &controller, &x0, &sim, None)?;
            Ok(())
        })?;
        let waypoints = load_waypoints(&team, None)?;
        let t_plan = median_time(a.repeats, || {
            plan_flat(&team, &eq, &waypoints, &FlatSettings::default())?;
            Ok(())
        })?;
        let row = [t_eq, t_lqr, t_hover, t_lqr_sim, t_plan];
        for (k, t) in row.iter().enumerate() {
            table[k].push((n as f64, *t));
        }
        csv.push_str(&format!("{n},{t_eq},{t_lqr},{t_hover},{t_lqr_sim},{t_plan}\n"));
        println!(
            "  n = {n:>2}: equilibrium {:8.2} ms, LQR {:8.2} ms, sim hover {:7.2} ms, sim LQR {:8.2} ms, plan {:7.2} ms",
            t_eq * 1e3,
            t_lqr * 1e3,
            t_hover * 1e3,
            t_lqr_sim * 1e3,
            t_plan * 1e3
        );
    }
    let mut md = "| n |".to_string();
    for name in names {
        md.push_str(&format!(" {name} |"));
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(names.len()));
    md.push('\n');
    for (row, n) in a.sizes.iter().enumerate() {
        md.push_str(&format!("| {n} |"));
        for col in &table {
            md.push_str(&format!(" {} |", fmt_time(col[row].1)));
        }
        md.push('\n');
    }
    md.push_str("| growth exponent |");
    let mut curves = Vec::new();
    for (k, col) in table.iter().enumerate() {
        let e = exponent(col);
        md.push_str(&format!(" {e:.2} |"));
        println!("  growth exponent of {}: {e:.2}", names[k]);
        curves.push(Curve {
            label: format!("{} (n^{e:.2})", names[k]),
            points: col.clone(),
        });
    }
    md.push('\n');
    std::fs::write(a.out.join("scaling.csv"), &csv)?;
    std::fs::write(a.out.join("scaling.md"), &md)?;
    let plot = write_curves(
        &a.out,
        "scaling",
        &Axes {
            title: "Cost against team size (median wall time, one core)".into(),
            x: "quadrotors n".into(),
            y: "wall time (s)".into(),
            log_log: true,
        },
        &curves,
    )?;
    println!("{md}");
    println!(
        "  written: {}, {}, {}",
        a.out.join("scaling.csv").display(),
        a.out.join("scaling.md").display(),
        plot.png.display()
    );
    Ok(())
}

fn fmt_time(t: f64) -> String {
    if t < 1e-3 {
        format!("{:.0} µs", t * 1e6)
    } else if t < 1.0 {
        format!("{:.2} ms", t * 1e3)
    } else {
        format!("{t:.2} s")
    }
}
