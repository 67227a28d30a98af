//! Differential flatness (paper IV-C, MODEL.md "Flat outputs"): from the load path, the
//! tension vectors `F_1 .. F_{n-1}` and the yaws to every quadrotor's full state and its
//! rotor thrusts, for any `n`; and plans through waypoints built on it.
//!
//! Derivatives travel as truncated Taylor series ([`Jet`]s), so the map is exact to
//! rounding: nothing is differenced. With `a_L = x_L''`:
//!
//! ```text
//! F_0 = m_L (a_L + g e3) - sum_{i>=1} F_i          T_i = |F_i|, q_i = F_i / T_i
//! x_i = x_L + (L_i + T_i / K_i) q_i                 (undamped cable)
//! f_i R_i e3 = m_i (x_i'' + g e3) + F_i             b3 = that / f_i, yaw -> R_i
//! hat(w_i) = R_i^T R_i'                             M_i = J_i w_i' + w_i x J_i w_i
//! ```
//!
//! The load path needs 6 derivatives and each `F_i` 4 (x_i'' involves F_i''; w_i'
//! involves R_i'' and so x_i''''). The map exists while every `T_i > 0`, every `f_i > 0`
//! and every body z axis stays above the horizon; elsewhere it reports which failed.

pub mod attitude;
mod plan;
pub mod rigid;

pub use plan::{Extreme, FlatPlan, FlatSettings, Limits, Margins, TensionMode, Waypoints, plan_flat};

use crate::math::{Jet, jet3, matrix_to_quat};
use crate::model::Team;

/// The built-in waypoints (MODEL.md's file): the load moves 2 m in 4 s through a raised
/// midpoint. `slung plan` and sweeps of `tvlqr` use them when given none.
pub const EXAMPLE_WAYPOINTS: &str = "\
[[waypoint]]
t = 0.0
load = [0.0, 0.0, 0.0]

[[waypoint]]
t = 2.0
load = [1.0, 0.5, 0.25]

[[waypoint]]
t = 4.0
load = [2.0, 0.0, 0.0]
";

/// Jet length used by the flat map: derivatives `0 ..= 6`.
pub const JET_LEN: usize = 7;

/// A jet of the flat map.
pub type FlatJet = Jet<JET_LEN>;

/// The flat outputs at one time, with their derivatives as jets: the load position
/// (valid to order 6), the tension vectors `F_1 .. F_{n-1}` (to order 4) and the yaws of
/// all `n` quadrotors (to order 2).
#[derive(Clone, Debug, PartialEq)]
pub struct FlatOutputs {
    /// `x_L` and its derivatives.
    pub load: [FlatJet; 3],
    /// `F_1 .. F_{n-1}` (N, world frame), cable 0's follows from the load's balance.
    pub tensions: Vec<[FlatJet; 3]>,
    /// `psi_0 .. psi_{n-1}` (rad).
    pub yaws: Vec<FlatJet>,
}

/// Everything the flat map recovers at one time.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatPoint {
    /// State, `13 n + 6` for a point load or `13 n + 13` for a rigid one (MODEL.md layout).
    pub state: Vec<f64>,
    /// Its time derivative, taken from the jets (so from the polynomials), not from `f`.
    pub state_dot: Vec<f64>,
    /// Rotor thrusts, `4 n`.
    pub input: Vec<f64>,
    /// Cable tensions `T_i` (N).
    pub tensions: Vec<f64>,
    /// Collective thrusts `f_i` (N).
    pub thrusts: Vec<f64>,
    /// Tilt of each body z axis from vertical (rad).
    pub tilts: Vec<f64>,
}

impl FlatPoint {
    /// All zeros, sized for `team`.
    fn zeros(team: &Team) -> Self {
        let (lay, n) = (team.layout(), team.n());
        Self {
            state: vec![0.0; lay.state_len()],
            state_dot: vec![0.0; lay.state_len()],
            input: vec![0.0; lay.input_len()],
            tensions: vec![0.0; n],
            thrusts: vec![0.0; n],
            tilts: vec![0.0; n],
        }
    }
}

/// The flat map needs undamped cables: with damping `T_i` would depend on the stretch
/// rate, and the map on an ODE.
fn undamped(team: &Team) -> Result<(), FlatError> {
    match team.cables().iter().enumerate().find(|(_, c)| c.damping != 0.0) {
        Some((cable, c)) => Err(FlatError::Damped {
            cable,
            damping: c.damping,
        }),
        None => Ok(()),
    }
}

/// Why the flat map (or a flat plan) does not exist or was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FlatError {
    /// A cable with damping: `T_i` would depend on the stretch rate, and the map on an ODE.
    #[error("cable {cable} has damping {damping} N s/m; the flat map needs undamped cables (damping = 0)")]
    Damped {
        /// The cable.
        cable: usize,
        /// Its damping.
        damping: f64,
    },
    /// A tension that is not positive: the cable would be slack and the map does not exist.
    #[error(
        "cable {cable} tension would be {tension:.4e} N at t = {t:.4} s (it must stay positive); slow the plan down or change the tension mode"
    )]
    Tension {
        /// The cable.
        cable: usize,
        /// The tension.
        tension: f64,
        /// When (s).
        t: f64,
    },
    /// A quadrotor's thrust vector vanishes or points below the horizon.
    #[error("quadrotor {quad} would need a thrust vector at or below the horizon at t = {t:.4} s")]
    Attitude {
        /// The quadrotor.
        quad: usize,
        /// When (s).
        t: f64,
    },
    /// Flat outputs of the wrong size.
    #[error("flat outputs: {0}")]
    Shape(String),
    /// The waypoints or settings.
    #[error("{0}")]
    Input(String),
    /// The polynomial planner failed.
    #[error(transparent)]
    Plan(#[from] crate::poly::PlanError),
}

/// The flat map of MODEL.md at one time `t` (used only in error messages).
///
/// ```
/// use slung::flatness::{flat_map, FlatJet, FlatOutputs};
/// use slung::Team;
/// let team = Team::open("paper3").unwrap();
/// let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
/// // The equilibrium's own tension vectors, held still: the map returns the formation.
/// let lay = team.layout();
/// let f = |i: usize| {
///     let d: Vec<f64> = (0..3).map(|k| eq.state[lay.quad_position(i)][k] - eq.state[lay.load_position()][k]).collect();
///     let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
///     [0, 1, 2].map(|k| FlatJet::constant(eq.tensions[i] * d[k] / len))
/// };
/// let z = FlatOutputs {
///     load: [FlatJet::constant(0.0); 3],
///     tensions: (1..3).map(f).collect(),
///     yaws: vec![FlatJet::constant(0.0); 3],
/// };
/// let p = flat_map(&team, &z, 0.0).unwrap();
/// assert!(p.input.iter().zip(&eq.input).all(|(a, b)| (a - b).abs() < 1e-12));
/// ```
pub fn flat_map(team: &Team, z: &FlatOutputs, t: f64) -> Result<FlatPoint, FlatError> {
    use jet3::{add, diff, scale, sub, value};
    let n = team.n();
    if team.rigid_body().is_some() {
        return Err(FlatError::Input(
            "flat_map takes a point load; a rigid load's pose is a flat output of rigid::rigid_flat_map"
                .into(),
        ));
    }
    if z.tensions.len() + 1 != n || z.yaws.len() != n {
        return Err(FlatError::Shape(format!(
            "a team of {n} needs {} tension vectors and {n} yaws, got {} and {}",
            n - 1,
            z.tensions.len(),
            z.yaws.len()
        )));
    }
    undamped(team)?;
    let lay = team.layout();
    let g = team.gravity();
    let up = [
        FlatJet::constant(0.0),
        FlatJet::constant(0.0),
        FlatJet::constant(g),
    ];
    let k = |v: f64| FlatJet::constant(v);
    let a_load = diff(diff(z.load));
    let mut f0 = scale(add(a_load, up), k(team.load().mass));
    for f in &z.tensions {
        f0 = sub(f0, *f);
    }
    let mut point = FlatPoint::zeros(team);
    for i in 0..n {
        let force = if i == 0 { f0 } else { z.tensions[i - 1] };
        quadrotor(team, i, z.load, force, z.yaws[i], t, &mut point)?;
    }
    point.state[lay.load_position()].copy_from_slice(&value(z.load));
    point.state[lay.load_velocity()].copy_from_slice(&z.load.map(|e| e.derivative(1)));
    point.state_dot[lay.load_position()].copy_from_slice(&z.load.map(|e| e.derivative(1)));
    point.state_dot[lay.load_velocity()].copy_from_slice(&a_load.map(|e| e.value()));
    Ok(point)
}

/// Quadrotor `i` of the flat map: its cable is tied at `anchor` (the load's position, or
/// a rigid load's attachment point) and pulls the load with `force = T_i q_i` (world
/// frame); fills the quadrotor's entries of `point`, its tension, thrust and tilt.
fn quadrotor(
    team: &Team,
    i: usize,
    anchor: [FlatJet; 3],
    force: [FlatJet; 3],
    yaw: FlatJet,
    t: f64,
    point: &mut FlatPoint,
) -> Result<(), FlatError> {
    use jet3::{add, cross, diff, norm, scale, value};
    let lay = team.layout();
    let k = |v: f64| FlatJet::constant(v);
    let up = [k(0.0), k(0.0), k(team.gravity())];
    let tension = norm(force);
    if !(tension.value() > 0.0) {
        return Err(FlatError::Tension {
            cable: i,
            tension: tension.value(),
            t,
        });
    }
    let (quad, cable) = (&team.quads()[i], &team.cables()[i]);
    let dir = scale(force, tension.recip());
    let length = tension * (1.0 / cable.stiffness) + cable.length;
    let x = add(anchor, scale(dir, length));
    let a = diff(diff(x));
    let thrust_vec = add(scale(add(a, up), k(quad.mass)), force);
    let thrust = norm(thrust_vec);
    let b3 = scale(thrust_vec, thrust.recip());
    if !(thrust.value() > 0.0) || !(b3[2].value() > 0.0) {
        return Err(FlatError::Attitude { quad: i, t });
    }
    let (s, c) = yaw.sin_cos();
    let yc = [-s, c, k(0.0)];
    let b1 = cross(yc, b3);
    let b1 = scale(b1, norm(b1).recip());
    let b2 = cross(b3, b1);
    let r: [[FlatJet; 3]; 3] = std::array::from_fn(|row| [b1[row], b2[row], b3[row]]);
    let w = body_rate(&r);
    let wv = value(w);
    let dw = w.map(|e| e.derivative(1));
    let jw = [0, 1, 2].map(|j| quad.inertia[j] * wv[j]);
    let gyro = crate::math::cross(wv, jw);
    let moment = [0, 1, 2].map(|j| quad.inertia[j] * dw[j] + gyro[j]);
    let u = team.unmix(i, thrust.value(), moment);
    let q = matrix_to_quat(r);

    point.state[lay.quad_position(i)].copy_from_slice(&value(x));
    point.state[lay.quad_quaternion(i)].copy_from_slice(&q.map(|e| e.value()));
    point.state[lay.quad_velocity(i)].copy_from_slice(&x.map(|e| e.derivative(1)));
    point.state[lay.quad_rate(i)].copy_from_slice(&wv);
    point.state_dot[lay.quad_position(i)].copy_from_slice(&x.map(|e| e.derivative(1)));
    point.state_dot[lay.quad_quaternion(i)].copy_from_slice(&q.map(|e| e.derivative(1)));
    point.state_dot[lay.quad_velocity(i)].copy_from_slice(&a.map(|e| e.value()));
    point.state_dot[lay.quad_rate(i)].copy_from_slice(&dw);
    point.input[lay.quad_input(i)].copy_from_slice(&u);
    point.tensions[i] = tension.value();
    point.thrusts[i] = thrust.value();
    point.tilts[i] = b3[2].value().clamp(-1.0, 1.0).acos();
    Ok(())
}

/// The body angular velocity of a rotation given as jets: `hat(w) = R^T R'`, so
/// `w = (W_21, W_02, W_10)` (one order fewer than `R` is exact).
fn body_rate(r: &[[FlatJet; 3]; 3]) -> [FlatJet; 3] {
    let rd: [[FlatJet; 3]; 3] = r.map(|row| row.map(|e| e.diff()));
    let w_entry =
        |a: usize, b: usize| (0..3).fold(FlatJet::constant(0.0), |acc, row| acc + r[row][a] * rd[row][b]);
    [w_entry(2, 1), w_entry(0, 2), w_entry(1, 0)]
}

/// The dynamics residual of a flat point: `max_j |x'_j - f_j(x, u)| / max(1, |f|_inf)`,
/// with `x'` from the jets. Zero to rounding when the map and the simulator agree.
pub fn dynamics_residual(team: &Team, point: &FlatPoint) -> f64 {
    let mut f = vec![0.0; point.state.len()];
    team.f(&point.state, &point.input, &mut f);
    let scale = f.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    f.iter()
        .zip(&point.state_dot)
        .fold(0.0f64, |a, (fv, d)| a.max((fv - d).abs()))
        / scale
}
