//! The field's standard cascade for a load on cables (after Lee, Sreenath and Kumar
//! 2013 for a point load, Lee 2018 for a rigid one): a load-level PD law with
//! feedforward gives the force the load needs (and for a rigid load the torque, from the
//! geometric attitude law on the load's SO(3)); an
//! allocation splits it into cable forces (the least change from the reference's,
//! every tension within bounds: a small QP solved exactly by an active set); each
//! quadrotor then tracks the position its cable force asks for with the geometric
//! controller on SE(3) (Lee, Leok and McClamroch 2010): thrust along the desired force,
//! attitude error `e_R = vee(R_d^T R - R^T R_d) / 2` on SO(3), no Euler angles.
//!
//! Elastic cables: the published derivation has inextensible cables and controls each
//! cable's direction on S^2. Here a cable is a stiff spring, so a desired cable force
//! `mu_i = T_i q_i` fixes where quadrotor `i` must be relative to the load:
//! `x_L + (L_i + T_i / K_i) q_i`, the stretch included. The quadrotor tracks that point,
//! moving with the load (its velocity, and the load's desired acceleration `F_d / m_L -
//! g e3` as feedforward, which the published law has too) with the cable force as
//! feedforward. While its cable is slack nothing ties it to the load, and it holds its
//! place about the reference instead (the Fig. 4 catch starts so).
//!
//! ```
//! use slung::control::{Controller, geometric::{GeometricController, GeometricGains}};
//! use slung::trajectory::SampledTrajectory;
//! let team = slung::Team::open("paper3").unwrap();
//! let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let hold = SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap();
//! let c = GeometricController::new(&team, hold, GeometricGains::default()).unwrap();
//! let mut u = vec![0.0; 12];
//! c.control(0.0, &eq.state, &mut u); // at the equilibrium: its thrusts
//! assert!(u.iter().zip(&eq.input).all(|(a, b)| (a - b).abs() < 1e-9));
//! ```

use super::Controller;
use super::loopmodel::{LoadIntegral, LoopModel, LoopModelError};
use crate::dynamics::Layout;
use crate::math::{cross, dot, norm, quat_to_matrix, rotation_from_z_yaw, scale, sub};
use crate::model::Team;
use crate::trajectory::Trajectory;
use std::cell::{Cell, RefCell};
use std::sync::Arc;

/// Gains of the cascade, as natural frequencies (rad/s) and damping ratios: each loop's
/// PD gains are `m w^2` and `2 zeta m w` for its mass (or inertia), so they scale with
/// the team.
///
/// As a file (`--gains FILE`), a `[geometric]` table with any of these keys, the rest
/// defaulted:
///
/// ```
/// let g = slung::control::geometric::GeometricGains::parse(
///     "[geometric]\nload_frequency = 1.5\nyaw_frequency = 3.0\n",
/// )
/// .unwrap();
/// assert_eq!((g.load_frequency, g.quad_frequency), (1.5, 5.0));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometricGains {
    /// Load position loop (default 2 rad/s).
    pub load_frequency: f64,
    /// Its damping ratio (default 0.9).
    pub load_damping: f64,
    /// Each quadrotor's position loop about its cable's point (default 5 rad/s).
    pub quad_frequency: f64,
    /// Its damping ratio (default 0.9).
    pub quad_damping: f64,
    /// The attitude loop on SO(3) (default 25 rad/s).
    pub attitude_frequency: f64,
    /// Its damping ratio (default 0.9).
    pub attitude_damping: f64,
    /// The yaw axis's frequency (default 4 rad/s): the rotors' yaw authority (`k_m`) is
    /// small, so a roll-pitch bandwidth on yaw saturates them.
    pub yaw_frequency: f64,
    /// Least tension the allocation leaves a cable (N, default 0.2): taut.
    pub min_tension: f64,
    /// Most tension it asks of a cable (N, default: the weight the team can lift, per
    /// cable).
    pub max_tension: Option<f64>,
    /// Integral action on the load's position (rad/s, default 0: none): the load law
    /// acts on `e + load_integral ξ`, `ξ` the integral of the load's position error `e`,
    /// summed at each control instant (a sampled loop: it needs the flight's
    /// `control_rate`). Below `2 load_damping load_frequency` the continuous load loop
    /// stays stable (Routh).
    pub load_integral: f64,
    /// The integral grows only while the load is within this distance of its reference
    /// (m, default 0.5), so that a catch from slack cables does not wind it up.
    pub integral_zone: f64,
    /// A disturbance observer of this time constant (s, default none): the accelerations
    /// the model misses on every body (wind, drag), estimated as the NMPC's observer
    /// estimates them ([`super::loopmodel::LoopModel`]), are cancelled by the load's and
    /// each quadrotor's force. A sampled loop: it needs the flight's `control_rate`.
    pub observer: Option<f64>,
    /// Whether the law acts on the state predicted at the control instant (default
    /// true): from the measurement, `latency` old, across the commands already sent and
    /// the motors' lag, as the NMPC predicts it ([`super::loopmodel::LoopModel`]). In a
    /// loop without latency it changes nothing; without it the loop's delay includes
    /// the latency, and [`GeometricGains::for_loop`] slows the loops for it.
    pub predict: bool,
}

impl Default for GeometricGains {
    fn default() -> Self {
        Self {
            load_frequency: 2.0,
            load_damping: 0.9,
            quad_frequency: 5.0,
            quad_damping: 0.9,
            attitude_frequency: 25.0,
            attitude_damping: 0.9,
            yaw_frequency: 4.0,
            min_tension: 0.2,
            max_tension: None,
            load_integral: 0.0,
            integral_zone: 0.5,
            observer: None,
            predict: true,
        }
    }
}

/// The most phase, in radians, that the loop's delay may cost at the attitude loop's
/// frequency in [`GeometricGains::for_loop`] (0.5 rad, about 29 degrees).
pub const LOOP_PHASE_BUDGET: f64 = 0.5;

impl GeometricGains {
    /// Reads a `[geometric]` table (TOML); unknown keys are errors with their place.
    /// Absent keys take [`GeometricGains::default`]. The values are checked when a
    /// controller is built ([`GeometricController::new`]).
    pub fn parse(text: &str) -> Result<Self, crate::model::ScenarioError> {
        Self::parse_over(text, Self::default())
    }

    /// As [`GeometricGains::parse`], absent keys taken from `base` (the gains designed
    /// for the loop, [`GeometricGains::for_loop`]).
    pub fn parse_over(text: &str, base: Self) -> Result<Self, crate::model::ScenarioError> {
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            geometric: Partial,
        }
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Partial {
            load_frequency: Option<f64>,
            load_damping: Option<f64>,
            quad_frequency: Option<f64>,
            quad_damping: Option<f64>,
            attitude_frequency: Option<f64>,
            attitude_damping: Option<f64>,
            yaw_frequency: Option<f64>,
            min_tension: Option<f64>,
            max_tension: Option<f64>,
            load_integral: Option<f64>,
            integral_zone: Option<f64>,
            observer: Option<f64>,
            predict: Option<bool>,
        }
        let p = toml::from_str::<File>(text)
            .map(|f| f.geometric)
            .map_err(|e| crate::model::syntax(text, e))?;
        Ok(Self {
            load_frequency: p.load_frequency.unwrap_or(base.load_frequency),
            load_damping: p.load_damping.unwrap_or(base.load_damping),
            quad_frequency: p.quad_frequency.unwrap_or(base.quad_frequency),
            quad_damping: p.quad_damping.unwrap_or(base.quad_damping),
            attitude_frequency: p.attitude_frequency.unwrap_or(base.attitude_frequency),
            attitude_damping: p.attitude_damping.unwrap_or(base.attitude_damping),
            yaw_frequency: p.yaw_frequency.unwrap_or(base.yaw_frequency),
            min_tension: p.min_tension.unwrap_or(base.min_tension),
            max_tension: p.max_tension.or(base.max_tension),
            load_integral: p.load_integral.unwrap_or(base.load_integral),
            integral_zone: p.integral_zone.unwrap_or(base.integral_zone),
            observer: p.observer.or(base.observer),
            predict: p.predict.unwrap_or(base.predict),
        })
    }

    /// A `[geometric]` table (TOML) whose absent keys are the gains designed for the
    /// loop ([`GeometricGains::for_loop`]) of the law it describes: with `predict =
    /// false`, for the loop's delay with its latency.
    pub fn parse_for_loop(
        text: &str,
        rate: Option<f64>,
        latency: f64,
        motor_time_constant: Option<f64>,
    ) -> Result<Self, crate::model::ScenarioError> {
        let predicted = Self::parse_over(text, Self::for_loop(rate, latency, motor_time_constant, true))?;
        if predicted.predict {
            Ok(predicted)
        } else {
            Self::parse_over(text, Self::for_loop(rate, latency, motor_time_constant, false))
        }
    }

    /// The default gains for a loop with a control rate (Hz), a measurement latency (s)
    /// and a motor time constant (s), for a law that predicts across the latency
    /// (`predict`, the default) or not. The loop delays the attitude law's action by
    /// about `τ = 1 / (2 rate) + T_motor`, plus the latency when the law does not predict
    /// across it (the zero-order hold counts for half a period; the prediction takes the
    /// latency out but not the motors' lag, whose thrusts it can only follow); at the
    /// attitude loop's frequency `ω` that costs `ω τ` of phase. The attitude frequency
    /// is at most [`LOOP_PHASE_BUDGET`]` / τ`, and the other loops' frequencies scale
    /// with it so that they stay as far below it as the defaults are (5 and 12.5 times),
    /// yaw too: the catch from slack cables needs that separation (at 4 times, 20 and
    /// 5 rad/s, 56 of 100 outdoor catches without wind settle, and one in ten ends
    /// over 85 m away). The damping ratios and tensions are the defaults'. A loop fast
    /// enough for the default 25 rad/s (`τ` up to 20 ms) keeps the defaults.
    pub fn for_loop(
        rate: Option<f64>,
        latency: f64,
        motor_time_constant: Option<f64>,
        predict: bool,
    ) -> Self {
        let d = Self {
            predict,
            ..Self::default()
        };
        let seen = if predict { 0.0 } else { latency };
        let tau = seen + rate.map_or(0.0, |r| 0.5 / r) + motor_time_constant.unwrap_or(0.0);
        let scale = if tau > 0.0 {
            (LOOP_PHASE_BUDGET / tau / d.attitude_frequency).min(1.0)
        } else {
            1.0
        };
        Self {
            load_frequency: d.load_frequency * scale,
            quad_frequency: d.quad_frequency * scale,
            attitude_frequency: d.attitude_frequency * scale,
            yaw_frequency: d.yaw_frequency * scale,
            ..d
        }
    }
}

/// Why a geometric controller cannot be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GeometricError {
    /// A gain that is not positive and finite, or tension bounds out of order.
    #[error("geometric gain `{field}` is {value}; {rule}")]
    Gain {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The rule.
        rule: &'static str,
    },
    /// The reference is of another team.
    #[error("the reference trajectory is of another team's layout")]
    Layout,
    /// A rigid load whose attitude no cable forces control.
    #[error(
        "the rigid load's attachment points are on one line: no cable forces make a torque about it, so the geometric controller cannot hold the load's attitude (its allocation would never settle); tie the cables at three or more points that are not on one line"
    )]
    Uncontrollable,
}

/// Cable forces `mu_i` closest to `reference` (sum of squared changes) that sum to
/// `force`, with each tension along its reference direction, `mu_i . q_i`, within
/// `[t_min, t_max]` (the tension bounds linearised about the reference's directions).
/// Exact: an active set over the bounds (each step solves the 3x3 system of the
/// equality's multiplier with the active bounds substituted); at most `4 n` steps.
/// The components across the reference directions are free, so for two or more
/// cables that are not parallel the program is always feasible; the flag reports an
/// active set that did not settle within the step cap (the equality is still met).
pub fn allocate_forces(
    reference: &[[f64; 3]],
    directions: &[[f64; 3]],
    force: [f64; 3],
    t_min: f64,
    t_max: f64,
) -> ([f64; 3], Vec<[f64; 3]>, bool) {
    let (lambda, mu, ok) = allocate_wrench(reference, directions, None, force, [0.0; 3], t_min, t_max);
    ([lambda[0], lambda[1], lambda[2]], mu, ok)
}

/// [`allocate_forces`] for a rigid load: the cable forces also make the torque `torque`
/// (world frame, about the load's centre of mass) through the lever arms `arms` (the
/// attachment points relative to it, world frame), the constraint rows `[I; hat(p_i)]`
/// per cable; 6x6 systems in the active set. Without `arms` it is the force alone.
/// Returns the equality's multiplier (3 or 6 entries), the forces and the settle flag.
pub fn allocate_wrench(
    reference: &[[f64; 3]],
    directions: &[[f64; 3]],
    arms: Option<&[[f64; 3]]>,
    force: [f64; 3],
    torque: [f64; 3],
    t_min: f64,
    t_max: f64,
) -> (Vec<f64>, Vec<[f64; 3]>, bool) {
    let n = reference.len();
    let dim = if arms.is_some() { 6 } else { 3 };
    // A_i^T y for a multiplier y = (y_f, y_t): y_f + y_t x p_i.
    let at = |i: usize, y: &[f64]| -> [f64; 3] {
        match arms {
            None => [y[0], y[1], y[2]],
            Some(p) => {
                let c = cross([y[3], y[4], y[5]], p[i]);
                [y[0] + c[0], y[1] + c[1], y[2] + c[2]]
            }
        }
    };
    // A_i v = (v, p_i x v).
    let a_of = |i: usize, v: [f64; 3]| -> Vec<f64> {
        match arms {
            None => v.to_vec(),
            Some(p) => {
                let c = cross(p[i], v);
                vec![v[0], v[1], v[2], c[0], c[1], c[2]]
            }
        }
    };
    let mut target = force.to_vec();
    if arms.is_some() {
        target.extend_from_slice(&torque);
    }
    let mut active: Vec<Option<f64>> = vec![None; n];
    let mut mu = reference.to_vec();
    let mut y = vec![0.0; dim];
    for _ in 0..4 * n + 1 {
        // (sum_i A_i A_i^T - sum_S A_i q q^T A_i^T) y = b - sum A_i mu_ref - sum_S (c - mu_ref.q) A_i q
        let mut m = vec![vec![0.0; dim]; dim];
        let mut rhs = target.clone();
        for i in 0..n {
            let ar = a_of(i, reference[i]);
            for r in 0..dim {
                rhs[r] -= ar[r];
            }
            for k in 0..dim {
                let mut e = vec![0.0; dim];
                e[k] = 1.0;
                let col = a_of(i, at(i, &e));
                for r in 0..dim {
                    m[r][k] += col[r];
                }
            }
            if let Some(c) = active[i] {
                let q = directions[i];
                let aq = a_of(i, q);
                let s = c - dot(reference[i], q);
                for r in 0..dim {
                    rhs[r] -= s * aq[r];
                    for k in 0..dim {
                        m[r][k] -= aq[r] * aq[k];
                    }
                }
            }
        }
        if let Some(sol) = solve_dense(m, rhs) {
            y = sol;
        }
        let mut worst: Option<(usize, f64, f64)> = None;
        let mut drop = None;
        for i in 0..n {
            let q = directions[i];
            let base = at(i, &y);
            let free: [f64; 3] = std::array::from_fn(|j| reference[i][j] + base[j]);
            let nu = match active[i] {
                Some(c) => c - dot(free, q),
                None => 0.0,
            };
            for j in 0..3 {
                mu[i][j] = free[j] + nu * q[j];
            }
            match active[i] {
                // A lower bound's multiplier must push up, an upper's down.
                Some(c) if (c == t_min && nu < -1e-12) || (c == t_max && nu > 1e-12) => drop = Some(i),
                Some(_) => {}
                None => {
                    let t = dot(mu[i], q);
                    let (gap, bound) = if t < t_min {
                        (t_min - t, t_min)
                    } else {
                        (t - t_max, t_max)
                    };
                    if gap > 1e-12 * (1.0 + t.abs()) && worst.is_none_or(|w| gap > w.1) {
                        worst = Some((i, gap, bound));
                    }
                }
            }
        }
        match (worst, drop) {
            (None, None) => return (y, mu, true),
            (Some((i, _, bound)), _) => active[i] = Some(bound),
            (None, Some(i)) => active[i] = None,
        }
    }
    (y, mu, false)
}

/// Solves a small dense system by Gaussian elimination with partial pivoting (`None` if
/// singular).
fn solve_dense(mut m: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let d = b.len();
    for c in 0..d {
        let p = (c..d).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if m[p][c].abs() < 1e-300 {
            return None;
        }
        m.swap(c, p);
        b.swap(c, p);
        let (top, below) = m.split_at_mut(c + 1);
        let pivot = &top[c];
        let bc = b[c];
        for (row, br) in below.iter_mut().zip(b[c + 1..].iter_mut()) {
            let f = row[c] / pivot[c];
            for (v, pv) in row[c..].iter_mut().zip(&pivot[c..]) {
                *v -= f * pv;
            }
            *br -= f * bc;
        }
    }
    let mut x = vec![0.0; d];
    for r in (0..d).rev() {
        let s: f64 = (r + 1..d).map(|k| m[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / m[r][r];
    }
    Some(x)
}

/// `vee` of a skew-symmetric matrix.
fn vee(m: [[f64; 3]; 3]) -> [f64; 3] {
    [m[2][1], m[0][2], m[1][0]]
}

fn transpose(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}

fn matmul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn matvec(a: [[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| dot(a[i], v))
}

/// The geometric attitude error `e_R = vee(R_d^T R - R^T R_d) / 2` (defined for every
/// pair of rotations; it vanishes at `R = R_d` and, with the gain, drives any attitude
/// but the one exactly 180 degrees away towards `R_d`).
pub fn attitude_error(r: [[f64; 3]; 3], rd: [[f64; 3]; 3]) -> [f64; 3] {
    let a = matmul(transpose(rd), r);
    let b = matmul(transpose(r), rd);
    let d = std::array::from_fn(|i| std::array::from_fn(|j| 0.5 * (a[i][j] - b[i][j])));
    vee(d)
}

/// The cascade as a [`Controller`] about a reference trajectory (a hover, a flatness
/// plan, a collocation result).
pub struct GeometricController {
    team: Team,
    layout: Layout,
    reference: Arc<dyn Trajectory + Send + Sync>,
    gains: GeometricGains,
    t_max: f64,
    scratch: RefCell<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    /// Calls whose allocation could not keep every tension within its bounds.
    fallbacks: Cell<u64>,
    calls: Cell<u64>,
    /// The load's integral `ξ`, summed at the control instants.
    integral: RefCell<LoadIntegral>,
    /// The loop's model (see [`GeometricController::in_loop`]): the disturbance observer
    /// and the prediction across the latency, when the gains ask for either.
    loop_model: Option<RefCell<LoopModel>>,
    /// The latency the law predicts across (s; 0: none).
    predicted: f64,
}

impl std::fmt::Debug for GeometricController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GeometricController")
            .field("gains", &self.gains)
            .finish()
    }
}

/// The fastest loop a gains table may ask for (rad/s): far beyond any vehicle's (the
/// default attitude loop is 25), and it bounds how stiff the closed loop gets, so the
/// adaptive integrator's steps over a run stay proportional to its length.
pub const MAX_FREQUENCY: f64 = 1e4;

/// The largest damping ratio a gains table may give.
pub const MAX_DAMPING: f64 = 100.0;

/// Every loop gain positive, finite and within its limit, or the one that is not, named.
fn check_loop_gains(gains: &GeometricGains) -> Result<(), GeometricError> {
    const FAST: &str = "at most 10000 rad/s: no loop of a vehicle is faster, and a faster one only makes the closed loop stiff";
    const DAMPED: &str = "at most 100: a damping ratio beyond that only makes the closed loop stiff";
    let loops = [
        ("load_frequency", gains.load_frequency, MAX_FREQUENCY, FAST),
        ("load_damping", gains.load_damping, MAX_DAMPING, DAMPED),
        ("quad_frequency", gains.quad_frequency, MAX_FREQUENCY, FAST),
        ("quad_damping", gains.quad_damping, MAX_DAMPING, DAMPED),
        (
            "attitude_frequency",
            gains.attitude_frequency,
            MAX_FREQUENCY,
            FAST,
        ),
        ("attitude_damping", gains.attitude_damping, MAX_DAMPING, DAMPED),
        ("yaw_frequency", gains.yaw_frequency, MAX_FREQUENCY, FAST),
    ];
    for (field, value, most, rule) in loops {
        if !(value.is_finite() && value > 0.0) {
            return Err(GeometricError::Gain {
                field,
                value,
                rule: "give a positive, finite value",
            });
        }
        if value > most {
            return Err(GeometricError::Gain { field, value, rule });
        }
    }
    let li = gains.load_integral;
    if !(li.is_finite() && li >= 0.0) {
        return Err(GeometricError::Gain {
            field: "load_integral",
            value: li,
            rule: "give a finite value >= 0 (rad/s; 0: no integral action)",
        });
    }
    if li >= 2.0 * gains.load_damping * gains.load_frequency {
        return Err(GeometricError::Gain {
            field: "load_integral",
            value: li,
            rule: "must be below 2 load_damping load_frequency, where the load loop stops being stable",
        });
    }
    if let Some(td) = gains.observer
        && !(td.is_finite() && td > 0.0 && td <= 100.0)
    {
        return Err(GeometricError::Gain {
            field: "observer",
            value: td,
            rule: "give a time constant above 0 and at most 100 s, or leave it out for no observer",
        });
    }
    if !(gains.integral_zone.is_finite() && gains.integral_zone > 0.0) {
        return Err(GeometricError::Gain {
            field: "integral_zone",
            value: gains.integral_zone,
            rule: "give a positive, finite distance (m)",
        });
    }
    Ok(())
}

/// Quadrotor `i`'s rotor thrusts for the desired force `f_des` (world frame, N) by the
/// SE(3) law: body z along the force, the reference's yaw, thrust the force's part along
/// the body z axis, moments from the attitude error on SO(3) (yaw on its own, slower
/// loop: the rotors' yaw authority `k_m` is small) with the gyroscopic term.
fn se3_rotors(
    team: &Team,
    i: usize,
    x: &[f64],
    x_ref: &[f64],
    f_des: [f64; 3],
    gains: &GeometricGains,
) -> [f64; 4] {
    let lay = team.layout();
    let v3 =
        |v: &[f64], r: std::ops::Range<usize>| -> [f64; 3] { [v[r.start], v[r.start + 1], v[r.start + 2]] };
    let (wa, za) = (gains.attitude_frequency, gains.attitude_damping);
    let qi: [f64; 4] = x[lay.quad_quaternion(i)].try_into().expect("quaternion");
    let r = quat_to_matrix(qi);
    let qr: [f64; 4] = x_ref[lay.quad_quaternion(i)].try_into().expect("quaternion");
    let rr = quat_to_matrix(qr);
    let psi = rr[1][0].atan2(rr[0][0]);
    let fn_ = norm(f_des);
    let b3d = if fn_ > 1e-9 {
        scale(f_des, 1.0 / fn_)
    } else {
        [0.0, 0.0, 1.0]
    };
    let rd = rotation_from_z_yaw(b3d, psi);
    let thrust = dot(f_des, [r[0][2], r[1][2], r[2][2]]).max(0.0);
    let e_r = attitude_error(r, rd);
    let w = v3(x, lay.quad_rate(i));
    let w_ref = v3(x_ref, lay.quad_rate(i));
    // Desired rate in the body frame: the reference's, carried by R^T R_d.
    let wd = matvec(matmul(transpose(r), rd), w_ref);
    let e_w = sub(w, wd);
    let j = team.quads()[i].inertia;
    let jw = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
    let gyro = cross(w, jw);
    let moment: [f64; 3] = std::array::from_fn(|k| {
        let w_k = if k == 2 { gains.yaw_frequency } else { wa };
        -j[k] * w_k * w_k * e_r[k] - 2.0 * za * j[k] * w_k * e_w[k] + gyro[k]
    });
    team.unmix(i, thrust, moment)
}

impl GeometricController {
    /// The controller of `team` about `reference` (point or rigid load).
    pub fn new<T: Trajectory + Send + Sync + 'static>(
        team: &Team,
        reference: T,
        gains: GeometricGains,
    ) -> Result<Self, GeometricError> {
        if reference.layout() != team.layout() {
            return Err(GeometricError::Layout);
        }
        if team.rigid_body().is_some_and(|b| b.collinear()) {
            return Err(GeometricError::Uncontrollable);
        }
        check_loop_gains(&gains)?;
        let lift: f64 = team
            .quads()
            .iter()
            .map(|q| 4.0 * q.max_rotor_thrust - q.mass * team.gravity())
            .sum();
        if !(gains.min_tension.is_finite() && gains.min_tension >= 0.0) {
            return Err(GeometricError::Gain {
                field: "min_tension",
                value: gains.min_tension,
                rule: "give a finite tension >= 0 (N)",
            });
        }
        if let Some(t) = gains.max_tension
            && !(t.is_finite() && t > 0.0)
        {
            return Err(GeometricError::Gain {
                field: "max_tension",
                value: t,
                rule: "give a positive, finite tension (N), or leave it out for the team's spare lift per cable",
            });
        }
        let t_max = gains.max_tension.unwrap_or(lift.max(0.0) / team.n() as f64);
        if gains.min_tension >= t_max {
            return Err(match gains.max_tension {
                Some(t) => GeometricError::Gain {
                    field: "max_tension",
                    value: t,
                    rule: "must be above min_tension (N); raise it or lower min_tension",
                },
                None => GeometricError::Gain {
                    field: "min_tension",
                    value: gains.min_tension,
                    rule: "must be below the default max_tension, the team's spare lift per cable \
                           (N); lower it or give max_tension",
                },
            });
        }
        let lay = team.layout();
        Self {
            team: team.clone(),
            layout: lay,
            reference: Arc::new(reference),
            gains,
            t_max,
            scratch: RefCell::new((
                vec![0.0; lay.state_len()],
                vec![0.0; lay.input_len()],
                vec![0.0; lay.state_len()],
            )),
            fallbacks: Cell::new(0),
            calls: Cell::new(0),
            integral: RefCell::new(LoadIntegral::default()),
            loop_model: None,
            predicted: 0.0,
        }
        .in_loop(0.0, None)
    }

    /// The cascade in a loop of `latency` (s) and motors of time constant `motor` (s,
    /// none: ideal rotors): what its disturbance observer models the measurements with,
    /// and what the law predicts across ([`GeometricGains::predict`];
    /// [`GeometricController::new`] builds it for a loop without latency or motor lag).
    /// Without an observer, and without latency or prediction, it changes nothing.
    pub fn in_loop(mut self, latency: f64, motor: Option<f64>) -> Result<Self, GeometricError> {
        self.predicted = if self.gains.predict { latency } else { 0.0 };
        self.loop_model = None;
        if self.gains.observer.is_some() || self.predicted > 0.0 {
            let m = LoopModel::new(&self.team, latency, motor, self.gains.observer).map_err(
                |LoopModelError::Setting { field, value, rule }| GeometricError::Gain { field, value, rule },
            )?;
            self.loop_model = Some(RefCell::new(m));
        }
        Ok(self)
    }

    /// The latency (s) the law predicts across: the loop's with
    /// [`GeometricGains::predict`], else 0.
    pub fn predicted_latency(&self) -> f64 {
        self.predicted
    }

    /// Its gains.
    pub fn gains(&self) -> &GeometricGains {
        &self.gains
    }

    /// The integral of the load's position error so far (m s).
    pub fn load_integral(&self) -> [f64; 3] {
        self.integral.borrow().value()
    }

    /// The disturbance observer's estimate so far (m/s^2, world frame: every quadrotor's,
    /// then the load's), or `None` without an observer.
    pub fn disturbance(&self) -> Option<Vec<f64>> {
        self.gains
            .observer
            .and(self.loop_model.as_ref())
            .map(|m| m.borrow().disturbance().to_vec())
    }

    /// `(calls, calls whose allocation had to give up a tension bound)`.
    pub fn allocation_stats(&self) -> (u64, u64) {
        (self.calls.get(), self.fallbacks.get())
    }
}

impl GeometricController {
    /// The law with the load's integral at `xi` (m s), the controller's state left as
    /// it is: what [`Controller::control`] does after summing the integral.
    pub fn law(&self, t: f64, x: &[f64], xi: [f64; 3], u: &mut [f64]) {
        self.law_disturbed(t, x, xi, None, u);
    }

    /// [`GeometricController::law`] cancelling the accelerations `d` (m/s^2, world
    /// frame: every quadrotor's, then the load's, as
    /// [`LoopModel::disturbance`]).
    fn law_disturbed(&self, t: f64, x: &[f64], xi: [f64; 3], d: Option<&[f64]>, u: &mut [f64]) {
        let lay = self.layout;
        let team = &self.team;
        let g = team.gravity();
        let e3 = [0.0, 0.0, 1.0];
        let mut s = self.scratch.borrow_mut();
        let (x_ref, u_ref, dx_ref) = &mut *s;
        self.reference.state_input(t, x_ref, u_ref);
        // The reference's own accelerations: exact for a dynamically consistent one.
        team.f(x_ref, u_ref, dx_ref);
        let n = team.n();
        let v3 = |v: &[f64], r: std::ops::Range<usize>| -> [f64; 3] {
            [v[r.start], v[r.start + 1], v[r.start + 2]]
        };
        let (xl, vl) = (v3(x, lay.load_position()), v3(x, lay.load_velocity()));
        let (xl_ref, vl_ref) = (v3(x_ref, lay.load_position()), v3(x_ref, lay.load_velocity()));
        // Reference cable forces and directions (from each attachment point).
        let tensions = team.tensions(x_ref);
        let anchors_ref: Vec<([f64; 3], [f64; 3])> = (0..n).map(|i| team.anchor(x_ref, i)).collect();
        let anchors: Vec<([f64; 3], [f64; 3])> = (0..n).map(|i| team.anchor(x, i)).collect();
        let mut mu_ref = Vec::with_capacity(n);
        let mut q_ref = Vec::with_capacity(n);
        for (i, t_i) in tensions.iter().enumerate() {
            let d = sub(v3(x_ref, lay.quad_position(i)), anchors_ref[i].0);
            let q = scale(d, 1.0 / norm(d));
            q_ref.push(q);
            mu_ref.push(scale(q, *t_i));
        }
        // Load law: the reference's cable forces, corrected by PD on the load.
        let ml = team.load().mass;
        let (wl, zl) = (self.gains.load_frequency, self.gains.load_damping);
        let sum_ref = mu_ref
            .iter()
            .fold([0.0; 3], |a, m| [a[0] + m[0], a[1] + m[1], a[2] + m[2]]);
        let el: [f64; 3] = std::array::from_fn(|j| xl[j] - xl_ref[j] + self.gains.load_integral * xi[j]);
        let evl = sub(vl, vl_ref);
        let push = |b: usize| -> [f64; 3] { d.map_or([0.0; 3], |d| [d[3 * b], d[3 * b + 1], d[3 * b + 2]]) };
        let dl = push(n);
        let force: [f64; 3] = std::array::from_fn(|j| {
            sum_ref[j] - ml * wl * wl * el[j] - 2.0 * zl * ml * wl * evl[j] - ml * dl[j]
        });
        // A rigid load's attitude: the reference's torque, corrected by the geometric
        // law on SO(3) at the load's frequency, made by the cables' lever arms.
        let (mu, feasible) = match (team.rigid_body(), lay.load_quaternion(), lay.load_rate()) {
            (Some(body), Some(qr), Some(wr)) => {
                let rl = quat_to_matrix::<f64>(x[qr.clone()].try_into().expect("quaternion"));
                let rl_ref = quat_to_matrix::<f64>(x_ref[qr].try_into().expect("quaternion"));
                let arms_ref: Vec<[f64; 3]> = body.attachments.iter().map(|r| matvec(rl_ref, *r)).collect();
                let torque_ref = (0..n).fold([0.0; 3], |a, i| {
                    let c = cross(arms_ref[i], mu_ref[i]);
                    [a[0] + c[0], a[1] + c[1], a[2] + c[2]]
                });
                let e_r = attitude_error(rl, rl_ref);
                let w = v3(x, wr.clone());
                let wd = matvec(matmul(transpose(rl), rl_ref), v3(x_ref, wr));
                let e_w = sub(w, wd);
                let j = body.inertia;
                // Body-frame correction, to the world frame.
                let corr: [f64; 3] =
                    std::array::from_fn(|k| -j[k] * (wl * wl * e_r[k] + 2.0 * zl * wl * e_w[k]));
                let corr_w = matvec(rl, corr);
                let torque: [f64; 3] = std::array::from_fn(|k| torque_ref[k] + corr_w[k]);
                let arms: Vec<[f64; 3]> = body.attachments.iter().map(|r| matvec(rl, *r)).collect();
                let (_, mu, ok) = allocate_wrench(
                    &mu_ref,
                    &q_ref,
                    Some(&arms),
                    force,
                    torque,
                    self.gains.min_tension,
                    self.t_max,
                );
                (mu, ok)
            }
            _ => {
                let (_, mu, ok) = allocate_forces(&mu_ref, &q_ref, force, self.gains.min_tension, self.t_max);
                (mu, ok)
            }
        };
        self.calls.set(self.calls.get() + 1);
        if !feasible {
            self.fallbacks.set(self.fallbacks.get() + 1);
        }
        let (wq, zq) = (self.gains.quad_frequency, self.gains.quad_damping);
        for (i, quad) in team.quads().iter().enumerate() {
            let cable = &team.cables()[i];
            // Where the cable force puts the quadrotor: its direction, stretched.
            let tension = norm(mu[i]).max(1e-9);
            let qd = scale(mu[i], 1.0 / tension);
            let (xi, vi) = (v3(x, lay.quad_position(i)), v3(x, lay.quad_velocity(i)));
            // Slack-aware anchor: a taut cable ties the quadrotor to the load where it is;
            // a slack one leaves it holding its place about the reference.
            let use_ref = norm(sub(xi, anchors[i].0)) <= cable.length;
            let anchor = if use_ref { anchors_ref[i].0 } else { anchors[i].0 };
            let xd: [f64; 3] =
                std::array::from_fn(|j| anchor[j] + (cable.length + tension / cable.stiffness) * qd[j]);
            let vi_ref = v3(x_ref, lay.quad_velocity(i));
            let vd: [f64; 3] = if use_ref {
                vi_ref
            } else {
                std::array::from_fn(|j| anchors[i].1[j] + vi_ref[j] - anchors_ref[i].1[j])
            };
            let cable_ff = mu[i];
            // The quadrotor accelerates with the load's desired acceleration (taut).
            let al_ref = v3(dx_ref, lay.load_velocity());
            let al_des: [f64; 3] = std::array::from_fn(|j| force[j] / ml - g * e3[j] + dl[j]);
            let ad: [f64; 3] = {
                let a = v3(dx_ref, lay.quad_velocity(i));
                if use_ref {
                    a
                } else {
                    std::array::from_fn(|j| a[j] + al_des[j] - al_ref[j])
                }
            };
            let m = quad.mass;
            let ex = sub(xi, xd);
            let ev = sub(vi, vd);
            let di = push(i);
            let f_des: [f64; 3] = std::array::from_fn(|j| {
                m * (ad[j] + g * e3[j] - di[j]) + cable_ff[j]
                    - m * wq * wq * ex[j]
                    - 2.0 * zq * m * wq * ev[j]
            });
            u[lay.quad_input(i)].copy_from_slice(&se3_rotors(team, i, x, x_ref, f_des, &self.gains));
        }
    }
}

impl Controller for GeometricController {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        let xi = if self.gains.load_integral > 0.0 {
            let l = self.layout.load_position();
            let mut x_ref = vec![0.0; self.layout.state_len()];
            let mut u_ref = vec![0.0; self.layout.input_len()];
            self.reference.state_input(t, &mut x_ref, &mut u_ref);
            let e: [f64; 3] = std::array::from_fn(|j| x[l.start + j] - x_ref[l.start + j]);
            self.integral.borrow_mut().update(t, e, self.gains.integral_zone)
        } else {
            [0.0; 3]
        };
        match &self.loop_model {
            Some(m) => {
                let mut m = m.borrow_mut();
                let predicted = m.measured(t, x);
                let at = if self.predicted > 0.0 { &predicted[..] } else { x };
                let d = self.gains.observer.map(|_| m.disturbance());
                self.law_disturbed(t, at, xi, d, u);
                // The rotors make the command within their limits: that is what is flown.
                let mut flown = u.to_vec();
                super::saturate(&self.team, &mut flown);
                m.sent(t, &flown);
            }
            None => self.law(t, x, xi, u),
        }
    }
    fn name(&self) -> String {
        "geometric".into()
    }
    fn report(&self) -> Option<String> {
        let (calls, fallbacks) = self.allocation_stats();
        Some(format!(
            "allocation: {calls} calls, {fallbacks} whose active set did not settle (equality kept)"
        ))
    }
}

/// The baseline the cascade's load loop is measured against: every quadrotor holds its
/// own place on the reference by the same SE(3) law (its position loop at
/// `quad_frequency`, the attitude loops of the cascade), with the reference's cable
/// force fed forward, and nothing fed back from the load. The load is held only through
/// the cables' geometry and damping: a disturbance of the load decays as slowly as the
/// cables let it, where the cascade steers the load itself. Point or rigid load.
pub struct DecoupledController {
    team: Team,
    reference: Arc<dyn Trajectory + Send + Sync>,
    gains: GeometricGains,
    scratch: RefCell<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

impl std::fmt::Debug for DecoupledController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DecoupledController")
            .field("gains", &self.gains)
            .finish()
    }
}

impl DecoupledController {
    /// The controller of `team` about `reference`; of `gains` it uses the quadrotors'
    /// position and attitude loops.
    pub fn new<T: Trajectory + Send + Sync + 'static>(
        team: &Team,
        reference: T,
        gains: GeometricGains,
    ) -> Result<Self, GeometricError> {
        if reference.layout() != team.layout() {
            return Err(GeometricError::Layout);
        }
        check_loop_gains(&gains)?;
        let lay = team.layout();
        Ok(Self {
            team: team.clone(),
            reference: Arc::new(reference),
            gains,
            scratch: RefCell::new((
                vec![0.0; lay.state_len()],
                vec![0.0; lay.input_len()],
                vec![0.0; lay.state_len()],
            )),
        })
    }
}

impl Controller for DecoupledController {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        let team = &self.team;
        let lay = team.layout();
        let g = team.gravity();
        let mut s = self.scratch.borrow_mut();
        let (x_ref, u_ref, dx_ref) = &mut *s;
        self.reference.state_input(t, x_ref, u_ref);
        team.f(x_ref, u_ref, dx_ref);
        let v3 = |v: &[f64], r: std::ops::Range<usize>| -> [f64; 3] {
            [v[r.start], v[r.start + 1], v[r.start + 2]]
        };
        let tensions = team.tensions(x_ref);
        let (wq, zq) = (self.gains.quad_frequency, self.gains.quad_damping);
        for (i, quad) in team.quads().iter().enumerate() {
            // The reference's pull of cable i on its quadrotor, fed forward.
            let xi_ref = v3(x_ref, lay.quad_position(i));
            let along = sub(xi_ref, team.anchor(x_ref, i).0);
            let cable_ff = scale(along, tensions[i] / norm(along).max(1e-12));
            let ex = sub(v3(x, lay.quad_position(i)), xi_ref);
            let ev = sub(v3(x, lay.quad_velocity(i)), v3(x_ref, lay.quad_velocity(i)));
            let ad = v3(dx_ref, lay.quad_velocity(i));
            let m = quad.mass;
            let f_des: [f64; 3] = std::array::from_fn(|j| {
                let gravity = if j == 2 { g } else { 0.0 };
                m * (ad[j] + gravity) + cable_ff[j] - m * wq * wq * ex[j] - 2.0 * zq * m * wq * ev[j]
            });
            u[lay.quad_input(i)].copy_from_slice(&se3_rotors(team, i, x, x_ref, f_des, &self.gains));
        }
    }
    fn name(&self) -> String {
        "decoupled".into()
    }
}
