//! Sensors and estimation (MODEL.md "Sensors and estimation"): the `[sensors]` table
//! checked into [`Sensors`], the measurements drawn from the true state
//! ([`SensorModel`]: IMU with biases that walk, position fixes with dropouts, the
//! load's optional sensors), and the estimator the controller then reads
//! ([`TeamEstimator`]: an error-state Kalman filter per quadrotor and a filter for the
//! load from the cables' forces felt in the quadrotors' accelerometers).
//!
//! ```
//! use slung::{estimate::Sensors, model::SensorsSpec};
//! let s = Sensors::new(&SensorsSpec::default(), 3).unwrap();
//! assert_eq!((s.imu_rate, s.fix_rate), (500.0, 100.0)); // MODEL.md's defaults
//! ```
use crate::model::{ScenarioError, SensorsSpec, finite_in as in_range, invalid};

mod load;
mod quad;
mod sensors;
mod team;
pub use load::{Consider, LOAD_STATE_LEN, LoadFilter};
pub use quad::{ImuNoise, QUAD_ERROR_LEN, QuadFilter};
pub use sensors::{Fix, ImuSample, SensorModel};
pub use team::{
    AirModel, EstimatorKind, LOAD_ACCEL_DENSITY, PRIOR_ATTITUDE_STD, PRIOR_VELOCITY_STD, SharedErrors,
    THRUST_STD_REL, TeamEstimator, cable_share, drawn_start,
};

/// The fastest sensor rate accepted (Hz).
pub const MAX_SENSOR_RATE: f64 = 1e4;

/// What a quadrotor's position fix measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FixKind {
    /// Motion capture: position and attitude.
    Mocap,
    /// GNSS: position and velocity.
    Gnss,
}

/// No position fixes for quadrotor `quad` (all: `None`) in `[t, t + duration)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dropout {
    /// s.
    pub t: f64,
    /// s.
    pub duration: f64,
    /// The quadrotor; `None`: every quadrotor.
    pub quad: Option<usize>,
}

/// The load's sensors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LoadSensors {
    /// Hz of a position fix on the load (0: none).
    pub fix_rate: f64,
    /// m.
    pub fix_position_noise: f64,
    /// rad: each cable's direction at its attachment, at the IMU rate.
    pub cable_direction_noise: Option<f64>,
    /// N: each cable's tension, at the IMU rate.
    pub tension_noise: Option<f64>,
}

/// Validated `[sensors]`: MODEL.md's keys, with its defaults where absent.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensors {
    /// Hz.
    pub imu_rate: f64,
    /// m/s^2 per sample.
    pub accel_noise: f64,
    /// rad/s per sample.
    pub gyro_noise: f64,
    /// m/s^2, the initial bias's standard deviation per axis.
    pub accel_bias: f64,
    /// rad/s.
    pub gyro_bias: f64,
    /// m/s^2 per sqrt(s).
    pub accel_bias_walk: f64,
    /// rad/s per sqrt(s).
    pub gyro_bias_walk: f64,
    /// What the fix measures.
    pub fix: FixKind,
    /// Hz.
    pub fix_rate: f64,
    /// s.
    pub fix_latency: f64,
    /// m.
    pub fix_position_noise: f64,
    /// rad.
    pub fix_attitude_noise: f64,
    /// m/s.
    pub fix_velocity_noise: f64,
    /// m: the prior standard deviation of every starting position estimate.
    pub initial_position_std: f64,
    /// Intervals without fixes.
    pub dropouts: Vec<Dropout>,
    /// The load's sensors (`None`: it carries none).
    pub load: Option<LoadSensors>,
    /// Keep every measurement in the trace (`--log-sensors`); not a key of the file.
    pub log: bool,
}

fn positive(field: &str, v: f64, hi: f64, unit: &str, why: &str) -> Result<f64, ScenarioError> {
    in_range(field, v, 0.0, hi, unit)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("is 0; {why}")))
    }
}

impl Sensors {
    /// Checks `[sensors]` for a team of `n` quadrotors; every rule names its key: rates
    /// in (0, [`MAX_SENSOR_RATE`]] Hz, noises finite and non-negative, the fixes' noises
    /// positive (a perfect fix would make the filter's covariance singular), a latency
    /// shorter than one second, dropouts with a quadrotor in range.
    pub fn new(spec: &SensorsSpec, n: usize) -> Result<Self, ScenarioError> {
        let rate = |field: &str, v: Option<f64>, default: f64| {
            positive(
                field,
                v.unwrap_or(default),
                MAX_SENSOR_RATE,
                "Hz",
                "give a rate in Hz, such as 100",
            )
        };
        let noise = |field: &str, v: Option<f64>, default: f64, unit: &str| {
            in_range(field, v.unwrap_or(default), 0.0, 1e3, unit)
        };
        let fix_noise = |field: &str, v: Option<f64>, default: f64, unit: &str| {
            positive(
                field,
                v.unwrap_or(default),
                1e3,
                unit,
                "a perfect fix makes the filter's covariance singular; give a small positive noise, such as 1e-4",
            )
        };
        let fix = match spec.fix.as_deref().unwrap_or("mocap") {
            "mocap" => FixKind::Mocap,
            "gnss" => FixKind::Gnss,
            other => {
                return Err(invalid(
                    "sensors.fix",
                    format!(
                        "is \"{other}\"; give \"mocap\" (position and attitude) or \"gnss\" (position and velocity)"
                    ),
                ));
            }
        };
        let mut dropouts = Vec::with_capacity(spec.dropout.len());
        for (k, d) in spec.dropout.iter().enumerate() {
            let key = |name: &str| format!("sensors.dropout[{k}].{name}");
            let quad = match d.quad {
                None => None,
                Some(q) => Some(usize::try_from(q).ok().filter(|q| *q < n).ok_or_else(|| {
                    invalid(key("quad"), format!("is {q}; give an index from 0 to {}", n - 1))
                })?),
            };
            dropouts.push(Dropout {
                t: in_range(&key("t"), d.t, 0.0, 1e9, "s")?,
                duration: in_range(&key("duration"), d.duration, 0.0, 1e9, "s")?,
                quad,
            });
        }
        let load = match &spec.load {
            None => None,
            Some(l) => {
                let fix_rate = in_range(
                    "sensors.load.fix_rate",
                    l.fix_rate.unwrap_or(0.0),
                    0.0,
                    MAX_SENSOR_RATE,
                    "Hz",
                )?;
                Some(LoadSensors {
                    fix_rate,
                    fix_position_noise: fix_noise(
                        "sensors.load.fix_position_noise",
                        l.fix_position_noise,
                        0.005,
                        "m",
                    )?,
                    cable_direction_noise: l
                        .cable_direction_noise
                        .map(|v| fix_noise("sensors.load.cable_direction_noise", Some(v), 0.0, "rad"))
                        .transpose()?,
                    tension_noise: l
                        .tension_noise
                        .map(|v| fix_noise("sensors.load.tension_noise", Some(v), 0.0, "N"))
                        .transpose()?,
                })
            }
        };
        Ok(Self {
            imu_rate: rate("sensors.imu_rate", spec.imu_rate, 500.0)?,
            accel_noise: noise("sensors.accel_noise", spec.accel_noise, 0.03, "m/s^2")?,
            gyro_noise: noise("sensors.gyro_noise", spec.gyro_noise, 0.003, "rad/s")?,
            accel_bias: noise("sensors.accel_bias", spec.accel_bias, 0.05, "m/s^2")?,
            gyro_bias: noise("sensors.gyro_bias", spec.gyro_bias, 0.005, "rad/s")?,
            accel_bias_walk: noise(
                "sensors.accel_bias_walk",
                spec.accel_bias_walk,
                0.001,
                "m/s^2 per sqrt(s)",
            )?,
            gyro_bias_walk: noise(
                "sensors.gyro_bias_walk",
                spec.gyro_bias_walk,
                0.0001,
                "rad/s per sqrt(s)",
            )?,
            fix,
            fix_rate: rate("sensors.fix_rate", spec.fix_rate, 100.0)?,
            fix_latency: in_range(
                "sensors.fix_latency",
                spec.fix_latency.unwrap_or(0.005),
                0.0,
                1.0,
                "s",
            )?,
            fix_position_noise: fix_noise("sensors.fix_position_noise", spec.fix_position_noise, 0.002, "m")?,
            fix_attitude_noise: fix_noise(
                "sensors.fix_attitude_noise",
                spec.fix_attitude_noise,
                0.005,
                "rad",
            )?,
            fix_velocity_noise: fix_noise(
                "sensors.fix_velocity_noise",
                spec.fix_velocity_noise,
                0.05,
                "m/s",
            )?,
            initial_position_std: fix_noise(
                "sensors.initial_position_std",
                spec.initial_position_std,
                0.01,
                "m",
            )?,
            dropouts,
            load,
            log: false,
        })
    }

    /// Whether quadrotor `quad`'s fix taken at `t` is lost to a dropout.
    pub fn dropped(&self, quad: usize, t: f64) -> bool {
        self.dropouts
            .iter()
            .any(|d| d.quad.is_none_or(|q| q == quad) && t >= d.t && t < d.t + d.duration)
    }
}
