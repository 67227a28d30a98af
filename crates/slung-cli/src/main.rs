//! `slung`: plan, simulate and control a team of quadrotors carrying a slung load.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;
use slung::io::StateFile;
use slung::ode::{AdaptiveSettings, Integrator};
use slung::pipeline::SlackDrop;
use slung::sim::{CableState, SimSettings, Trace, simulate};
use slung::{ConstantController, Controller, HoverController, Team, ZeroController, symmetric_formation};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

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
    /// List the built-in scenarios.
    Scenarios,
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
        Command::Demo { out } => demo(&out),
        Command::Simulate(args) => simulate_cmd(&args),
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
        IntegratorArg::Adaptive => Integrator::Adaptive(AdaptiveSettings {
            rtol: a.rtol,
            atol: a.atol,
            ..Default::default()
        }),
    };
    integrator
        .validate()
        .map_err(|e| anyhow::anyhow!("{e}").context("integrator flags (--rtol, --atol, --dt)"))?;
    let formation = || {
        symmetric_formation(&team, a.cable_angle.to_radians(), [0.0; 3], 0.0)
            .with_context(|| format!("--cable-angle {}", a.cable_angle))
    };
    let (x0, eq_input) = match parse_start(&a.start)? {
        Start::Formation => {
            let eq = formation()?;
            (eq.state, Some(eq.input))
        }
        Start::SlackDrop(dz) => {
            let eq = formation()?;
            let mut x = eq.state;
            x[lay.load_position().start + 2] += dz;
            (x, Some(eq.input))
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
            let u = match (thrusts, eq_input) {
                (Some(u), _) | (None, Some(u)) => u,
                (None, None) => formation()?.input,
            };
            Box::new(HoverController { thrusts: u })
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

fn write_trace(trace: &Trace, path: &Path) -> Result<()> {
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

fn demo(out: &Path) -> Result<()> {
    let team = Team::open("paper3")?;
    println!(
        "slung demo: scenario paper3 ({} quadrotors, load {} kg, cables {} m at {} N/m)",
        team.n(),
        team.load().mass,
        team.cables()[0].length,
        team.cables()[0].stiffness
    );
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;

    // Experiment 1: the slack-start drop under hover feedforward.
    let drop = SlackDrop::default();
    println!(
        "\n[1] slack start: closed-form formation at {:.0} degrees, load raised {} m (every cable slack), hover thrusts held open loop, {} s",
        drop.cable_angle.to_degrees(),
        drop.rise,
        drop.settings.t_final
    );
    let run = drop.run(&team, None)?;
    let path = out.join("slack_drop.csv");
    write_trace(&run.trace, &path)?;
    let st = run.trace.stats;
    match run.first_all_taut {
        Some(t) => println!("    all cables first taut at t = {t:.6} s"),
        None => println!("    the cables never were all taut at once"),
    }
    println!(
        "    {} cable switches; peak tension {:.3} N ({:.2}x the formation's {:.3} N)",
        run.trace.switches.len(),
        run.max_tension,
        run.max_tension / run.equilibrium_tension,
        run.equilibrium_tension
    );
    println!(
        "    {} steps, {} derivative evaluations, {:.1} ms wall ({:.0} simulated s per wall s)",
        st.ode.steps,
        st.ode.evals,
        st.wall_time * 1e3,
        drop.settings.t_final / st.wall_time.max(1e-12)
    );
    println!("    trajectory: {}", path.display());
    println!(
        "\nNot yet in slung (open issues): equilibrium search, LQR stabilisation, flatness planning, direct collocation, reports."
    );
    println!("Results in {}", out.display());
    Ok(())
}
