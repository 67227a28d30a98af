//! `slung simulate`: a team from a start state under any controller of the registry,
//! written as MODEL.md's trajectory CSV, with a summary.

use crate::inputs::{equilibrium, non_negative, positive, start_state, state_file};
use crate::paths::{InFile, OutFile, Spec};
use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use serde_json::json;
use slung::flight::{FaultKind, Flight};
use slung::numfmt::Num;
use slung::ode::Integrator;
use slung::pipeline::Supervisor;
use slung::sim::{CableState, SimError, SimSettings, Trace};
use slung::{Controller, ControllerKind, Team};

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum IntegratorArg {
    /// Fixed-step RK4 (step --dt).
    Rk4,
    /// Dormand-Prince 5(4) with error control and cable-switch location.
    Adaptive,
}

#[derive(clap::Args)]
pub struct SimulateArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// Simulated time (s).
    #[arg(long)]
    t_final: f64,
    /// RK4 step (s); at most --sample.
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
    start: Vec<Spec>,
    /// Cable angle from vertical of the closed-form formation (degrees; default 30,
    /// with `--equilibrium formation` only).
    #[arg(long)]
    cable_angle: Option<f64>,
    /// The equilibrium the starts, hover thrusts and LQR designs refer to: `formation`,
    /// `solve` or a JSON file with `state` and `input` (as `slung equilibrium` writes).
    #[arg(long, default_value = "formation")]
    equilibrium: Spec,
    /// Horizon of `fhlqr` (s; default 10).
    #[arg(long)]
    horizon: Option<f64>,
    /// Controller.
    #[arg(long, value_parser = crate::inputs::controller_kind(), default_value = "hover")]
    controller: ControllerKind,
    /// Rotor thrusts as JSON ({"input": [4n numbers]}), for `constant` (and `hover`).
    #[arg(long)]
    thrusts: Option<InFile>,
    /// Output sample interval (s).
    #[arg(long, default_value_t = 0.01)]
    sample: f64,
    #[command(flatten)]
    design: crate::inputs::DesignArgs,
    /// With a `quadrotor` or `cable` fault in the flight: a supervisor re-solves the
    /// remaining team's equilibrium at the fault and switches to the same controller
    /// designed for them (any controller that holds an equilibrium; lqr by default).
    #[arg(long)]
    recover: bool,
    /// Flight conditions (MODEL.md "Flight conditions": `[flight]` and its tables);
    /// overrides the scenario's own `[flight]`.
    #[arg(long)]
    flight: Option<InFile>,
    #[command(flatten)]
    sensing: crate::inputs::SensorArgs,
    /// With sensors: write every measurement to this CSV (time, sensor, quadrotor,
    /// values; README "Sensors and estimation").
    #[arg(long)]
    log_sensors: Option<OutFile>,
    /// Fly the controller designed on --scenario against this team instead (same
    /// number of quadrotors and load kind): a wrong model of the load, cables or
    /// quadrotors.
    #[arg(long)]
    truth: Option<Spec>,
    #[command(flatten)]
    world: crate::inputs::WorldArgs,
    /// A task file (MODEL.md "Obstacles, clearance and tasks"): its scenario,
    /// environment and margin, and its start as the equilibrium, in place of --scenario,
    /// --env, --margin, --equilibrium and --cable-angle.
    #[arg(long, conflicts_with_all = ["scenario", "env", "margin", "equilibrium", "cable_angle"])]
    task: Option<InFile>,
    /// Trajectory CSV to write (MODEL.md columns).
    #[arg(long)]
    out: OutFile,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

enum Start {
    Formation,
    SlackDrop(f64),
    File(InFile),
}

fn parse_start(words: &[Spec]) -> Result<Start> {
    let first = words[0].0.as_str();
    let (kind, inline) = match first.split_once('=') {
        Some((k, v)) if k == "slack-drop" => (k, Some(v.to_string())),
        _ => (first, None),
    };
    match (kind, words.get(1).map(|w| w.0.clone()).or(inline)) {
        ("formation", None) => Ok(Start::Formation),
        ("slack-drop", Some(dz)) => {
            let dz: f64 = dz
                .parse()
                .with_context(|| format!("--start slack-drop: `{dz}` is not a number of metres"))?;
            if !(dz.is_finite() && (0.0..=slung::limits::MAX_POSITION).contains(&dz)) {
                bail!(
                    "--start slack-drop: the rise must be from 0 to {} m, got {}",
                    Num(slung::limits::MAX_POSITION),
                    Num(dz)
                );
            }
            Ok(Start::SlackDrop(dz))
        }
        ("slack-drop", None) => {
            bail!("--start slack-drop needs the rise in metres, e.g. `--start slack-drop 0.3`")
        }
        (_, None) => Ok(Start::File(crate::paths::InFile::from_spec("--start", first))),
        (_, Some(extra)) => bail!("--start {first}: unexpected `{extra}` (only slack-drop takes a value)"),
    }
}

pub fn simulate_cmd(a: &SimulateArgs) -> Result<()> {
    let task = crate::inputs::task_run(a.task.as_ref())?;
    let (team, world) = match &task {
        Some(t) => (t.team.clone(), t.world.clone()),
        None => (crate::inputs::team(&a.scenario)?, a.world.load()?),
    };
    let lay = team.layout();
    non_negative("--t-final", a.t_final)?;
    positive("--sample", a.sample)?;
    let integrator = match a.integrator {
        IntegratorArg::Rk4 => {
            positive("--dt", a.dt)?;
            Integrator::Rk4 { dt: a.dt }
        }
        IntegratorArg::Adaptive => Integrator::adaptive(a.rtol, a.atol),
    };
    let settings = SimSettings {
        t_final: a.t_final,
        integrator,
        sample_dt: a.sample,
    };
    settings.check(&team).map_err(|e| {
        let flag = match &e {
            SimError::Settings { field: "dt", .. } => "--dt",
            SimError::Settings {
                field: "sample_dt", ..
            } => "--sample",
            SimError::Settings { field: "t_final", .. } => "--t-final",
            _ => "--rtol/--atol",
        };
        anyhow::Error::new(e).context(flag)
    })?;
    let start = parse_start(&a.start)?;
    let thrusts = match &a.thrusts {
        Some(file) => {
            let u = state_file("--thrusts", file.path())?
                .input_for(lay)
                .with_context(|| format!("--thrusts {file}"))?
                .to_vec();
            crate::inputs::finite("--thrusts", &u)?;
            Some(u)
        }
        None => None,
    };
    // The equilibrium only where the run uses it: a start about it, a feedback design,
    // or hover thrusts that nothing else gives.
    let (file_start, start_input) = match &start {
        Start::File(file) => {
            let (x, u) = start_state(&team, "--start", file)?;
            (Some(x), u)
        }
        _ => (None, None),
    };
    let needs_eq = file_start.is_none()
        || a.controller.is_feedback()
        || (a.controller == ControllerKind::Hover && thrusts.is_none() && start_input.is_none());
    if !needs_eq && a.cable_angle.is_some() {
        bail!(
            "--cable-angle sets the formation this run would hold, but it holds none (a start file and --controller {}): drop --cable-angle",
            a.controller
        );
    }
    if thrusts.is_some() && !matches!(a.controller, ControllerKind::Constant | ControllerKind::Hover) {
        bail!(
            "--thrusts gives the rotor thrusts of --controller constant or hover; --controller {} computes its own: drop --thrusts",
            a.controller
        );
    }
    let eq = match (&task, needs_eq) {
        (_, false) => None,
        (Some(t), true) => Some(t.start.clone()),
        (None, true) => Some(equilibrium(
            &team,
            "--equilibrium",
            &a.equilibrium,
            a.cable_angle,
        )?),
    };
    let x0 = match (start, &eq) {
        (Start::Formation, Some(eq)) => eq.state.clone(),
        (Start::SlackDrop(dz), Some(eq)) => {
            let mut x = eq.state.clone();
            x[lay.load_position().start + 2] += dz;
            x
        }
        _ => file_start
            .clone()
            .expect("a start file when no equilibrium is needed"),
    };
    let flight = match (&task, &a.flight) {
        (Some(t), None) => crate::inputs::task_flight(t, &team)?,
        _ => crate::inputs::flight(&a.scenario, a.flight.as_ref(), &team)?,
    };
    let mut flight = crate::inputs::sensed(flight, &a.sensing, &team)?;
    if a.log_sensors.is_some() {
        match flight.as_mut().and_then(|f| f.sensors.as_mut()) {
            Some(s) => s.log = true,
            None => bail!("--log-sensors needs sensors: give --sensors FILE or a flight file with [sensors]"),
        }
    }
    let truth = crate::inputs::truth(a.truth.as_ref(), &team)?;
    if a.horizon.is_some() && a.controller != ControllerKind::Fhlqr {
        bail!("--horizon is for --controller fhlqr");
    }
    if let Some(h) = a.horizon {
        positive("--horizon", h)?;
    }
    let mut settings_design = a.design.settings(a.controller, &team, flight.as_ref())?;
    settings_design.horizon = a.horizon.filter(|_| a.controller == ControllerKind::Fhlqr);
    settings_design.thrusts = match a.controller {
        ControllerKind::Constant if thrusts.is_none() => {
            bail!("--controller constant needs --thrusts FILE.json")
        }
        // --thrusts, else the start file's input, else the equilibrium's.
        ControllerKind::Hover => thrusts
            .or(start_input)
            .or_else(|| eq.as_ref().map(|e| e.input.clone())),
        ControllerKind::Constant => thrusts,
        _ => None,
    };
    let reference = match &eq {
        Some(eq) => slung::Reference::hold(&team, eq)?,
        // An open-loop run with its thrusts given: nothing refers to an equilibrium.
        None => slung::Reference::track(slung::trajectory::SampledTrajectory::hold(
            lay,
            &x0,
            &vec![0.0; lay.input_len()],
        )?),
    };
    // With --env the NMPC keeps clear of the obstacles by --margin at every predicted node.
    if let (Some((env, margin)), ControllerKind::Nmpc) = (&world, a.controller) {
        let nmpc = settings_design.nmpc.get_or_insert_with(Default::default);
        nmpc.clearance = Some(slung::mpc::ClearanceRows::new(
            std::sync::Arc::new(env.clone()),
            *margin,
        ));
    }
    let design = crate::inputs::design(a.controller, &team, &reference, &settings_design)?;
    if flight.is_some() {
        crate::inputs::warn_if_unstable("simulate", a.controller, &team, &reference, &settings_design);
    }
    let controller = design.build();
    let design_note = design.note().map(str::to_string);
    let flown = truth.as_ref().unwrap_or(&team);
    let flight = flight.or_else(|| truth.as_ref().map(|_| Flight::default()));
    let supervisor = if a.recover {
        if !(a.controller.is_feedback() && a.controller.holds()) {
            bail!(
                "--recover supervises a feedback controller that holds the equilibrium, not {}",
                a.controller
            );
        }
        let fault = flight
            .as_ref()
            .and_then(|f| {
                f.faults
                    .iter()
                    .find(|x| matches!(x.kind, FaultKind::Quadrotor { .. } | FaultKind::Cable { .. }))
            })
            .copied()
            .context(
                "--recover needs a `quadrotor` or `cable` fault in the flight conditions (--flight FILE)",
            )?;
        let mut rest = settings_design.clone();
        rest.thrusts = None;
        Some(Supervisor::new(&design, rest, fault, 0.0))
    } else {
        None
    };
    let active: &dyn Controller = match &supervisor {
        Some(s) => s,
        None => controller.as_ref(),
    };
    let mut trace = crate::progress::fly_with_progress(flown, active, &x0, &settings, flight.as_ref())?;
    if let Some((env, _)) = &world {
        trace.check_world(flown, env);
    }
    crate::runs::write_trace(&trace, &a.out)?;
    if let (Some(out), Some(e)) = (&a.log_sensors, &trace.estimation) {
        out.write(|w| Ok(e.write_sensor_log(w)?))?;
    }
    let calm = flight
        .as_ref()
        .is_none_or(|f| f.wind.quadrotor_drag == 0.0 && f.wind.load_drag == 0.0);
    let conserved =
        a.controller == ControllerKind::Zero && flown.cables().iter().all(|c| c.damping == 0.0) && calm;
    let mut summary = summary(flown, &trace, &settings, active, conserved, &a.out);
    if let Some(note) = design_note {
        summary["design"] = json!(note);
    }
    if let Some(r) = active.report() {
        summary["controller_report"] = json!(r);
    }
    let verdict = active.verdict();
    summary["failure"] = json!(verdict.as_ref().err());
    if let Some(f) = &flight {
        summary["flight"] = flight_summary(f);
        summary["faults"] = json!(
            trace
                .faults
                .iter()
                .map(|f| json!({"t": f.t, "what": f.what}))
                .collect::<Vec<_>>()
        );
    }
    if let Some(r) = supervisor.as_ref().map(|s| s.report()) {
        summary["recovery"] = json!({
            "switched_at": r.switched_at,
            "warm_start": r.warm,
            "equilibrium_ms": r.equilibrium_wall * 1e3,
            "lqr_ms": r.lqr_wall * 1e3,
            "new_equilibrium": r.equilibrium.as_ref().map(|e| json!({"state": e.state, "input": e.input})),
            "failure": r.failure,
        });
    }
    if let Some((_, margin)) = &world {
        summary["clearance"] = crate::inputs::clearance_json(trace.tightest.as_ref(), *margin);
        summary["clearance_line"] = json!(slung::world::margin_line(trace.tightest.as_ref(), *margin));
        summary["contacts"] = json!(
            trace
                .contacts
                .iter()
                .map(|c| json!({"t": c.t, "body": c.body.to_string(), "other": c.other.to_string()}))
                .collect::<Vec<_>>()
        );
    }
    if let Some(t) = &truth {
        summary["designed_on"] = json!(team.name());
        summary["truth"] = json!(t.name());
    }
    if a.json {
        say!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
    }
    verdict
        .map_err(|why| crate::RunFailed(format!("the run finished, but its controller failed: {why}")).into())
}

/// The conditions of a run, for summaries.
pub use slung::flight::summary as flight_summary;

fn summary(
    team: &Team,
    trace: &Trace,
    settings: &SimSettings,
    controller: &dyn Controller,
    conserved: bool,
    out: &OutFile,
) -> serde_json::Value {
    let st = trace.stats;
    let (integrator, tolerances) = match &settings.integrator {
        Integrator::Rk4 { dt } => {
            // The steps land on every sample: equal steps of at most dt per interval.
            let per = (settings.sample_dt / dt - 1e-9).ceil().max(1.0);
            ("rk4", json!({ "dt": dt, "step": settings.sample_dt / per }))
        }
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
        "sim_seconds_per_wall_second": if st.wall_time > 0.0 { json!(settings.t_final / st.wall_time) } else { serde_json::Value::Null },
        "out": out.to_string(),
    })
}

fn print_summary(s: &serde_json::Value) {
    let f = |k: &str| Num(s[k].as_f64().unwrap_or(f64::NAN));
    say!(
        "{} (n = {}), {} controller, {} integrator{}: {} s simulated",
        s["scenario"].as_str().unwrap_or("?"),
        s["n"],
        s["controller"].as_str().unwrap_or("?"),
        s["integrator"].as_str().unwrap_or("?"),
        s["settings"]["step"]
            .as_f64()
            .map_or(String::new(), |h| format!(" (step {} s)", Num(h))),
        f("t_final")
    );
    if let Some(d) = s["design"].as_str() {
        say!("  controller: {d}");
    }
    if let Some(r) = s["controller_report"].as_str() {
        say!("  {r}");
    }
    if let Some(t) = s["truth"].as_str() {
        say!(
            "  designed on {}, flown on {t}",
            s["designed_on"].as_str().unwrap_or("?")
        );
    }
    if s["flight"].is_object() {
        let f = &s["flight"];
        let rate = f["control_rate"]
            .as_f64()
            .map_or("continuous".to_string(), |r| format!("{} Hz", Num(r)));
        say!(
            "  flight: control {rate}, latency {} s, motors {}, seed {}",
            Num(f["latency"].as_f64().unwrap_or(0.0)),
            f["motor_time_constant"]
                .as_f64()
                .map_or("instant".to_string(), |t| format!("tau {} s", Num(t))),
            f["seed"]
        );
        if let Some(t) = s["recovery"]["switched_at"].as_f64() {
            say!(
                "  recovery: at {} s the remaining team's equilibrium in {:.1} ms, their LQR in {:.1} ms",
                Num(t),
                s["recovery"]["equilibrium_ms"].as_f64().unwrap_or(f64::NAN),
                s["recovery"]["lqr_ms"].as_f64().unwrap_or(f64::NAN)
            );
        } else if let Some(why) = s["recovery"]["failure"].as_str() {
            say!("  recovery failed: {why}");
        }
        for x in s["faults"].as_array().into_iter().flatten() {
            say!(
                "  fault at {} s: {}",
                Num(x["t"].as_f64().unwrap_or(f64::NAN)),
                x["what"].as_str().unwrap_or("?")
            );
        }
    }
    say!(
        "  {} steps ({} rejected), {} derivative evaluations, {} cable switches",
        s["steps"],
        s["rejected_steps"],
        s["derivative_evaluations"],
        s["cable_switches"]
    );
    say!(
        "  max tension {:.3} N, saturated fraction {:.3}",
        f("max_tension"),
        f("saturated_fraction")
    );
    if let Some(d) = s["energy_drift"].as_f64() {
        say!("  relative energy drift {d:.3e}");
    }
    if let Some(line) = s["clearance_line"].as_str() {
        say!("  {line}");
        let contacts = s["contacts"].as_array().map_or(&[][..], |v| v.as_slice());
        if contacts.is_empty() {
            say!("  no contact");
        }
        for c in contacts {
            say!(
                "  CONTACT: {} with {} at t = {} s",
                c["body"].as_str().unwrap_or("?"),
                c["other"].as_str().unwrap_or("?"),
                Num((c["t"].as_f64().unwrap_or(f64::NAN) * 1e6).round() / 1e6)
            );
        }
    }
    match s["sim_seconds_per_wall_second"].as_f64() {
        Some(r) => say!(
            "  wall time {:.4} s ({:.0} simulated s per wall s)",
            f("wall_time_s"),
            Num(r)
        ),
        None => say!("  wall time {:.4} s", f("wall_time_s")),
    }
    say!("  trajectory written to {}", s["out"].as_str().unwrap_or("?"));
}
