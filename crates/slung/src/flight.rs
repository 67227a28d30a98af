//! Flight conditions (MODEL.md "Flight conditions"): the controller sampled at its
//! rate with its thrusts held in between, a measurement delay, seeded measurement
//! noise, rotors that lag their commands, wind with gusts and drag, and faults at
//! given times. [`fly`] runs the closed loop under a [`Flight`]; with an ideal flight
//! it is still a different code path from [`crate::sim::simulate`], which stays the
//! ideal simulator bit for bit.
//!
//! ```
//! use slung::{flight::{fly, Flight}, model::FlightFile, sim::SimSettings, Team};
//! let team = Team::open("paper3").unwrap();
//! let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let spec = FlightFile::parse("[flight]\ncontrol_rate = 100.0\nmotor_time_constant = 0.02\n").unwrap();
//! let flight = Flight::new(&spec, &team).unwrap();
//! let settings = SimSettings { t_final: 0.5, ..SimSettings::default() };
//! let trace = fly(&team, &eq.hover(), &eq.state, &settings, &flight, None).unwrap();
//! assert_eq!(trace.commands.len(), trace.inputs.len()); // quad{i}.cmd{j} beside quad{i}.u{j}
//! ```
//!
//! The loop, instant by instant: every sample, control instant `k / control_rate`,
//! measurement instant `k / control_rate - latency`, gust knot and fault time is a stop
//! of the integrator, so each interval between stops has a smooth right-hand side and
//! the adaptive integrator keeps its accuracy. At a stop, in this order: faults take
//! effect, the gusts move to their next knot, due measurements are taken (the true
//! state with noise, queued), and the controller runs on the oldest queued measurement;
//! its saturated command is then held until the next control instant. A measurement
//! instant before `t = 0` is taken at `t = 0`.

use crate::control::{Controller, saturate};
use crate::dynamics::{CableModes, Layout};
use crate::math::{SplitMix64, quat_exp, quat_mul};
use crate::model::{FlightSpec, ScenarioError, Team, invalid};
use crate::numfmt::Num;
use crate::ode::{HybridOde, Solver, Switch};
use crate::sim::{
    FaultRecord, SimError, SimSettings, SimStats, Trace, cable_guard, cable_switches, ode_error,
};
use std::collections::VecDeque;
use std::time::Instant;

/// Spacing of the gusts' knots (s): the Ornstein-Uhlenbeck process is drawn exactly at
/// `k * GUST_STEP` and interpolated linearly in between, so the wind is continuous and
/// the same for every control rate.
pub const GUST_STEP: f64 = 0.01;
/// The fastest control rate accepted (Hz).
pub const MAX_CONTROL_RATE: f64 = 1e5;
/// The shortest motor time constant accepted (s): as the fastest cable mode, it
/// bounds the adaptive integrator's work per second.
pub const MIN_MOTOR_TIME_CONSTANT: f64 = 1e-4;
/// The longest latency accepted (s).
pub const MAX_LATENCY: f64 = 10.0;

/// Standard deviations of the white Gaussian measurement noise (0: none).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Noise {
    /// m, on every quadrotor's and the load's position.
    pub position: f64,
    /// rad, a rotation vector applied in the body frame (quadrotors, a rigid load).
    pub attitude: f64,
    /// m/s.
    pub velocity: f64,
    /// rad/s, body rates (quadrotors, a rigid load).
    pub rate: f64,
}

/// Wind: a mean plus per-axis Ornstein-Uhlenbeck gusts, and quadratic drag
/// `-c |v - w| (v - w)` on every quadrotor and on the load.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Wind {
    /// m/s, world frame.
    pub mean: [f64; 3],
    /// m/s: each axis's stationary standard deviation.
    pub gust: f64,
    /// s: the gusts' correlation time.
    pub gust_time: f64,
    /// N s^2/m^2, on each quadrotor.
    pub quadrotor_drag: f64,
    /// N s^2/m^2, on the load.
    pub load_drag: f64,
}

/// What fails.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaultKind {
    /// Rotor `rotor` of quadrotor `quad` gives `efficiency` times its command.
    Rotor {
        /// Quadrotor.
        quad: usize,
        /// Rotor, 0..3.
        rotor: usize,
        /// In [0, 1].
        efficiency: f64,
    },
    /// Cable `cable` breaks: no tension from then on.
    Cable {
        /// Cable (= quadrotor) index.
        cable: usize,
    },
    /// Every rotor of quadrotor `quad` stops.
    Quadrotor {
        /// Quadrotor.
        quad: usize,
    },
}

/// A fault at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fault {
    /// s.
    pub t: f64,
    /// What fails.
    pub kind: FaultKind,
}

impl Fault {
    fn describe(&self) -> String {
        match self.kind {
            FaultKind::Rotor {
                quad,
                rotor,
                efficiency,
            } => format!("quad{quad} rotor {rotor} at efficiency {}", Num(efficiency)),
            FaultKind::Cable { cable } => format!("cable {cable} broke"),
            FaultKind::Quadrotor { quad } => format!("quad{quad} stopped"),
        }
    }
}

/// Validated flight conditions. `Flight::default()` is the ideal flight.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Flight {
    /// Hz; `None`: the controller is a continuous-time law.
    pub control_rate: Option<f64>,
    /// s (needs a control rate when positive).
    pub latency: f64,
    /// s; `None`: rotors give their command at once.
    pub motor_time_constant: Option<f64>,
    /// Seed of the noise and the gusts.
    pub seed: u64,
    /// Measurement noise (needs a control rate when any is positive).
    pub noise: Noise,
    /// Wind.
    pub wind: Wind,
    /// Faults in time order.
    pub faults: Vec<Fault>,
}

fn finite_in(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, ScenarioError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(invalid(
            field,
            format!("is {}; give a value in [{}, {}] {unit}", Num(v), Num(lo), Num(hi)),
        ))
    }
}

impl Flight {
    /// Checks `[flight]` for a team of `team.n()` quadrotors. Every rule names its key:
    /// a positive, finite control rate of at most [`MAX_CONTROL_RATE`]; latency and
    /// noise only with a control rate (a continuous-time law has no sampling instant to
    /// delay or corrupt); a motor time constant of at least
    /// [`MIN_MOTOR_TIME_CONSTANT`]; a gust with its correlation time; faults in time
    /// order, with indices in range and an efficiency in [0, 1] for rotor faults only.
    pub fn new(spec: &FlightSpec, team: &Team) -> Result<Self, ScenarioError> {
        let n = team.n();
        let control_rate = spec
            .control_rate
            .map(|r| {
                finite_in("flight.control_rate", r, 0.0, MAX_CONTROL_RATE, "Hz")?;
                if r > 0.0 {
                    Ok(r)
                } else {
                    Err(invalid(
                        "flight.control_rate",
                        "is 0; give a rate in Hz such as 200",
                    ))
                }
            })
            .transpose()?;
        let latency = finite_in(
            "flight.latency",
            spec.latency.unwrap_or(0.0),
            0.0,
            MAX_LATENCY,
            "s",
        )?;
        if latency > 0.0 && control_rate.is_none() {
            return Err(invalid(
                "flight.latency",
                "needs `flight.control_rate`: a continuous-time controller has no measurement to delay",
            ));
        }
        let motor_time_constant = spec
            .motor_time_constant
            .map(|tau| {
                finite_in(
                    "flight.motor_time_constant",
                    tau,
                    MIN_MOTOR_TIME_CONSTANT,
                    10.0,
                    "s",
                )
            })
            .transpose()?;
        let seed = match spec.seed {
            None => 0,
            Some(s) if s >= 0 => s as u64,
            Some(s) => {
                return Err(invalid(
                    "flight.seed",
                    format!("is {s}; give a non-negative integer"),
                ));
            }
        };
        let mut noise = Noise::default();
        if let Some(ns) = &spec.noise {
            let f = |field, v: Option<f64>, unit| finite_in(field, v.unwrap_or(0.0), 0.0, 1e3, unit);
            noise = Noise {
                position: f("flight.noise.position", ns.position, "m")?,
                attitude: f("flight.noise.attitude", ns.attitude, "rad")?,
                velocity: f("flight.noise.velocity", ns.velocity, "m/s")?,
                rate: f("flight.noise.rate", ns.rate, "rad/s")?,
            };
            if noise != Noise::default() && control_rate.is_none() {
                return Err(invalid(
                    "flight.noise",
                    "needs `flight.control_rate`: white noise is drawn once per control instant",
                ));
            }
        }
        let mut wind = Wind::default();
        if let Some(ws) = &spec.wind {
            let mean = ws.mean.unwrap_or([0.0; 3]);
            for (k, v) in mean.iter().enumerate() {
                finite_in(&format!("flight.wind.mean[{k}]"), *v, -100.0, 100.0, "m/s")?;
            }
            let gust = finite_in("flight.wind.gust", ws.gust.unwrap_or(0.0), 0.0, 100.0, "m/s")?;
            let gust_time = match ws.gust_time {
                Some(tc) => finite_in("flight.wind.gust_time", tc, GUST_STEP, 1e6, "s")?,
                None if gust > 0.0 => {
                    return Err(invalid(
                        "flight.wind.gust_time",
                        "is missing; a gust needs its correlation time in s, such as 2.0",
                    ));
                }
                None => 1.0,
            };
            wind = Wind {
                mean,
                gust,
                gust_time,
                quadrotor_drag: finite_in(
                    "flight.wind.quadrotor_drag",
                    ws.quadrotor_drag.unwrap_or(0.0),
                    0.0,
                    1e3,
                    "N s^2/m^2",
                )?,
                load_drag: finite_in(
                    "flight.wind.load_drag",
                    ws.load_drag.unwrap_or(0.0),
                    0.0,
                    1e3,
                    "N s^2/m^2",
                )?,
            };
        }
        let mut faults = Vec::with_capacity(spec.fault.len());
        for (k, f) in spec.fault.iter().enumerate() {
            let key = |name: &str| format!("flight.fault[{k}].{name}");
            let t = finite_in(&key("t"), f.t, 0.0, 1e9, "s")?;
            if let Some(prev) = faults.last().map(|p: &Fault| p.t)
                && t < prev
            {
                return Err(invalid(
                    key("t"),
                    format!(
                        "is {} s, before the previous fault's {} s; list faults in time order",
                        Num(t),
                        Num(prev)
                    ),
                ));
            }
            let quad = usize::try_from(f.quad).ok().filter(|q| *q < n).ok_or_else(|| {
                invalid(
                    key("quad"),
                    format!("is {}; give an index from 0 to {}", f.quad, n - 1),
                )
            })?;
            let only_rotor = |name: &str, given: bool| {
                if given {
                    Err(invalid(
                        key(name),
                        format!("belongs to a \"rotor\" fault, not a \"{}\" one", f.kind),
                    ))
                } else {
                    Ok(())
                }
            };
            let kind = match f.kind.as_str() {
                "rotor" => {
                    let rotor = f
                        .rotor
                        .ok_or_else(|| invalid(key("rotor"), "is missing; give the rotor, 0 to 3"))?;
                    let rotor = usize::try_from(rotor).ok().filter(|r| *r < 4).ok_or_else(|| {
                        invalid(key("rotor"), format!("is {rotor}; give a rotor from 0 to 3"))
                    })?;
                    let e = f.efficiency.ok_or_else(|| {
                        invalid(
                            key("efficiency"),
                            "is missing; give the fraction of its command the rotor gives, in [0, 1]",
                        )
                    })?;
                    FaultKind::Rotor {
                        quad,
                        rotor,
                        efficiency: finite_in(&key("efficiency"), e, 0.0, 1.0, "")?,
                    }
                }
                "cable" | "quadrotor" => {
                    only_rotor("rotor", f.rotor.is_some())?;
                    only_rotor("efficiency", f.efficiency.is_some())?;
                    if f.kind == "cable" {
                        FaultKind::Cable { cable: quad }
                    } else {
                        FaultKind::Quadrotor { quad }
                    }
                }
                other => {
                    return Err(invalid(
                        key("kind"),
                        format!("is \"{other}\"; give \"rotor\", \"cable\" or \"quadrotor\""),
                    ));
                }
            };
            faults.push(Fault { t, kind });
        }
        Ok(Self {
            control_rate,
            latency,
            motor_time_constant,
            seed,
            noise,
            wind,
            faults,
        })
    }

    /// Checks the run's size under these conditions: control instants and gust knots
    /// count as steps, the measurements in flight as stored values.
    pub fn check(&self, team: &Team, settings: &SimSettings) -> Result<(), SimError> {
        use crate::limits::{MAX_STEPS, MAX_VALUES, check};
        let too_large = |field, e: crate::limits::TooLarge| SimError::Settings {
            field,
            reason: format!("{e}: use a slower rate or a shorter run"),
        };
        if let Some(rate) = self.control_rate {
            let what = format!(
                "control_rate = {} Hz over t_final = {} s",
                Num(rate),
                Num(settings.t_final)
            );
            check(what, settings.t_final * rate, MAX_STEPS, "control instants")
                .map_err(|e| too_large("flight.control_rate", e))?;
            let queued = (self.latency * rate + 1.0) * team.layout().state_len() as f64;
            check(
                format!("latency = {} s", Num(self.latency)),
                queued,
                MAX_VALUES,
                "values",
            )
            .map_err(|e| too_large("flight.latency", e))?;
        }
        if self.wind.gust > 0.0 {
            let what = format!(
                "gust knots every {GUST_STEP} s over t_final = {} s",
                Num(settings.t_final)
            );
            check(what, settings.t_final / GUST_STEP, MAX_STEPS, "knots")
                .map_err(|e| too_large("t_final", e))?;
        }
        for f in &self.faults {
            let i = match f.kind {
                FaultKind::Rotor { quad, .. } | FaultKind::Quadrotor { quad } => quad,
                FaultKind::Cable { cable } => cable,
            };
            if i >= team.n() {
                return Err(SimError::Settings {
                    field: "flight.fault",
                    reason: format!("names quadrotor {i}, but the team has {}", team.n()),
                });
            }
        }
        Ok(())
    }
}

/// Independent random streams: one per measured quantity and one for the gusts, so
/// that noise on one quantity never changes another's samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stream {
    /// Position noise.
    Position = 0,
    /// Attitude noise.
    Attitude = 1,
    /// Velocity noise.
    Velocity = 2,
    /// Rate noise.
    Rate = 3,
    /// Gusts.
    Gust = 4,
}

impl Stream {
    /// The stream's generator for a seed.
    pub fn rng(self, seed: u64) -> SplitMix64 {
        SplitMix64(SplitMix64(seed ^ ((self as u64 + 1) << 56)).next_u64())
    }
}

/// A standard normal draw (Box-Muller, one value per two uniforms).
pub fn normal(rng: &mut SplitMix64) -> f64 {
    let u1 = 1.0 - rng.unit(); // in (0, 1]
    let u2 = rng.unit();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The gusts: per axis an Ornstein-Uhlenbeck process with stationary standard
/// deviation `gust` and correlation time `gust_time`, drawn exactly at the knots
/// `k * GUST_STEP` (`g_{k+1} = a g_k + gust sqrt(1 - a^2) xi`, `a = exp(-GUST_STEP /
/// gust_time)`, `g_0` from the stationary law) and linear in between.
#[derive(Clone, Debug)]
pub struct Gusts {
    rng: SplitMix64,
    a: f64,
    kick: f64,
    k: u64,
    g0: [f64; 3],
    g1: [f64; 3],
}

impl Gusts {
    /// The gusts of `wind` for a seed.
    pub fn new(wind: &Wind, seed: u64) -> Self {
        let mut rng = Stream::Gust.rng(seed);
        let a = (-GUST_STEP / wind.gust_time).exp();
        let kick = wind.gust * (1.0 - a * a).sqrt();
        let g0 = [0; 3].map(|_| wind.gust * normal(&mut rng));
        let mut g = Self {
            rng,
            a,
            kick,
            k: 0,
            g0,
            g1: g0,
        };
        g.g1 = g.next_knot();
        g
    }
    fn next_knot(&mut self) -> [f64; 3] {
        let (a, kick, g) = (self.a, self.kick, self.g1);
        [0, 1, 2].map(|j| a * g[j] + kick * normal(&mut self.rng))
    }
    /// Moves on to the interval `[k, k + 1] * GUST_STEP` (never back).
    pub fn advance_to(&mut self, k: u64) {
        while self.k < k {
            self.g0 = self.g1;
            self.g1 = self.next_knot();
            self.k += 1;
        }
    }
    /// The gust at `t` within the current interval.
    pub fn at(&self, t: f64) -> [f64; 3] {
        let s = (t / GUST_STEP - self.k as f64).clamp(0.0, 1.0);
        [0, 1, 2].map(|j| self.g0[j] + s * (self.g1[j] - self.g0[j]))
    }
}

/// Adds the noise of `noise` to a team state in place, each quantity from its own
/// stream (bodies in layout order: quadrotors, then the load).
pub fn add_noise(lay: Layout, noise: &Noise, rngs: &mut [SplitMix64; 4], x: &mut [f64]) {
    let n = lay.n();
    let mut bodies_with =
        |sigma: f64, rng: &mut SplitMix64, ranges: &mut dyn Iterator<Item = std::ops::Range<usize>>| {
            if sigma > 0.0 {
                for r in ranges {
                    x[r].iter_mut().for_each(|v| *v += sigma * normal(rng));
                }
            }
        };
    let [rp, ra, rv, rw] = rngs;
    bodies_with(
        noise.position,
        rp,
        &mut (0..n).map(|i| lay.quad_position(i)).chain([lay.load_position()]),
    );
    bodies_with(
        noise.velocity,
        rv,
        &mut (0..n).map(|i| lay.quad_velocity(i)).chain([lay.load_velocity()]),
    );
    bodies_with(
        noise.rate,
        rw,
        &mut (0..n).map(|i| lay.quad_rate(i)).chain(lay.load_rate()),
    );
    if noise.attitude > 0.0 {
        for r in (0..n)
            .map(|i| lay.quad_quaternion(i))
            .chain(lay.load_quaternion())
        {
            let dq = quat_exp([0; 3].map(|_| noise.attitude * normal(ra)));
            let q: [f64; 4] = x[r.clone()].try_into().expect("quaternion block");
            x[r].copy_from_slice(&quat_mul(q, dq));
        }
    }
}

struct FlightLoop<'a, C: ?Sized> {
    team: &'a Team,
    controller: &'a C,
    /// Length of the team's state; the rotor thrusts (with motor lag) follow it.
    d: usize,
    sampled: bool,
    tau: Option<f64>,
    /// The controller's command, saturated to `[0, u_max]` (held when sampled).
    cmd: Vec<f64>,
    /// What each rotor is driven to: its efficiency times `cmd`.
    driven: Vec<f64>,
    efficiency: Vec<f64>,
    broken: Vec<bool>,
    modes: Vec<bool>,
    wind: Wind,
    gusts: Option<Gusts>,
    /// Clamped (rotor, command) pairs, and commands given.
    saturated: usize,
    commands_given: usize,
    bad_input: Option<(f64, usize)>,
}

impl<C: Controller + ?Sized> FlightLoop<'_, C> {
    /// Runs the controller on `x` at `t` and holds its saturated command; `count`: the
    /// command is one of the run's (a control instant or a sample), not a stage's.
    fn command(&mut self, t: f64, x: &[f64], count: bool) {
        self.controller.control(t, x, &mut self.cmd);
        if self.bad_input.is_none() {
            self.bad_input = self.cmd.iter().position(|v| !v.is_finite()).map(|k| (t, k));
        }
        let clamped = saturate(self.team, &mut self.cmd);
        if count {
            self.saturated += clamped;
            self.commands_given += 1;
        }
        self.drive();
    }
    fn drive(&mut self) {
        for ((d, c), e) in self.driven.iter_mut().zip(&self.cmd).zip(&self.efficiency) {
            *d = c * e;
        }
    }
    fn air(&self, t: f64) -> [f64; 3] {
        let g = self.gusts.as_ref().map_or([0.0; 3], |g| g.at(t));
        [0, 1, 2].map(|j| self.wind.mean[j] + g[j])
    }
}

/// Adds `-c |v - w| (v - w) / m` to an acceleration.
fn drag(c: f64, mass: f64, v: &[f64], w: [f64; 3], acc: &mut [f64]) {
    let r = [v[0] - w[0], v[1] - w[1], v[2] - w[2]];
    let s = c * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt() / mass;
    for j in 0..3 {
        acc[j] -= s * r[j];
    }
}

impl<C: Controller + ?Sized> HybridOde for FlightLoop<'_, C> {
    fn dim(&self) -> usize {
        self.d + if self.tau.is_some() { self.cmd.len() } else { 0 }
    }
    fn num_guards(&self) -> usize {
        self.team.n()
    }
    fn rhs(&mut self, t: f64, y: &[f64], modes: Option<&[bool]>, dy: &mut [f64]) {
        let d = self.d;
        let (x, rotors) = y.split_at(d);
        if !self.sampled {
            self.command(t, x, false);
        }
        for i in 0..self.modes.len() {
            let taut = match modes {
                Some(m) => m[i],
                None => cable_guard(self.team, i, x) > 0.0,
            };
            self.modes[i] = taut && !self.broken[i];
        }
        let u = if self.tau.is_some() {
            rotors
        } else {
            &self.driven[..]
        };
        let (dx, drotors) = dy.split_at_mut(d);
        self.team.f_modes(x, u, CableModes::Fixed(&self.modes), dx);
        let lay = self.team.layout();
        if self.wind.quadrotor_drag > 0.0 || self.wind.load_drag > 0.0 {
            let w = self.air(t);
            for (i, q) in self.team.quads().iter().enumerate() {
                let v = lay.quad_velocity(i);
                drag(self.wind.quadrotor_drag, q.mass, &x[v.clone()], w, &mut dx[v]);
            }
            let v = lay.load_velocity();
            drag(
                self.wind.load_drag,
                self.team.load().mass,
                &x[v.clone()],
                w,
                &mut dx[v],
            );
        }
        if let Some(tau) = self.tau {
            for ((dr, r), c) in drotors.iter_mut().zip(rotors).zip(&self.driven) {
                *dr = (c - r) / tau;
            }
        }
    }
    fn guard(&self, i: usize, y: &[f64]) -> f64 {
        if self.broken[i] {
            -1.0
        } else {
            cable_guard(self.team, i, y)
        }
    }
    fn project(&self, y: &mut [f64]) {
        self.team.layout().normalize_quaternions(&mut y[..self.d]);
    }
}

/// Simulates the closed loop under `flight`: `team` is the truth the controller flies
/// (it may have been designed on another team of the same layout, `--truth`).
///
/// Samples, the switch log and errors are as [`crate::sim::simulate`]'s; the trace adds
/// the commands (`Trace::commands`) and the faults. With a control rate the controller
/// sees noisy, delayed measurements at its instants; without one it is called at every
/// right-hand-side evaluation on the exact state, as in `simulate`.
pub fn fly<C: Controller + ?Sized>(
    team: &Team,
    controller: &C,
    x0: &[f64],
    settings: &SimSettings,
    flight: &Flight,
    mut progress: Option<&mut dyn FnMut(f64)>,
) -> Result<Trace, SimError> {
    let lay = team.layout();
    let samples = settings.check(team)?;
    flight.check(team, settings)?;
    lay.check_state(x0).map_err(|reason| SimError::Start { reason })?;
    let (d, m, n) = (lay.state_len(), lay.input_len(), lay.n());
    let mut sys = FlightLoop {
        team,
        controller,
        d,
        sampled: flight.control_rate.is_some(),
        tau: flight.motor_time_constant,
        cmd: vec![0.0; m],
        driven: vec![0.0; m],
        efficiency: vec![1.0; m],
        broken: vec![false; n],
        modes: vec![false; n],
        wind: flight.wind,
        gusts: (flight.wind.gust > 0.0).then(|| Gusts::new(&flight.wind, flight.seed)),
        saturated: 0,
        commands_given: 0,
        bad_input: None,
    };
    let mut rngs =
        [Stream::Position, Stream::Attitude, Stream::Velocity, Stream::Rate].map(|s| s.rng(flight.seed));
    let period = flight.control_rate.map(|r| 1.0 / r);
    let eps = |t: f64| 1e-12 * (1.0 + t.abs());
    let sample_time = |k: usize| {
        if k + 1 == samples {
            settings.t_final
        } else {
            k as f64 * settings.sample_dt
        }
    };
    let control_time = |k: u64| period.map_or(f64::INFINITY, |p| k as f64 * p);
    let measure_time = |k: u64| (control_time(k) - flight.latency).max(0.0);
    let knot_time = |k: u64| {
        if flight.wind.gust > 0.0 {
            k as f64 * GUST_STEP
        } else {
            f64::INFINITY
        }
    };
    let (mut k_sample, mut k_control, mut k_measure, mut k_knot, mut k_fault) =
        (0usize, 0u64, 0u64, 0u64, 0usize);
    let mut queue: VecDeque<Vec<f64>> = VecDeque::new();
    let mut y = x0.to_vec();
    lay.normalize_quaternions(&mut y);
    y.resize(sys.dim(), 0.0);
    let mut solver: Option<Solver> = None;
    let mut switches: Vec<Switch> = Vec::new();
    let mut trace = Trace {
        layout: lay,
        times: Vec::with_capacity(samples),
        states: Vec::with_capacity(samples * d),
        inputs: Vec::with_capacity(samples * m),
        tensions: Vec::with_capacity(samples * n),
        switches: Vec::new(),
        stats: SimStats::default(),
        commands: Vec::with_capacity(samples * m),
        faults: Vec::new(),
    };
    let mut tension = vec![0.0; n];
    let start = Instant::now();
    let mut t = 0.0;
    loop {
        let x: Vec<f64> = solver.as_ref().map_or(&y[..], |s| s.y()).to_vec();
        let mut changed = false;
        while let Some(f) = flight.faults.get(k_fault).filter(|f| f.t <= t + eps(t)) {
            match f.kind {
                FaultKind::Rotor {
                    quad,
                    rotor,
                    efficiency,
                } => sys.efficiency[4 * quad + rotor] = efficiency,
                FaultKind::Cable { cable } => sys.broken[cable] = true,
                FaultKind::Quadrotor { quad } => sys.efficiency[4 * quad..4 * quad + 4].fill(0.0),
            }
            sys.drive();
            trace.faults.push(FaultRecord {
                t,
                what: f.describe(),
            });
            k_fault += 1;
            changed = true;
        }
        while knot_time(k_knot) <= t + eps(t) {
            if let Some(g) = sys.gusts.as_mut() {
                g.advance_to(k_knot);
            }
            k_knot += 1;
        }
        while control_time(k_measure) <= settings.t_final + eps(settings.t_final)
            && measure_time(k_measure) <= t + eps(t)
        {
            let mut z = x[..d].to_vec();
            add_noise(lay, &flight.noise, &mut rngs, &mut z);
            queue.push_back(z);
            k_measure += 1;
        }
        if control_time(k_control) <= t + eps(t) {
            let z = queue
                .pop_front()
                .expect("a control instant's measurement is taken before it");
            sys.command(control_time(k_control), &z, true);
            k_control += 1;
            changed = true;
        }
        if solver.is_none() {
            if !sys.sampled {
                sys.command(0.0, &x[..d], false);
            }
            // Rotors start at their first command.
            if sys.tau.is_some() {
                y[d..].copy_from_slice(&sys.driven);
            }
            solver =
                Some(Solver::new(settings.integrator.clone(), &sys, 0.0, &y).map_err(|e| ode_error(lay, e))?);
            changed = false;
        }
        let s = solver.as_mut().expect("started");
        if let Some((t, index)) = sys.bad_input {
            return Err(SimError::ControllerNonFinite {
                t,
                quad: index / 4,
                rotor: index % 4,
            });
        }
        if changed {
            s.restart(&sys, &mut switches);
        }
        if sample_time(k_sample) <= t + eps(t) {
            let t_s = sample_time(k_sample);
            let x = s.y();
            if let Err(reason) = lay.check_magnitudes(&x[..d]) {
                return Err(SimError::Diverged { t: t_s, reason });
            }
            if !sys.sampled {
                sys.command(t_s, &x[..d], true);
            }
            team.tensions_into(&x[..d], &mut tension);
            for (tn, b) in tension.iter_mut().zip(&sys.broken) {
                if *b {
                    *tn = 0.0;
                }
            }
            trace.times.push(t_s);
            trace.states.extend_from_slice(&x[..d]);
            if sys.tau.is_some() {
                trace.inputs.extend_from_slice(&x[d..]);
            } else {
                trace.inputs.extend_from_slice(&sys.driven);
            }
            trace.commands.extend_from_slice(&sys.cmd);
            trace.tensions.extend_from_slice(&tension);
            if let Some(p) = progress.as_mut() {
                p(t_s);
            }
            if crate::limits::interrupted() {
                return Err(SimError::Interrupted { t: t_s });
            }
            k_sample += 1;
            if k_sample == samples {
                break;
            }
        }
        let t_next = [
            sample_time(k_sample),
            control_time(k_control),
            if control_time(k_measure) <= settings.t_final + eps(settings.t_final) {
                measure_time(k_measure)
            } else {
                f64::INFINITY
            },
            knot_time(k_knot),
            flight.faults.get(k_fault).map_or(f64::INFINITY, |f| f.t),
        ]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
        .min(settings.t_final);
        s.advance(&mut sys, t_next, &mut switches)
            .map_err(|e| ode_error(lay, e))?;
        if let Some((t, index)) = sys.bad_input {
            return Err(SimError::ControllerNonFinite {
                t,
                quad: index / 4,
                rotor: index % 4,
            });
        }
        t = t_next;
    }
    let s = solver.expect("started");
    trace.stats = SimStats {
        ode: s.stats(),
        saturated_fraction: sys.saturated as f64 / (sys.commands_given.max(1) * m) as f64,
        wall_time: start.elapsed().as_secs_f64(),
    };
    trace.switches = cable_switches(&switches);
    Ok(trace)
}

/// The flight conditions as JSON (the run summaries and the sweep header print it).
pub fn summary(f: &Flight) -> serde_json::Value {
    let faults: Vec<_> = f
        .faults
        .iter()
        .map(|x| serde_json::json!({"t": x.t, "kind": format!("{:?}", x.kind)}))
        .collect();
    serde_json::json!({
        "control_rate": f.control_rate,
        "latency": f.latency,
        "motor_time_constant": f.motor_time_constant,
        "seed": f.seed,
        "noise": {"position": f.noise.position, "attitude": f.noise.attitude, "velocity": f.noise.velocity, "rate": f.noise.rate},
        "wind": {"mean": f.wind.mean, "gust": f.wind.gust, "gust_time": f.wind.gust_time, "quadrotor_drag": f.wind.quadrotor_drag, "load_drag": f.wind.load_drag},
        "faults": faults,
    })
}
