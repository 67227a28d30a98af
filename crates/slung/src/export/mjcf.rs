//! The team as a MuJoCo model (MJCF), built so that MuJoCo's dynamics are MODEL.md's.
//!
//! - Each quadrotor is a free body (`quad{i}`, joint `quad{i}.free`) with its mass and
//!   diagonal inertia given (`inertiafromgeom` off), a site at its centre and one per
//!   rotor at `+x, +y, -x, -y` (`quad{i}.rotor{j}`). Each rotor is a motor
//!   (`quad{i}.u{j}`) on its site with gear `(0, 0, 1, 0, 0, ±k_m)`: its force is the
//!   thrust along body z (the arm makes MODEL.md's roll and pitch moments) and its torque
//!   the mixer's yaw term, `+k_m` for rotors 0 and 2, `-k_m` for 1 and 3; `ctrlrange` is
//!   `[0, u_max]`.
//! - The load is a free body `load` (joint `load.free`): a point load with a negligible
//!   inertia (no force on it has a moment, so it never turns), a rigid load with its own;
//!   attachment sites `load.attach{i}` (the centre for a point load).
//! - Each cable is a spatial tendon `cable{i}` from the quadrotor's centre to its
//!   attachment with `stiffness = K` and the dead band `springlength = "0 L"`: no force
//!   up to `L`, `K (len - L)` beyond, so a slack cable never pushes. MuJoCo's tendon
//!   damping acts both ways, not as MODEL.md's one-sided law, so a damped cable is
//!   refused.
//! - RK4 at the given time step, gravity `-g e3`, no air. Without an environment every
//!   contact is off; with one, its obstacles are geoms that touch the team's collision
//!   shapes (the quadrotors' spheres, the load's sphere or box), and the team's shapes
//!   do not touch one another (the cables have none, and the bounds are not walls).
//! - A keyframe `start` with the start state and its thrusts as `ctrl`.
//!
//! The free joints' `qpos` is position then quaternion `w x y z`, their `qvel` the
//! world-frame velocity then the body-frame angular velocity: MODEL.md's quadrotor block
//! without reordering, and for a point load its position and velocity with the
//! identity quaternion and zero rate.

use super::ExportError;
use crate::model::Team;
use crate::world::{Environment, Obstacle};
use std::fmt::Write;

/// A point load's principal moments in the model (kg m^2): it never turns, so they do
/// not enter the dynamics, but MuJoCo needs a free body's to be positive.
pub const POINT_LOAD_INERTIA: f64 = 1e-6;

/// Settings of [`mjcf`].
#[derive(Clone, Debug, PartialEq)]
pub struct MjcfSettings {
    /// The integrator's time step (s). Default 0.001.
    pub timestep: f64,
}

impl Default for MjcfSettings {
    fn default() -> Self {
        Self { timestep: 1e-3 }
    }
}

/// The MJCF text of `team` (in `env`, if any) with the keyframe `start`: a state in
/// MODEL.md's layout and its thrusts (`4 n`).
pub fn mjcf(
    team: &Team,
    env: Option<&Environment>,
    start: (&[f64], &[f64]),
    settings: &MjcfSettings,
) -> Result<String, ExportError> {
    let lay = team.layout();
    let (x, u) = start;
    if x.len() != lay.state_len() || u.len() != lay.input_len() {
        return Err(ExportError::Invalid(format!(
            "the start has {} state and {} input entries; {} has {} and {}",
            x.len(),
            u.len(),
            team.name(),
            lay.state_len(),
            lay.input_len()
        )));
    }
    lay.check_state(x)
        .map_err(|reason| ExportError::Invalid(format!("the start state: {reason}")))?;
    if let Some(k) = x.iter().chain(u).position(|v| !v.is_finite()) {
        return Err(ExportError::Invalid(format!(
            "the start's entry {k} is not finite"
        )));
    }
    if !(settings.timestep > 0.0 && settings.timestep <= 0.1) {
        return Err(ExportError::Invalid(format!(
            "the time step must be in (0, 0.1] s, got {}",
            settings.timestep
        )));
    }
    if let Some((i, c)) = team.cables().iter().enumerate().find(|(_, c)| c.damping != 0.0) {
        return Err(ExportError::Unsupported(format!(
            "cable {i} has damping {} N s/m: MuJoCo's tendon damping acts whether the cable is taut or slack and pushes as well as pulls, unlike MODEL.md's one-sided law, so the model would not be slung's; export the team with undamped cables",
            c.damping
        )));
    }
    let world = env.filter(|e| !e.is_empty());
    // Obstacles: contype 1, conaffinity 2; the team's shapes the other way round, so
    // only team-obstacle pairs touch.
    let team_contact = if world.is_some() {
        "contype=\"2\" conaffinity=\"1\""
    } else {
        "contype=\"0\" conaffinity=\"0\""
    };
    let mut s = String::new();
    let w = &mut s;
    let num = |v: f64| format!("{v:?}");
    let v3 = |v: &[f64]| format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]));
    let _ = writeln!(w, "<mujoco model=\"slung {}\">", escape(team.name()));
    let _ = writeln!(
        w,
        "  <!-- Written by slung: MODEL.md's dynamics (see slung::export::mjcf). -->"
    );
    let _ = writeln!(
        w,
        "  <compiler angle=\"radian\" inertiafromgeom=\"false\" autolimits=\"true\"/>"
    );
    let _ = writeln!(
        w,
        "  <option timestep=\"{}\" integrator=\"RK4\" gravity=\"0 0 {}\" density=\"0\" viscosity=\"0\">",
        num(settings.timestep),
        num(-team.gravity())
    );
    if world.is_none() {
        let _ = writeln!(w, "    <flag contact=\"disable\"/>");
    }
    let _ = writeln!(w, "  </option>");
    let _ = writeln!(w, "  <worldbody>");
    if let Some(e) = world {
        for (k, o) in e.obstacles().iter().enumerate() {
            let shape = match *o {
                Obstacle::Box { center, size, yaw } => format!(
                    "type=\"box\" pos=\"{}\" size=\"{} {} {}\" euler=\"0 0 {}\"",
                    v3(&center),
                    num(size[0] / 2.0),
                    num(size[1] / 2.0),
                    num(size[2] / 2.0),
                    num(yaw)
                ),
                Obstacle::Cylinder {
                    center,
                    radius,
                    height,
                } => format!(
                    "type=\"cylinder\" pos=\"{}\" size=\"{} {}\"",
                    v3(&center),
                    num(radius),
                    num(height / 2.0)
                ),
                Obstacle::Sphere { center, radius } => {
                    format!("type=\"sphere\" pos=\"{}\" size=\"{}\"", v3(&center), num(radius))
                }
            };
            let _ = writeln!(
                w,
                "    <geom name=\"obstacle{k}\" {shape} contype=\"1\" conaffinity=\"2\" rgba=\"0.6 0.6 0.6 0.5\"/>"
            );
        }
    }
    for (i, q) in team.quads().iter().enumerate() {
        let p = &x[lay.quad_position(i)];
        let qu = &x[lay.quad_quaternion(i)];
        let _ = writeln!(
            w,
            "    <body name=\"quad{i}\" pos=\"{}\" quat=\"{} {}\">",
            v3(p),
            num(qu[0]),
            v3(&qu[1..])
        );
        let _ = writeln!(w, "      <freejoint name=\"quad{i}.free\"/>");
        let _ = writeln!(
            w,
            "      <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"{}\"/>",
            num(q.mass),
            v3(&q.inertia)
        );
        let _ = writeln!(
            w,
            "      <geom name=\"quad{i}.shape\" type=\"sphere\" size=\"{}\" {team_contact} rgba=\"0.2 0.4 0.8 0.6\"/>",
            num(q.collision_radius.max(1e-3))
        );
        let _ = writeln!(w, "      <site name=\"quad{i}.center\" pos=\"0 0 0\"/>");
        let l = q.arm_length;
        for (j, r) in [[l, 0.0, 0.0], [0.0, l, 0.0], [-l, 0.0, 0.0], [0.0, -l, 0.0]]
            .iter()
            .enumerate()
        {
            let _ = writeln!(w, "      <site name=\"quad{i}.rotor{j}\" pos=\"{}\"/>", v3(r));
        }
        let _ = writeln!(w, "    </body>");
    }
    let p = &x[lay.load_position()];
    let (quat, inertia) = match (lay.load_quaternion(), team.rigid_body()) {
        (Some(r), Some(b)) => (x[r].to_vec(), b.inertia),
        _ => (vec![1.0, 0.0, 0.0, 0.0], [POINT_LOAD_INERTIA; 3]),
    };
    let _ = writeln!(
        w,
        "    <body name=\"load\" pos=\"{}\" quat=\"{} {}\">",
        v3(p),
        num(quat[0]),
        v3(&quat[1..])
    );
    let _ = writeln!(w, "      <freejoint name=\"load.free\"/>");
    let _ = writeln!(
        w,
        "      <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"{}\"/>",
        num(team.load().mass),
        v3(&inertia)
    );
    let grow = team.load().collision_radius;
    match team.rigid_body() {
        Some(b) => {
            if let Some(size) = b.size {
                let half: Vec<f64> = size.iter().map(|v| v / 2.0 + grow).collect();
                let _ = writeln!(
                    w,
                    "      <geom name=\"load.shape\" type=\"box\" size=\"{}\" {team_contact} rgba=\"0.8 0.5 0.2 0.8\"/>",
                    v3(&half)
                );
            }
            for (i, r) in b.attachments.iter().enumerate() {
                let _ = writeln!(w, "      <site name=\"load.attach{i}\" pos=\"{}\"/>", v3(r));
            }
        }
        None => {
            // A point load without a collision sphere has no shape that can touch.
            let contact = if grow > 0.0 {
                team_contact
            } else {
                "contype=\"0\" conaffinity=\"0\""
            };
            let _ = writeln!(
                w,
                "      <geom name=\"load.shape\" type=\"sphere\" size=\"{}\" {contact} rgba=\"0.8 0.5 0.2 0.8\"/>",
                num(if grow > 0.0 { grow } else { 0.02 })
            );
            for i in 0..team.n() {
                let _ = writeln!(w, "      <site name=\"load.attach{i}\" pos=\"0 0 0\"/>");
            }
        }
    }
    let _ = writeln!(w, "    </body>");
    let _ = writeln!(w, "  </worldbody>");
    let _ = writeln!(w, "  <tendon>");
    for (i, c) in team.cables().iter().enumerate() {
        let _ = writeln!(
            w,
            "    <spatial name=\"cable{i}\" stiffness=\"{}\" springlength=\"0 {}\" width=\"0.003\">",
            num(c.stiffness),
            num(c.length)
        );
        let _ = writeln!(w, "      <site site=\"quad{i}.center\"/>");
        let _ = writeln!(w, "      <site site=\"load.attach{i}\"/>");
        let _ = writeln!(w, "    </spatial>");
    }
    let _ = writeln!(w, "  </tendon>");
    let _ = writeln!(w, "  <actuator>");
    for (i, q) in team.quads().iter().enumerate() {
        for j in 0..4 {
            let km = if j % 2 == 0 {
                q.torque_constant
            } else {
                -q.torque_constant
            };
            let _ = writeln!(
                w,
                "    <general name=\"quad{i}.u{j}\" site=\"quad{i}.rotor{j}\" gear=\"0 0 1 0 0 {}\" ctrlrange=\"0 {}\"/>",
                num(km),
                num(q.max_rotor_thrust)
            );
        }
    }
    let _ = writeln!(w, "  </actuator>");
    let (qpos, qvel) = mujoco_state(team, x);
    let join = |v: &[f64]| v.iter().map(|v| num(*v)).collect::<Vec<_>>().join(" ");
    let _ = writeln!(w, "  <keyframe>");
    let _ = writeln!(
        w,
        "    <key name=\"start\" qpos=\"{}\" qvel=\"{}\" ctrl=\"{}\"/>",
        join(&qpos),
        join(&qvel),
        join(u)
    );
    let _ = writeln!(w, "  </keyframe>");
    let _ = writeln!(w, "</mujoco>");
    Ok(s)
}

/// MuJoCo's `qpos` and `qvel` of a slung state: each free body's position and
/// quaternion, its world velocity and body rate; a point load with the identity
/// quaternion and no rate.
pub fn mujoco_state(team: &Team, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let lay = team.layout();
    let (mut qpos, mut qvel) = (Vec::new(), Vec::new());
    for i in 0..team.n() {
        qpos.extend_from_slice(&x[lay.quad_position(i)]);
        qpos.extend_from_slice(&x[lay.quad_quaternion(i)]);
        qvel.extend_from_slice(&x[lay.quad_velocity(i)]);
        qvel.extend_from_slice(&x[lay.quad_rate(i)]);
    }
    qpos.extend_from_slice(&x[lay.load_position()]);
    qvel.extend_from_slice(&x[lay.load_velocity()]);
    match (lay.load_quaternion(), lay.load_rate()) {
        (Some(q), Some(w)) => {
            qpos.extend_from_slice(&x[q]);
            qvel.extend_from_slice(&x[w]);
        }
        _ => {
            qpos.extend_from_slice(&[1.0, 0.0, 0.0, 0.0]);
            qvel.extend_from_slice(&[0.0; 3]);
        }
    }
    (qpos, qvel)
}

/// Text safe inside an XML attribute.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
