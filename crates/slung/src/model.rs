//! Validated physical parameters of a team, and the scenario file (TOML) they come from.
//!
//! The scenario format is MODEL.md's: unknown keys are errors, every field but
//! `team.count` has a default, and `[[team.override]]` tables change single
//! quadrotors or cables. [`Scenario::parse`] reads the text, [`Scenario::team`] checks
//! every rule and returns a [`Team`] whose values are known to be physical.
//!
//! ```
//! let team = slung::Scenario::parse("[team]\ncount = 3\n").unwrap().team().unwrap();
//! assert_eq!(team.n(), 3);
//! assert_eq!(team.quads()[0].mass, 0.775);
//! ```

use crate::limits::{MAX_TEAM, MAX_TEXT_BYTES};
use crate::numfmt::Num;
use serde::Deserialize;
use std::path::Path;

/// Parameters of one quadrotor (MODEL.md "Bodies").
#[derive(Clone, Debug, PartialEq)]
pub struct Quadrotor {
    /// Mass `m_i` (kg).
    pub mass: f64,
    /// Diagonal body inertia `J_i` (kg m^2).
    pub inertia: [f64; 3],
    /// Arm length `l_i`, rotor to centre (m).
    pub arm_length: f64,
    /// Yaw torque per newton of rotor thrust `k_m` (m).
    pub torque_constant: f64,
    /// Upper rotor thrust limit `u_max` (N); the lower limit is 0.
    pub max_rotor_thrust: f64,
    /// Radius of the sphere about the centre of mass that stands for it in clearance
    /// checks (m; MODEL.md "Obstacles, clearance and tasks", default `1.5 l`).
    pub collision_radius: f64,
}

/// Parameters of one cable (MODEL.md "Cable tension").
#[derive(Clone, Debug, PartialEq)]
pub struct Cable {
    /// Rest length `L_i` (m).
    pub length: f64,
    /// Stiffness `K_i` (N/m).
    pub stiffness: f64,
    /// Damping `c_i` (N s/m), acting only while taut and never pushing.
    pub damping: f64,
    /// Radius about the cable's chord (quadrotor to attachment) in clearance checks (m,
    /// default 0).
    pub collision_radius: f64,
}

/// The load's mass (for a rigid load, its body is [`RigidBody`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Load {
    /// Mass `m_L` (kg).
    pub mass: f64,
    /// A point load's sphere in clearance checks, or how far a rigid load's box is grown
    /// (m, default 0).
    pub collision_radius: f64,
}

/// What the load is (MODEL.md "Rigid-body loads"): it decides the load's block of the
/// state and error state, where each cable is tied, and the load's equations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LoadKind {
    /// A point mass (the paper's): position and velocity, every cable tied at it.
    #[default]
    Point,
    /// A rigid body: position, orientation, velocity and body rate; cable `i` tied at
    /// the attachment point `r_i` of its [`RigidBody`].
    Rigid,
}

/// A rigid load's body (MODEL.md): diagonal inertia about its centre of mass (body
/// frame), the cables' attachment points `r_i` (body frame, from the centre of mass, one
/// per cable in cable order), and its box size when given (for drawing; with no
/// inertia given it defines the uniform box's).
#[derive(Clone, Debug, PartialEq)]
pub struct RigidBody {
    /// `J_L` (kg m^2).
    pub inertia: [f64; 3],
    /// Side lengths along body x, y, z (m), if given.
    pub size: Option<[f64; 3]>,
    /// `r_i` (m), one per cable.
    pub attachments: Vec<[f64; 3]>,
}

impl RigidBody {
    /// Whether the attachment points lie on one line (to a millionth of their spread):
    /// then no cable forces make a torque about that line, and no controller holds the
    /// load's attitude about it.
    pub fn collinear(&self) -> bool {
        let r = &self.attachments;
        let Some(&first) = r.first() else { return true };
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let norm = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        let (far, spread) = r
            .iter()
            .map(|p| (*p, norm(sub(*p, first))))
            .fold((first, 0.0), |best, p| if p.1 > best.1 { p } else { best });
        if spread == 0.0 {
            return true;
        }
        let d = sub(far, first).map(|v| v / spread);
        r.iter().all(|p| {
            let v = sub(*p, first);
            let c = [
                v[1] * d[2] - v[2] * d[1],
                v[2] * d[0] - v[0] * d[2],
                v[0] * d[1] - v[1] * d[0],
            ];
            norm(c) <= 1e-6 * spread
        })
    }

    /// The uniform box's inertia, `m / 12 (b^2 + c^2, a^2 + c^2, a^2 + b^2)`.
    pub fn box_inertia(mass: f64, size: [f64; 3]) -> [f64; 3] {
        let [a, b, c] = size;
        [
            mass / 12.0 * (b * b + c * c),
            mass / 12.0 * (a * a + c * c),
            mass / 12.0 * (a * a + b * b),
        ]
    }

    /// MODEL.md's default attachments on the top face of a box of `size`:
    /// `(rho cos(2 pi i / n), rho sin(2 pi i / n), c / 2)`, `rho = min(a, b) / 2`.
    pub fn default_attachments(size: [f64; 3], n: usize) -> Vec<[f64; 3]> {
        let rho = size[0].min(size[1]) / 2.0;
        (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                [rho * a.cos(), rho * a.sin(), size[2] / 2.0]
            })
            .collect()
    }
}

/// A validated team: `n >= 2` quadrotors, one cable each, one load.
///
/// Built by [`Scenario::team`] (or [`Team::new`]), so every value is finite and
/// physical; the fields are read through accessors so that they stay so. The dynamics
/// live on this type (see [`crate::dynamics`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Team {
    pub(crate) name: String,
    pub(crate) gravity: f64,
    pub(crate) load: Load,
    pub(crate) quads: Vec<Quadrotor>,
    pub(crate) cables: Vec<Cable>,
    /// Reciprocals the dynamics multiply by, per quadrotor: `1/m`, `1/J` (3).
    pub(crate) inverse: Vec<[f64; 4]>,
    /// Values that are legal but odd (see [`Team::warnings`]).
    pub(crate) warnings: Vec<String>,
    /// The rigid load's body, or `None` for a point load.
    pub(crate) body: Option<RigidBody>,
    /// `1/J_L` of a rigid load (ones for a point load).
    pub(crate) load_inverse_inertia: [f64; 3],
}

/// Why a scenario was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The TOML text does not parse, or has a key the format does not know.
    #[error("scenario syntax error at line {line}, column {column}: {message}")]
    Syntax {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A field breaks a rule.
    #[error("invalid scenario field `{field}`: {reason}")]
    Invalid {
        /// The field, as a TOML path (`team.override[0].cable.length`).
        field: String,
        /// The rule it breaks and how to fix it.
        reason: String,
    },
    /// The file could not be read.
    #[error("cannot read scenario file {path}: {source}")]
    Io {
        /// The path given.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A name that is neither a built-in scenario nor a file.
    #[error("unknown scenario `{name}`: not a file, and not one of the built-in scenarios {}", builtin_names().join(", "))]
    Unknown {
        /// The name given.
        name: String,
    },
}

pub(crate) fn syntax(text: &str, e: toml::de::Error) -> ScenarioError {
    let (line, column) = e.span().map(|s| line_column(text, s.start)).unwrap_or((1, 1));
    ScenarioError::Syntax {
        line,
        column,
        message: e.message().trim().to_string(),
    }
}

pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// `v` when it is finite and in `[lo, hi]`; else an error naming `field`, the range and
/// its unit.
pub(crate) fn finite_in(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, ScenarioError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(invalid(
            field,
            format!("is {}; give a value in [{}, {}] {unit}", Num(v), Num(lo), Num(hi)),
        ))
    }
}

/// The scenario file, as written (all defaults applied, not yet validated).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Scenario name.
    #[serde(default = "default_name")]
    pub name: String,
    /// `g` (m/s^2).
    #[serde(default = "default_gravity")]
    pub gravity: f64,
    /// `[load]`.
    #[serde(default)]
    pub load: LoadSpec,
    /// `[quadrotor]`: every quadrotor unless overridden.
    #[serde(default)]
    pub quadrotor: QuadrotorSpec,
    /// `[cable]`: every cable unless overridden.
    #[serde(default)]
    pub cable: CableSpec,
    /// `[team]`.
    pub team: TeamSpec,
    /// `[flight]`: flight conditions (MODEL.md "Flight conditions"); absent, the flight
    /// is ideal. Checked by `slung::flight::Flight::new`.
    #[serde(default)]
    pub flight: Option<FlightSpec>,
    /// `[sensors]` (MODEL.md "Sensors and estimation"): moved into `flight` when the
    /// scenario is parsed.
    #[serde(default)]
    pub sensors: Option<SensorsSpec>,
}

/// `[load]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    /// kg, default 0.5.
    #[serde(default = "default_load_mass")]
    pub mass: f64,
    /// `"point"` (the default) or `"rigid"`.
    #[serde(default)]
    pub kind: Option<String>,
    /// Box side lengths along body x, y, z (m); rigid loads only.
    #[serde(default, deserialize_with = "three_opt")]
    pub size: Option<[f64; 3]>,
    /// Diagonal inertia, body frame (kg m^2); rigid loads only (default: the box's).
    #[serde(default, deserialize_with = "three_opt")]
    pub inertia: Option<[f64; 3]>,
    /// Attachment points, body frame (m), one per cable; rigid loads only.
    #[serde(default, deserialize_with = "threes")]
    pub attachments: Option<Vec<[f64; 3]>>,
    /// m, default 0.
    #[serde(default)]
    pub collision_radius: f64,
}

/// `[quadrotor]` table (defaults: Drake's `QuadrotorPlant`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadrotorSpec {
    /// kg, default 0.775.
    #[serde(default = "default_quad_mass")]
    pub mass: f64,
    /// kg m^2, default `[0.0015, 0.0025, 0.0035]`.
    #[serde(default = "default_inertia", deserialize_with = "three")]
    pub inertia: [f64; 3],
    /// m, default 0.15.
    #[serde(default = "default_arm")]
    pub arm_length: f64,
    /// m, default 0.0245.
    #[serde(default = "default_km")]
    pub torque_constant: f64,
    /// N, default 4.0.
    #[serde(default = "default_umax")]
    pub max_rotor_thrust: f64,
    /// m, default `1.5 arm_length` (of each quadrotor, after its overrides).
    #[serde(default)]
    pub collision_radius: Option<f64>,
}

/// `[cable]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CableSpec {
    /// m, default 1.0.
    #[serde(default = "default_length")]
    pub length: f64,
    /// N/m, default 200.
    #[serde(default = "default_stiffness")]
    pub stiffness: f64,
    /// N s/m, default 0.
    #[serde(default)]
    pub damping: f64,
    /// m, default 0.
    #[serde(default)]
    pub collision_radius: f64,
}

/// `[team]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeamSpec {
    /// Number of quadrotors, at least 2.
    pub count: i64,
    /// `[[team.override]]` entries.
    #[serde(default, rename = "override")]
    pub overrides: Vec<OverrideSpec>,
}

/// One `[[team.override]]`: changes quadrotor `index` and/or its cable.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OverrideSpec {
    /// 0-based quadrotor index.
    pub index: i64,
    /// Fields that replace the `[quadrotor]` values.
    #[serde(default)]
    pub quadrotor: QuadrotorOverride,
    /// Fields that replace the `[cable]` values.
    #[serde(default)]
    pub cable: CableOverride,
}

/// Optional quadrotor fields of an override.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadrotorOverride {
    /// kg.
    pub mass: Option<f64>,
    /// kg m^2.
    #[serde(default, deserialize_with = "three_opt")]
    pub inertia: Option<[f64; 3]>,
    /// m.
    pub arm_length: Option<f64>,
    /// m.
    pub torque_constant: Option<f64>,
    /// N.
    pub max_rotor_thrust: Option<f64>,
    /// m.
    pub collision_radius: Option<f64>,
}

/// `[flight]`: every key optional, absent meaning "ideal" for that aspect.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightSpec {
    /// Hz: the controller runs at `t = k / control_rate`, thrusts held in between.
    pub control_rate: Option<f64>,
    /// s: the controller sees the measurement taken `latency` earlier.
    pub latency: Option<f64>,
    /// s: each rotor's thrust follows its command by a first-order lag.
    pub motor_time_constant: Option<f64>,
    /// Seed of the measurement noise and the gusts (default 0).
    pub seed: Option<i64>,
    /// `[flight.noise]`.
    pub noise: Option<NoiseSpec>,
    /// `[flight.wind]`.
    pub wind: Option<WindSpec>,
    /// `[[flight.fault]]`, in time order.
    #[serde(default)]
    pub fault: Vec<FaultSpec>,
    /// `[sensors]`, a top-level table of the flight file or the scenario (MODEL.md
    /// "Sensors and estimation"), carried here so the flight is checked whole.
    #[serde(skip)]
    pub sensors: Option<SensorsSpec>,
}

/// `[sensors]`: every key optional, absent taking MODEL.md's defaults.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsSpec {
    /// Hz, every quadrotor's IMU.
    pub imu_rate: Option<f64>,
    /// m/s^2, white, per sample.
    pub accel_noise: Option<f64>,
    /// rad/s, white, per sample.
    pub gyro_noise: Option<f64>,
    /// m/s^2: the initial accelerometer bias's standard deviation per axis.
    pub accel_bias: Option<f64>,
    /// rad/s: the initial gyroscope bias's standard deviation per axis.
    pub gyro_bias: Option<f64>,
    /// m/s^2 per sqrt(s).
    pub accel_bias_walk: Option<f64>,
    /// rad/s per sqrt(s).
    pub gyro_bias_walk: Option<f64>,
    /// `"mocap"` (position and attitude) or `"gnss"` (position and velocity).
    pub fix: Option<String>,
    /// Hz.
    pub fix_rate: Option<f64>,
    /// s.
    pub fix_latency: Option<f64>,
    /// m.
    pub fix_position_noise: Option<f64>,
    /// rad (mocap).
    pub fix_attitude_noise: Option<f64>,
    /// m/s (gnss).
    pub fix_velocity_noise: Option<f64>,
    /// m: the standard deviation of the estimate's starting position error (the
    /// filters' prior).
    pub initial_position_std: Option<f64>,
    /// `[[sensors.dropout]]`.
    #[serde(default)]
    pub dropout: Vec<DropoutSpec>,
    /// `[sensors.load]`: absent, the load carries no sensor.
    pub load: Option<LoadSensorsSpec>,
}

/// One `[[sensors.dropout]]`: no position fixes in `[t, t + duration)`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DropoutSpec {
    /// s.
    pub t: f64,
    /// s.
    pub duration: f64,
    /// The quadrotor; absent: every quadrotor.
    pub quad: Option<i64>,
}

/// `[sensors.load]`.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSensorsSpec {
    /// Hz: a position fix on the load (0: none).
    pub fix_rate: Option<f64>,
    /// m.
    pub fix_position_noise: Option<f64>,
    /// rad: each cable's direction at its attachment (absent: none).
    pub cable_direction_noise: Option<f64>,
    /// N: each cable's tension (absent: none).
    pub tension_noise: Option<f64>,
}

/// `[flight.noise]`: standard deviations of white Gaussian measurement noise.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// m.
    pub position: Option<f64>,
    /// rad, rotation vector.
    pub attitude: Option<f64>,
    /// m/s.
    pub velocity: Option<f64>,
    /// rad/s.
    pub rate: Option<f64>,
}

/// `[flight.wind]`.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindSpec {
    /// m/s, world frame.
    #[serde(default, deserialize_with = "three_opt")]
    pub mean: Option<[f64; 3]>,
    /// m/s: the standard deviation of each axis's Ornstein-Uhlenbeck gust.
    pub gust: Option<f64>,
    /// s: the gusts' correlation time.
    pub gust_time: Option<f64>,
    /// N s^2/m^2, on each quadrotor.
    pub quadrotor_drag: Option<f64>,
    /// N s^2/m^2, on the load.
    pub load_drag: Option<f64>,
}

/// One `[[flight.fault]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// s.
    pub t: f64,
    /// `"rotor"`, `"cable"` or `"quadrotor"`.
    pub kind: String,
    /// The quadrotor (or, for `"cable"`, its cable).
    pub quad: i64,
    /// `"rotor"` only: 0..3.
    pub rotor: Option<i64>,
    /// `"rotor"` only: the fraction of its command the rotor gives, in [0, 1].
    pub efficiency: Option<f64>,
}

/// A file of flight conditions (`--flight FILE`): the `[flight]` tables and
/// `[sensors]`, either of which may be absent.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightFile {
    /// `[flight]`.
    #[serde(default)]
    pub flight: FlightSpec,
    /// `[sensors]`.
    pub sensors: Option<SensorsSpec>,
}

impl FlightFile {
    /// Parses the TOML text of a flight-conditions file (its `[sensors]` carried in
    /// `FlightSpec::sensors`); errors as [`Scenario::parse`].
    pub fn parse(text: &str) -> Result<FlightSpec, ScenarioError> {
        toml::from_str::<FlightFile>(text)
            .map(|f| FlightSpec {
                sensors: f.sensors,
                ..f.flight
            })
            .map_err(|e| syntax(text, e))
    }
}

/// Optional cable fields of an override.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CableOverride {
    /// m.
    pub length: Option<f64>,
    /// N/m.
    pub stiffness: Option<f64>,
    /// N s/m.
    pub damping: Option<f64>,
    /// m.
    pub collision_radius: Option<f64>,
}

/// Exactly three numbers (serde's fixed arrays from TOML accept longer lists and drop
/// the rest; a scenario must not lose values silently).
pub(crate) fn three<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; 3]>::try_from(v.as_slice()).map_err(|_| {
        serde::de::Error::custom(format!("expected exactly 3 numbers [x, y, z], got {}", v.len()))
    })
}

pub(crate) fn three_opt<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 3]>, D::Error> {
    three(d).map(Some)
}

/// A list of 3-vectors, each exactly three numbers.
pub(crate) fn threes<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Vec<[f64; 3]>>, D::Error> {
    let v = Vec::<Vec<f64>>::deserialize(d)?;
    v.iter()
        .enumerate()
        .map(|(k, f)| {
            <[f64; 3]>::try_from(f.as_slice()).map_err(|_| {
                serde::de::Error::custom(format!(
                    "vector {k}: expected exactly 3 numbers [fx, fy, fz], got {}",
                    f.len()
                ))
            })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

fn default_name() -> String {
    "scenario".into()
}
fn default_gravity() -> f64 {
    9.81
}
fn default_load_mass() -> f64 {
    0.5
}
fn default_quad_mass() -> f64 {
    0.775
}
fn default_inertia() -> [f64; 3] {
    [0.0015, 0.0025, 0.0035]
}
fn default_arm() -> f64 {
    0.15
}
fn default_km() -> f64 {
    0.0245
}
fn default_umax() -> f64 {
    4.0
}
fn default_length() -> f64 {
    1.0
}
fn default_stiffness() -> f64 {
    200.0
}

impl Default for LoadSpec {
    fn default() -> Self {
        Self {
            mass: default_load_mass(),
            kind: None,
            size: None,
            inertia: None,
            attachments: None,
            collision_radius: 0.0,
        }
    }
}
impl Default for QuadrotorSpec {
    fn default() -> Self {
        Self {
            mass: default_quad_mass(),
            inertia: default_inertia(),
            arm_length: default_arm(),
            torque_constant: default_km(),
            max_rotor_thrust: default_umax(),
            collision_radius: None,
        }
    }
}
impl Default for CableSpec {
    fn default() -> Self {
        Self {
            length: default_length(),
            stiffness: default_stiffness(),
            damping: 0.0,
            collision_radius: 0.0,
        }
    }
}

/// The built-in scenarios, usable by name: `(name, TOML text)`.
const BUILTIN: &[(&str, &str)] = &[
    ("paper3", include_str!("../../../scenarios/paper3.toml")),
    ("paper2", include_str!("../../../scenarios/paper2.toml")),
    ("paper4", include_str!("../../../scenarios/paper4.toml")),
    ("paper6", include_str!("../../../scenarios/paper6.toml")),
    ("mixed4", include_str!("../../../scenarios/mixed4.toml")),
    ("box4", include_str!("../../../scenarios/box4.toml")),
    ("triangle3", include_str!("../../../scenarios/triangle3.toml")),
    ("crazyflie2", include_str!("../../../scenarios/crazyflie2.toml")),
    ("crazyflie3", include_str!("../../../scenarios/crazyflie3.toml")),
    ("crazyflie4", include_str!("../../../scenarios/crazyflie4.toml")),
    ("crazyflie5", include_str!("../../../scenarios/crazyflie5.toml")),
    ("crazyflie6", include_str!("../../../scenarios/crazyflie6.toml")),
];

/// Names of the built-in scenarios.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTIN.iter().map(|(n, _)| *n).collect()
}

/// The TOML text of a built-in scenario.
pub fn builtin_text(name: &str) -> Option<&'static str> {
    BUILTIN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

impl Scenario {
    /// Parses scenario TOML. Syntax errors and unknown keys give
    /// [`ScenarioError::Syntax`] with line and column.
    pub fn parse(text: &str) -> Result<Self, ScenarioError> {
        let mut s: Self = toml::from_str(text).map_err(|e| syntax(text, e))?;
        if let Some(sensors) = s.sensors.take() {
            s.flight.get_or_insert_with(FlightSpec::default).sensors = Some(sensors);
        }
        Ok(s)
    }

    /// Loads a built-in scenario by name, or else reads the file at that path.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some(text) = builtin_text(name_or_path) {
            return Self::parse(text);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return Err(ScenarioError::Unknown {
                name: name_or_path.into(),
            });
        }
        let text = crate::limits::read_text(path, MAX_TEXT_BYTES).map_err(|source| ScenarioError::Io {
            path: name_or_path.into(),
            source,
        })?;
        Self::parse(&text)
    }

    /// Applies the overrides and checks every rule, giving a [`Team`].
    pub fn team(&self) -> Result<Team, ScenarioError> {
        if self.team.count < 2 {
            return Err(invalid(
                "team.count",
                format!("is {}, but a team needs at least 2 quadrotors", self.team.count),
            ));
        }
        let n = usize::try_from(self.team.count).unwrap_or(usize::MAX);
        if n > MAX_TEAM {
            return Err(invalid(
                "team.count",
                format!("is {n}; at most {MAX_TEAM} quadrotors are supported"),
            ));
        }
        let q = &self.quadrotor;
        let base_quad = Quadrotor {
            mass: q.mass,
            inertia: q.inertia,
            arm_length: q.arm_length,
            torque_constant: q.torque_constant,
            max_rotor_thrust: q.max_rotor_thrust,
            collision_radius: f64::NAN,
        };
        let base_cable = Cable {
            length: self.cable.length,
            stiffness: self.cable.stiffness,
            damping: self.cable.damping,
            collision_radius: self.cable.collision_radius,
        };
        let mut quads = vec![base_quad; n];
        // Set for a quadrotor whose radius is written; the others get `1.5 l` below.
        let mut quad_radius = vec![q.collision_radius; n];
        let mut cables = vec![base_cable; n];
        // Field names: where a value came from, for error messages.
        let mut quad_src = vec!["quadrotor".to_string(); n];
        let mut cable_src = vec!["cable".to_string(); n];
        for (k, o) in self.team.overrides.iter().enumerate() {
            let at = format!("team.override[{k}]");
            if o.index < 0 || o.index >= self.team.count {
                return Err(invalid(
                    format!("{at}.index"),
                    format!(
                        "is {}, but quadrotor indices run from 0 to {} (team.count = {})",
                        o.index,
                        n - 1,
                        n
                    ),
                ));
            }
            let i = o.index as usize;
            if let Some(first) = self.team.overrides[..k].iter().position(|p| p.index == o.index) {
                return Err(invalid(
                    format!("{at}.index"),
                    format!(
                        "is {i}, which team.override[{first}] already changes; put every change of quadrotor {i} in one [[team.override]]"
                    ),
                ));
            }
            let (qo, co) = (&o.quadrotor, &o.cable);
            let quad = &mut quads[i];
            let cable = &mut cables[i];
            let any_quad = qo.mass.is_some()
                || qo.inertia.is_some()
                || qo.arm_length.is_some()
                || qo.torque_constant.is_some()
                || qo.max_rotor_thrust.is_some()
                || qo.collision_radius.is_some();
            if any_quad {
                quad_src[i] = format!("{at}.quadrotor");
            }
            if co.length.is_some()
                || co.stiffness.is_some()
                || co.damping.is_some()
                || co.collision_radius.is_some()
            {
                cable_src[i] = format!("{at}.cable");
            }
            quad.mass = qo.mass.unwrap_or(quad.mass);
            quad.inertia = qo.inertia.unwrap_or(quad.inertia);
            quad.arm_length = qo.arm_length.unwrap_or(quad.arm_length);
            quad.torque_constant = qo.torque_constant.unwrap_or(quad.torque_constant);
            quad.max_rotor_thrust = qo.max_rotor_thrust.unwrap_or(quad.max_rotor_thrust);
            cable.length = co.length.unwrap_or(cable.length);
            cable.stiffness = co.stiffness.unwrap_or(cable.stiffness);
            cable.damping = co.damping.unwrap_or(cable.damping);
            cable.collision_radius = co.collision_radius.unwrap_or(cable.collision_radius);
            quad_radius[i] = qo.collision_radius.or(quad_radius[i]);
        }
        for (quad, r) in quads.iter_mut().zip(&quad_radius) {
            quad.collision_radius = r.unwrap_or(1.5 * quad.arm_length);
        }
        let body = self.load.body(n)?;
        Team::check(
            self.name.clone(),
            self.gravity,
            Load {
                mass: self.load.mass,
                collision_radius: self.load.collision_radius,
            },
            body,
            quads,
            cables,
            &quad_src,
            &cable_src,
        )
    }
}

impl LoadSpec {
    /// The rigid body the table describes (`None` for a point load), with MODEL.md's
    /// defaults applied and its keys checked for a team of `n`.
    fn body(&self, n: usize) -> Result<Option<RigidBody>, ScenarioError> {
        let kind = match self.kind.as_deref() {
            None | Some("point") => LoadKind::Point,
            Some("rigid") => LoadKind::Rigid,
            Some(other) => {
                return Err(invalid(
                    "load.kind",
                    format!("is `{other}`; use \"point\" (the default) or \"rigid\""),
                ));
            }
        };
        if kind == LoadKind::Point {
            for (key, given) in [
                ("size", self.size.is_some()),
                ("inertia", self.inertia.is_some()),
                ("attachments", self.attachments.is_some()),
            ] {
                if given {
                    return Err(invalid(
                        format!("load.{key}"),
                        "is for a rigid load; add `kind = \"rigid\"` to [load] or remove the key",
                    ));
                }
            }
            return Ok(None);
        }
        if let Some(size) = self.size {
            for (k, v) in size.iter().enumerate() {
                LOAD_SIZE.check(format!("load.size[{k}]"), *v)?;
            }
        }
        let inertia = match (self.inertia, self.size) {
            (Some(j), _) => j,
            (None, Some(size)) => RigidBody::box_inertia(self.mass, size),
            (None, None) => {
                return Err(invalid(
                    "load.inertia",
                    "is missing: a rigid load needs `inertia` (kg m^2, body frame) or `size` (the box whose inertia is taken)",
                ));
            }
        };
        let attachments = match (&self.attachments, self.size) {
            (Some(a), _) => a.clone(),
            (None, Some(size)) => RigidBody::default_attachments(size, n),
            (None, None) => {
                return Err(invalid(
                    "load.attachments",
                    "is missing: a rigid load needs `attachments` (one point per cable, body frame) or `size` (they go on its top face)",
                ));
            }
        };
        if attachments.len() != n {
            return Err(invalid(
                "load.attachments",
                format!(
                    "has {} points, but the team has {n} cables (team.count): give one per cable, in cable order",
                    attachments.len()
                ),
            ));
        }
        for (i, r) in attachments.iter().enumerate() {
            for (k, v) in r.iter().enumerate() {
                ATTACHMENT.check(format!("load.attachments[{i}][{k}]"), *v)?;
            }
            // A cable is tied to the box: on its surface or inside it (to rounding).
            if let Some(size) = self.size {
                for k in 0..3 {
                    let half = 0.5 * size[k];
                    if r[k].abs() > half * (1.0 + 1e-9) {
                        return Err(invalid(
                            format!("load.attachments[{i}][{k}]"),
                            format!(
                                "is {} m, outside the load's box (size[{k}] = {} m reaches {} m from \
                                 its centre); tie the cable to the box, or give the size it has",
                                crate::numfmt::Num(r[k]),
                                crate::numfmt::Num(size[k]),
                                crate::numfmt::Num(half)
                            ),
                        ));
                    }
                }
            }
        }
        Ok(Some(RigidBody {
            inertia,
            size: self.size,
            attachments,
        }))
    }
}

/// The range a parameter must lie in: physical, and inside what the integrators and
/// solvers handle in bounded time. Documented in README.md ("Scenario limits").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    /// Smallest value allowed.
    pub min: f64,
    /// Largest value allowed.
    pub max: f64,
    /// Unit, for messages.
    pub unit: &'static str,
}

/// `gravity` (m/s^2): positive (hover, the flat map and every equilibrium need it).
pub const GRAVITY: Range = Range::new(1e-3, 100.0, "m/s^2");
/// Masses of quadrotors and load (kg).
pub const MASS: Range = Range::new(1e-4, 1e4, "kg");
/// Each principal moment of inertia (kg m^2).
pub const INERTIA: Range = Range::new(1e-9, 1e4, "kg m^2");
/// Arm length (m).
pub const ARM_LENGTH: Range = Range::new(1e-3, 10.0, "m");
/// Rotor torque constant `k_m` (m).
pub const TORQUE_CONSTANT: Range = Range::new(1e-6, 1.0, "m");
/// Rotor thrust limit `u_max` (N).
pub const MAX_ROTOR_THRUST: Range = Range::new(1e-4, 1e6, "N");
/// Cable rest length (m).
pub const CABLE_LENGTH: Range = Range::new(1e-3, 1e3, "m");
/// Cable stiffness (N/m).
pub const STIFFNESS: Range = Range::new(1e-3, 1e9, "N/m");
/// Side lengths of a rigid load's box (m).
pub const LOAD_SIZE: Range = Range::new(1e-3, 1e3, "m");
/// Each coordinate of an attachment point (m; may be negative).
pub const ATTACHMENT: Range = Range::new(-1e3, 1e3, "m");
/// Collision radii of quadrotors, cables and the load (m; 0 for none).
pub const COLLISION_RADIUS: Range = Range::new(0.0, 100.0, "m");
/// Cable damping (N s/m); 0 for none.
pub const DAMPING: Range = Range::new(0.0, 1e6, "N s/m");
/// Fastest cable mode allowed (rad/s): `sqrt(K (1/m_i + 1/m_L))`, and the damping rate
/// `c (1/m_i + 1/m_L)` (1/s). Beyond it every integrator step shrinks below 0.1 ms and a
/// run of seconds takes millions of steps.
pub const MAX_CABLE_RATE: f64 = 1e4;

impl Range {
    /// The range `min ..= max` in `unit`.
    pub const fn new(min: f64, max: f64, unit: &'static str) -> Self {
        Self { min, max, unit }
    }

    /// Checks `v`, naming `field` and the fix.
    pub fn check(&self, field: impl Into<String>, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v >= self.min && v <= self.max {
            return Ok(());
        }
        let sign = if self.min > 0.0 {
            "a positive, finite number"
        } else if self.min == 0.0 {
            "a finite, non-negative number"
        } else {
            "a finite number"
        };
        Err(invalid(
            field,
            format!(
                "is {}, but must be {sign} from {} to {} {}",
                Num(v),
                Num(self.min),
                Num(self.max),
                self.unit
            ),
        ))
    }
}

impl Team {
    /// Builds a team from parameters, checking the same rules as a scenario file.
    pub fn new(
        name: impl Into<String>,
        gravity: f64,
        load: Load,
        quads: Vec<Quadrotor>,
        cables: Vec<Cable>,
    ) -> Result<Self, ScenarioError> {
        Self::build(name, gravity, load, None, quads, cables)
    }

    /// [`Team::new`] with a rigid load of body `body` (MODEL.md "Rigid-body loads").
    pub fn new_rigid(
        name: impl Into<String>,
        gravity: f64,
        load: Load,
        body: RigidBody,
        quads: Vec<Quadrotor>,
        cables: Vec<Cable>,
    ) -> Result<Self, ScenarioError> {
        Self::build(name, gravity, load, Some(body), quads, cables)
    }

    fn build(
        name: impl Into<String>,
        gravity: f64,
        load: Load,
        body: Option<RigidBody>,
        quads: Vec<Quadrotor>,
        cables: Vec<Cable>,
    ) -> Result<Self, ScenarioError> {
        let n = quads.len();
        if cables.len() != n {
            return Err(invalid(
                "cable",
                format!("{} cables given for {n} quadrotors", cables.len()),
            ));
        }
        if !(2..=MAX_TEAM).contains(&n) {
            return Err(invalid(
                "team.count",
                format!("is {n}, but a team has 2 to {MAX_TEAM} quadrotors"),
            ));
        }
        let qs: Vec<String> = (0..n).map(|i| format!("quadrotor[{i}]")).collect();
        let cs: Vec<String> = (0..n).map(|i| format!("cable[{i}]")).collect();
        Self::check(name.into(), gravity, load, body, quads, cables, &qs, &cs)
    }

    fn check(
        name: String,
        gravity: f64,
        load: Load,
        body: Option<RigidBody>,
        quads: Vec<Quadrotor>,
        cables: Vec<Cable>,
        quad_src: &[String],
        cable_src: &[String],
    ) -> Result<Self, ScenarioError> {
        GRAVITY.check("gravity", gravity)?;
        MASS.check("load.mass", load.mass)?;
        COLLISION_RADIUS.check("load.collision_radius", load.collision_radius)?;
        let mut warnings = Vec::new();
        for (q, src) in quads.iter().zip(quad_src) {
            MASS.check(format!("{src}.mass"), q.mass)?;
            for (k, j) in q.inertia.iter().enumerate() {
                INERTIA.check(format!("{src}.inertia[{k}]"), *j)?;
            }
            ARM_LENGTH.check(format!("{src}.arm_length"), q.arm_length)?;
            TORQUE_CONSTANT.check(format!("{src}.torque_constant"), q.torque_constant)?;
            MAX_ROTOR_THRUST.check(format!("{src}.max_rotor_thrust"), q.max_rotor_thrust)?;
            COLLISION_RADIUS.check(format!("{src}.collision_radius"), q.collision_radius)?;
            warnings.extend(triangle_warning(src, q.inertia));
        }
        for (k, (c, src)) in cables.iter().zip(cable_src).enumerate() {
            CABLE_LENGTH.check(format!("{src}.length"), c.length)?;
            STIFFNESS.check(format!("{src}.stiffness"), c.stiffness)?;
            DAMPING.check(format!("{src}.damping"), c.damping)?;
            COLLISION_RADIUS.check(format!("{src}.collision_radius"), c.collision_radius)?;
            let reduced = 1.0 / quads[k].mass + 1.0 / load.mass;
            let omega = (c.stiffness * reduced).sqrt();
            if omega > MAX_CABLE_RATE {
                return Err(invalid(
                    format!("{src}.stiffness"),
                    format!(
                        "makes cable {k} ring at {} rad/s with quadrotor {k} and the load (sqrt(K (1/m_i + 1/m_L))); at most {} rad/s is supported: lower the stiffness or raise the masses",
                        Num(omega),
                        Num(MAX_CABLE_RATE)
                    ),
                ));
            }
            if c.damping * reduced > MAX_CABLE_RATE {
                return Err(invalid(
                    format!("{src}.damping"),
                    format!(
                        "damps cable {k} at a rate of {} /s (c (1/m_i + 1/m_L)); at most {} /s is supported: lower the damping or raise the masses",
                        Num(c.damping * reduced),
                        Num(MAX_CABLE_RATE)
                    ),
                ));
            }
        }
        let weight = (quads.iter().map(|q| q.mass).sum::<f64>() + load.mass) * gravity;
        let lift: f64 = quads.iter().map(|q| 4.0 * q.max_rotor_thrust).sum();
        if lift < weight {
            return Err(invalid(
                "quadrotor.max_rotor_thrust",
                format!(
                    "all rotors at full thrust give {lift:.3} N, less than the {weight:.3} N \
                     weight of the team and load; raise max_rotor_thrust or lower the masses"
                ),
            ));
        }
        let mut load_inverse_inertia = [1.0; 3];
        if let Some(body) = &body {
            if body.attachments.len() != quads.len() {
                return Err(invalid(
                    "load.attachments",
                    format!(
                        "has {} points for {} cables: give one per cable",
                        body.attachments.len(),
                        quads.len()
                    ),
                ));
            }
            for (k, j) in body.inertia.iter().enumerate() {
                INERTIA.check(format!("load.inertia[{k}]"), *j)?;
            }
            warnings.extend(triangle_warning("load", body.inertia));
            let j_min = body.inertia.iter().copied().fold(f64::INFINITY, f64::min);
            // The cable's pull at r_i turns the load too: that mode is bounded like the
            // translational one.
            for (k, (c, r)) in cables.iter().zip(&body.attachments).enumerate() {
                let arm2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
                let omega = (c.stiffness * arm2 / j_min).sqrt();
                if omega > MAX_CABLE_RATE {
                    return Err(invalid(
                        "load.inertia",
                        format!(
                            "with cable {k}'s stiffness and attachment makes the load turn at {} rad/s (sqrt(K |r|^2 / J_min)); at most {} rad/s is supported: raise the inertia or lower the stiffness",
                            Num(omega),
                            Num(MAX_CABLE_RATE)
                        ),
                    ));
                }
            }
            load_inverse_inertia = body.inertia.map(|j| 1.0 / j);
        }
        let inverse = quads
            .iter()
            .map(|q| {
                [
                    1.0 / q.mass,
                    1.0 / q.inertia[0],
                    1.0 / q.inertia[1],
                    1.0 / q.inertia[2],
                ]
            })
            .collect();
        Ok(Self {
            name,
            gravity,
            load,
            quads,
            cables,
            inverse,
            warnings,
            body,
            load_inverse_inertia,
        })
    }

    /// Scenario name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Gravitational acceleration `g` (m/s^2), along `-e3`.
    pub fn gravity(&self) -> f64 {
        self.gravity
    }
    /// The load.
    pub fn load(&self) -> &Load {
        &self.load
    }
    /// Quadrotor `i` is `quads()[i]`.
    pub fn quads(&self) -> &[Quadrotor] {
        &self.quads
    }
    /// `u_max` of every rotor, in MODEL.md's input layout (`4 n`).
    pub fn rotor_limits(&self) -> Vec<f64> {
        self.quads.iter().flat_map(|q| [q.max_rotor_thrust; 4]).collect()
    }
    /// Cable `i` joins quadrotor `i` to the load.
    pub fn cables(&self) -> &[Cable] {
        &self.cables
    }

    /// The load's kind.
    pub fn load_kind(&self) -> LoadKind {
        if self.body.is_some() {
            LoadKind::Rigid
        } else {
            LoadKind::Point
        }
    }

    /// The rigid load's body (`None` for a point load).
    pub fn rigid_body(&self) -> Option<&RigidBody> {
        self.body.as_ref()
    }

    /// Values the team accepted that are legal but physically odd (principal moments
    /// that break the triangle inequality), each a sentence naming the field. Tools
    /// print them; the dynamics do not depend on them.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Number of quadrotors `n`.
    pub fn n(&self) -> usize {
        self.quads.len()
    }

    /// A built-in scenario's team by name (`paper3`, ...), or a scenario file's.
    pub fn open(name_or_path: &str) -> Result<Self, ScenarioError> {
        Scenario::load(name_or_path)?.team()
    }

    /// The team left when quadrotor `lost` is gone (it stopped, or its cable broke), its
    /// load `extra_load_mass` heavier (a stopped quadrotor hanging from the load on its
    /// cable). Quadrotors after `lost` move down one index. `None` for a rigid load (its
    /// attachments and inertia would change too) or when fewer than two would remain.
    pub fn without(&self, lost: usize, extra_load_mass: f64) -> Option<Team> {
        if self.body.is_some() || self.n() < 3 || lost >= self.n() || !(extra_load_mass >= 0.0) {
            return None;
        }
        fn all_but<T: Clone>(v: &[T], lost: usize) -> Vec<T> {
            v.iter()
                .enumerate()
                .filter(|(i, _)| *i != lost)
                .map(|(_, x)| x.clone())
                .collect()
        }
        Some(Team {
            name: format!("{} without quad{lost}", self.name),
            gravity: self.gravity,
            load: Load {
                mass: self.load.mass + extra_load_mass,
                collision_radius: self.load.collision_radius,
            },
            quads: all_but(&self.quads, lost),
            cables: all_but(&self.cables, lost),
            inverse: all_but(&self.inverse, lost),
            warnings: Vec::new(),
            body: None,
            load_inverse_inertia: self.load_inverse_inertia,
        })
    }

    /// Total mass of quadrotors and load (kg).
    pub fn total_mass(&self) -> f64 {
        self.quads.iter().map(|q| q.mass).sum::<f64>() + self.load.mass
    }
}

/// The warning for principal moments that break the triangle inequality `J_a <= J_b +
/// J_c` (legal here, since the equations do not need it, but no real body's).
fn triangle_warning(src: &str, inertia: [f64; 3]) -> Option<String> {
    let [jx, jy, jz] = inertia;
    [(jx, jy, jz, 'x'), (jy, jx, jz, 'y'), (jz, jx, jy, 'z')]
        .into_iter()
        .find(|(a, b, c, _)| *a > (b + c) * (1.0 + 1e-12))
        .map(|(a, b, c, name)| {
            format!(
                "{src}.inertia: J{name} = {} exceeds the sum of the other two ({}); no rigid body has such moments (check the order x, y, z)",
                Num(a),
                Num(b + c)
            )
        })
}

/// 1-based (line, column) of a byte offset.
pub(crate) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_is_valid() {
        for name in builtin_names() {
            let team = Team::open(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(team.n() >= 2);
        }
    }

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("ab\ncd", 0), (1, 1));
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
    }
}
