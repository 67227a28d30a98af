//! Equilibria of the team: the closed-form symmetric formation, and the paper's
//! equilibrium program (section IV-A) solved by interior point.

mod allocate;
mod nlp;

pub use allocate::{Allocation, AllocationError, allocate, allocate_conic};

pub use nlp::{
    EquilibriumError, EquilibriumNlp, EquilibriumSettings, EquilibriumSolution, MAX_RESTARTS, MAX_TEAM,
    Start, VERIFY_TOL, find_equilibrium, solve_from, solve_warm,
};

use crate::control::HoverController;
use crate::math::{matrix_to_quat, norm, rotation_from_z_yaw};
use crate::model::Team;
use serde::{Deserialize, Serialize};

/// A static configuration: state (velocities zero) and the rotor thrusts that hold it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Equilibrium {
    /// State, `13 n + 6` for a point load or `13 n + 13` for a rigid one (MODEL.md layout).
    pub state: Vec<f64>,
    /// Rotor thrusts, `4 n`.
    pub input: Vec<f64>,
    /// Cable tensions (N), `n`.
    pub tensions: Vec<f64>,
}

impl Equilibrium {
    /// Hover feedforward: this equilibrium's thrusts, held open loop.
    pub fn hover(&self) -> HoverController {
        HoverController {
            thrusts: self.input.clone(),
        }
    }
}

/// Why a formation cannot be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FormationError {
    /// The cable angle is outside `[0, 90)` degrees.
    #[error("cable angle {degrees} degrees is outside [0, 90): the cables must hold the load from above")]
    Angle {
        /// The angle given, in degrees.
        degrees: f64,
    },
    /// A value that must be finite is not.
    #[error("formation {field} must be finite")]
    NotFinite {
        /// Which input.
        field: &'static str,
    },
    /// A rigid load whose attachments are not arranged so that equal, radially spread
    /// cables balance it.
    #[error(
        "the attachment points hold no symmetric formation: equal tensions spread radially leave a force of {force:.3e} N and a torque of {torque:.3e} N m on the load; solve the equilibrium program instead"
    )]
    Unbalanced {
        /// Force left on the load (N).
        force: f64,
        /// Torque left on the load (N m).
        torque: f64,
    },
    /// A rotor would need more than its maximum thrust.
    #[error(
        "quadrotor {quad} needs {needed:.4} N per rotor at this cable angle, above its max_rotor_thrust {max} N; use a smaller angle"
    )]
    ThrustLimit {
        /// The quadrotor.
        quad: usize,
        /// Thrust per rotor it needs (N).
        needed: f64,
        /// Its limit (N).
        max: f64,
    },
}

/// The symmetric formation: quadrotor `i` at azimuth `2 pi i / n` around the load,
/// every cable at `cable_angle` (rad) from vertical, the load at `load_position`, every
/// quadrotor at yaw `yaw`, all at rest.
///
/// Equations (MODEL.md with `dv/dt = 0`): equal tensions `T = m_L g / (n cos α)` so
/// `Σ T q_i = m_L g e3` (the horizontal parts cancel on the circle); cable `i` has
/// length `L_i + T / K_i` along `q_i = (sin α cos φ_i, sin α sin φ_i, cos α)`; the
/// quadrotor's thrust vector is `f_i R_i e3 = m_i g e3 + T q_i`, its attitude follows
/// from that direction and the yaw, and zero moments make all four rotors equal,
/// `u = f_i / 4`. Per-quadrotor masses and cables may differ: the tensions stay equal.
///
/// With a rigid load the load is level (body axes along the world's) and cable `i`
/// leaves its attachment point `r_i` at `cable_angle` from vertical towards the
/// horizontal direction of `r_i`, with the same equal tensions. That balances the load's
/// force and torque when the attachments are spread symmetrically (opposite pairs or
/// equal angles, as `box4` and `triangle3` are); other arrangements give
/// [`FormationError::Unbalanced`].
pub fn symmetric_formation(
    team: &Team,
    cable_angle: f64,
    load_position: [f64; 3],
    yaw: f64,
) -> Result<Equilibrium, FormationError> {
    let degrees = cable_angle.to_degrees();
    if !(0.0..90.0).contains(&degrees) {
        return Err(FormationError::Angle { degrees });
    }
    if !load_position.iter().all(|v| v.is_finite()) {
        return Err(FormationError::NotFinite {
            field: "load position",
        });
    }
    if !yaw.is_finite() {
        return Err(FormationError::NotFinite { field: "yaw" });
    }
    let n = team.n();
    let lay = team.layout();
    let g = team.gravity;
    let (sa, ca) = cable_angle.sin_cos();
    let tension = team.load.mass * g / (n as f64 * ca);
    let mut state = vec![0.0; lay.state_len()];
    let mut input = vec![0.0; lay.input_len()];
    let (mut force, mut torque) = ([0.0, 0.0, -team.load.mass * g], [0.0; 3]);
    for i in 0..n {
        // Where the cable is tied, and the azimuth it leaves in.
        let (r, phi) = match team.rigid_body() {
            Some(body) => {
                let r = body.attachments[i];
                let phi = if r[0].hypot(r[1]) > 1e-12 {
                    r[1].atan2(r[0])
                } else {
                    2.0 * std::f64::consts::PI * i as f64 / n as f64
                };
                (r, phi)
            }
            None => ([0.0; 3], 2.0 * std::f64::consts::PI * i as f64 / n as f64),
        };
        let (sp, cp) = phi.sin_cos();
        let q = [sa * cp, sa * sp, ca];
        let pull = q.map(|v| tension * v);
        let arm = crate::math::cross(r, pull);
        for k in 0..3 {
            force[k] += pull[k];
            torque[k] += arm[k];
        }
        let len = team.cables[i].length + tension / team.cables[i].stiffness;
        // (A point load adds no attachment offset, so its formation is unchanged.)
        let anchor = match team.rigid_body() {
            Some(_) => std::array::from_fn(|k| load_position[k] + r[k]),
            None => load_position,
        };
        for k in 0..3 {
            state[lay.quad_position(i).start + k] = anchor[k] + len * q[k];
        }
        let m = team.quads[i].mass;
        let thrust_vec = [tension * q[0], tension * q[1], m * g + tension * q[2]];
        let thrust = norm(thrust_vec);
        let b3 = thrust_vec.map(|v| v / thrust);
        let quat = matrix_to_quat(rotation_from_z_yaw(b3, yaw));
        state[lay.quad_quaternion(i)].copy_from_slice(&quat);
        let per_rotor = thrust / 4.0;
        let max = team.quads[i].max_rotor_thrust;
        if per_rotor > max {
            return Err(FormationError::ThrustLimit {
                quad: i,
                needed: per_rotor,
                max,
            });
        }
        input[lay.quad_input(i)].fill(per_rotor);
    }
    state[lay.load_position()].copy_from_slice(&load_position);
    if let Some(qr) = lay.load_quaternion() {
        state[qr].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
        let scale = team.load.mass * g;
        let (f, t) = (norm(force), norm(torque));
        if !(f <= 1e-12 * scale && t <= 1e-12 * scale) {
            return Err(FormationError::Unbalanced { force: f, torque: t });
        }
    }
    Ok(Equilibrium {
        state,
        input,
        tensions: vec![tension; n],
    })
}
