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
use crate::estimate::{EstimatorKind, Sensors};
use crate::model::{FlightSpec, ScenarioError, Team, finite_in, invalid};
use crate::numfmt::Num;
use crate::sim::{SimError, SimSettings};

mod disturbances;
mod sampled;
mod sensing;
pub use disturbances::{Gusts, Stream, add_noise, normal};
pub use sampled::{fly, run};
pub use sensing::{WIND_WALK_FACTOR, air_model};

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

impl Noise {
    /// MODEL.md's example noise: 2 mm, 5 mrad, 1 cm/s, 0.01 rad/s.
    pub const EXAMPLE: Noise = Noise {
        position: 0.002,
        attitude: 0.005,
        velocity: 0.01,
        rate: 0.01,
    };

    /// Every standard deviation times `k`.
    pub fn scaled(self, k: f64) -> Noise {
        Noise {
            position: k * self.position,
            attitude: k * self.attitude,
            velocity: k * self.velocity,
            rate: k * self.rate,
        }
    }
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
    /// Sensors (MODEL.md "Sensors and estimation"): with them the controller reads the
    /// estimator's estimate instead of the state with `noise`.
    pub sensors: Option<Sensors>,
    /// The estimator that turns the sensors' measurements into that estimate.
    pub estimator: EstimatorKind,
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
            // Air acts only through drag: wind without it would be flown as calm air.
            if (wind.mean != [0.0; 3] || wind.gust > 0.0)
                && wind.quadrotor_drag == 0.0
                && wind.load_drag == 0.0
            {
                return Err(invalid(
                    "flight.wind",
                    "blows with no drag to act through (quadrotor_drag = load_drag = 0), so it \
                     would change nothing; give quadrotor_drag or load_drag in N s^2/m^2, such as 0.05",
                ));
            }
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
        let mut flight = Self {
            control_rate,
            latency,
            motor_time_constant,
            seed,
            noise,
            wind,
            faults,
            sensors: None,
            estimator: EstimatorKind::default(),
        };
        if let Some(spec) = &spec.sensors {
            if noise != Noise::default() {
                return Err(invalid(
                    "flight.noise",
                    "is given beside [sensors]: with sensors the controller reads the estimator's \
                     estimate, whose errors the sensors' noise sets; drop [flight.noise]",
                ));
            }
            flight = flight.with_sensors(Sensors::new(spec, n)?, team)?;
        }
        Ok(flight)
    }

    /// These conditions with `sensors` (replacing `[flight.noise]`: the controller reads
    /// the estimate). Sensors need a control rate (the instants the estimate is read)
    /// and a point load (the load's filter has no attitude).
    pub fn with_sensors(mut self, sensors: Sensors, team: &Team) -> Result<Self, ScenarioError> {
        if self.control_rate.is_none() {
            return Err(invalid(
                "sensors",
                "needs `flight.control_rate`: the controller reads the estimate at its control instants",
            ));
        }
        if team.layout().load_quaternion().is_some() {
            return Err(invalid(
                "sensors",
                "are for a point load: the load's filter estimates a position and a velocity, no attitude; \
                 fly a rigid load with [flight.noise]",
            ));
        }
        self.noise = Noise::default();
        self.sensors = Some(sensors);
        Ok(self)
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
        if let Some(s) = &self.sensors {
            let what = format!(
                "imu_rate = {} Hz over t_final = {} s",
                Num(s.imu_rate),
                Num(settings.t_final)
            );
            check(what, settings.t_final * s.imu_rate, MAX_STEPS, "IMU samples")
                .map_err(|e| too_large("sensors.imu_rate", e))?;
            if s.log {
                let what = format!("every measurement of {} quadrotors logged", team.n());
                let per_second = (s.imu_rate * 7.0 + s.fix_rate * 7.0) * team.n() as f64;
                check(what, settings.t_final * per_second, MAX_VALUES, "values")
                    .map_err(|e| too_large("--log-sensors", e))?;
            }
        }
        if self.wind.gust > 0.0 {
            let what = format!(
                "gust knots every {GUST_STEP} s over t_final = {} s",
                Num(settings.t_final)
            );
            check(what, settings.t_final / GUST_STEP, MAX_STEPS, "knots")
                .map_err(|e| too_large("t_final", e))?;
        }
        if self.latency > 0.0 && self.latency >= settings.t_final {
            return Err(SimError::Settings {
                field: "flight.latency",
                reason: format!(
                    "is {} s, as long as the run (t_final = {} s): no command would arrive; \
                     give a shorter latency or a longer run",
                    Num(self.latency),
                    Num(settings.t_final)
                ),
            });
        }
        for (k, f) in self.faults.iter().enumerate() {
            if f.t > settings.t_final {
                return Err(SimError::Settings {
                    field: "flight.fault",
                    reason: format!(
                        "[{k}] is at t = {} s, after the run ends (t_final = {} s), so it would \
                         never happen; give t <= {} s or a longer run",
                        Num(f.t),
                        Num(settings.t_final),
                        Num(settings.t_final)
                    ),
                });
            }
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
        "sensors": f.sensors.as_ref().map(|s| serde_json::json!({
            "imu_rate": s.imu_rate,
            "fix": format!("{:?}", s.fix).to_lowercase(),
            "fix_rate": s.fix_rate,
            "fix_latency": s.fix_latency,
            "load": s.load.is_some(),
            "estimator": f.estimator.to_string(),
        })),
    })
}
