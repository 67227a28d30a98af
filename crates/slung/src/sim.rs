//! Closed-loop simulation: a [`Controller`] drives the team through the hybrid
//! dynamics; the run is sampled at a fixed rate into a [`Trace`] with every cable
//! switch logged.
//!
//! ```
//! use slung::{sim::{simulate, SimSettings}, Team};
//! let team = Team::open("paper3").unwrap();
//! let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let settings = SimSettings { t_final: 1.0, ..SimSettings::default() };
//! let trace = simulate(&team, &eq.hover(), &eq.state, &settings, None).unwrap();
//! assert_eq!(trace.len(), 101); // samples at 0, 0.01, ..., 1.0
//! assert!(trace.switches.is_empty());
//! ```

use crate::control::{Controller, saturate};
use crate::dynamics::{CableModes, Layout, StateError};
use crate::model::Team;
use crate::numfmt::Num;
use crate::ode::{HybridOde, Integrator, OdeError, OdeStats, Solver, Switch};
use crate::world::Environment;
use crate::world::check::{Contact, Tightest, check_run};
use std::io::Write;
use std::time::Instant;

/// Settings of a simulation run.
#[derive(Clone, Debug, PartialEq)]
pub struct SimSettings {
    /// Final time (s), from t = 0 (default 10).
    pub t_final: f64,
    /// Integrator (default adaptive, rtol = atol = 1e-8).
    pub integrator: Integrator,
    /// Output sample interval (s, default 0.01). Samples fall at `k * sample_dt` and
    /// at `t_final`; the integrators step exactly onto them.
    pub sample_dt: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            t_final: 10.0,
            integrator: Integrator::default(),
            sample_dt: 0.01,
        }
    }
}

/// A cable's new state at a switch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CableState {
    /// `len <= L`: no tension.
    Slack,
    /// `len > L`.
    Taut,
}

/// One logged cable switch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CableSwitch {
    /// Time (s).
    pub t: f64,
    /// How well `t` is known (s): see [`Switch::uncertainty`].
    pub uncertainty: f64,
    /// Cable (= quadrotor) index.
    pub cable: usize,
    /// The state it switched to.
    pub to: CableState,
}

/// Counters and timing of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SimStats {
    /// Integrator counters.
    pub ode: OdeStats,
    /// Fraction of (rotor, sample) pairs whose commanded thrust sat at a limit, 0 or
    /// `u_max` (clamped there by the controller itself or by the simulator).
    pub saturated_fraction: f64,
    /// Wall-clock time of the integration (s).
    pub wall_time: f64,
}

/// A sampled run: MODEL.md's trajectory rows plus the switch log.
#[derive(Clone, Debug)]
pub struct Trace {
    /// Layout of the team that produced it.
    pub layout: Layout,
    /// Sample times (s).
    pub times: Vec<f64>,
    /// States, row-major: sample `k` is `states[k * d..]` with `d` the layout's state length.
    pub states: Vec<f64>,
    /// Saturated rotor thrusts applied at each sample, row-major (4n per sample).
    pub inputs: Vec<f64>,
    /// Cable tensions at each sample, row-major (n per sample).
    pub tensions: Vec<f64>,
    /// Every cable switch, in time order.
    pub switches: Vec<CableSwitch>,
    /// Counters.
    pub stats: SimStats,
    /// Rotor commands at each sample (4n per sample) when they differ from the thrusts
    /// given (a flight with motor lag or faults, [`crate::flight`]); empty otherwise.
    pub commands: Vec<f64>,
    /// Faults injected during the run, in time order.
    pub faults: Vec<FaultRecord>,
    /// The least clearance at each sample, when the run was checked against an
    /// environment ([`Trace::check_world`]); empty otherwise.
    pub clearance: Vec<f64>,
    /// The tightest pair of the run in that environment.
    pub tightest: Option<Tightest>,
    /// Each pair's first contact in that environment, in time order (the model has no
    /// contact forces: the physics is unchanged).
    pub contacts: Vec<Contact>,
    /// What the estimator did, in a flight with sensors ([`crate::estimate`]).
    pub estimation: Option<EstimateLog>,
}

/// A normalised innovation squared of one filter update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NisRecord {
    /// When the measurement was taken (s).
    pub t: f64,
    /// The filter: a quadrotor's index, or `n` for the load's.
    pub filter: usize,
    /// `fix` (a quadrotor's or the load's position fix) or `cable` (a taut cable's
    /// geometry).
    pub kind: &'static str,
    /// `r^T S^-1 r`.
    pub nis: f64,
    /// Its degrees of freedom.
    pub dof: usize,
}

/// A sensor's measurement, as `--log-sensors` writes it.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    /// When it was taken (s).
    pub t: f64,
    /// `imu` (accelerometer x y z, gyroscope x y z), `mocap` (position, quaternion w x
    /// y z), `gnss` (position, velocity), `load_fix` (position), `cable_direction`
    /// (unit vector from the load), `tension` (N).
    pub sensor: &'static str,
    /// The quadrotor (or cable); `None` for the load's fix.
    pub quad: Option<usize>,
    /// Its values.
    pub values: Vec<f64>,
}

/// The header of a sensor log: time, sensor, quadrotor, then up to seven values.
pub const SENSOR_LOG_HEADER: &str = "t,sensor,quad,v0,v1,v2,v3,v4,v5,v6";

/// What the estimator of a flight with sensors did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EstimateLog {
    /// The estimate the controller could read at each sample (a state vector each).
    pub estimates: Vec<f64>,
    /// Three standard deviations of every error-state entry at each sample (`12 n + 6`
    /// each, MODEL.md's error-state order).
    pub sigma3: Vec<f64>,
    /// The load's filter's wind estimate at each sample (m/s; zero without drag).
    pub wind: Vec<[f64; 3]>,
    /// Each filter's NEES at each sample (`n + 1` each: the quadrotors' with 15 degrees
    /// of freedom, then the load's with 6).
    pub nees: Vec<f64>,
    /// Every update's NIS, in time order.
    pub nis: Vec<NisRecord>,
    /// Updates the estimator refused as outliers (their NIS beyond its gate).
    pub refused: usize,
    /// Every measurement, when the sensors were logged.
    pub measurements: Vec<Measurement>,
    /// Per quadrotor at the end of the run: the true accelerometer and gyroscope
    /// biases, then their estimates (`[b_a, b_g, b_a estimated, b_g estimated]`).
    pub final_biases: Vec<[[f64; 3]; 4]>,
}

impl EstimateLog {
    /// The sensor log as CSV ([`SENSOR_LOG_HEADER`]).
    pub fn write_sensor_log(&self, w: impl Write) -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(w);
        writeln!(w, "{SENSOR_LOG_HEADER}")?;
        for m in &self.measurements {
            write!(w, "{},{},", Num(m.t), m.sensor)?;
            if let Some(q) = m.quad {
                write!(w, "{q}")?;
            }
            for k in 0..7 {
                match m.values.get(k) {
                    Some(v) => write!(w, ",{}", Num(*v))?,
                    None => write!(w, ",")?,
                }
            }
            writeln!(w)?;
        }
        w.flush()
    }
}

pub use crate::world::CLEARANCE_COLUMN;

/// Names of the error-state entries as CSV columns: per quadrotor `x y z ex ey ez vx vy
/// vz wx wy wz`, then the load's (`x y z vx vy vz`, a rigid load as a quadrotor).
pub fn error_names(lay: Layout) -> Vec<String> {
    const Q: [&str; 12] = [
        "x", "y", "z", "ex", "ey", "ez", "vx", "vy", "vz", "wx", "wy", "wz",
    ];
    let mut names: Vec<String> = (0..lay.n())
        .flat_map(|i| Q.iter().map(move |c| format!("quad{i}.{c}")))
        .collect();
    if lay.load_quaternion().is_some() {
        names.extend(Q.iter().map(|c| format!("load.{c}")));
    } else {
        names.extend(
            ["x", "y", "z", "vx", "vy", "vz"]
                .iter()
                .map(|c| format!("load.{c}")),
        );
    }
    names
}

/// The trajectory CSV column a run with faults adds: how many faults have happened by
/// each sample (so a reader finds their times without the summary).
pub const FAULT_COLUMN: &str = "fault_count";

/// A fault as it happened in a run.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultRecord {
    /// Time (s).
    pub t: f64,
    /// What failed, e.g. `cable 2 broke` or `quad1 rotor 3 at efficiency 0.5`.
    pub what: String,
}

impl SimSettings {
    /// Checks the settings for a team and returns the number of samples: a finite,
    /// non-negative `t_final`, a positive `sample_dt`, at most
    /// [`limits::MAX_SAMPLES`](crate::limits::MAX_SAMPLES) samples holding at most
    /// [`limits::MAX_VALUES`](crate::limits::MAX_VALUES) values, valid integrator
    /// settings, and for RK4 a step no longer than the sample interval (the steps land
    /// on every sample, so a longer one could not be kept) and at most
    /// [`limits::MAX_STEPS`](crate::limits::MAX_STEPS) steps in all.
    pub fn check(&self, team: &Team) -> Result<usize, SimError> {
        use crate::limits::{MAX_SAMPLES, MAX_STEPS, MAX_VALUES, check, count};
        let bad = |field, reason: String| Err(SimError::Settings { field, reason });
        if !(self.t_final.is_finite() && self.t_final >= 0.0) {
            return bad(
                "t_final",
                format!("is {}; give a finite, non-negative time (s)", Num(self.t_final)),
            );
        }
        if !(self.sample_dt.is_finite() && self.sample_dt > 0.0) {
            return bad(
                "sample_dt",
                format!(
                    "is {}; give a positive interval such as 0.01 s",
                    Num(self.sample_dt)
                ),
            );
        }
        self.integrator.validate().map_err(SimError::Integrator)?;
        let lay = team.layout();
        let what = || {
            format!(
                "sample_dt = {} s over t_final = {} s",
                Num(self.sample_dt),
                Num(self.t_final)
            )
        };
        let samples = count(self.t_final, self.sample_dt);
        let too_large = |e: crate::limits::TooLarge| SimError::Settings {
            field: "sample_dt",
            reason: format!("{e}: use a longer interval or a shorter run"),
        };
        check(what(), samples, MAX_SAMPLES, "samples").map_err(too_large)?;
        let row = (1 + lay.state_len() + lay.input_len() + lay.n()) as f64;
        check(
            format!("{} ({} values each)", what(), row),
            samples * row,
            MAX_VALUES,
            "values",
        )
        .map_err(too_large)?;
        if let Integrator::Rk4 { dt } = self.integrator {
            if dt > self.sample_dt * (1.0 + 1e-12) {
                return bad(
                    "dt",
                    format!(
                        "is {} s, longer than the sample interval {} s; RK4 steps land on every sample, so give a step of at most {} s (or a longer sample interval)",
                        Num(dt),
                        Num(self.sample_dt),
                        Num(self.sample_dt)
                    ),
                );
            }
            let steps = (self.t_final / dt).ceil() + samples;
            check(
                format!("dt = {} s over t_final = {} s", Num(dt), Num(self.t_final)),
                steps,
                MAX_STEPS,
                "steps",
            )
            .map_err(|e| SimError::Settings {
                field: "dt",
                reason: format!("{e}: use a longer step or a shorter run"),
            })?;
        }
        Ok(samples as usize)
    }
}

/// Why a simulation stopped.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A setting or argument breaks a rule.
    #[error("invalid simulation setting `{field}`: {reason}")]
    Settings {
        /// The setting.
        field: &'static str,
        /// The rule and a fix.
        reason: String,
    },
    /// The start state is not one a team could be in.
    #[error("the start state is refused: {reason}")]
    Start {
        /// What is wrong with it.
        reason: StateError,
    },
    /// The state grew beyond any physical magnitude: the run has diverged.
    #[error("the run diverged at t = {} s: {reason}", Num(*t))]
    Diverged {
        /// Time of the sample (s).
        t: f64,
        /// The block and its magnitude.
        reason: StateError,
    },
    /// The state went NaN or infinite.
    #[error("the state became non-finite at t = {} s in {block}", Num(*t))]
    NonFinite {
        /// Time (s).
        t: f64,
        /// The state block, e.g. `quad1.angular_velocity`.
        block: String,
    },
    /// The controller returned NaN or an infinite thrust.
    #[error("the controller returned a non-finite thrust at t = {} s for quad{quad}.u{rotor}", Num(*t))]
    ControllerNonFinite {
        /// Time (s).
        t: f64,
        /// Quadrotor.
        quad: usize,
        /// Rotor.
        rotor: usize,
    },
    /// The integrator failed.
    #[error(transparent)]
    Integrator(OdeError),
    /// The caller stopped the run (its `go_on` returned false).
    #[error("the run was interrupted at t = {} s", Num(*t))]
    Interrupted {
        /// Time of the last sample (s).
        t: f64,
    },
}

struct ClosedLoop<'a, C: ?Sized> {
    team: &'a Team,
    controller: &'a C,
    u: Vec<f64>,
    /// `u_max` of every rotor, in the input layout.
    u_max: Vec<f64>,
    bad_input: Option<(f64, usize)>,
}

impl<C: Controller + ?Sized> HybridOde for ClosedLoop<'_, C> {
    fn dim(&self) -> usize {
        self.team.layout().state_len()
    }
    fn num_guards(&self) -> usize {
        self.team.n()
    }
    #[inline]
    fn rhs(&mut self, t: f64, y: &[f64], modes: Option<&[bool]>, dy: &mut [f64]) {
        self.controller.control(t, y, &mut self.u);
        // Saturate to [0, u_max] (as `saturate`, without counting), noting the first
        // non-finite thrust: the run stops with it after this step.
        let mut finite = true;
        for (v, m) in self.u.iter_mut().zip(&self.u_max) {
            finite &= v.is_finite();
            *v = v.max(0.0).min(*m);
        }
        if !finite && self.bad_input.is_none() {
            self.controller.control(t, y, &mut self.u);
            self.bad_input = self.u.iter().position(|v| !v.is_finite()).map(|k| (t, k));
        }
        let modes = modes.map_or(CableModes::Geometric, CableModes::Fixed);
        self.team.f_modes(y, &self.u, modes, dy);
    }
    /// `|x_i - x_L|^2 - L_i^2`: the sign and the root of `len_i - L_i`, without a
    /// square root.
    #[inline]
    fn guard(&self, i: usize, y: &[f64]) -> f64 {
        cable_guard(self.team, i, y)
    }
    fn project(&self, y: &mut [f64]) {
        self.team.layout().normalize_quaternions(y);
    }
}

/// `|x_i - a_i|^2 - L_i^2` of cable `i` (`a_i` its anchor on the load): the sign and
/// the root of `len_i - L_i`, without a square root.
#[inline]
pub(crate) fn cable_guard(team: &Team, i: usize, y: &[f64]) -> f64 {
    let lay = team.layout();
    let p = &y[lay.quad_position(i)];
    let anchor;
    let l = if lay.load_quaternion().is_some() {
        anchor = team.anchor(y, i).0;
        &anchor[..]
    } else {
        &y[lay.load_position()]
    };
    let d = [p[0] - l[0], p[1] - l[1], p[2] - l[2]];
    let len = team.cables[i].length;
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2] - len * len
}

/// Simulates the closed loop `dx/dt = f(x, sat(k(t, x)))` from `x0` at t = 0.
///
/// The controller is evaluated at every right-hand-side evaluation and its output
/// clamped to `[0, u_max]`. `progress`, when given, is called with the simulated time
/// at every sample. Fails with [`SimError`] on bad settings, a wrong state length, a
/// non-finite state or thrust (naming the time and block), or an integrator failure.
pub fn simulate<C: Controller + ?Sized>(
    team: &Team,
    controller: &C,
    x0: &[f64],
    settings: &SimSettings,
    mut progress: Option<&mut dyn FnMut(f64)>,
) -> Result<Trace, SimError> {
    match progress.as_mut() {
        Some(p) => simulate_until(
            team,
            controller,
            x0,
            settings,
            Some(&mut |t| {
                p(t);
                true
            }),
        ),
        None => simulate_until(team, controller, x0, settings, None),
    }
}

/// [`simulate`] that can be stopped: `go_on`, when given, is called with the simulated
/// time at every sample, and the run ends with [`SimError::Interrupted`] when it returns
/// false (a binding checks for Ctrl-C there).
pub fn simulate_until<C: Controller + ?Sized>(
    team: &Team,
    controller: &C,
    x0: &[f64],
    settings: &SimSettings,
    mut progress: Option<&mut dyn FnMut(f64) -> bool>,
) -> Result<Trace, SimError> {
    let lay = team.layout();
    let samples = settings.check(team)?;
    lay.check_state(x0).map_err(|reason| SimError::Start { reason })?;
    let mut x0 = x0.to_vec();
    lay.normalize_quaternions(&mut x0);
    let mut sys = ClosedLoop {
        team,
        controller,
        u: vec![0.0; lay.input_len()],
        u_max: team.rotor_limits(),
        bad_input: None,
    };
    let mut solver =
        Solver::new(settings.integrator.clone(), &sys, 0.0, &x0).map_err(|e| ode_error(lay, e))?;
    let mut trace = Trace {
        layout: lay,
        times: Vec::with_capacity(samples),
        states: Vec::with_capacity(samples * lay.state_len()),
        inputs: Vec::with_capacity(samples * lay.input_len()),
        tensions: Vec::with_capacity(samples * lay.n()),
        switches: Vec::new(),
        stats: SimStats::default(),
        commands: Vec::new(),
        faults: Vec::new(),
        clearance: Vec::new(),
        tightest: None,
        contacts: Vec::new(),
        estimation: None,
    };
    let mut switches: Vec<Switch> = Vec::new();
    let mut saturated = 0usize;
    let mut tension = vec![0.0; lay.n()];
    let start = Instant::now();
    for k in 0..samples {
        let t = if k + 1 == samples {
            settings.t_final
        } else {
            k as f64 * settings.sample_dt
        };
        let result = solver.advance(&mut sys, t, &mut switches);
        if let Some((t, index)) = sys.bad_input {
            return Err(SimError::ControllerNonFinite {
                t,
                quad: index / 4,
                rotor: index % 4,
            });
        }
        result.map_err(|e| ode_error(lay, e))?;
        let x = solver.y();
        if let Err(reason) = lay.check_magnitudes(x) {
            return Err(SimError::Diverged { t, reason });
        }
        controller.control(t, x, &mut sys.u);
        saturated += saturate(team, &mut sys.u);
        team.tensions_into(x, &mut tension);
        trace.times.push(t);
        trace.states.extend_from_slice(x);
        trace.inputs.extend_from_slice(&sys.u);
        trace.tensions.extend_from_slice(&tension);
        if let Some(p) = progress.as_mut()
            && !p(t)
        {
            return Err(SimError::Interrupted { t });
        }
        if crate::limits::interrupted() {
            return Err(SimError::Interrupted { t });
        }
    }
    trace.stats = SimStats {
        ode: solver.stats(),
        saturated_fraction: saturated as f64 / (samples * lay.input_len()) as f64,
        wall_time: start.elapsed().as_secs_f64(),
    };
    trace.switches = cable_switches(&switches);
    Ok(trace)
}

/// An integrator error as a simulation error, naming the state block of a non-finite
/// entry (entries past the team's state: the rotor thrusts of a flight's motor lag).
pub(crate) fn ode_error(lay: Layout, e: OdeError) -> SimError {
    match e {
        OdeError::NonFinite { t, index } if index < lay.state_len() => SimError::NonFinite {
            t,
            block: lay.block_name(index),
        },
        OdeError::NonFinite { t, index } => SimError::NonFinite {
            t,
            block: format!("rotor thrust {}", index - lay.state_len()),
        },
        e => SimError::Integrator(e),
    }
}

/// The integrator's guard switches as the log of cable switches.
pub(crate) fn cable_switches(switches: &[Switch]) -> Vec<CableSwitch> {
    switches
        .iter()
        .map(|s| CableSwitch {
            t: s.t,
            uncertainty: s.uncertainty,
            cable: s.guard,
            to: if s.on { CableState::Taut } else { CableState::Slack },
        })
        .collect()
}

impl Trace {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.times.len()
    }
    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }
    /// State at sample `k`.
    pub fn state(&self, k: usize) -> &[f64] {
        let d = self.layout.state_len();
        &self.states[k * d..(k + 1) * d]
    }
    /// Rotor thrusts at sample `k`.
    pub fn input(&self, k: usize) -> &[f64] {
        let d = self.layout.input_len();
        &self.inputs[k * d..(k + 1) * d]
    }
    /// Tensions at sample `k`.
    pub fn tension(&self, k: usize) -> &[f64] {
        let n = self.layout.n();
        &self.tensions[k * n..(k + 1) * n]
    }
    /// The final state.
    pub fn final_state(&self) -> &[f64] {
        self.state(self.len() - 1)
    }

    /// Energy drift of the run: `max_k |E_k - E_0|` over the samples, divided by the
    /// largest kinetic plus elastic energy seen (the energy that moves around; the
    /// gravitational part depends on where `z = 0` is). Meaningful when the energy is
    /// conserved: undamped cables and zero thrust.
    pub fn relative_energy_drift(&self, team: &Team) -> f64 {
        let e0 = team.energy(self.state(0));
        let (mut drift, mut scale) = (0.0f64, 0.0f64);
        for k in 0..self.len() {
            let p = team.energy_parts(self.state(k));
            drift = drift.max((p.total() - e0).abs());
            scale = scale.max(p.kinetic + p.elastic);
        }
        if scale > 0.0 { drift / scale } else { drift }
    }

    /// Rotor commands at sample `k`, when the run recorded them.
    pub fn command(&self, k: usize) -> Option<&[f64]> {
        let d = self.layout.input_len();
        self.commands.get(k * d..(k + 1) * d)
    }

    /// MODEL.md's CSV header: `t`, the state, the inputs, then `cable{i}.tension`, and
    /// `quad{i}.cmd{j}` when the run recorded commands.
    pub fn csv_header(&self) -> Vec<String> {
        let mut h = crate::io::trajectory_header(self.layout);
        if !self.commands.is_empty() {
            h.extend((0..self.layout.n()).flat_map(|i| (0..4).map(move |j| format!("quad{i}.cmd{j}"))));
        }
        if !self.faults.is_empty() {
            h.push(FAULT_COLUMN.to_string());
        }
        if !self.clearance.is_empty() {
            h.push(CLEARANCE_COLUMN.to_string());
        }
        if self.estimation.is_some() {
            let lay = self.layout;
            h.extend(lay.state_names().iter().map(|c| format!("est.{c}")));
            h.extend(error_names(lay).iter().map(|c| format!("sigma3.{c}")));
        }
        h
    }

    /// Checks the run against an environment: the least clearance at every sample, the
    /// tightest pair, and each pair's first contact.
    pub fn check_world(&mut self, team: &Team, env: &Environment) {
        let c = check_run(team, env, &self.times, &self.states);
        self.clearance = c.least;
        self.tightest = c.tightest;
        self.contacts = c.contacts;
    }

    /// Writes the trace as MODEL.md's trajectory CSV. Numbers are written in their
    /// shortest round-trip form ([`Num`]: scientific when very large or small), so
    /// reading them back gives the same `f64`s.
    pub fn write_csv(&self, w: impl Write) -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(w);
        writeln!(w, "{}", self.csv_header().join(","))?;
        for k in 0..self.len() {
            write!(w, "{}", Num(self.times[k]))?;
            let cmd = self.command(k).unwrap_or(&[]);
            for v in self
                .state(k)
                .iter()
                .chain(self.input(k))
                .chain(self.tension(k))
                .chain(cmd)
            {
                write!(w, ",{}", Num(*v))?;
            }
            if !self.faults.is_empty() {
                let t = self.times[k];
                write!(w, ",{}", self.faults.iter().filter(|f| f.t <= t).count())?;
            }
            if let Some(c) = self.clearance.get(k) {
                write!(w, ",{}", Num(*c))?;
            }
            if let Some(e) = &self.estimation {
                let (d, m) = (self.layout.state_len(), self.layout.error_len());
                for v in e.estimates[k * d..(k + 1) * d]
                    .iter()
                    .chain(&e.sigma3[k * m..(k + 1) * m])
                {
                    write!(w, ",{}", Num(*v))?;
                }
            }
            writeln!(w)?;
        }
        w.flush()
    }
}
