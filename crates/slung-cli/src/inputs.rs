//! Arguments several commands share: the scenario, state and equilibrium files, and
//! checks of numeric flags (each message names the flag and the fix).

use crate::paths::{InFile, Spec, read_text};
use anyhow::{Context, Result, bail};
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::io::StateFile;
use slung::limits::MAX_TEXT_BYTES;
use slung::numfmt::Num;
use slung::{Equilibrium, Team, symmetric_formation};
use std::path::Path;

/// The scenario `NAME|FILE` given with `flag`, read once per run however many times it
/// is asked for (a scenario given as `/dev/stdin` or a FIFO can be read only once).
pub fn scenario(flag: &str, spec: &str) -> Result<slung::Scenario> {
    use std::collections::HashMap;
    use std::sync::Mutex;
    static READ: Mutex<Option<HashMap<String, slung::Scenario>>> = Mutex::new(None);
    let mut read = READ.lock().unwrap_or_else(|e| e.into_inner());
    let read = read.get_or_insert_with(HashMap::new);
    if let Some(s) = read.get(spec) {
        return Ok(s.clone());
    }
    let s = slung::Scenario::load(spec).with_context(|| format!("{flag} {spec}"))?;
    read.insert(spec.to_string(), s.clone());
    Ok(s)
}

/// The team of `--scenario NAME|FILE`; its warnings (legal but odd values) go to stderr.
pub fn team(spec: &Spec) -> Result<Team> {
    let team = scenario("--scenario", spec)?
        .team()
        .with_context(|| format!("--scenario {spec}"))?;
    for w in team.warnings() {
        eprintln!("warning: --scenario {spec}: {w}");
    }
    Ok(team)
}

/// A state or equilibrium JSON file.
pub fn state_file(flag: &str, path: &Path) -> Result<StateFile> {
    let text = read_text(flag, path, MAX_TEXT_BYTES)?;
    StateFile::parse(&text).with_context(|| format!("{flag} {}", path.display()))
}

/// The state of a state file given with `flag`, checked to be one the team can be in.
pub fn start_state(team: &Team, flag: &str, file: &InFile) -> Result<(Vec<f64>, Option<Vec<f64>>)> {
    let lay = team.layout();
    let f = state_file(flag, file.path())?;
    let x = f
        .state_for(lay)
        .with_context(|| format!("{flag} {file}"))?
        .to_vec();
    lay.check_state(&x)
        .map_err(|e| anyhow::anyhow!("{flag} {file}: the state {e}"))?;
    Ok((x, f.input.clone().filter(|u| u.len() == lay.input_len())))
}

/// The cable angle of the closed-form formation when `--cable-angle` is not given (degrees).
pub const CABLE_ANGLE: f64 = 30.0;

/// The equilibrium named by `flag` (`--equilibrium`, `--from`, `--to`): `formation`
/// (closed form at `--cable-angle`, default 30 degrees), `solve` (the equilibrium program)
/// or a JSON file, checked to be an equilibrium of this team. A cable angle given with
/// anything but `formation` is refused: nothing would use it.
pub fn equilibrium(team: &Team, flag: &str, spec: &str, cable_angle: Option<f64>) -> Result<Equilibrium> {
    let lay = team.layout();
    if spec != "formation"
        && let Some(angle) = cable_angle
    {
        bail!(
            "--cable-angle {} sets the closed-form formation's angle, but {flag} is `{spec}`: drop --cable-angle, or use {flag} formation",
            Num(angle)
        );
    }
    let cable_angle = cable_angle.unwrap_or(CABLE_ANGLE);
    if spec == "formation" {
        if !(cable_angle.is_finite() && cable_angle > 0.0 && cable_angle < 90.0) {
            bail!(
                "--cable-angle must be between 0 and 90 degrees, got {}",
                Num(cable_angle)
            );
        }
        return symmetric_formation(team, cable_angle.to_radians(), [0.0; 3], 0.0)
            .with_context(|| format!("{flag} formation (--cable-angle {})", Num(cable_angle)));
    }
    if spec == "solve" {
        let _busy = crate::progress::busy("solving the equilibrium program");
        let sol = find_equilibrium(team, &EquilibriumSettings::default())
            .with_context(|| format!("{flag} solve"))?;
        return Ok(sol.equilibrium);
    }
    let path = Path::new(spec);
    let f = state_file(flag, path)?;
    let ctx = || format!("{flag} {spec}");
    let state = f.state_for(lay).with_context(ctx)?.to_vec();
    let input = f.input_for(lay).with_context(ctx)?.to_vec();
    lay.check_state(&state)
        .map_err(|e| anyhow::anyhow!("{flag} {spec}: the state {e}"))?;
    if let Some(k) = input.iter().position(|v| !v.is_finite()) {
        bail!("{flag} {spec}: input {k} is not finite");
    }
    let mut dx = vec![0.0; lay.state_len()];
    team.f(&state, &input, &mut dx);
    let residual = dx.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(residual <= 1e-6) {
        bail!(
            "{flag} {spec}: not an equilibrium of this scenario (|f(x, u)| = {residual:e}; at most 1e-6 allowed)"
        );
    }
    let tensions = team.tensions(&state);
    Ok(Equilibrium {
        state,
        input,
        tensions,
    })
}

/// A flag that must be a positive, finite number.
pub fn positive(flag: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bail!("{flag} must be a positive number, got {}", Num(v))
    }
}

/// A flag that must be a finite, non-negative number.
pub fn non_negative(flag: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        bail!("{flag} must be a finite, non-negative number, got {}", Num(v))
    }
}

/// Flags that must all be finite (a vector such as `--move DX DY DZ`).
pub fn finite(flag: &str, v: &[f64]) -> Result<()> {
    match v.iter().find(|x| !x.is_finite()) {
        None => Ok(()),
        Some(x) => bail!("{flag} must be finite numbers, got {}", Num(*x)),
    }
}

/// The flight conditions of a run: `--flight FILE` if given, else the scenario's
/// `[flight]` table; `None` when neither is there (the ideal simulator runs).
pub fn flight(scenario: &Spec, file: Option<&InFile>, team: &Team) -> Result<Option<slung::flight::Flight>> {
    let (spec, source) = match file {
        Some(f) => {
            let text = read_text("--flight", f.path(), MAX_TEXT_BYTES)?;
            let spec = slung::model::FlightFile::parse(&text).with_context(|| format!("--flight {f}"))?;
            (Some(spec), format!("--flight {f}"))
        }
        None => {
            let s = self::scenario("--scenario", scenario)?;
            (s.flight, format!("--scenario {scenario}"))
        }
    };
    spec.map(|spec| slung::flight::Flight::new(&spec, team).with_context(|| source))
        .transpose()
}

/// The sensors and estimator of a run, shared by every subcommand that flies a
/// controller under flight conditions.
#[derive(clap::Args, Clone, Default)]
pub struct SensorArgs {
    /// Sensors and an estimator in the loop: a TOML file with a `[sensors]` table
    /// (MODEL.md "Sensors and estimation"; an empty table takes its defaults: a 500 Hz
    /// IMU, 100 Hz motion capture on the quadrotors, no load sensor). The controller then
    /// reads the estimate, not the state; the sensors replace `[flight.noise]`. Needs a
    /// control rate (--flight FILE). A flight file's own `[sensors]` table does the same.
    #[arg(long)]
    pub sensors: Option<InFile>,
    /// The estimator with sensors: `default` (= `eskf`: an error-state Kalman filter per
    /// quadrotor, the load from the cables' felt forces and geometry).
    #[arg(long, default_value = "default")]
    pub estimator: String,
}

/// `flight` with the sensors and estimator of `args`: `--sensors FILE` replaces the
/// flight's `[flight.noise]` (said on stderr) and its own `[sensors]`.
pub fn sensed(
    flight: Option<slung::flight::Flight>,
    args: &SensorArgs,
    team: &Team,
) -> Result<Option<slung::flight::Flight>> {
    let estimator: slung::estimate::EstimatorKind = args
        .estimator
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--estimator: {e}"))?;
    let mut flight = match &args.sensors {
        None => flight,
        Some(file) => {
            let text = read_text("--sensors", file.path(), MAX_TEXT_BYTES)?;
            let spec = slung::model::FlightFile::parse(&text)
                .with_context(|| format!("--sensors {file}"))?
                .sensors
                .with_context(|| format!("--sensors {file}: the file has no [sensors] table; write one (an empty `[sensors]` takes MODEL.md's defaults)"))?;
            let sensors = slung::estimate::Sensors::new(&spec, team.n())
                .with_context(|| format!("--sensors {file}"))?;
            let f = flight.with_context(|| {
                "--sensors needs flight conditions with a control rate: give --flight FILE \
                 (scenarios/flight/outdoor.toml has 100 Hz)"
                    .to_string()
            })?;
            if f.noise != slung::flight::Noise::default() {
                eprintln!(
                    "note: --sensors {file} replaces the flight's [flight.noise]: the controller reads the estimate"
                );
            }
            Some(
                f.with_sensors(sensors, team)
                    .with_context(|| format!("--sensors {file}"))?,
            )
        }
    };
    match flight.as_mut() {
        Some(f) if f.sensors.is_some() => f.estimator = estimator,
        _ if args.estimator != "default" => bail!("--estimator needs sensors: give --sensors FILE"),
        _ => {}
    }
    Ok(flight)
}

/// The team a controller designed on `team` flies (`--truth NAME|FILE`): it must have
/// the same number of quadrotors and the same kind of load, so that states and inputs
/// mean the same.
pub fn truth(spec: Option<&Spec>, team: &Team) -> Result<Option<Team>> {
    let Some(spec) = spec else { return Ok(None) };
    let truth = scenario("--truth", spec)?
        .team()
        .with_context(|| format!("--truth {spec}"))?;
    for w in truth.warnings() {
        eprintln!("warning: --truth {spec}: {w}");
    }
    if truth.layout() != team.layout() {
        bail!(
            "--truth {spec}: its team has {} quadrotors and a {:?} load, the --scenario's {} and a {:?} load; the controller can only fly a team of the same size and load kind",
            truth.n(),
            truth.load_kind(),
            team.n(),
            team.load_kind()
        );
    }
    Ok(Some(truth))
}

/// The geometric controller's gains of `--gains FILE` (a `[geometric]` table), its
/// absent keys those designed for the loop of `flight`
/// ([`slung::control::geometric::GeometricGains::for_loop`]); `None` without a file
/// (the registry designs them for the loop).
pub fn geometric_gains(
    file: Option<&InFile>,
    flight: Option<&slung::flight::Flight>,
) -> Result<Option<slung::control::geometric::GeometricGains>> {
    use slung::control::geometric::GeometricGains;
    let Some(f) = file else { return Ok(None) };
    let text = read_text("--gains", f.path(), MAX_TEXT_BYTES)?;
    match flight {
        Some(fl) => {
            GeometricGains::parse_for_loop(&text, fl.control_rate, fl.latency, fl.motor_time_constant)
        }
        None => GeometricGains::parse(&text),
    }
    .map(Some)
    .with_context(|| format!("--gains {f}"))
}

/// The waypoints of `--waypoints FILE` (or the built-in example), and where they came from.
pub fn load_waypoints(team: &Team, file: Option<&InFile>) -> Result<(slung::flatness::Waypoints, String)> {
    let (text, source) = match file {
        Some(f) => (read_text("--waypoints", f.path(), MAX_TEXT_BYTES)?, f.to_string()),
        None => (
            slung::flatness::EXAMPLE_WAYPOINTS.to_string(),
            "built-in example".to_string(),
        ),
    };
    let waypoints = slung::flatness::Waypoints::parse(&text, team.n())
        .with_context(|| format!("--waypoints {source}"))?;
    Ok((waypoints, source))
}

/// `--controller`'s parser: every kind of the registry, each listed with its help.
pub fn controller_kind() -> impl clap::builder::TypedValueParser<Value = slung::ControllerKind> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    PossibleValuesParser::new(slung::ControllerKind::ALL.map(|k| PossibleValue::new(k.name()).help(k.help())))
        .map(|s| {
            s.parse::<slung::ControllerKind>()
                .expect("one of the registry's names")
        })
}

/// The flags that set a controller's design beyond the team and the reference, shared
/// by every subcommand that flies a controller of the registry.
#[derive(clap::Args)]
pub struct DesignArgs {
    /// With --controller dlqr: integral action on the load's position with this weight
    /// (1e4 rejects a steady wind; see BENCHMARKS.md).
    #[arg(long)]
    pub integral: Option<f64>,
    /// With --controller geometric: its gains, a `[geometric]` TOML table (keys
    /// load_frequency, load_damping, quad_frequency, quad_damping, attitude_frequency,
    /// attitude_damping, yaw_frequency, min_tension, max_tension, load_integral,
    /// integral_zone, observer); absent keys are the
    /// gains designed for the flight conditions' loop (the defaults without them).
    #[arg(long)]
    pub gains: Option<InFile>,
    /// With --controller nmpc: its horizon (s; default 1).
    #[arg(long)]
    nmpc_horizon: Option<f64>,
    /// With --controller nmpc: intervals of the horizon (default 20).
    #[arg(long)]
    nmpc_nodes: Option<usize>,
    /// With --controller nmpc: QPs per control step (default 1: real-time iterations).
    #[arg(long)]
    nmpc_iterations: Option<usize>,
    /// With --controller nmpc: keep every predicted cable tension within MIN MAX (N;
    /// default: from a twentieth of the smallest hover tension up).
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"])]
    nmpc_tension_band: Option<Vec<f64>>,
    /// With --controller nmpc: diagonal weights POSITION OTHER INPUT (positions of every
    /// body, every other error-state entry, every rotor; default the paper's 10 1 1).
    #[arg(long, num_args = 3, value_names = ["POSITION", "OTHER", "INPUT"])]
    nmpc_weights: Option<Vec<f64>>,
    /// With --controller nmpc: no tension band (input bounds alone).
    #[arg(long)]
    nmpc_no_tension_band: bool,
    /// With --controller nmpc: keep every pair of quadrotors at least D apart (m) at
    /// every predicted node.
    #[arg(long, value_name = "D")]
    nmpc_separation: Option<f64>,
    /// With --controller nmpc: integral action on the load's position at this rate (1/s;
    /// the reference shifted by -RATE times the integral of the load's error; 1 takes up
    /// a steady wind in a few seconds).
    #[arg(long, value_name = "RATE")]
    nmpc_integral: Option<f64>,
    /// With --controller nmpc: a disturbance observer of time constant T (s): the
    /// accelerations its model misses (wind, drag), estimated from the measurements and
    /// added to its predictions.
    #[arg(long, value_name = "T")]
    nmpc_observer: Option<f64>,
    /// With --controller nmpc: the QP iterations a step with the tension band may take
    /// (default 5, its real-time budget): an iterate at the limit inside the band is
    /// flown, one still outside it solved again without the band.
    #[arg(long, value_name = "N")]
    nmpc_band_iterations: Option<usize>,
}

impl DesignArgs {
    /// Refuses a flag that none of `kinds` reads, naming it.
    pub fn check(&self, kinds: &[slung::ControllerKind]) -> Result<()> {
        use slung::ControllerKind as K;
        let nmpc = self.nmpc_horizon.is_some()
            || self.nmpc_nodes.is_some()
            || self.nmpc_iterations.is_some()
            || self.nmpc_tension_band.is_some()
            || self.nmpc_weights.is_some()
            || self.nmpc_no_tension_band
            || self.nmpc_separation.is_some()
            || self.nmpc_integral.is_some()
            || self.nmpc_observer.is_some()
            || self.nmpc_band_iterations.is_some();
        for (given, flag, owner) in [
            (self.integral.is_some(), "--integral", K::Dlqr),
            (self.gains.is_some(), "--gains", K::Geometric),
            (nmpc, "--nmpc-* flags", K::Nmpc),
        ] {
            if given && !kinds.contains(&owner) {
                bail!("{flag} is for --controller {owner}");
            }
        }
        Ok(())
    }

    /// The design settings of `kind` under `flight` (only what `kind` reads), refusing a
    /// flag it does not read.
    pub fn settings(
        &self,
        kind: slung::ControllerKind,
        team: &Team,
        flight: Option<&slung::flight::Flight>,
    ) -> Result<slung::DesignSettings> {
        self.check(&[kind])?;
        self.settings_of(kind, team, flight)
    }

    /// As [`DesignArgs::settings`], the flags of other kinds ignored (a comparison of
    /// several, checked once with [`DesignArgs::check`]).
    pub fn settings_of(
        &self,
        kind: slung::ControllerKind,
        team: &Team,
        flight: Option<&slung::flight::Flight>,
    ) -> Result<slung::DesignSettings> {
        use slung::ControllerKind as K;
        if let Some(wi) = self.integral
            && !(wi.is_finite() && wi > 0.0)
        {
            bail!("--integral must be a positive weight, got {}", Num(wi));
        }
        let nmpc = if kind == K::Nmpc {
            let weights = match self.nmpc_weights.as_deref() {
                Some(&[p, o, i]) => {
                    if !(p.is_finite() && o.is_finite() && i.is_finite() && p >= 0.0 && o >= 0.0 && i > 0.0) {
                        bail!(
                            "--nmpc-weights: POSITION and OTHER must be finite and >= 0, INPUT finite and > 0; got {p} {o} {i}"
                        );
                    }
                    Some(slung::control::LqrWeights::diagonal(team.layout(), p, o, i))
                }
                _ => None,
            };
            let d = slung::mpc::NmpcSettings::default();
            Some(slung::mpc::NmpcSettings {
                weights,
                horizon: self.nmpc_horizon.unwrap_or(d.horizon),
                nodes: self.nmpc_nodes.unwrap_or(d.nodes),
                iterations: self.nmpc_iterations.unwrap_or(d.iterations),
                tension_band: self.nmpc_tension_band.as_ref().map(|b| [b[0], b[1]]),
                tension_constraints: !self.nmpc_no_tension_band,
                separation: self.nmpc_separation,
                integral: self.nmpc_integral,
                observer: self.nmpc_observer,
                band_iterations: self.nmpc_band_iterations.unwrap_or(d.band_iterations),
                ..d
            })
        } else {
            None
        };
        Ok(slung::DesignSettings {
            flight: flight.cloned(),
            integral: self.integral.filter(|_| kind == K::Dlqr),
            gains: match kind {
                K::Geometric => geometric_gains(self.gains.as_ref(), flight)?,
                _ => None,
            },
            nmpc,
            ..slung::DesignSettings::default()
        })
    }
}

/// The registry's design of `kind`, its errors in the CLI's words.
pub fn design(
    kind: slung::ControllerKind,
    team: &Team,
    reference: &slung::Reference,
    settings: &slung::DesignSettings,
) -> Result<slung::Design> {
    // The registry's errors start with the kind's name.
    slung::registry::design(kind, team, reference, settings).map_err(|e| anyhow::anyhow!("--controller {e}"))
}

/// Warns on stderr when the loop check ([`slung::loopcheck`]) finds the loop that
/// `kind` is about to fly about `reference`'s equilibrium unstable (a feedback law that
/// holds an equilibrium, the NMPC by its first-order law; plans tracked are not
/// checked, nor what the check cannot linearise). `what` names the run.
pub fn warn_if_unstable(
    what: &str,
    kind: slung::ControllerKind,
    team: &Team,
    reference: &slung::Reference,
    settings: &slung::DesignSettings,
) {
    let Some(eq) = reference.equilibrium() else { return };
    if !kind.is_feedback() {
        return;
    }
    if let Ok(c) = slung::loopcheck::check_loop(kind, team, eq, settings, false)
        && !c.stable
    {
        let blocks: Vec<&str> = c.mode.blocks.iter().map(|(b, _)| b.as_str()).collect();
        eprintln!(
            "warning: {what}: the loop check finds {kind} UNSTABLE in this loop (spectral radius {:.4}; its least stable mode, {:.1} Hz, moves {}); `slung check-loop` gives the margins",
            c.spectral_radius,
            c.mode.frequency,
            blocks.join(", ")
        );
    }
}

/// `--env FILE` and `--margin M`: the environment a plan, a collocation or a run is
/// checked against (MODEL.md "Obstacles, clearance and tasks").
#[derive(clap::Args, Clone, Debug)]
pub struct WorldArgs {
    /// Environment TOML (MODEL.md "Obstacles, clearance and tasks"): every sample is
    /// checked against it, the CSV gains a `clearance` column, and the tightest pair is
    /// printed.
    #[arg(long = "env")]
    pub env: Option<InFile>,
    /// With --env: the least clearance allowed (m, default 0).
    #[arg(long)]
    pub margin: Option<f64>,
}

impl WorldArgs {
    /// The environment and margin, if `--env` was given; `--margin` alone is refused.
    pub fn load(&self) -> Result<Option<(slung::world::Environment, f64)>> {
        let Some(file) = &self.env else {
            if self.margin.is_some() {
                bail!("--margin is the clearance kept from an environment: give --env FILE too");
            }
            return Ok(None);
        };
        let margin = self.margin.unwrap_or(0.0);
        if !(margin.is_finite() && (0.0..=10.0).contains(&margin)) {
            bail!("--margin must be a clearance from 0 to 10 m, got {}", Num(margin));
        }
        Ok(Some((environment(file)?, margin)))
    }
}

/// The task file `--task` names (MODEL.md "Obstacles, clearance and tasks").
pub fn task(file: &InFile) -> Result<slung::world::Task> {
    slung::world::Task::open(file.path()).with_context(|| format!("--task {file}"))
}

/// What `--task` gives a run: the team, the environment and margin (none when the
/// task names no environment), the start's rest state, and the scenario's flight.
pub struct TaskRun {
    pub team: Team,
    pub world: Option<(slung::world::Environment, f64)>,
    pub start: slung::equilibrium::Equilibrium,
    pub flight: Option<slung::model::FlightSpec>,
}

/// The flight conditions of a task's scenario (its `[flight]` table), if any.
pub fn task_flight(task: &TaskRun, team: &Team) -> Result<Option<slung::flight::Flight>> {
    task.flight
        .as_ref()
        .map(|spec| slung::flight::Flight::new(spec, team).context("--task: its scenario's [flight]"))
        .transpose()
}

/// `--task` read for a run, if given.
pub fn task_run(file: Option<&InFile>) -> Result<Option<TaskRun>> {
    let Some(file) = file else { return Ok(None) };
    let t = task(file)?;
    Ok(Some(TaskRun {
        world: (!t.environment.is_empty()).then(|| (t.environment.clone(), t.margin)),
        team: t.team,
        start: t.start,
        flight: t.flight,
    }))
}

/// The environment file `--env` names.
pub fn environment(file: &InFile) -> Result<slung::world::Environment> {
    let text = read_text("--env", file.path(), MAX_TEXT_BYTES)?;
    slung::world::Environment::parse(&text).with_context(|| format!("--env {file}"))
}

/// The tightest pair as the JSON summaries give it.
pub fn clearance_json(tightest: Option<&slung::world::Tightest>, margin: f64) -> serde_json::Value {
    match tightest {
        Some(t) => serde_json::json!({
            "least": t.clearance.value,
            "t": t.t,
            "body": t.clearance.body.to_string(),
            "other": t.clearance.other.to_string(),
            "margin": margin,
            "below_margin": t.clearance.value < margin,
        }),
        None => serde_json::json!({ "least": null, "margin": margin }),
    }
}
