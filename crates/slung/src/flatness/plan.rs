//! Flat plans through waypoints: the load path by minimum snap, the tension paths by one
//! of three modes, the yaws held or planned; the full state and inputs by the flat map,
//! with feasibility margins sampled densely along the whole plan.

use super::attitude::{AttitudePlan, plan_attitude, quat_from_rpy};
use super::rigid::{Grasp, Internal, RigidOutputs, TensionBand, rigid_flat_map};
use super::{FlatError, FlatJet, FlatOutputs, FlatPoint, JET_LEN, dynamics_residual, flat_map, undamped};
use crate::dynamics::Layout;
use crate::equilibrium::Equilibrium;
use crate::io::WaypointFile;
use crate::math::{Jet, jet3, quat_to_matrix};
use crate::model::Team;
use crate::numfmt::Num;
use crate::poly::{PiecewisePolynomial, PlanSettings, plan};
use crate::trajectory::{SampledTrajectory, Trajectory};
use crate::world::{Environment, Tightest, least_clearance};

/// Load waypoints, with optional yaws and tension vectors (MODEL.md's waypoint file).
#[derive(Clone, Debug, PartialEq)]
pub struct Waypoints {
    /// Times (s), strictly increasing; the first is the plan's start.
    pub times: Vec<f64>,
    /// Load positions (m).
    pub load: Vec<[f64; 3]>,
    /// Yaw of every quadrotor at every waypoint (rad), or none (the equilibrium's yaws).
    pub yaws: Option<Vec<Vec<f64>>>,
    /// `F_1 .. F_{n-1}` at every waypoint (N), for [`TensionMode::Waypoints`].
    pub tensions: Option<Vec<Vec<[f64; 3]>>>,
    /// A rigid load's attitude at every waypoint (Z-Y-X angles, rad; level with yaw 0
    /// where a waypoint gives none), when any waypoint gives one
    /// ([`crate::flatness::attitude::plan_attitude`] plans through them).
    pub load_attitude: Option<Vec<[f64; 3]>>,
    /// A rigid load's body-frame cable forces `f_0 .. f_{n-1}` at every waypoint (N), for
    /// [`TensionMode::Waypoints`] with a rigid load: their internal parts are planned.
    pub cable_forces: Option<Vec<Vec<[f64; 3]>>>,
}

impl Waypoints {
    /// Load positions at times; no yaws or tensions.
    pub fn new(times: Vec<f64>, load: Vec<[f64; 3]>) -> Self {
        Self {
            times,
            load,
            yaws: None,
            tensions: None,
            load_attitude: None,
            cable_forces: None,
        }
    }

    /// From a parsed file, checked for a team of `n`: yaws and tensions are given at every
    /// waypoint or at none, with `n` yaws and `n - 1` tension vectors each.
    pub fn from_file(file: &WaypointFile, n: usize) -> Result<Self, FlatError> {
        let w = &file.waypoint;
        let all_or_none = |what: &str, given: usize| {
            if given != 0 && given != w.len() {
                Err(FlatError::Input(format!(
                    "waypoints: `{what}` is given at {given} of {} waypoints; give it at every waypoint or at none",
                    w.len()
                )))
            } else {
                Ok(given != 0)
            }
        };
        let has_yaw = all_or_none("yaw", w.iter().filter(|p| p.yaw.is_some()).count())?;
        let has_tensions = all_or_none("tensions", w.iter().filter(|p| p.tensions.is_some()).count())?;
        let has_forces = all_or_none(
            "cable_forces",
            w.iter().filter(|p| p.cable_forces.is_some()).count(),
        )?;
        for (k, p) in w.iter().enumerate() {
            if let Some(y) = &p.yaw
                && y.len() != n
            {
                return Err(FlatError::Input(format!(
                    "waypoint {k}: `yaw` has {} values, the team has {n} quadrotors",
                    y.len()
                )));
            }
            if let Some(f) = &p.cable_forces
                && f.len() != n
            {
                return Err(FlatError::Input(format!(
                    "waypoint {k}: `cable_forces` has {} vectors; a team of {n} has {n} cables",
                    f.len()
                )));
            }
            if let Some(f) = &p.tensions
                && f.len() + 1 != n
            {
                return Err(FlatError::Input(format!(
                    "waypoint {k}: `tensions` has {} vectors; a team of {n} needs F_1..F_{} ({} vectors)",
                    f.len(),
                    n - 1,
                    n - 1
                )));
            }
        }
        Ok(Self {
            times: w.iter().map(|p| p.t).collect(),
            load: w.iter().map(|p| p.load).collect(),
            yaws: has_yaw.then(|| w.iter().map(|p| p.yaw.clone().unwrap_or_default()).collect()),
            tensions: has_tensions
                .then(|| w.iter().map(|p| p.tensions.clone().unwrap_or_default()).collect()),
            load_attitude: w
                .iter()
                .any(|p| p.load_attitude.is_some())
                .then(|| w.iter().map(|p| p.load_attitude.unwrap_or([0.0; 3])).collect()),
            cable_forces: has_forces.then(|| {
                w.iter()
                    .map(|p| p.cable_forces.clone().unwrap_or_default())
                    .collect()
            }),
        })
    }

    /// Parses MODEL.md's waypoint TOML for a team of `n`.
    pub fn parse(text: &str, n: usize) -> Result<Self, FlatError> {
        let file = WaypointFile::parse(text).map_err(|e| FlatError::Input(format!("waypoints: {e}")))?;
        Self::from_file(&file, n)
    }
}

/// How the tension paths `F_1 .. F_{n-1}` (point load) or the internal forces (rigid
/// load) are chosen.
///
/// With a rigid load the wrench the motion needs is always spread by `G^+` (the least
/// cable forces that make it), and the mode picks the internal forces `lambda` on top:
/// `Hold` and `Share` both hold the equilibrium's (`lambda = N^T f*`, so at rest the
/// equilibrium's forces come back exactly); `Band` keeps every tension within a band with
/// the least internal force ([`TensionBand`] says what it guarantees); `Waypoints` plans
/// `lambda` through the internal parts of the `cable_forces` given at every waypoint.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum TensionMode {
    /// The paper's: `F_1 .. F_{n-1}` held at the equilibrium's values, so cable 0 alone
    /// takes every change of load force, `F_0 = F_0* + m_L a_L`. Guarantees constant
    /// tensions in cables `1 .. n-1`; cable 0 may go slack under modest accelerations.
    Hold,
    /// Every cable keeps its equilibrium tension vector and takes its equilibrium share of
    /// the load's acceleration force: `F_i = F_i* + (T_i* / sum_j T_j*) m_L a_L`. The
    /// forces balance the load exactly for any `n`; directions tilt with the acceleration
    /// as a pendulum's would, and every tension stays positive while
    /// `|m_L a_L| < min_i T_i* (sum_j T_j*) / T_i*` (margins report it along the plan).
    #[default]
    Share,
    /// `F_1 .. F_{n-1}` planned by the same minimum-derivative planner through tension
    /// vectors given at every waypoint. Guarantees only what those vectors imply; check
    /// the margins.
    Waypoints,
    /// Rigid loads only: every tension within `[min, max]` by the least internal force.
    Band(TensionBand),
}

/// Hard limits a plan is checked against (the rotor limits come from the team).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Smallest allowed cable tension (N). Default 0 (tensions must stay positive).
    pub min_tension: f64,
    /// Largest tilt of any body z axis from vertical (rad). Default 60 degrees.
    pub max_tilt: f64,
    /// Smallest distance between quadrotor centres (m). Default 0.5.
    pub min_separation: f64,
    /// Largest tilt of a rigid load's body z axis from vertical (rad). Default 90 degrees.
    pub max_load_tilt: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            min_tension: 0.0,
            max_tilt: 60f64.to_radians(),
            min_separation: 0.5,
            max_load_tilt: std::f64::consts::FRAC_PI_2,
        }
    }
}

/// Settings of [`plan_flat`].
#[derive(Clone, Debug, PartialEq)]
pub struct FlatSettings {
    /// The polynomial planner (load path; yaw and tension paths too). Default: minimum
    /// snap, degree 13, 6 continuous derivatives, rest at both ends.
    pub poly: PlanSettings,
    /// Tension mode. Default [`TensionMode::Share`].
    pub tensions: TensionMode,
    /// Limits the margins are judged by.
    pub limits: Limits,
    /// Spacing of the margin samples (s). Default 0.001.
    pub sample_dt: f64,
}

impl Default for FlatSettings {
    fn default() -> Self {
        Self {
            poly: PlanSettings::default(),
            tensions: TensionMode::default(),
            limits: Limits::default(),
            sample_dt: 1e-3,
        }
    }
}

/// An extreme value along a plan: the value, when, and which cable, quadrotor or rotor
/// (`index`; a pair of quadrotors is `index` and `other`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extreme {
    /// The value.
    pub value: f64,
    /// When (s).
    pub t: f64,
    /// Which cable or quadrotor (or the first of a pair).
    pub index: usize,
    /// The rotor (for thrusts) or second quadrotor of a pair; otherwise 0.
    pub other: usize,
}

impl Extreme {
    fn new(value: f64) -> Self {
        Self {
            value,
            t: f64::NAN,
            index: 0,
            other: 0,
        }
    }
    fn take(&mut self, value: f64, t: f64, index: usize, other: usize, smaller: bool) {
        if (smaller && value < self.value) || (!smaller && value > self.value) {
            *self = Self {
                value,
                t,
                index,
                other,
            };
        }
    }
}

/// Feasibility margins of a plan, sampled every `sample_dt` along it, ends included.
#[derive(Clone, Debug, PartialEq)]
pub struct Margins {
    /// Sample times checked.
    pub samples: usize,
    /// Smallest cable tension (N; `index` = cable).
    pub min_tension: Extreme,
    /// Largest rotor thrust (N; `index` = quadrotor, `other` = rotor).
    pub max_rotor: Extreme,
    /// Smallest rotor thrust (N).
    pub min_rotor: Extreme,
    /// Largest tilt from vertical (rad; `index` = quadrotor).
    pub max_tilt: Extreme,
    /// Smallest distance between two quadrotors (m).
    pub min_separation: Extreme,
    /// Least headroom `u_max - u` of any rotor (N), for teams with mixed limits.
    pub min_headroom: Extreme,
    /// Largest dynamics residual `|x' - f(x, u)| / max(1, |f|)` at the samples.
    pub max_residual: f64,
    /// A rigid load's largest tilt from level (rad; NaN for a point load).
    pub max_load_tilt: Extreme,
    /// A rigid load's attitude error: the largest angle between the plan's attitude at a
    /// waypoint's time and the `load_attitude` asked for there (rad; 0 for a point load).
    pub load_attitude_error: f64,
}

impl Margins {
    /// Every hard limit the plan breaks, as sentences that say what and when.
    pub fn violations(&self, limits: &Limits) -> Vec<String> {
        let mut out = Vec::new();
        let m = &self.min_tension;
        if !(m.value > limits.min_tension) {
            out.push(format!(
                "cable {} tension falls to {:.4} N at t = {:.3} s (limit: above {} N)",
                m.index, m.value, m.t, limits.min_tension
            ));
        }
        let h = &self.min_headroom;
        if h.value < 0.0 {
            out.push(format!(
                "quadrotor {} rotor {} needs {:.4} N more than its max_rotor_thrust at t = {:.3} s",
                h.index, h.other, -h.value, h.t
            ));
        }
        let r = &self.min_rotor;
        if r.value < 0.0 {
            out.push(format!(
                "quadrotor {} rotor {} would need a negative thrust {:.4} N at t = {:.3} s",
                r.index, r.other, r.value, r.t
            ));
        }
        let a = &self.max_tilt;
        if a.value > limits.max_tilt {
            out.push(format!(
                "quadrotor {} tilts {:.1} degrees at t = {:.3} s (limit {:.1})",
                a.index,
                a.value.to_degrees(),
                a.t,
                limits.max_tilt.to_degrees()
            ));
        }
        let l = &self.max_load_tilt;
        if l.value > limits.max_load_tilt {
            out.push(format!(
                "the load tilts {:.1} degrees at t = {:.3} s (limit {:.1})",
                l.value.to_degrees(),
                l.t,
                limits.max_load_tilt.to_degrees()
            ));
        }
        let d = &self.min_separation;
        if d.value < limits.min_separation {
            out.push(format!(
                "quadrotors {} and {} come within {:.3} m at t = {:.3} s (limit {} m)",
                d.index, d.other, d.value, d.t, limits.min_separation
            ));
        }
        out
    }
}

/// The tension paths `F_1 .. F_{n-1}` of a plan.
#[derive(Clone, Debug, PartialEq)]
enum TensionPaths {
    /// Constant `F_1 .. F_{n-1}`.
    Hold(Vec<[f64; 3]>),
    /// `F_i* + w_i m_L a_L` for `i >= 1`.
    Share { base: Vec<[f64; 3]>, weights: Vec<f64> },
    /// Planned polynomials, dimension `3 (n - 1)`.
    Planned(PiecewisePolynomial),
}

/// The internal forces of a rigid plan.
#[derive(Clone, Debug, PartialEq)]
enum InternalPaths {
    /// Constant (the equilibrium's).
    Hold(Vec<f64>),
    /// Chosen by a band at each time, the search started from the nearest entry of a
    /// table of solutions every [`BAND_TABLE_STEP`] from the plan's start (each entry
    /// `(lambda, W)`, tabulated in time order when the plan is built, so a time's answer
    /// does not depend on which times were asked for before).
    Band {
        band: TensionBand,
        table: Vec<(Vec<f64>, [f64; 6])>,
        start: f64,
    },
    /// Planned polynomials, dimension `3 n - 6`.
    Planned(PiecewisePolynomial),
}

/// Spacing of the band's table of warm starts (s).
const BAND_TABLE_STEP: f64 = 0.01;

/// The cable forces of a plan: a point load's tension paths, or a rigid load's attitude
/// and internal forces.
#[derive(Clone, Debug)]
enum Forces {
    Point(TensionPaths),
    Rigid {
        grasp: Grasp,
        attitude: AttitudePlan,
        internal: InternalPaths,
    },
}

/// The flat outputs of a plan at one time.
#[derive(Clone, Debug, PartialEq)]
pub enum PlanOutputs {
    /// A point load's.
    Point(Box<FlatOutputs>),
    /// A rigid load's.
    Rigid(Box<RigidOutputs>),
}

/// The yaw paths of a plan.
#[derive(Clone, Debug, PartialEq)]
enum YawPaths {
    Hold(Vec<f64>),
    Planned(PiecewisePolynomial),
}

/// A plan in flat outputs, and through the flat map a [`Trajectory`] of full states and
/// inputs that satisfies the dynamics exactly (to rounding) while every cable is taut.
#[derive(Clone, Debug)]
pub struct FlatPlan {
    team: Team,
    load: PiecewisePolynomial,
    forces: Forces,
    yaws: YawPaths,
    margins: Margins,
}

/// Jets of a piecewise polynomial's value at `t`, one per dimension.
fn jets(p: &PiecewisePolynomial, t: f64, scratch: &mut Vec<f64>) -> Vec<FlatJet> {
    let dim = p.dim();
    scratch.resize(JET_LEN * dim, 0.0);
    p.derivatives_into(t, JET_LEN - 1, scratch);
    (0..dim)
        .map(|d| {
            let derivs: Vec<f64> = (0..JET_LEN).map(|r| scratch[r * dim + d]).collect();
            Jet::from_derivatives(&derivs)
        })
        .collect()
}

impl FlatPlan {
    /// The team it was planned for.
    pub fn team(&self) -> &Team {
        &self.team
    }

    /// The load path.
    pub fn load_path(&self) -> &PiecewisePolynomial {
        &self.load
    }

    /// A rigid load's attitude path (`None` for a point load).
    pub fn attitude_path(&self) -> Option<&AttitudePlan> {
        match &self.forces {
            Forces::Rigid { attitude, .. } => Some(attitude),
            Forces::Point(_) => None,
        }
    }

    /// Margins sampled along the plan when it was built.
    pub fn margins(&self) -> &Margins {
        &self.margins
    }

    /// The flat outputs at `t` (clamped to the plan's span).
    pub fn outputs(&self, t: f64) -> PlanOutputs {
        let t = t.clamp(self.load.start(), self.load.end());
        let mut scratch = Vec::new();
        let l = jets(&self.load, t, &mut scratch);
        let load = [l[0], l[1], l[2]];
        let n = self.team.n();
        let yaws = match &self.yaws {
            YawPaths::Hold(y) => y.iter().map(|v| FlatJet::constant(*v)).collect(),
            YawPaths::Planned(p) => jets(p, t, &mut scratch),
        };
        let tensions = match &self.forces {
            Forces::Point(TensionPaths::Hold(f)) => f.iter().map(|v| v.map(FlatJet::constant)).collect(),
            Forces::Point(TensionPaths::Share { base, weights }) => {
                let ma = jet3::scale(
                    jet3::diff(jet3::diff(load)),
                    FlatJet::constant(self.team.load().mass),
                );
                (1..n)
                    .map(|i| {
                        jet3::add(
                            base[i].map(FlatJet::constant),
                            jet3::scale(ma, FlatJet::constant(weights[i])),
                        )
                    })
                    .collect()
            }
            Forces::Point(TensionPaths::Planned(p)) => {
                let f = jets(p, t, &mut scratch);
                (0..n - 1)
                    .map(|i| [f[3 * i], f[3 * i + 1], f[3 * i + 2]])
                    .collect()
            }
            Forces::Rigid {
                attitude, internal, ..
            } => {
                let phi = jets(&attitude.path, t, &mut scratch);
                let internal = match internal {
                    InternalPaths::Hold(l) => {
                        Internal::Given(l.iter().map(|v| FlatJet::constant(*v)).collect())
                    }
                    InternalPaths::Band { band, table, start } => {
                        let k = ((t - start) / BAND_TABLE_STEP).round().max(0.0) as usize;
                        let (lambda, wrench) = &table[k.min(table.len() - 1)];
                        Internal::Band {
                            band: *band,
                            start: lambda.clone(),
                            start_wrench: *wrench,
                        }
                    }
                    InternalPaths::Planned(p) => Internal::Given(jets(p, t, &mut scratch)),
                };
                return PlanOutputs::Rigid(Box::new(RigidOutputs {
                    load,
                    attitude: (attitude.origin, [phi[0], phi[1], phi[2]]),
                    internal,
                    yaws,
                }));
            }
        };
        PlanOutputs::Point(Box::new(FlatOutputs { load, tensions, yaws }))
    }

    /// State, input and more at `t` (clamped to the plan's span).
    pub fn point(&self, t: f64) -> Result<FlatPoint, FlatError> {
        let t = t.clamp(self.load.start(), self.load.end());
        match (self.outputs(t), &self.forces) {
            (PlanOutputs::Rigid(z), Forces::Rigid { grasp, .. }) => rigid_flat_map(&self.team, grasp, &z, t),
            (PlanOutputs::Point(z), _) => flat_map(&self.team, &z, t),
            (PlanOutputs::Rigid(_), Forces::Point(_)) => unreachable!("rigid outputs come from a rigid plan"),
        }
    }

    /// Sample times every `dt` from start to end, the end included. Fails when `dt` is
    /// not positive or gives more than [`MAX_SAMPLES`](crate::limits::MAX_SAMPLES).
    pub fn sample_times(&self, dt: f64) -> Result<Vec<f64>, FlatError> {
        check_samples(self.load.end() - self.load.start(), dt, "sample interval")?;
        Ok(crate::trajectory::sample_times(
            self.load.start(),
            self.load.end(),
            dt,
        ))
    }

    /// The plan sampled every `dt` as knots of a [`SampledTrajectory`] (at most
    /// [`MAX_VALUES`](crate::limits::MAX_VALUES) values).
    pub fn sample(&self, dt: f64) -> Result<SampledTrajectory, FlatError> {
        let times = self.sample_times(dt)?;
        let lay = self.team.layout();
        crate::limits::check(
            format!("sampling the plan every {} s", Num(dt)),
            (times.len() * (lay.state_len() + lay.input_len())) as f64,
            crate::limits::MAX_VALUES,
            "values",
        )
        .map_err(|e| FlatError::Input(e.to_string()))?;
        let (mut states, mut inputs) = (Vec::new(), Vec::new());
        for &t in &times {
            let p = self.point(t)?;
            states.extend_from_slice(&p.state);
            inputs.extend_from_slice(&p.input);
        }
        SampledTrajectory::new(self.team.layout(), times, states, inputs)
            .map_err(|e| FlatError::Input(e.to_string()))
    }

    /// Writes the plan sampled every `dt` as MODEL.md's trajectory CSV (state, inputs,
    /// tensions), numbers in shortest round-trip form.
    pub fn write_csv(&self, w: impl std::io::Write, dt: f64) -> Result<(), FlatError> {
        self.write_csv_in(w, dt, None)
    }

    /// [`FlatPlan::write_csv`], with a `clearance` column (the least clearance at each
    /// sample) when checked against an environment.
    pub fn write_csv_in(
        &self,
        w: impl std::io::Write,
        dt: f64,
        env: Option<&Environment>,
    ) -> Result<(), FlatError> {
        use std::io::Write;
        let io = |e: std::io::Error| FlatError::Input(format!("writing the plan: {e}"));
        let mut w = std::io::BufWriter::new(w);
        let mut header = crate::io::trajectory_header(self.team.layout());
        if env.is_some() {
            header.push(crate::world::CLEARANCE_COLUMN.to_string());
        }
        writeln!(w, "{}", header.join(",")).map_err(io)?;
        for t in self.sample_times(dt)? {
            let p = self.point(t)?;
            write!(w, "{}", Num(t)).map_err(io)?;
            for v in p.state.iter().chain(&p.input).chain(&p.tensions) {
                write!(w, ",{}", Num(*v)).map_err(io)?;
            }
            if let Some(env) = env {
                let c = least_clearance(&self.team, env, &p.state).map_or(f64::INFINITY, |c| c.value);
                write!(w, ",{}", Num(c)).map_err(io)?;
            }
            writeln!(w).map_err(io)?;
        }
        w.flush().map_err(io)
    }

    /// The plan's tightest pair in an environment, sampled every `dt`.
    pub fn tightest(&self, env: &Environment, dt: f64) -> Result<Option<Tightest>, FlatError> {
        let times = self.sample_times(dt)?;
        let mut best: Option<Tightest> = None;
        for t in times {
            let p = self.point(t)?;
            if let Some(c) = least_clearance(&self.team, env, &p.state)
                && best.is_none_or(|b| c.value < b.clearance.value)
            {
                best = Some(Tightest { t, clearance: c });
            }
        }
        Ok(best)
    }
}

/// Checks that sampling a span of `span` s every `dt` s gives a bounded count.
fn check_samples(span: f64, dt: f64, what: &str) -> Result<usize, FlatError> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(FlatError::Input(format!(
            "{what} must be positive and finite, got {}",
            Num(dt)
        )));
    }
    crate::limits::check(
        format!("{what} {} s over the plan's {} s", Num(dt), Num(span)),
        crate::limits::count(span, dt),
        crate::limits::MAX_SAMPLES,
        "samples",
    )
    .map_err(|e| FlatError::Input(format!("{e}: sample less often or shorten the plan")))
}

impl Trajectory for FlatPlan {
    fn layout(&self) -> Layout {
        self.team.layout()
    }
    fn start(&self) -> f64 {
        self.load.start()
    }
    fn end(&self) -> f64 {
        self.load.end()
    }
    /// The flat map's state; NaN where the map does not exist (never at the margin samples).
    fn state(&self, t: f64, out: &mut [f64]) {
        match self.point(t) {
            Ok(p) => out.copy_from_slice(&p.state),
            Err(_) => out.fill(f64::NAN),
        }
    }
    fn input(&self, t: f64, out: &mut [f64]) {
        match self.point(t) {
            Ok(p) => out.copy_from_slice(&p.input),
            Err(_) => out.fill(f64::NAN),
        }
    }
    fn state_input(&self, t: f64, x: &mut [f64], u: &mut [f64]) {
        match self.point(t) {
            Ok(p) => {
                x.copy_from_slice(&p.state);
                u.copy_from_slice(&p.input);
            }
            Err(_) => {
                x.fill(f64::NAN);
                u.fill(f64::NAN);
            }
        }
    }
}

/// A rigid load's attachment points in the world `x_L + R_L r_i` (`None`: a point load).
fn load_anchors(team: &Team, state: &[f64]) -> Option<Vec<[f64; 3]>> {
    let lay = team.layout();
    let body = team.rigid_body()?;
    let q: [f64; 4] = state[lay.load_quaternion()?].try_into().expect("quaternion");
    let r = quat_to_matrix(crate::math::quat_normalize(q));
    let xl = &state[lay.load_position()];
    Some(
        body.attachments
            .iter()
            .map(|a| std::array::from_fn(|k| xl[k] + r[k][0] * a[0] + r[k][1] * a[1] + r[k][2] * a[2]))
            .collect(),
    )
}

/// The tension vectors `F_i = T_i q_i` of an equilibrium (world frame), and its yaws.
fn equilibrium_outputs(team: &Team, eq: &Equilibrium) -> Result<(Vec<[f64; 3]>, Vec<f64>), FlatError> {
    let lay = team.layout();
    if eq.state.len() != lay.state_len() || eq.tensions.len() != team.n() {
        return Err(FlatError::Shape(format!(
            "the equilibrium has {} state entries and {} tensions; a team of {} needs {} and {}",
            eq.state.len(),
            eq.tensions.len(),
            team.n(),
            lay.state_len(),
            team.n()
        )));
    }
    let xl = &eq.state[lay.load_position()];
    let anchors = load_anchors(team, &eq.state);
    let forces = (0..team.n())
        .map(|i| {
            let xi = &eq.state[lay.quad_position(i)];
            let p = anchors.as_ref().map_or([xl[0], xl[1], xl[2]], |a| a[i]);
            let d = [xi[0] - p[0], xi[1] - p[1], xi[2] - p[2]];
            let len = crate::math::norm(d);
            d.map(|v| eq.tensions[i] * v / len)
        })
        .collect();
    let yaws = (0..team.n())
        .map(|i| {
            let q: [f64; 4] = eq.state[lay.quad_quaternion(i)].try_into().expect("quaternion");
            let r = quat_to_matrix(q);
            r[1][0].atan2(r[0][0])
        })
        .collect();
    Ok((forces, yaws))
}

/// Plans through `waypoints`: the load path by [`plan`], the tension paths by
/// `settings.tensions` about the equilibrium `eq` (only its tension vectors and yaws are
/// used; the formation moves with the load), and the yaws held at `eq`'s or planned
/// through the waypoints' yaws. Then samples the flat map every `settings.sample_dt` and
/// records the margins.
///
/// Errors: damped cables, bad waypoints or settings, a polynomial plan that fails, and
/// any sample where the map does not exist (a tension or thrust that is not positive).
/// Limits are not errors here: read [`FlatPlan::margins`] and [`Margins::violations`].
pub fn plan_flat(
    team: &Team,
    eq: &Equilibrium,
    waypoints: &Waypoints,
    settings: &FlatSettings,
) -> Result<FlatPlan, FlatError> {
    if team.rigid_body().is_none() && waypoints.load_attitude.is_some() {
        return Err(FlatError::Input(
            "waypoints: `load_attitude` is for a rigid load; this team's load is a point".into(),
        ));
    }
    undamped(team)?;
    if !(settings.sample_dt > 0.0) || !settings.sample_dt.is_finite() {
        return Err(FlatError::Input(format!(
            "sample_dt must be positive and finite, got {}",
            Num(settings.sample_dt)
        )));
    }
    let n = team.n();
    if let (Some(first), Some(last)) = (waypoints.times.first(), waypoints.times.last()) {
        check_samples(last - first, settings.sample_dt, "the margins' sample_dt")?;
    }
    if team.rigid_body().is_some() && waypoints.tensions.is_some() {
        return Err(FlatError::Input(
            "waypoints: `tensions` (F_1..F_{n-1}) is for a point load; a rigid load's internal forces come from `cable_forces` (n body-frame vectors, with tension mode `waypoints`)"
                .into(),
        ));
    }
    if team.rigid_body().is_none() && waypoints.cable_forces.is_some() {
        return Err(FlatError::Input(
            "waypoints: `cable_forces` is for a rigid load; this team's load is a point (use `tensions`)"
                .into(),
        ));
    }
    if waypoints.load.len() != waypoints.times.len() {
        return Err(FlatError::Input(format!(
            "{} waypoint times but {} load positions",
            waypoints.times.len(),
            waypoints.load.len()
        )));
    }
    let (forces, eq_yaws) = equilibrium_outputs(team, eq)?;
    let load_values: Vec<Vec<f64>> = waypoints.load.iter().map(|p| p.to_vec()).collect();
    let load = plan(&waypoints.times, &load_values, &settings.poly)?;
    let forces = if team.rigid_body().is_some() {
        rigid_forces(team, eq, &forces, waypoints, settings)?
    } else {
        Forces::Point(point_tensions(eq, forces, waypoints, settings)?)
    };
    let yaws = match &waypoints.yaws {
        None => YawPaths::Hold(eq_yaws),
        Some(y) => YawPaths::Planned(plan(&waypoints.times, y, &settings.poly)?),
    };
    let mut plan = FlatPlan {
        team: team.clone(),
        load,
        forces,
        yaws,
        margins: Margins {
            samples: 0,
            min_tension: Extreme::new(f64::INFINITY),
            max_rotor: Extreme::new(f64::NEG_INFINITY),
            min_rotor: Extreme::new(f64::INFINITY),
            max_tilt: Extreme::new(f64::NEG_INFINITY),
            min_separation: Extreme::new(f64::INFINITY),
            min_headroom: Extreme::new(f64::INFINITY),
            max_residual: 0.0,
            max_load_tilt: Extreme::new(if team.rigid_body().is_some() {
                f64::NEG_INFINITY
            } else {
                f64::NAN
            }),
            load_attitude_error: 0.0,
        },
    };
    tabulate_band(&mut plan)?;
    let asked: Option<Vec<(f64, [f64; 3])>> = team.rigid_body().map(|_| {
        let a = waypoints
            .load_attitude
            .clone()
            .unwrap_or_else(|| vec![[0.0; 3]; waypoints.times.len()]);
        waypoints.times.iter().copied().zip(a).collect()
    });
    plan.margins = measure(&plan, settings.sample_dt, n, asked.as_deref())?;
    Ok(plan)
}

/// A point load's tension paths for the mode.
fn point_tensions(
    eq: &Equilibrium,
    forces: Vec<[f64; 3]>,
    waypoints: &Waypoints,
    settings: &FlatSettings,
) -> Result<TensionPaths, FlatError> {
    Ok(match (settings.tensions, &waypoints.tensions) {
        (TensionMode::Waypoints, None) => {
            return Err(FlatError::Input(
                "tension mode `waypoints` needs `tensions` (F_1..F_{n-1}) at every waypoint".into(),
            ));
        }
        (TensionMode::Band(_), _) => {
            return Err(FlatError::Input(
                "tension mode `band` is for a rigid load, whose internal forces it chooses; a point load's tensions follow from `share`, `hold` or `waypoints`".into(),
            ));
        }
        (TensionMode::Hold | TensionMode::Share, Some(_)) => {
            return Err(FlatError::Input(
                "the waypoints give `tensions`; use tension mode `waypoints` to plan through them".into(),
            ));
        }
        (TensionMode::Hold, None) => TensionPaths::Hold(forces[1..].to_vec()),
        (TensionMode::Share, None) => {
            let total: f64 = eq.tensions.iter().sum();
            TensionPaths::Share {
                base: forces,
                weights: eq.tensions.iter().map(|t| t / total).collect(),
            }
        }
        (TensionMode::Waypoints, Some(f)) => {
            let values: Vec<Vec<f64>> = f.iter().map(|w| w.iter().flatten().copied().collect()).collect();
            TensionPaths::Planned(plan(&waypoints.times, &values, &settings.poly)?)
        }
    })
}

/// A rigid load's attitude path and internal forces for the mode.
fn rigid_forces(
    team: &Team,
    eq: &Equilibrium,
    world_forces: &[[f64; 3]],
    waypoints: &Waypoints,
    settings: &FlatSettings,
) -> Result<Forces, FlatError> {
    let grasp = Grasp::new(team)?;
    let lay = team.layout();
    let q: [f64; 4] = eq.state[lay.load_quaternion().expect("rigid")]
        .try_into()
        .expect("quaternion");
    let r_eq = quat_to_matrix(crate::math::quat_normalize(q));
    let body: Vec<[f64; 3]> = world_forces
        .iter()
        .map(|f| std::array::from_fn(|k| r_eq[0][k] * f[0] + r_eq[1][k] * f[1] + r_eq[2][k] * f[2]))
        .collect();
    let attitudes = waypoints
        .load_attitude
        .clone()
        .unwrap_or_else(|| vec![[0.0; 3]; waypoints.times.len()]);
    let attitude = plan_attitude(&waypoints.times, &attitudes, &settings.poly)?;
    let internal = match (settings.tensions, &waypoints.cable_forces) {
        (TensionMode::Hold | TensionMode::Share | TensionMode::Band(_), Some(_)) => {
            return Err(FlatError::Input(
                "the waypoints give `cable_forces`; use tension mode `waypoints` to plan the internal forces through them".into(),
            ));
        }
        (TensionMode::Waypoints, None) => {
            return Err(FlatError::Input(
                "tension mode `waypoints` with a rigid load needs `cable_forces` (n body-frame vectors) at every waypoint".into(),
            ));
        }
        (TensionMode::Waypoints, Some(f)) => {
            let values: Vec<Vec<f64>> = f.iter().map(|w| grasp.internal_of(w)).collect();
            InternalPaths::Planned(plan(&waypoints.times, &values, &settings.poly)?)
        }
        (TensionMode::Hold | TensionMode::Share, None) => InternalPaths::Hold(grasp.internal_of(&body)),
        (TensionMode::Band(band), None) => {
            band.validate()?;
            if let Some((i, t)) = eq
                .tensions
                .iter()
                .enumerate()
                .find(|(_, t)| !(**t > band.min && **t < band.max))
            {
                return Err(FlatError::Input(format!(
                    "the equilibrium's cable {i} tension {t:.4} N is outside the band [{}, {}] N; the band's search starts from the equilibrium: widen the band or give an equilibrium inside it",
                    band.min, band.max
                )));
            }
            let mut wrench = [0.0; 6];
            for (f, r) in body.iter().zip(grasp.attachments()) {
                let tq = crate::math::cross(*r, *f);
                for k in 0..3 {
                    wrench[k] += f[k];
                    wrench[3 + k] += tq[k];
                }
            }
            InternalPaths::Band {
                band,
                table: vec![(grasp.internal_of(&body), wrench)],
                start: waypoints.times.first().copied().unwrap_or(0.0),
            }
        }
    };
    Ok(Forces::Rigid {
        grasp,
        attitude,
        internal,
    })
}

/// Fills a band plan's table of warm starts in time order, each entry's search started
/// from the one before (the first is the equilibrium's).
fn tabulate_band(plan: &mut FlatPlan) -> Result<(), FlatError> {
    let (start, end) = (plan.load.start(), plan.load.end());
    let Forces::Rigid {
        internal: InternalPaths::Band { .. },
        ..
    } = &plan.forces
    else {
        return Ok(());
    };
    let count = ((end - start) / BAND_TABLE_STEP).ceil() as usize;
    for k in 0..=count {
        let t = (start + k as f64 * BAND_TABLE_STEP).min(end);
        let (PlanOutputs::Rigid(z), Forces::Rigid { grasp, .. }) = (plan.outputs(t), &plan.forces) else {
            unreachable!("a rigid plan");
        };
        let entry = super::rigid::band_point(&plan.team, grasp, &z, t)?;
        if let Forces::Rigid {
            internal: InternalPaths::Band { table: t, .. },
            ..
        } = &mut plan.forces
        {
            if k == 0 {
                t.clear();
            }
            t.push(entry);
        }
    }
    Ok(())
}

/// Samples the plan and records its margins.
fn measure(
    plan: &FlatPlan,
    dt: f64,
    n: usize,
    waypoints_attitudes: Option<&[(f64, [f64; 3])]>,
) -> Result<Margins, FlatError> {
    let mut m = plan.margins.clone();
    let lay = plan.team.layout();
    for t in plan.sample_times(dt)? {
        let p = plan.point(t)?;
        m.samples += 1;
        for i in 0..n {
            m.min_tension.take(p.tensions[i], t, i, 0, true);
            m.max_tilt.take(p.tilts[i], t, i, 0, false);
            let u_max = plan.team.quads()[i].max_rotor_thrust;
            for (r, u) in p.input[lay.quad_input(i)].iter().enumerate() {
                m.max_rotor.take(*u, t, i, r, false);
                m.min_rotor.take(*u, t, i, r, true);
                m.min_headroom.take(u_max - u, t, i, r, true);
            }
            let xi = &p.state[lay.quad_position(i)];
            for j in i + 1..n {
                let xj = &p.state[lay.quad_position(j)];
                let d = ((xi[0] - xj[0]).powi(2) + (xi[1] - xj[1]).powi(2) + (xi[2] - xj[2]).powi(2)).sqrt();
                m.min_separation.take(d, t, i, j, true);
            }
        }
        m.max_residual = m.max_residual.max(dynamics_residual(&plan.team, &p));
        if let Some(range) = lay.load_quaternion() {
            let q: [f64; 4] = p.state[range].try_into().expect("quaternion");
            let z = quat_to_matrix(q)[2][2];
            m.max_load_tilt.take(z.clamp(-1.0, 1.0).acos(), t, 0, 0, false);
        }
    }
    if let (Some(a), Some(asked)) = (plan.attitude_path(), waypoints_attitudes) {
        for (t, rpy) in asked {
            let e = crate::math::quat_mul(crate::math::quat_conj(a.quaternion(*t)), quat_from_rpy(*rpy));
            let angle = 2.0 * crate::math::norm([e[1], e[2], e[3]]).atan2(e[0].abs());
            m.load_attitude_error = m.load_attitude_error.max(angle);
        }
    }
    Ok(m)
}
