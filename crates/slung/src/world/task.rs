//! Task files (MODEL.md "Obstacles, clearance and tasks"): a team, an environment, a
//! margin, and a start and a goal at rest.
//!
//! A start (or goal) given by its quadrotor positions is the rest state with each cable
//! taut along the line from its attachment point to its quadrotor, the tensions the
//! least-norm solution of the load's balance (all positive; what they leave unbalanced,
//! at most [`MAX_IMBALANCE`] of the weight, is taken up by the least change of the cable
//! forces, which turns the cables slightly), each cable at its taut
//! length `L_i + T_i / K_i` along that line (so the given positions move by the
//! cable's stretch; a position further than 5 % of the rest length from it is refused),
//! each quadrotor's thrust balancing its weight and its cable, and the yaws given
//! (default 0). Without quadrotors the start is the symmetric formation at 30 degrees
//! about the load ([`crate::equilibrium::symmetric_formation`]); the goal's formation
//! is then the planner's to choose.
//!
//! ```
//! let text = "scenario = \"crazyflie3\"\n[start]\nload = [0.0, 0.0, 0.0]\n[goal]\nload = [1.0, 0.0, 0.0]\n";
//! let task = slung::world::Task::parse(text, std::path::Path::new(".")).unwrap();
//! assert_eq!(task.team.n(), 3);
//! assert_eq!(task.goal.load, [1.0, 0.0, 0.0]);
//! ```

use super::clearance::clearances;
use super::{Environment, WorldError, read, syntax};
use crate::equilibrium::{Equilibrium, symmetric_formation};
use crate::math::{matrix_to_quat, norm, quat_from_rpy, quat_to_matrix, rotation_from_z_yaw, sub};
use crate::model::{FlightSpec, Scenario, Team};
use crate::numfmt::Num;
use serde::Deserialize;
use std::path::Path;

/// The cable angle of a start without quadrotor positions (degrees from vertical).
pub const DEFAULT_CABLE_ANGLE: f64 = 30.0;

/// The largest share of the load's weight that the least-norm tensions may leave
/// unbalanced before a formation is refused (what is left is taken up exactly by the
/// least change of the cable forces; dynobench's two-robot starts leave 5e-4).
pub const MAX_IMBALANCE: f64 = 1e-2;

/// Why a task was refused.
pub type TaskError = WorldError;

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> WorldError {
    WorldError::Invalid {
        what: "task",
        field: field.into(),
        reason: reason.into(),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskFile {
    scenario: String,
    #[serde(default)]
    environment: Option<String>,
    #[serde(default)]
    margin: f64,
    start: EndFile,
    goal: EndFile,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EndFile {
    #[serde(deserialize_with = "crate::model::three")]
    load: [f64; 3],
    #[serde(default, deserialize_with = "crate::model::three_opt")]
    load_attitude: Option<[f64; 3]>,
    #[serde(default, deserialize_with = "crate::model::threes")]
    quadrotors: Option<Vec<[f64; 3]>>,
    #[serde(default)]
    yaw: Option<Vec<f64>>,
}

/// Where a task ends.
#[derive(Clone, Debug, PartialEq)]
pub struct Goal {
    /// The load's position (m).
    pub load: [f64; 3],
    /// A rigid load's Z-Y-X attitude (rad), if given.
    pub load_attitude: Option<[f64; 3]>,
    /// The rest state, when the task gives the quadrotors' positions.
    pub formation: Option<Equilibrium>,
}

/// A checked task.
#[derive(Clone, Debug)]
pub struct Task {
    /// The team.
    pub team: Team,
    /// The scenario's flight conditions (its `[flight]` table), if any.
    pub flight: Option<FlightSpec>,
    /// The environment (empty when the task names none).
    pub environment: Environment,
    /// Every clearance must stay at or above this (m).
    pub margin: f64,
    /// The start, at rest.
    pub start: Equilibrium,
    /// The goal.
    pub goal: Goal,
}

impl Task {
    /// Reads and checks a task file; its `scenario` and `environment` paths are taken
    /// relative to the file's directory.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, WorldError> {
        let path = path.as_ref();
        let text = read("task", path)?;
        Self::parse(&text, path.parent().unwrap_or(Path::new(".")))
    }

    /// Reads and checks a task's text, with paths relative to `dir`.
    pub fn parse(text: &str, dir: &Path) -> Result<Self, WorldError> {
        let file: TaskFile = toml::from_str(text).map_err(|e| syntax("task", text, e))?;
        let scenario = if crate::model::builtin_text(&file.scenario).is_some() {
            Scenario::load(&file.scenario)
        } else {
            Scenario::load(&dir.join(&file.scenario).to_string_lossy())
        }
        .map_err(|e| invalid("scenario", format!("`{}`: {e}", file.scenario)))?;
        let team = scenario
            .team()
            .map_err(|e| invalid("scenario", format!("`{}`: {e}", file.scenario)))?;
        let environment = match &file.environment {
            Some(p) => {
                Environment::open(dir.join(p)).map_err(|e| invalid("environment", format!("`{p}`: {e}")))?
            }
            None => Environment::default(),
        };
        if !(file.margin.is_finite() && (0.0..=10.0).contains(&file.margin)) {
            return Err(invalid(
                "margin",
                format!("is {}; give a clearance from 0 to 10 m", Num(file.margin)),
            ));
        }
        let start = end_state(&team, &file.start, "start")?.ok_or(()).or_else(|()| {
            if file.start.load_attitude.is_some_and(|a| a != [0.0; 3]) {
                return Err(invalid(
                    "start.load_attitude",
                    "turns the load, but the symmetric formation holds it level: give [start] quadrotors too",
                ));
            }
            symmetric_formation(&team, DEFAULT_CABLE_ANGLE.to_radians(), file.start.load, 0.0)
                .map_err(|e| invalid("start", format!("the symmetric formation about the load: {e}")))
        })?;
        let formation = end_state(&team, &file.goal, "goal")?;
        let goal = Goal {
            load: file.goal.load,
            load_attitude: file.goal.load_attitude,
            formation,
        };
        let task = Task {
            team,
            flight: scenario.flight,
            environment,
            margin: file.margin,
            start,
            goal,
        };
        task.check_clear()?;
        Ok(task)
    }

    /// The task in `environment` instead of its own (for a world built in memory),
    /// checked again: the start and goal must be clear of it by the margin.
    pub fn in_environment(self, environment: Environment) -> Result<Self, WorldError> {
        let task = Task { environment, ..self };
        task.check_clear()?;
        Ok(task)
    }

    /// The start (and a goal with its formation) must be clear by the margin; a goal's
    /// load must lie inside the bounds and outside every obstacle.
    fn check_clear(&self) -> Result<(), WorldError> {
        let env = &self.environment;
        let mut ends = vec![("start", &self.start)];
        if let Some(g) = &self.goal.formation {
            ends.push(("goal", g));
        }
        for (name, end) in ends {
            if let Some(c) = clearances(&self.team, env, &end.state)
                .into_iter()
                .find(|c| c.value < self.margin)
            {
                return Err(invalid(
                    name,
                    format!(
                        "is not clear: {c}, below the task's margin of {} m; move the {name} or the obstacle",
                        Num(self.margin)
                    ),
                ));
            }
        }
        let p = self.goal.load;
        if let Some(b) = env.bounds()
            && !b.contains(p)
        {
            return Err(invalid(
                "goal.load",
                format!("{p:?} lies outside the bounds {:?} .. {:?}", b.min, b.max),
            ));
        }
        for (k, s) in env.solids().iter().enumerate() {
            let d = s.signed(p).value - self.team.load().collision_radius;
            if d < self.margin {
                return Err(invalid(
                    "goal.load",
                    format!(
                        "{p:?} is {} m from obstacle {k}, below the task's margin of {} m",
                        Num(d),
                        Num(self.margin)
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The pseudo-inverse of a balance matrix (by the SVD, so least-norm and least-squares
/// at once).
fn pseudo_inverse(m: &faer::Mat<f64>, name: &str) -> Result<faer::Mat<f64>, WorldError> {
    Ok(m.thin_svd()
        .map_err(|_| {
            invalid(
                format!("{name}.quadrotors"),
                "the balance of the load could not be solved",
            )
        })?
        .pseudoinverse())
}

/// The rest state of an end given by its quadrotors (`None` without them).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ViaFile {
    via: Vec<EndFile>,
}

/// The largest number of formations a via file may list.
pub const MAX_VIA: usize = 1000;

/// Formations on the way (a collocation's guess through them): TOML with one `[[via]]`
/// table per rest state, each with a task start's keys (`load`, `quadrotors`, and
/// optionally `load_attitude`, `yaw`), built as [`rest_formation`] builds them.
///
/// ```
/// let team = slung::Team::open("crazyflie3").unwrap();
/// let text = "[[via]]\nload = [0.5, 0.0, 0.0]\nquadrotors = [[0.5, 0.0, 0.5], [0.821394, 0.0, 0.383022], [0.178606, 0.0, 0.383022]]\n";
/// let via = slung::world::parse_via(&team, text).unwrap();
/// assert_eq!(via.len(), 1);
/// ```
pub fn parse_via(team: &Team, text: &str) -> Result<Vec<Equilibrium>, WorldError> {
    let file: ViaFile = toml::from_str(text).map_err(|e| syntax("via", text, e))?;
    if file.via.is_empty() || file.via.len() > MAX_VIA {
        return Err(WorldError::Invalid {
            what: "via",
            field: "via".into(),
            reason: format!(
                "lists {} formations; give 1 to {MAX_VIA} [[via]] tables",
                file.via.len()
            ),
        });
    }
    file.via
        .iter()
        .enumerate()
        .map(|(k, end)| {
            let name = format!("via[{k}]");
            if end.quadrotors.is_none() {
                return Err(invalid(
                    format!("{name}.quadrotors"),
                    "is missing: a formation on the way gives every quadrotor's position",
                ));
            }
            Ok(end_state(team, end, &name)?.expect("the quadrotors are given"))
        })
        .collect::<Result<_, _>>()
        .map_err(|e| match e {
            WorldError::Invalid { field, reason, .. } => WorldError::Invalid {
                what: "via",
                field,
                reason,
            },
            e => e,
        })
}

/// The team at rest with its quadrotors at `quadrotors` (and a rigid load at
/// `load_attitude`, Z-Y-X rad), built as a task's start and goal are: the least-norm
/// tensions along the cables, any imbalance up to 1 % of the load's weight taken up by
/// the least change of the cable forces, each cable stretched to its tension. Errors name
/// `formation.*` fields.
pub fn rest_formation(
    team: &Team,
    load: [f64; 3],
    load_attitude: Option<[f64; 3]>,
    quadrotors: &[[f64; 3]],
    yaw: Option<&[f64]>,
) -> Result<Equilibrium, WorldError> {
    let end = EndFile {
        load,
        load_attitude,
        quadrotors: Some(quadrotors.to_vec()),
        yaw: yaw.map(<[f64]>::to_vec),
    };
    Ok(end_state(team, &end, "formation")?.expect("the quadrotors are given"))
}

fn end_state(team: &Team, end: &EndFile, name: &str) -> Result<Option<Equilibrium>, WorldError> {
    let n = team.n();
    for (k, v) in end.load.iter().enumerate() {
        if !(v.is_finite() && v.abs() <= super::MAX_EXTENT) {
            return Err(invalid(
                format!("{name}.load[{k}]"),
                format!("is {}; give a finite position", Num(*v)),
            ));
        }
    }
    if let Some(a) = end.load_attitude {
        if team.rigid_body().is_none() {
            return Err(invalid(
                format!("{name}.load_attitude"),
                "is for a rigid load; the scenario's load is a point",
            ));
        }
        if !a.iter().all(|v| v.is_finite() && v.abs() <= std::f64::consts::PI) {
            return Err(invalid(
                format!("{name}.load_attitude"),
                "needs three finite angles [roll, pitch, yaw] within pi radians",
            ));
        }
    }
    let Some(quads) = &end.quadrotors else {
        if end.yaw.is_some() {
            return Err(invalid(
                format!("{name}.yaw"),
                "needs quadrotors: give their positions too",
            ));
        }
        return Ok(None);
    };
    if quads.len() != n {
        return Err(invalid(
            format!("{name}.quadrotors"),
            format!(
                "has {} positions for a team of {n}: give one per quadrotor",
                quads.len()
            ),
        ));
    }
    let yaw = end.yaw.clone().unwrap_or(vec![0.0; n]);
    if yaw.len() != n || !yaw.iter().all(|v| v.is_finite()) {
        return Err(invalid(
            format!("{name}.yaw"),
            format!("needs {n} finite angles (rad), one per quadrotor"),
        ));
    }
    let lay = team.layout();
    let g = team.gravity();
    let rot = end.load_attitude.map(quat_from_rpy);
    let r = rot.map(quat_to_matrix::<f64>);
    // Where each cable is tied, and the unit vector from there to its quadrotor.
    let mut dirs = Vec::with_capacity(n);
    let mut anchors = Vec::with_capacity(n);
    for (i, x) in quads.iter().enumerate() {
        if !x.iter().all(|v| v.is_finite() && v.abs() <= super::MAX_EXTENT) {
            return Err(invalid(
                format!("{name}.quadrotors[{i}]"),
                "needs three finite coordinates",
            ));
        }
        let a = match (team.rigid_body(), &r) {
            (Some(b), Some(r)) => std::array::from_fn(|k| {
                end.load[k] + (0..3).map(|j| r[k][j] * b.attachments[i][j]).sum::<f64>()
            }),
            (Some(b), None) => std::array::from_fn(|k| end.load[k] + b.attachments[i][k]),
            _ => end.load,
        };
        let d = sub(*x, a);
        let len = norm(d);
        let rest = team.cables()[i].length;
        if !(len > 0.95 * rest && len < 1.05 * rest) {
            return Err(invalid(
                format!("{name}.quadrotors[{i}]"),
                format!(
                    "is {} m from its attachment point, but its cable is {} m long: a rest state has it taut, at its length",
                    Num(len),
                    Num(rest)
                ),
            ));
        }
        dirs.push(d.map(|v| v / len));
        anchors.push(a);
    }
    // The load's balance: sum T_i e_i = m_L g e3 and, for a rigid load, sum (a_i - p) x T_i e_i = 0.
    let rows = if team.rigid_body().is_some() { 6 } else { 3 };
    let mut a = faer::Mat::<f64>::zeros(rows, n);
    for i in 0..n {
        for k in 0..3 {
            a[(k, i)] = dirs[i][k];
        }
        if rows == 6 {
            let arm = sub(anchors[i], end.load);
            let t = crate::math::cross(arm, dirs[i]);
            for k in 0..3 {
                a[(3 + k, i)] = t[k];
            }
        }
    }
    let mut b = faer::Mat::<f64>::zeros(rows, 1);
    let weight = team.load().mass * g;
    b[(2, 0)] = weight;
    let pinv = pseudo_inverse(&a, name)?;
    let mut tensions: Vec<f64> = (0..n)
        .map(|i| (0..rows).map(|k| pinv[(i, k)] * b[(k, 0)]).sum())
        .collect();
    let residual = (0..rows)
        .map(|k| ((0..n).map(|i| a[(k, i)] * tensions[i]).sum::<f64>() - b[(k, 0)]).powi(2))
        .sum::<f64>()
        .sqrt();
    if residual > MAX_IMBALANCE * weight {
        return Err(invalid(
            format!("{name}.quadrotors"),
            format!(
                "cannot hold the load at rest: the best tensions along these cables leave {} N of its {} N weight unbalanced; put the quadrotors where their cables can hold it",
                Num(residual),
                Num(weight)
            ),
        ));
    }
    if let Some((i, t)) = tensions.iter().enumerate().find(|(_, t)| !(**t > 0.0)) {
        return Err(invalid(
            format!("{name}.quadrotors[{i}]"),
            format!(
                "would need a tension of {} N in its cable (the least-norm balance of the load); a cable only pulls: move quadrotor {i}",
                Num(*t)
            ),
        ));
    }
    // What the least-norm tensions leave unbalanced is taken up by the least change of
    // the cable forces (all 3 n components), so the state is at rest exactly; the
    // cables turn by that change.
    if residual > 0.0 {
        let mut c = faer::Mat::<f64>::zeros(rows, 3 * n);
        let mut left = b.clone();
        for i in 0..n {
            let arm = sub(anchors[i], end.load);
            for k in 0..3 {
                c[(k, 3 * i + k)] = 1.0;
                left[(k, 0)] -= tensions[i] * dirs[i][k];
            }
            if rows == 6 {
                // arm x f as a matrix acting on f.
                let m = [
                    [0.0, -arm[2], arm[1]],
                    [arm[2], 0.0, -arm[0]],
                    [-arm[1], arm[0], 0.0],
                ];
                let t = crate::math::cross(arm, dirs[i]);
                for r in 0..3 {
                    for k in 0..3 {
                        c[(3 + r, 3 * i + k)] = m[r][k];
                    }
                    left[(3 + r, 0)] -= tensions[i] * t[r];
                }
            }
        }
        let cinv = pseudo_inverse(&c, name)?;
        for i in 0..n {
            let f: [f64; 3] = std::array::from_fn(|k| {
                tensions[i] * dirs[i][k]
                    + (0..rows)
                        .map(|r| cinv[(3 * i + k, r)] * left[(r, 0)])
                        .sum::<f64>()
            });
            tensions[i] = norm(f);
            dirs[i] = f.map(|v| v / tensions[i]);
        }
    }
    let mut state = vec![0.0; lay.state_len()];
    let mut input = vec![0.0; lay.input_len()];
    for i in 0..n {
        let cable = &team.cables()[i];
        let len = cable.length + tensions[i] / cable.stiffness;
        for k in 0..3 {
            state[lay.quad_position(i).start + k] = anchors[i][k] + len * dirs[i][k];
        }
        let quad = &team.quads()[i];
        let thrust_vec = [
            tensions[i] * dirs[i][0],
            tensions[i] * dirs[i][1],
            quad.mass * g + tensions[i] * dirs[i][2],
        ];
        let thrust = norm(thrust_vec);
        let b3 = thrust_vec.map(|v| v / thrust);
        if b3[2] <= 0.0 {
            return Err(invalid(
                format!("{name}.quadrotors[{i}]"),
                "would have to thrust downwards to hold its cable: move it above its attachment point",
            ));
        }
        state[lay.quad_quaternion(i)].copy_from_slice(&matrix_to_quat(rotation_from_z_yaw(b3, yaw[i])));
        let per_rotor = thrust / 4.0;
        if per_rotor > quad.max_rotor_thrust {
            return Err(invalid(
                format!("{name}.quadrotors[{i}]"),
                format!(
                    "needs {} N per rotor to hold its cable, above its max_rotor_thrust {} N",
                    Num(per_rotor),
                    Num(quad.max_rotor_thrust)
                ),
            ));
        }
        input[lay.quad_input(i)].fill(per_rotor);
    }
    state[lay.load_position()].copy_from_slice(&end.load);
    if let Some(qr) = lay.load_quaternion() {
        state[qr].copy_from_slice(&rot.unwrap_or([1.0, 0.0, 0.0, 0.0]));
    }
    Ok(Some(Equilibrium {
        state,
        input,
        tensions,
    }))
}
