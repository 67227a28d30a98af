//! `slung`: plan, simulate and control a team of quadrotors carrying a slung load.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;
use slung::control::{LqrController, LqrWeights, RiccatiSettings, TvlqrController, finite_horizon_lqr, lqr};
use slung::equilibrium::{EquilibriumSettings, Start as EqStart, find_equilibrium};
use slung::io::StateFile;
use slung::ode::Integrator;
use slung::sim::{CableState, SimSettings, Trace, simulate};
use slung::{
    ConstantController, Controller, Equilibrium, HoverController, Team, ZeroController, symmetric_formation,
};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

mod demo;
mod dircol;
mod plan;
mod sweep;

#[derive(Parser)]
#[command(
    name = "slung",
    version,
    about = "Plan, simulate and control a team of quadrotors carrying a slung load"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's experiments on the built-in `paper3` scenario and write the results.
    Demo {
        /// Directory for the results.
        #[arg(long, default_value = "slung-demo")]
        out: PathBuf,
    },
    /// Simulate a team from a start state under an open-loop controller.
    #[command(allow_negative_numbers = true)]
    Simulate(SimulateArgs),
    /// Find an equilibrium by the paper's nonlinear program and write it as JSON.
    Equilibrium(EquilibriumArgs),
    /// Design an LQR controller about an equilibrium and write A, B, K, S as JSON.
    Lqr(LqrArgs),
    /// Plan through waypoints by differential flatness, check its margins, and
    /// optionally track it with time-varying LQR.
    Plan(plan::PlanArgs),
    /// A move between equilibria by direct collocation (Hermite-Simpson), judged on its
    /// spline, optionally tracked by TVLQR.
    Dircol(dircol::DircolArgs),
    /// Turn a trajectory CSV into plots, a 3D replay and an index page.
    Report(ReportArgs),
    /// Many closed-loop runs from seeded random perturbations, in parallel; `sweep merge`
    /// combines shards.
    Sweep(sweep::SweepArgs),
    /// Success rate against perturbation size (or plan speed): table and plot.
    Roa(sweep::RoaArgs),
    /// Cost of the main computations against team size: table, log-log plot, exponents.
    Scaling(sweep::ScalingArgs),
    /// List the built-in scenarios.
    Scenarios,
}

#[derive(clap::Args)]
struct ReportArgs {
    /// A trajectory CSV in MODEL.md's columns (as `simulate --out` or `plan --out` write).
    #[arg(long)]
    trace: PathBuf,
    /// A plan CSV whose load path is the reference (interpolated at the trace's times).
    #[arg(long)]
    reference: Option<PathBuf>,
    /// The scenario the trace was made with (for limits, arm lengths; n must match).
    #[arg(long, default_value = "paper3")]
    scenario: String,
    /// Title of the report (default: the trace's file name).
    #[arg(long)]
    title: Option<String>,
    /// What controlled the run, for the summary (the CSV does not say).
    #[arg(long)]
    controller: Option<String>,
    /// Directory for index.html, replay.html and the plots.
    #[arg(long)]
    out: PathBuf,
}

#[derive(clap::Args)]
struct EquilibriumArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: String,
    /// Tautness margin: every cable at least L + delta long (m).
    #[arg(long, default_value_t = 0.002)]
    delta: f64,
    /// Minimum distance between any two quadrotors (m).
    #[arg(long, default_value_t = 0.8)]
    d_min: f64,
    /// Leave every quadrotor's yaw free (default: yaw 0).
    #[arg(long)]
    free_yaw: bool,
    /// Seed of the random starts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Random starts after the formation start.
    #[arg(long, default_value_t = 20)]
    restarts: usize,
    /// Run every start and keep the cheapest equilibrium (default: the first verified one).
    #[arg(long)]
    best_of_all: bool,
    /// Interior-point implementation: the dense one with pounce as fallback (auto), or
    /// either alone.
    #[arg(long, value_enum, default_value_t = SolverChoice::Auto)]
    solver: SolverChoice,
    /// Where to write the equilibrium JSON ({"state", "input", "cost", "tensions", ...}).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

/// `--solver` values.
#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum SolverChoice {
    /// The dense interior-point method, pounce when it does not converge.
    Auto,
    /// The dense method alone.
    Dense,
    /// pounce (sparse, Ipopt's algorithm) alone.
    Pounce,
}

#[derive(clap::Args)]
struct LqrArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: String,
    /// The equilibrium: `formation` (closed form, see --cable-angle) or a JSON file
    /// with `state` and `input`.
    #[arg(long, default_value = "formation")]
    equilibrium: String,
    /// Cable angle from vertical of the closed-form formation (degrees).
    #[arg(long, default_value_t = 30.0)]
    cable_angle: f64,
    /// Finite horizon (s): integrate the Riccati equation backward from S(T) = Q.
    #[arg(long, conflicts_with = "infinite")]
    horizon: Option<f64>,
    /// Infinite horizon (the default): solve the algebraic Riccati equation.
    #[arg(long)]
    infinite: bool,
    /// Where to write the JSON (A, B, K, S, residual); stdout if absent.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum IntegratorArg {
    /// Fixed-step RK4 (step --dt).
    Rk4,
    /// Dormand-Prince 5(4) with error control and cable-switch location.
    Adaptive,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum ControllerArg {
    /// All rotors off.
    Zero,
    /// The equilibrium thrusts of the formation (or of --thrusts), held open loop.
    Hover,
    /// The thrusts in --thrusts FILE.json.
    Constant,
    /// Infinite-horizon LQR about --equilibrium (the paper's weights).
    Lqr,
    /// Finite-horizon LQR about --equilibrium over --horizon (S(T) = S_inf).
    Fhlqr,
}

#[derive(clap::Args)]
struct SimulateArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: String,
    /// Simulated time (s).
    #[arg(long)]
    t_final: f64,
    /// RK4 step (s).
    #[arg(long, default_value_t = 1e-3)]
    dt: f64,
    /// Integrator.
    #[arg(long, value_enum, default_value_t = IntegratorArg::Adaptive)]
    integrator: IntegratorArg,
    /// Relative tolerance of the adaptive integrator.
    #[arg(long, default_value_t = 1e-8)]
    rtol: f64,
    /// Absolute tolerance of the adaptive integrator.
    #[arg(long, default_value_t = 1e-8)]
    atol: f64,
    /// Start state: `formation`, `slack-drop DZ` (the formation with the load raised DZ m),
    /// or a state JSON file ({"state": [...]}).
    #[arg(long, num_args = 1..=2, value_names = ["START", "DZ"], default_values = ["formation"])]
    start: Vec<String>,
    /// Cable angle from vertical of the closed-form formation (degrees).
    #[arg(long, default_value_t = 30.0)]
    cable_angle: f64,
    /// The equilibrium the starts, hover thrusts and LQR designs refer to: `formation`
    /// or a JSON file with `state` and `input` (as `slung equilibrium` writes).
    #[arg(long, default_value = "formation")]
    equilibrium: String,
    /// Horizon of `fhlqr` (s).
    #[arg(long, default_value_t = 10.0)]
    horizon: f64,
    /// Controller.
    #[arg(long, value_enum, default_value_t = ControllerArg::Hover)]
    controller: ControllerArg,
    /// Rotor thrusts as JSON ({"input": [4n numbers]}), for `constant` (and `hover`).
    #[arg(long)]
    thrusts: Option<PathBuf>,
    /// Output sample interval (s).
    #[arg(long, default_value_t = 0.01)]
    sample: f64,
    /// Trajectory CSV to write (MODEL.md columns).
    #[arg(long)]
    out: PathBuf,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo { out } => demo::demo(&out),
        Command::Simulate(args) => simulate_cmd(&args),
        Command::Lqr(args) => lqr_cmd(&args),
        Command::Equilibrium(args) => equilibrium_cmd(&args),
        Command::Plan(args) => plan::plan_cmd(&args),
        Command::Report(args) => report_cmd(&args),
        Command::Dircol(args) => dircol::dircol_cmd(&args),
        Command::Sweep(args) => sweep::sweep_cmd(&args),
        Command::Roa(args) => sweep::roa_cmd(&args),
        Command::Scaling(args) => sweep::scaling_cmd(&args),
        Command::Scenarios => {
            for name in slung::model::builtin_names() {
                match Team::open(name) {
                    Ok(team) => println!("{name:8} n = {}", team.n()),
                    Err(e) => println!("{name:8} invalid: {e}"),
                }
            }
            Ok(())
        }
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

enum Start {
    Formation,
    SlackDrop(f64),
    File(PathBuf),
}

fn parse_start(words: &[String]) -> Result<Start> {
    let first = words[0].as_str();
    let (kind, inline) = match first.split_once('=') {
        Some((k, v)) if k == "slack-drop" => (k, Some(v.to_string())),
        _ => (first, None),
    };
    match (kind, words.get(1).cloned().or(inline)) {
        ("formation", None) => Ok(Start::Formation),
        ("slack-drop", Some(dz)) => {
            let dz: f64 = dz
                .parse()
                .with_context(|| format!("--start slack-drop: `{dz}` is not a number of metres"))?;
            if !(dz.is_finite() && dz >= 0.0) {
                bail!("--start slack-drop: the rise must be finite and non-negative (m), got {dz}");
            }
            Ok(Start::SlackDrop(dz))
        }
        ("slack-drop", None) => {
            bail!("--start slack-drop needs the rise in metres, e.g. `--start slack-drop 0.3`")
        }
        (_, None) => Ok(Start::File(PathBuf::from(first))),
        (_, Some(extra)) => bail!("--start {first}: unexpected `{extra}` (only slack-drop takes a value)"),
    }
}

fn read_state_file(path: &Path) -> Result<StateFile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    StateFile::parse(&text).with_context(|| format!("in {}", path.display()))
}

fn positive(flag: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bail!("{flag} must be a positive number, got {v}")
    }
}

fn simulate_cmd(a: &SimulateArgs) -> Result<()> {
    let team = Team::open(&a.scenario).with_context(|| format!("scenario `{}`", a.scenario))?;
    let lay = team.layout();
    if !(a.t_final.is_finite() && a.t_final >= 0.0) {
        bail!(
            "--t-final must be a finite, non-negative time in seconds, got {}",
            a.t_final
        );
    }
    positive("--sample", a.sample)?;
    let integrator = match a.integrator {
        IntegratorArg::Rk4 => {
            positive("--dt", a.dt)?;
            Integrator::Rk4 { dt: a.dt }
        }
        IntegratorArg::Adaptive => Integrator::adaptive(a.rtol, a.atol),
    };
    integrator
        .validate()
        .map_err(|e| anyhow::anyhow!("{e}").context("integrator flags (--rtol, --atol, --dt)"))?;
    let eq = equilibrium(&team, &a.equilibrium, a.cable_angle)?;
    let (x0, start_input) = match parse_start(&a.start)? {
        Start::Formation => (eq.state.clone(), None),
        Start::SlackDrop(dz) => {
            let mut x = eq.state.clone();
            x[lay.load_position().start + 2] += dz;
            (x, None)
        }
        Start::File(path) => {
            let f = read_state_file(&path)?;
            let x = f
                .state_for(lay)
                .with_context(|| format!("--start {}", path.display()))?
                .to_vec();
            (x, f.input.clone().filter(|u| u.len() == lay.input_len()))
        }
    };
    let thrusts = match &a.thrusts {
        Some(path) => Some(
            read_state_file(path)?
                .input_for(lay)
                .with_context(|| format!("--thrusts {}", path.display()))?
                .to_vec(),
        ),
        None => None,
    };
    let controller: Box<dyn Controller> = match a.controller {
        ControllerArg::Zero => Box::new(ZeroController),
        ControllerArg::Constant => {
            let Some(u) = thrusts else {
                bail!("--controller constant needs --thrusts FILE.json")
            };
            Box::new(ConstantController { thrusts: u })
        }
        ControllerArg::Hover => {
            // --thrusts, else the start file's input, else the equilibrium's.
            Box::new(HoverController {
                thrusts: thrusts.or(start_input).unwrap_or_else(|| eq.input.clone()),
            })
        }
        ControllerArg::Lqr => {
            let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(lay)).context("LQR design")?;
            Box::new(LqrController::new(&design, &team))
        }
        ControllerArg::Fhlqr => {
            positive("--horizon", a.horizon)?;
            let w = LqrWeights::paper(lay);
            let design = finite_horizon_lqr(
                &team,
                &eq.state,
                &eq.input,
                &w,
                None,
                a.horizon,
                &RiccatiSettings::default(),
            )
            .context("finite-horizon LQR design")?;
            Box::new(TvlqrController::new(&design, &team))
        }
    };
    let settings = SimSettings {
        t_final: a.t_final,
        integrator,
        sample_dt: a.sample,
    };
    let trace = run_with_progress(&team, controller.as_ref(), &x0, &settings)?;
    write_trace(&trace, &a.out)?;
    let conserved = a.controller == ControllerArg::Zero && team.cables().iter().all(|c| c.damping == 0.0);
    let summary = summary(&team, &trace, &settings, controller.as_ref(), conserved, &a.out);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
    }
    Ok(())
}

/// The equilibrium named by `--equilibrium`: the closed-form formation or a JSON file,
/// checked to be one.
fn equilibrium(team: &Team, spec: &str, cable_angle: f64) -> Result<Equilibrium> {
    let lay = team.layout();
    if spec == "formation" {
        return symmetric_formation(team, cable_angle.to_radians(), [0.0; 3], 0.0)
            .with_context(|| format!("--cable-angle {cable_angle}"));
    }
    if spec == "solve" {
        let sol = find_equilibrium(team, &EquilibriumSettings::default()).context("--equilibrium solve")?;
        return Ok(sol.equilibrium);
    }
    let f = read_state_file(Path::new(spec))?;
    let ctx = || format!("--equilibrium {spec}");
    let state = f.state_for(lay).with_context(ctx)?.to_vec();
    let input = f.input_for(lay).with_context(ctx)?.to_vec();
    let mut dx = vec![0.0; lay.state_len()];
    team.f(&state, &input, &mut dx);
    let residual = dx.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(residual <= 1e-6) {
        bail!(
            "--equilibrium {spec}: not an equilibrium of this scenario (|f(x, u)| = {residual:e}; at most 1e-6 allowed)"
        );
    }
    let tensions = team.tensions(&state);
    Ok(Equilibrium {
        state,
        input,
        tensions,
    })
}

fn equilibrium_cmd(a: &EquilibriumArgs) -> Result<()> {
    let team = Team::open(&a.scenario).with_context(|| format!("scenario `{}`", a.scenario))?;
    let settings = EquilibriumSettings {
        delta: a.delta,
        d_min: a.d_min,
        yaw: if a.free_yaw { None } else { Some(0.0) },
        seed: a.seed,
        restarts: a.restarts,
        best_of_all: a.best_of_all,
        solver: slung::opt::SolverSettings {
            backend: match a.solver {
                SolverChoice::Auto => slung::opt::Backend::Auto,
                SolverChoice::Dense => slung::opt::Backend::Dense,
                SolverChoice::Pounce => slung::opt::Backend::Pounce,
            },
            ..slung::opt::SolverSettings::default()
        },
        ..EquilibriumSettings::default()
    };
    let sol = find_equilibrium(&team, &settings)?;
    let start = match sol.start {
        EqStart::Formation => "formation".to_string(),
        EqStart::Random(k) => format!("random {k}"),
        EqStart::Warm => "warm".to_string(),
    };
    let out = json!({
        "state": sol.equilibrium.state,
        "input": sol.equilibrium.input,
        "cost": sol.cost,
        "tensions": sol.equilibrium.tensions,
        "status": format!("{:?}", sol.info.status),
        "residual": sol.residual,
        "violation": sol.violation,
        "start": start,
        "starts_tried": sol.starts_tried,
        "iterations": sol.info.iterations,
        "solver": sol.info.solver,
        "solve_time_s": sol.info.wall_time,
        "wall_time_s": sol.wall_time,
        "scenario": team.name(),
        "n": team.n(),
    });
    if let Some(path) = &a.out {
        std::fs::write(path, serde_json::to_string_pretty(&out)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "{} (n = {}): cost {:.6}, |f(x, u)| = {:.1e}, constraints met to {:.1e}, from the {start} start \
             ({} tried), {} iterations ({} solver), {:.1} ms",
            team.name(),
            team.n(),
            sol.cost,
            sol.residual,
            sol.violation,
            sol.starts_tried,
            sol.info.iterations,
            sol.info.solver,
            sol.wall_time * 1e3
        );
        println!("  tensions {:.4?} N", sol.equilibrium.tensions);
        if let Some(path) = &a.out {
            println!("  written to {}", path.display());
        }
    }
    Ok(())
}

fn rows(m: faer::MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

fn lqr_cmd(a: &LqrArgs) -> Result<()> {
    let team = Team::open(&a.scenario).with_context(|| format!("scenario `{}`", a.scenario))?;
    let lay = team.layout();
    let eq = equilibrium(&team, &a.equilibrium, a.cable_angle)?;
    let w = LqrWeights::paper(lay);
    let clock = Instant::now();
    let design = lqr(&team, &eq.state, &eq.input, &w).context("LQR design")?;
    let mut out = json!({
        "scenario": team.name(),
        "n": team.n(),
        "equilibrium": a.equilibrium,
        "weights": "paper: R = I; Q = 10 on positions of quadrotors and load, 1 elsewhere",
        "a": rows(design.linearization.a.as_ref()),
        "b": rows(design.linearization.b.as_ref()),
        "residual": design.care.residual,
        "stable": design.care.stable(),
        "max_closed_loop_real": design.care.max_closed_loop_real,
        "sign_iterations": design.care.sign_iterations,
        "newton_steps": design.care.newton_steps,
    });
    let label = match a.horizon {
        None => {
            out["horizon"] = serde_json::Value::Null;
            out["k"] = json!(rows(design.care.k.as_ref()));
            out["s"] = json!(rows(design.care.s.as_ref()));
            "infinite-horizon".to_string()
        }
        Some(h) => {
            positive("--horizon", h)?;
            let settings = RiccatiSettings::default();
            let fh = finite_horizon_lqr(&team, &eq.state, &eq.input, &w, Some(w.q.as_ref()), h, &settings)
                .context("finite-horizon LQR design")?;
            out["horizon"] = json!(h);
            out["final_cost"] = json!("Q");
            out["k"] = json!(rows(fh.k[0].as_ref()));
            out["s"] = json!(rows(fh.s[0].as_ref()));
            out["riccati_steps"] = json!(fh.stats.steps);
            format!("{h} s finite-horizon (K and S at t = 0)")
        }
    };
    let wall = clock.elapsed().as_secs_f64();
    out["wall_time_s"] = json!(wall);
    let text = serde_json::to_string_pretty(&out)?;
    match &a.out {
        Some(path) => {
            std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
            println!(
                "{} (n = {}): {label} LQR, CARE residual {:.2e}, closed loop {} (max Re = {:.4} /s), {:.1} ms; written to {}",
                team.name(),
                team.n(),
                design.care.residual,
                if design.care.stable() {
                    "stable"
                } else {
                    "UNSTABLE"
                },
                design.care.max_closed_loop_real,
                wall * 1e3,
                path.display()
            );
        }
        None => println!("{text}"),
    }
    Ok(())
}

fn run_with_progress(
    team: &Team,
    controller: &dyn Controller,
    x0: &[f64],
    settings: &SimSettings,
) -> Result<Trace> {
    let bar = ProgressBar::hidden();
    bar.set_length((settings.t_final * 1000.0).ceil() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} ms simulated, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let start = Instant::now();
    let mut shown = false;
    let mut progress = |t: f64| {
        if !shown && start.elapsed() > Duration::from_secs(1) {
            // Drawn only when stderr is a terminal.
            bar.set_draw_target(ProgressDrawTarget::stderr());
            shown = true;
        }
        bar.set_position((t * 1000.0) as u64);
    };
    let trace = simulate(team, controller, x0, settings, Some(&mut progress))?;
    bar.finish_and_clear();
    Ok(trace)
}

pub(crate) fn write_trace(trace: &Trace, path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let file = std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    trace
        .write_csv(file)
        .with_context(|| format!("writing {}", path.display()))
}

fn summary(
    team: &Team,
    trace: &Trace,
    settings: &SimSettings,
    controller: &dyn Controller,
    conserved: bool,
    out: &Path,
) -> serde_json::Value {
    let st = trace.stats;
    let (integrator, tolerances) = match &settings.integrator {
        Integrator::Rk4 { dt } => ("rk4", json!({ "dt": dt })),
        Integrator::Adaptive(s) => ("adaptive", json!({ "rtol": s.rtol, "atol": s.atol })),
    };
    let switches: Vec<_> = trace
        .switches
        .iter()
        .map(|s| json!({ "t": s.t, "cable": s.cable, "to": if s.to == CableState::Taut { "taut" } else { "slack" } }))
        .collect();
    let max_tension = trace.tensions.iter().fold(0.0f64, |m, t| m.max(*t));
    json!({
        "scenario": team.name(),
        "n": team.n(),
        "controller": controller.name(),
        "integrator": integrator,
        "settings": tolerances,
        "t_final": settings.t_final,
        "samples": trace.len(),
        "steps": st.ode.steps,
        "rejected_steps": st.ode.rejected,
        "derivative_evaluations": st.ode.evals,
        "cable_switches": trace.switches.len(),
        "switches": switches,
        "max_tension": max_tension,
        "energy_initial": team.energy(trace.state(0)),
        "energy_final": team.energy(trace.final_state()),
        "energy_drift": if conserved { json!(trace.relative_energy_drift(team)) } else { serde_json::Value::Null },
        "saturated_fraction": st.saturated_fraction,
        "wall_time_s": st.wall_time,
        "sim_seconds_per_wall_second": if st.wall_time > 0.0 { settings.t_final / st.wall_time } else { f64::INFINITY },
        "out": out.display().to_string(),
    })
}

fn print_summary(s: &serde_json::Value) {
    println!(
        "{} (n = {}), {} controller, {} integrator: {} s simulated",
        s["scenario"].as_str().unwrap_or("?"),
        s["n"],
        s["controller"].as_str().unwrap_or("?"),
        s["integrator"].as_str().unwrap_or("?"),
        s["t_final"]
    );
    println!(
        "  {} steps ({} rejected), {} derivative evaluations, {} cable switches",
        s["steps"], s["rejected_steps"], s["derivative_evaluations"], s["cable_switches"]
    );
    println!(
        "  max tension {:.3} N, saturated fraction {:.3}",
        s["max_tension"].as_f64().unwrap_or(0.0),
        s["saturated_fraction"].as_f64().unwrap_or(0.0)
    );
    if let Some(d) = s["energy_drift"].as_f64() {
        println!("  relative energy drift {d:.3e}");
    }
    println!(
        "  wall time {:.4} s ({:.0} simulated s per wall s)",
        s["wall_time_s"].as_f64().unwrap_or(0.0),
        s["sim_seconds_per_wall_second"].as_f64().unwrap_or(0.0)
    );
    println!("  trajectory written to {}", s["out"].as_str().unwrap_or("?"));
}

fn read_run(team: &Team, path: &Path, title: &str) -> Result<slung_report::Run> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let table = slung::io::Table::parse_csv(&text).with_context(|| format!("in {}", path.display()))?;
    slung_report::Run::from_table(team, &table, title).with_context(|| format!("in {}", path.display()))
}

fn report_cmd(a: &ReportArgs) -> Result<()> {
    let team = Team::open(&a.scenario).with_context(|| format!("scenario `{}`", a.scenario))?;
    let name = a
        .trace
        .file_name()
        .map_or("run".into(), |s| s.to_string_lossy().into_owned());
    let title = a.title.clone().unwrap_or(name);
    let mut run = read_run(&team, &a.trace, &title)?;
    if let Some(path) = &a.reference {
        let plan = read_run(&team, path, "reference")?;
        run.set_reference_run(&plan);
    }
    run.summary = vec![
        (
            "scenario".to_string(),
            format!("{} (n = {})", team.name(), team.n()),
        ),
        ("file".to_string(), a.trace.display().to_string()),
    ];
    run.summary.extend(run_summary(&run));
    let report = slung_report::Report {
        title: title.clone(),
        intro: vec![format!(
            "{} (scenario {}, n = {}), {} samples from t = {} s to {} s.",
            a.trace.display(),
            team.name(),
            team.n(),
            run.len(),
            run.times[0],
            run.times[run.len() - 1]
        )],
        sections: vec![slung_report::Section {
            title,
            text: Vec::new(),
            run: Some(run),
        }],
    };
    let files = report.write(&a.out)?;
    println!(
        "report: {} ({} plots, replay {})",
        files.index.display(),
        files.plots.len(),
        files.replays[0].display()
    );
    Ok(())
}

/// Summary lines every run gets: duration, tensions, slack, thrusts, tracking error.
pub(crate) fn run_summary(run: &slung_report::Run) -> Vec<(String, String)> {
    let n = run.team.n();
    let mut s = vec![(
        "samples".to_string(),
        format!(
            "{} over {:.3} s",
            run.len(),
            run.times[run.len() - 1] - run.times[0]
        ),
    )];
    let t_max = run.tensions.iter().copied().fold(0.0f64, f64::max);
    s.push(("max tension".into(), format!("{t_max:.3} N")));
    let slack: usize = (0..n).map(|i| run.slack_intervals(i).len()).sum();
    s.push(("slack intervals (at the samples)".into(), slack.to_string()));
    let switches = (1..run.len())
        .flat_map(|k| (0..n).map(move |i| (k, i)))
        .filter(|&(k, i)| (run.tension(k)[i] > 0.0) != (run.tension(k - 1)[i] > 0.0))
        .count();
    s.push(("cable switches (at the samples)".into(), switches.to_string()));
    let t_min = run.tensions.iter().copied().fold(f64::INFINITY, f64::min);
    s.push(("min tension".into(), format!("{t_min:.3} N")));
    let tilt = (0..run.len())
        .flat_map(|k| (0..n).map(move |i| (k, i)))
        .map(|(k, i)| run.tilt(k, i))
        .fold(0.0f64, f64::max);
    s.push(("max tilt".into(), format!("{:.2} degrees", tilt.to_degrees())));
    let mut sep = f64::INFINITY;
    for k in 0..run.len() {
        for i in 0..n {
            for j in i + 1..n {
                let (a, b) = (run.quad(k, i), run.quad(k, j));
                sep = sep.min(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt());
            }
        }
    }
    s.push(("min quadrotor separation".into(), format!("{sep:.3} m")));
    let (u_lo, u_hi) = run
        .inputs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), u| {
            (a.min(*u), b.max(*u))
        });
    s.push(("rotor thrusts".into(), format!("{u_lo:.3} .. {u_hi:.3} N")));
    if let Some(e) = run.load_errors() {
        let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
        let max = e.iter().copied().fold(0.0f64, f64::max);
        s.push((
            "load error".into(),
            format!("RMS {rms:.2e} m, max {max:.2e} m, final {:.2e} m", e[e.len() - 1]),
        ));
    }
    s
}
