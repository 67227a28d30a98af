//! Section IV-A of the paper: the equilibrium as a nonlinear program, solved by
//! interior point from the closed-form formation and from seeded random starts.
//!
//! Variables `z`: per quadrotor `x_i (3), q_i (4), u_i (4)`, then `x_L (3)` (velocities
//! and rates are zero). Constraints per quadrotor: force balance
//! `f_i R_i e3 - T_i q_i - m_i g e3 = 0` (3), zero moments (3), `|q_i|^2 = 1`, the yaw
//! (optional: `sin ψ R00 - cos ψ R10 = 0` and `cos ψ R00 + sin ψ R10 >= 0`), taut with
//! margin `|x_i - x_L|^2 >= (L_i + δ)^2`; the load's balance `Σ T_i q_i - m_L g e3 = 0`
//! (3); every pair `|x_i - x_j|^2 >= d_min^2`; `0 <= u <= u_max`. Objective
//! `w_x Σ |x_i|^2 + w_L |x_L|^2 + w_u |u|^2`.
//!
//! First and second derivatives come from dual and hyper-dual numbers through one
//! generic per-quadrotor function; the Lagrangian separates into per-quadrotor groups
//! (own variables plus the load position) and pairwise distance terms.

use super::{Equilibrium, symmetric_formation};
use crate::math::{Scalar, SplitMix64, c, dot, quat_normalize, quat_z_axis, sub};
use crate::model::Team;
use crate::numfmt::Num;
use crate::opt::{Backend, INF, Nlp, SolveInfo, SolveStatus, SolverSettings, solve};
use num_dual::{Dual64, HyperDual64};
use std::collections::BTreeMap;

/// Variables per quadrotor.
const QV: usize = 11;
/// Most variables in one quadrotor's group: its own, the load position and (a rigid
/// load's) quaternion.
const GV: usize = QV + 7;
/// A rigid load stays upright: its body z-axis points into the upper half-space,
/// `R_L[2][2] = qw^2 - qx^2 - qy^2 + qz^2 >= 0` (these are its coefficients). Without
/// this row the program also admits the load hanging upside down (box4: cost 113.600
/// against 113.916 upright), which the model cannot tell from the right one but which
/// would pass the cables through a box tied on its top face.
const UPRIGHT: [f64; 4] = [1.0, -1.0, -1.0, 1.0];

/// The equilibrium program's settings (every default written out).
#[derive(Clone, Debug, PartialEq)]
pub struct EquilibriumSettings {
    /// Tautness margin `δ` (m, default 0.002).
    pub delta: f64,
    /// Minimum quadrotor spacing `d_min` (m, default 0.8).
    pub d_min: f64,
    /// Yaw of every quadrotor (rad, default `Some(0.0)`); `None` leaves yaw free.
    pub yaw: Option<f64>,
    /// Weight on `Σ |x_i|^2` (default 1).
    pub weight_quad_position: f64,
    /// Weight on `|x_L|^2` (default 1).
    pub weight_load_position: f64,
    /// Weight on `|u|^2` (default 1).
    pub weight_input: f64,
    /// Seed of the random starts (default 0).
    pub seed: u64,
    /// Random starts tried after the formation start (default 20).
    pub restarts: usize,
    /// Keep going after the first success and return the best of all starts
    /// (default false: stop at the first verified solution).
    pub best_of_all: bool,
    /// Seed random starts with the convex allocation ([`super::allocate`]) of their
    /// cable directions, so the load's balance holds from the start (default true).
    pub allocate_starts: bool,
    /// Interior-point settings.
    pub solver: SolverSettings,
}

impl Default for EquilibriumSettings {
    fn default() -> Self {
        Self {
            delta: 0.002,
            d_min: 0.8,
            yaw: Some(0.0),
            weight_quad_position: 1.0,
            weight_load_position: 1.0,
            weight_input: 1.0,
            seed: 0,
            restarts: 20,
            best_of_all: false,
            allocate_starts: true,
            solver: SolverSettings::default(),
        }
    }
}

/// Where a solve started.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// The closed-form symmetric formation (at 30 degrees, else 20, 10, 0); for a team
    /// with none (a rigid load's lopsided attachments) the middle of the random starts'
    /// ranges: the load level at 0.8 m below the origin, the cables meeting below its
    /// centre of mass at 40 degrees, tensions allocated to hold it.
    Formation,
    /// Random start number `k` (0-based) of the seeded generator.
    Random(usize),
    /// A given equilibrium (see [`solve_warm`]; `solve_from` starts it from the
    /// formation, having no guess).
    Warm,
}

/// A verified equilibrium and how it was found.
#[derive(Clone, Debug)]
pub struct EquilibriumSolution {
    /// The equilibrium (state, thrusts, tensions).
    pub equilibrium: Equilibrium,
    /// Objective value.
    pub cost: f64,
    /// `|f(x, u)|_inf` at the answer.
    pub residual: f64,
    /// Largest violation of any bound or constraint at the answer.
    pub violation: f64,
    /// The start that produced it.
    pub start: Start,
    /// Starts tried in all.
    pub starts_tried: usize,
    /// Diagnostics of the winning solve.
    pub info: SolveInfo,
    /// Wall time of the whole search (s).
    pub wall_time: f64,
}

/// Why no equilibrium was returned.
#[derive(Debug, thiserror::Error)]
pub enum EquilibriumError {
    /// A setting breaks a rule.
    #[error("invalid equilibrium setting `{field}`: {reason}")]
    Settings {
        /// The setting.
        field: &'static str,
        /// The rule and a fix.
        reason: String,
    },
    /// Every start failed; the last solver status and the best violation reached.
    #[error(
        "no equilibrium found in {tried} starts (last status {last:?}, smallest constraint violation {violation:e}); \
         the constraints may be infeasible: check d_min against the cable lengths and max_rotor_thrust against the weight"
    )]
    NotFound {
        /// Starts tried.
        tried: usize,
        /// Status of the last solve.
        last: SolveStatus,
        /// Smallest violation reached by any start.
        violation: f64,
    },
}

/// The program (see the module documentation).
#[derive(Clone, Debug)]
pub struct EquilibriumNlp {
    team: Team,
    settings: EquilibriumSettings,
    /// Constraint rows per quadrotor.
    rows: usize,
    /// The load's variables: its position (3), and a rigid load's quaternion (4 more).
    lv: usize,
    /// The load's rows: force balance (3), and for a rigid load torque balance (3),
    /// `|q_L|^2 = 1` and the upright row (see [`UPRIGHT`]).
    load_rows: usize,
    jac: Vec<(usize, usize)>,
    hess: Vec<(usize, usize)>,
    /// The group-local pairs `(a, b)`, `b <= a`, with a second derivative (see
    /// [`couples`]), and for quadrotor `i` at `pair_slots[i * pairs.len() + k]` the slot
    /// of pair `k` in the Hessian values.
    pairs: Vec<(usize, usize)>,
    pair_slots: Vec<usize>,
    /// Slot of every diagonal entry `(v, v)`.
    diagonal: Vec<usize>,
    /// Slots of `(x_i, x_i)`, `(x_j, x_j)`, `(x_j, x_i)` per spacing row and axis.
    spacing_slots: Vec<[[usize; 3]; 3]>,
}

/// Whether one quadrotor's rows can have a nonzero second derivative in its group
/// variables `a` and `b` (`[x_i, q_i, u_i, x_L]`): positions with positions (the cable),
/// the quaternion with itself and with the thrusts (`R(q) e3` times their sum). The
/// thrusts enter the rows linearly, and positions and attitude never meet.
fn couples(a: usize, b: usize) -> bool {
    let block = |k: usize| match k {
        0..3 => 0,
        3..7 => 1,
        7..QV => 2,
        _ => 0,
    };
    matches!((block(a), block(b)), (0, 0) | (1, 1) | (1, 2) | (2, 1))
}

/// One quadrotor's constraint rows, and its cable's force on the load and (a rigid
/// load's) torque about the load's centre in the load's frame, from its group variables
/// `[x_i (3), q_i (4), u_i (4), x_L (3)]` and for a rigid load `q_L (4)`: the cable is
/// tied at `x_L + R(q_L) r_i`.
fn quad_rows<T: Scalar>(team: &Team, i: usize, yaw: Option<f64>, z: &[T], rows: &mut [T]) -> [T; 6] {
    let (quad, cable) = (&team.quads[i], &team.cables[i]);
    let p = [z[0], z[1], z[2]];
    let q = [z[3], z[4], z[5], z[6]];
    let u = [z[7], z[8], z[9], z[10]];
    let pl = [z[11], z[12], z[13]];
    let rigid = team.rigid_body().map(|body| {
        let r = crate::math::quat_to_matrix([z[14], z[15], z[16], z[17]]);
        let ri = body.attachments[i].map(c::<T>);
        (r, ri)
    });
    let anchor = match &rigid {
        None => pl,
        Some((r, ri)) => {
            let world: [T; 3] = std::array::from_fn(|k| r[k][0] * ri[0] + r[k][1] * ri[1] + r[k][2] * ri[2]);
            crate::math::add(pl, world)
        }
    };
    let d = sub(p, anchor);
    let len2 = dot(d, d);
    let len = len2.sqrt();
    // Taut law (the program keeps the cable taut), T q = K (len - L) d / len.
    let force = (len - cable.length) * cable.stiffness / len;
    let cable_force = [d[0] * force, d[1] * force, d[2] * force];
    let thrust = u[0] + u[1] + u[2] + u[3];
    let b3 = quat_z_axis(q);
    let mg = quad.mass * team.gravity;
    rows[0] = b3[0] * thrust - cable_force[0];
    rows[1] = b3[1] * thrust - cable_force[1];
    rows[2] = b3[2] * thrust - cable_force[2] - mg;
    rows[3] = (u[1] - u[3]) * quad.arm_length;
    rows[4] = (u[2] - u[0]) * quad.arm_length;
    rows[5] = (u[0] - u[1] + u[2] - u[3]) * quad.torque_constant;
    rows[6] = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    let mut k = 7;
    if let Some(psi) = yaw {
        let (s, co) = psi.sin_cos();
        let r00 = c::<T>(1.0) - (q[2] * q[2] + q[3] * q[3]) * 2.0;
        let r10 = (q[1] * q[2] + q[0] * q[3]) * 2.0;
        rows[7] = r00 * s - r10 * co;
        rows[8] = r00 * co + r10 * s;
        k = 9;
    }
    rows[k] = len2;
    let torque = match &rigid {
        None => [c::<T>(0.0); 3],
        Some((r, ri)) => {
            let body: [T; 3] = std::array::from_fn(|k| {
                r[0][k] * cable_force[0] + r[1][k] * cable_force[1] + r[2][k] * cable_force[2]
            });
            crate::math::cross(*ri, body)
        }
    };
    [
        cable_force[0],
        cable_force[1],
        cable_force[2],
        torque[0],
        torque[1],
        torque[2],
    ]
}

impl EquilibriumNlp {
    /// The program for `team`.
    pub fn new(team: &Team, settings: &EquilibriumSettings) -> Self {
        let n = team.n();
        let rows = if settings.yaw.is_some() { 10 } else { 8 };
        let (lv, load_rows) = if team.rigid_body().is_some() {
            (7, 8)
        } else {
            (3, 3)
        };
        let load_row = rows * n;
        let load_col = QV * n;
        let mut jac = Vec::new();
        for i in 0..n {
            let group: Vec<usize> = (QV * i..QV * i + QV).chain(load_col..load_col + lv).collect();
            for r in 0..rows {
                for &col in &group {
                    jac.push((rows * i + r, col));
                }
            }
        }
        // Force (and torque) balance: every quadrotor's position and the load's variables.
        for r in 0..load_rows.min(6) {
            for i in 0..n {
                for k in 0..3 {
                    jac.push((load_row + r, QV * i + k));
                }
            }
            for k in 0..lv {
                jac.push((load_row + r, load_col + k));
            }
        }
        if lv == 7 {
            for row in [6, 7] {
                for k in 3..7 {
                    jac.push((load_row + row, load_col + k));
                }
            }
        }
        let mut pair_row = load_row + load_rows;
        for i in 0..n {
            for j in i + 1..n {
                for k in 0..3 {
                    jac.push((pair_row, QV * i + k));
                    jac.push((pair_row, QV * j + k));
                }
                pair_row += 1;
            }
        }
        let mut hess_index = BTreeMap::new();
        let mut add = |r: usize, c: usize| {
            let key = (r.max(c), r.min(c));
            let len = hess_index.len();
            hess_index.entry(key).or_insert(len);
        };
        let pairs: Vec<(usize, usize)> = (0..QV + lv)
            .flat_map(|a| (0..=a).map(move |b| (a, b)))
            .filter(|&(a, b)| couples(a, b))
            .collect();
        let global = |i: usize, k: usize| if k < QV { QV * i + k } else { load_col + k - QV };
        for i in 0..n {
            for &(a, b) in &pairs {
                add(global(i, a), global(i, b));
            }
        }
        for v in 0..load_col + lv {
            add(v, v);
        }
        for i in 0..n {
            for j in i + 1..n {
                for k in 0..3 {
                    add(QV * j + k, QV * i + k);
                }
            }
        }
        let slot = |r: usize, c: usize| hess_index[&(r.max(c), r.min(c))];
        let pair_slots = (0..n)
            .flat_map(|i| pairs.iter().map(move |&(a, b)| (global(i, a), global(i, b))))
            .map(|(r, c)| slot(r, c))
            .collect();
        let diagonal = (0..load_col + lv).map(|v| slot(v, v)).collect();
        let mut spacing_slots = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                spacing_slots.push(std::array::from_fn(|k| {
                    [
                        slot(QV * i + k, QV * i + k),
                        slot(QV * j + k, QV * j + k),
                        slot(QV * j + k, QV * i + k),
                    ]
                }));
            }
        }
        let mut hess = vec![(0, 0); hess_index.len()];
        for (&key, &idx) in &hess_index {
            hess[idx] = key;
        }
        Self {
            team: team.clone(),
            settings: settings.clone(),
            rows,
            lv,
            load_rows,
            jac,
            hess,
            pairs,
            pair_slots,
            diagonal,
            spacing_slots,
        }
    }

    fn n(&self) -> usize {
        self.team.n()
    }

    /// Quadrotor `i`'s group variables (the first `QV + lv` entries; the rest unused).
    fn group(&self, z: &[f64], i: usize) -> [f64; GV] {
        let lc = QV * self.n();
        std::array::from_fn(|k| {
            if k < QV {
                z[QV * i + k]
            } else if k < QV + self.lv {
                z[lc + k - QV]
            } else {
                0.0
            }
        })
    }

    /// The state and input of a solution vector.
    pub fn unpack(&self, z: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let n = self.n();
        let lay = self.team.layout();
        let mut x = vec![0.0; lay.state_len()];
        let mut u = vec![0.0; lay.input_len()];
        for i in 0..n {
            x[lay.quad_position(i)].copy_from_slice(&z[QV * i..QV * i + 3]);
            let q: [f64; 4] = z[QV * i + 3..QV * i + 7].try_into().expect("quaternion");
            x[lay.quad_quaternion(i)].copy_from_slice(&quat_normalize(q));
            u[lay.quad_input(i)].copy_from_slice(&z[QV * i + 7..QV * i + 11]);
        }
        x[lay.load_position()].copy_from_slice(&z[QV * n..QV * n + 3]);
        if let Some(r) = lay.load_quaternion() {
            let q: [f64; 4] = z[QV * n + 3..QV * n + 7].try_into().expect("quaternion");
            x[r].copy_from_slice(&quat_normalize(q));
        }
        (x, u)
    }

    /// The solution vector of a state and input.
    pub fn pack(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        let n = self.n();
        let lay = self.team.layout();
        let mut z = vec![0.0; QV * n + self.lv];
        for i in 0..n {
            z[QV * i..QV * i + 3].copy_from_slice(&x[lay.quad_position(i)]);
            z[QV * i + 3..QV * i + 7].copy_from_slice(&x[lay.quad_quaternion(i)]);
            z[QV * i + 7..QV * i + 11].copy_from_slice(&u[lay.quad_input(i)]);
        }
        z[QV * n..QV * n + 3].copy_from_slice(&x[lay.load_position()]);
        if let Some(r) = lay.load_quaternion() {
            z[QV * n + 3..QV * n + 7].copy_from_slice(&x[r]);
        }
        z
    }
}

impl Nlp for EquilibriumNlp {
    fn num_variables(&self) -> usize {
        QV * self.n() + self.lv
    }
    fn num_constraints(&self) -> usize {
        let n = self.n();
        self.rows * n + self.load_rows + n * (n - 1) / 2
    }
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(-INF);
        upper.fill(INF);
        for (i, quad) in self.team.quads.iter().enumerate() {
            for k in 3..7 {
                lower[QV * i + k] = -1.5;
                upper[QV * i + k] = 1.5;
            }
            for k in 7..11 {
                lower[QV * i + k] = 0.0;
                upper[QV * i + k] = quad.max_rotor_thrust;
            }
        }
        let lc = QV * self.n();
        for k in lc + 3..lc + self.lv {
            lower[k] = -1.5;
            upper[k] = 1.5;
        }
    }
    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        let n = self.n();
        lower.fill(0.0);
        upper.fill(0.0);
        for i in 0..n {
            let r = self.rows * i;
            lower[r + 6] = 1.0;
            upper[r + 6] = 1.0;
            if self.settings.yaw.is_some() {
                upper[r + 8] = INF;
            }
            let taut = self.team.cables[i].length + self.settings.delta;
            lower[r + self.rows - 1] = taut * taut;
            upper[r + self.rows - 1] = INF;
        }
        if self.lv == 7 {
            lower[self.rows * n + 6] = 1.0;
            upper[self.rows * n + 6] = 1.0;
            upper[self.rows * n + 7] = INF;
        }
        for k in self.rows * n + self.load_rows..self.num_constraints() {
            lower[k] = self.settings.d_min * self.settings.d_min;
            upper[k] = INF;
        }
    }
    fn objective(&self, z: &[f64]) -> f64 {
        let s = &self.settings;
        let n = self.n();
        let mut f = 0.0;
        for i in 0..n {
            f += s.weight_quad_position * z[QV * i..QV * i + 3].iter().map(|v| v * v).sum::<f64>();
            f += s.weight_input * z[QV * i + 7..QV * i + 11].iter().map(|v| v * v).sum::<f64>();
        }
        f + s.weight_load_position * z[QV * n..QV * n + 3].iter().map(|v| v * v).sum::<f64>()
    }
    fn gradient(&self, z: &[f64], g: &mut [f64]) {
        let s = &self.settings;
        let n = self.n();
        g.fill(0.0);
        for i in 0..n {
            for k in 0..3 {
                g[QV * i + k] = 2.0 * s.weight_quad_position * z[QV * i + k];
            }
            for k in 7..11 {
                g[QV * i + k] = 2.0 * s.weight_input * z[QV * i + k];
            }
        }
        for k in 0..3 {
            g[QV * n + k] = 2.0 * s.weight_load_position * z[QV * n + k];
        }
    }
    fn constraints(&self, z: &[f64], out: &mut [f64]) {
        let n = self.n();
        let load_row = self.rows * n;
        let gv = QV + self.lv;
        let mut load = [0.0; 6];
        for i in 0..n {
            let g = self.group(z, i);
            let f = quad_rows(
                &self.team,
                i,
                self.settings.yaw,
                &g[..gv],
                &mut out[self.rows * i..self.rows * (i + 1)],
            );
            for k in 0..6 {
                load[k] += f[k];
            }
        }
        load[2] -= self.team.load.mass * self.team.gravity;
        out[load_row..load_row + 3].copy_from_slice(&load[..3]);
        if self.lv == 7 {
            out[load_row + 3..load_row + 6].copy_from_slice(&load[3..]);
            let q = &z[QV * n + 3..QV * n + 7];
            out[load_row + 6] = q.iter().map(|v| v * v).sum();
            out[load_row + 7] = q[0] * q[0] - q[1] * q[1] - q[2] * q[2] + q[3] * q[3];
        }
        let mut r = load_row + self.load_rows;
        for i in 0..n {
            for j in i + 1..n {
                let d: f64 = (0..3).map(|k| (z[QV * i + k] - z[QV * j + k]).powi(2)).sum();
                out[r] = d;
                r += 1;
            }
        }
    }
    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        self.jac.clone()
    }
    fn jacobian_values(&self, z: &[f64], values: &mut [f64]) {
        let n = self.n();
        let rows = self.rows;
        let (lv, gv) = (self.lv, QV + self.lv);
        let balance = self.load_rows.min(6);
        // Per-quadrotor rows (dense over the group), and the cable forces' (and
        // torques') derivatives for the load rows: d/d(x_i) and d/d(load variables).
        let mut df_dp = vec![[[0.0; 3]; 6]; n];
        let mut df_dl = [[0.0; 7]; 6];
        let mut pos = 0;
        let mut out = vec![Dual64::from(0.0); rows];
        let mut cols = vec![[0.0; GV]; rows];
        for (i, dp) in df_dp.iter_mut().enumerate() {
            let g = self.group(z, i);
            for v in 0..gv {
                let zd = crate::math::dual_seeded(&g, v);
                let f = quad_rows(&self.team, i, self.settings.yaw, &zd[..gv], &mut out);
                for r in 0..rows {
                    cols[r][v] = out[r].eps;
                }
                for k in 0..balance {
                    if v < 3 {
                        dp[k][v] = f[k].eps;
                    } else if v >= QV {
                        df_dl[k][v - QV] += f[k].eps;
                    }
                }
            }
            for col in cols.iter() {
                values[pos..pos + gv].copy_from_slice(&col[..gv]);
                pos += gv;
            }
        }
        for k in 0..balance {
            for d in df_dp.iter() {
                values[pos..pos + 3].copy_from_slice(&d[k]);
                pos += 3;
            }
            values[pos..pos + lv].copy_from_slice(&df_dl[k][..lv]);
            pos += lv;
        }
        if lv == 7 {
            for k in 3..7 {
                values[pos] = 2.0 * z[QV * n + k];
                pos += 1;
            }
            for (k, sign) in (3..7).zip(UPRIGHT) {
                values[pos] = 2.0 * sign * z[QV * n + k];
                pos += 1;
            }
        }
        for i in 0..n {
            for j in i + 1..n {
                for k in 0..3 {
                    let d = z[QV * i + k] - z[QV * j + k];
                    values[pos] = 2.0 * d;
                    values[pos + 1] = -2.0 * d;
                    pos += 2;
                }
            }
        }
    }
    fn hessian_structure(&self) -> Vec<(usize, usize)> {
        self.hess.clone()
    }
    fn hessian_values(&self, z: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        let n = self.n();
        let rows = self.rows;
        let gv = QV + self.lv;
        let balance = self.load_rows.min(6);
        let load_l = &lambda[rows * n..rows * n + balance];
        values.fill(0.0);
        let mut out = vec![HyperDual64::from(0.0); rows];
        let np = self.pairs.len();
        for i in 0..n {
            let g = self.group(z, i);
            let li = &lambda[rows * i..rows * (i + 1)];
            for (&(a, b), &slot) in self.pairs.iter().zip(&self.pair_slots[i * np..(i + 1) * np]) {
                let zd = crate::math::hyper_dual_seeded(&g, a, b);
                let f = quad_rows(&self.team, i, self.settings.yaw, &zd[..gv], &mut out);
                let mut h = 0.0;
                for r in 0..rows {
                    h += li[r] * out[r].eps1eps2;
                }
                for k in 0..balance {
                    h += load_l[k] * f[k].eps1eps2;
                }
                values[slot] += h;
            }
        }
        if self.lv == 7 {
            // |q_L|^2 = 1, and the upright row.
            let (unit, upright) = (lambda[rows * n + 6], lambda[rows * n + 7]);
            for (k, sign) in (3..7).zip(UPRIGHT) {
                values[self.diagonal[QV * n + k]] += 2.0 * (unit + sign * upright);
            }
        }
        // Objective (diagonal) and spacing terms.
        let s = &self.settings;
        for i in 0..n {
            for k in 0..3 {
                values[self.diagonal[QV * i + k]] += 2.0 * sigma * s.weight_quad_position;
            }
            for k in 7..11 {
                values[self.diagonal[QV * i + k]] += 2.0 * sigma * s.weight_input;
            }
        }
        for k in 0..3 {
            values[self.diagonal[QV * n + k]] += 2.0 * sigma * s.weight_load_position;
        }
        for (slots, l) in self
            .spacing_slots
            .iter()
            .zip(&lambda[rows * n + self.load_rows..])
        {
            for [ii, jj, ji] in slots {
                values[*ii] += 2.0 * l;
                values[*jj] += 2.0 * l;
                values[*ji] -= 2.0 * l;
            }
        }
    }
}

/// Checks the settings, naming the field, and the requests that cannot be met whatever
/// the solver does.
fn check(team: &Team, s: &EquilibriumSettings) -> Result<(), EquilibriumError> {
    let bad = |field, reason: String| Err(EquilibriumError::Settings { field, reason });
    if team.n() > MAX_TEAM {
        return bad(
            "team",
            format!(
                "has {} quadrotors; the equilibrium program supports at most {MAX_TEAM} (a solve for n = 16 takes about 0.3 s, and beyond about 16 the default spacing d_min = 0.8 m no longer fits around 1 m cables)",
                team.n()
            ),
        );
    }
    if s.restarts > MAX_RESTARTS {
        return bad(
            "restarts",
            format!(
                "is {}; at most {MAX_RESTARTS} random starts are allowed",
                s.restarts
            ),
        );
    }
    for (i, q) in team.quads.iter().enumerate() {
        let weight = q.mass * team.gravity;
        if 4.0 * q.max_rotor_thrust <= weight {
            return bad(
                "max_rotor_thrust",
                format!(
                    "quadrotor {i} cannot lift even itself: 4 x {} N <= its weight {weight:.3} N",
                    q.max_rotor_thrust
                ),
            );
        }
    }
    // Every quadrotor is within one cable's reach of the load, so no two are further
    // apart than twice the longest stretched cable (tension at most the rotors' lift).
    let reach = team
        .quads
        .iter()
        .zip(&team.cables)
        .map(|(q, c)| c.length + 4.0 * q.max_rotor_thrust / c.stiffness)
        .fold(0.0, f64::max);
    if s.d_min > 2.0 * reach {
        return bad(
            "d_min",
            format!(
                "is {} m, but no two quadrotors can be more than {:.3} m apart on these cables",
                Num(s.d_min),
                2.0 * reach
            ),
        );
    }
    if !(s.delta.is_finite() && s.delta >= 0.0) {
        return bad(
            "delta",
            format!("is {}; use a non-negative margin such as 0.002 m", Num(s.delta)),
        );
    }
    if !(s.d_min.is_finite() && s.d_min >= 0.0) {
        return bad(
            "d_min",
            format!("is {}; use a non-negative spacing such as 0.8 m", Num(s.d_min)),
        );
    }
    for (field, w) in [
        ("weight_quad_position", s.weight_quad_position),
        ("weight_load_position", s.weight_load_position),
        ("weight_input", s.weight_input),
    ] {
        if !(w.is_finite() && w >= 0.0) {
            return bad(
                field,
                format!("is {}; weights must be finite and non-negative", Num(w)),
            );
        }
    }
    if let Some(y) = s.yaw
        && !y.is_finite()
    {
        return bad(
            "yaw",
            format!("is {}; give a finite angle in radians or leave yaw free", Num(y)),
        );
    }
    Ok(())
}

/// Where a start's numbers come from: a seeded generator, or the middle of every range
/// (the deterministic start for a team with no closed-form formation).
enum Draws<'a> {
    Seeded(&'a mut SplitMix64),
    Middle,
}

impl Draws<'_> {
    /// Uniform in `[0, 1)`; 0.5 in the middle.
    fn unit(&mut self) -> f64 {
        match self {
            Draws::Seeded(rng) => rng.unit(),
            Draws::Middle => 0.5,
        }
    }
    /// Uniform in `[-1, 1)`; 0 in the middle.
    fn symmetric(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }
}

/// A seeded random start: the load at a random point; each cable at a random direction
/// (azimuth jittered about an even spread, opposite for two cables; angle from vertical
/// between 10 and 70 degrees) and a random tension near its share of the load; each quadrotor where that
/// cable puts it, attitude and thrusts balancing its weight and cable exactly (with a
/// random yaw when yaw is free). Only the load's balance and the spacing are left for
/// the solver to fix.
fn random_start(nlp: &EquilibriumNlp, rng: &mut Draws) -> Vec<f64> {
    let team = &nlp.team;
    let n = team.n();
    let mut z = vec![0.0; QV * n + nlp.lv];
    let pl = [
        0.3 * rng.symmetric(),
        0.3 * rng.symmetric(),
        -0.4 - 0.8 * rng.unit(),
    ];
    z[QV * n..QV * n + 3].copy_from_slice(&pl);
    // A rigid load with spread attachments starts at a random pose (any heading, tilted
    // up to 10 degrees about each horizontal axis) with every cable's line through one point below its centre of
    // mass: the weight's line passes through that point too, so the cables' torques
    // about it vanish whatever their tensions and the start balances the load's torque
    // exactly. Attachments (nearly) at the centre give the point load's random cables.
    let attachments = team.rigid_body().map(|b| b.attachments.clone());
    let spread = attachments
        .as_ref()
        .map_or(0.0, |a| a.iter().map(|r| r[0].hypot(r[1])).fold(0.0, f64::max));
    let (pose, anchors) = if let Some(a) = attachments.as_ref().filter(|_| spread >= 0.05) {
        let heading = crate::math::quat_exp([0.0, 0.0, std::f64::consts::PI * rng.symmetric()]);
        let tilt = 10f64.to_radians();
        let tilt = crate::math::quat_exp([tilt * rng.symmetric(), tilt * rng.symmetric(), 0.0]);
        let q = crate::math::quat_mul(tilt, heading);
        let r = crate::math::quat_to_matrix(q);
        let anchors: Vec<[f64; 3]> = a
            .iter()
            .map(|ri| std::array::from_fn(|k| (0..3).map(|j| r[k][j] * ri[j]).sum()))
            .collect();
        (Some(q), anchors)
    } else {
        (None, attachments.unwrap_or_else(|| vec![[0.0; 3]; n]))
    };
    if nlp.lv == 7 {
        z[QV * n + 3..QV * n + 7].copy_from_slice(&pose.unwrap_or([1.0, 0.0, 0.0, 0.0]));
    }
    let tau = std::f64::consts::TAU;
    let offset = tau * rng.unit();
    // The concurrent cables' meeting point, deep enough that the widest cable leans
    // between 10 and 70 degrees from vertical.
    let depth = match pose {
        Some(_) => spread / (10.0 + 60.0 * rng.unit()).to_radians().tan(),
        None => 0.0,
    };
    let mut dirs = Vec::with_capacity(n);
    let mut shares = Vec::with_capacity(n);
    for anchor in &anchors {
        let i = dirs.len();
        let dir = if pose.is_some() {
            let v = [anchor[0], anchor[1], anchor[2] + depth];
            v.map(|c| c / crate::math::norm(v))
        } else {
            // Two cables can only hold the load in a vertical plane: opposite azimuths.
            let jitter = if n == 2 { 0.0 } else { 0.4 * rng.symmetric() };
            let phi = offset + tau * (i as f64 + jitter) / n as f64;
            let alpha = (10.0 + 60.0 * rng.unit()).to_radians();
            [alpha.sin() * phi.cos(), alpha.sin() * phi.sin(), alpha.cos()]
        };
        shares.push(team.load.mass * team.gravity / (n as f64 * dir[2]) * (0.8 + 0.4 * rng.unit()));
        dirs.push(dir);
    }
    let yaws: Vec<f64> = (0..n)
        .map(|_| {
            nlp.settings
                .yaw
                .unwrap_or_else(|| std::f64::consts::PI * rng.symmetric())
        })
        .collect();
    // Tensions that hold the load exactly along these directions, where they exist.
    let tensions = if nlp.settings.allocate_starts {
        super::allocate(team, &dirs, nlp.settings.delta).map_or(shares, |a| a.tensions)
    } else {
        shares
    };
    for (i, quad) in team.quads.iter().enumerate() {
        let (cable, q, tension) = (&team.cables[i], dirs[i], tensions[i]);
        let len = cable.length + tension / cable.stiffness;
        for k in 0..3 {
            z[QV * i + k] = pl[k] + anchors[i][k] + len * q[k];
        }
        let f = [
            tension * q[0],
            tension * q[1],
            quad.mass * team.gravity + tension * q[2],
        ];
        let thrust = crate::math::norm(f);
        let r = crate::math::rotation_from_z_yaw(f.map(|v| v / thrust), yaws[i]);
        z[QV * i + 3..QV * i + 7].copy_from_slice(&crate::math::matrix_to_quat(r));
        for k in 7..11 {
            z[QV * i + k] = (thrust / 4.0).min(quad.max_rotor_thrust);
        }
    }
    z
}

/// Verifies a solve: `|f(x, u)|_inf` of the returned (normalised) state, and the
/// constraint violation both at the solver's own point (where the unit-quaternion rows
/// are a real test: `unpack` normalises, so at the returned state they hold exactly)
/// and at the returned state.
fn verify(nlp: &EquilibriumNlp, info: &SolveInfo) -> (Equilibrium, f64, f64) {
    let (x, u) = nlp.unpack(&info.x);
    let lay = nlp.team.layout();
    let mut dx = vec![0.0; lay.state_len()];
    nlp.team.f(&x, &u, &mut dx);
    let residual = dx.iter().fold(
        0.0f64,
        |m, v| if v.is_nan() { f64::INFINITY } else { m.max(v.abs()) },
    );
    let violation = crate::opt::violation(nlp, &info.x).max(crate::opt::violation(nlp, &nlp.pack(&x, &u)));
    let tensions = nlp.team.tensions(&x);
    (
        Equilibrium {
            state: x,
            input: u,
            tensions,
        },
        residual,
        violation,
    )
}

/// Tolerance of the post-solve check on `|f|_inf` and on every constraint.
pub const VERIFY_TOL: f64 = 1e-9;

/// The starting point of `start`: the closed-form formation (at 30 degrees, or the
/// steepest angle the rotors allow), or the `k`-th draw of the seeded generator.
fn start_point(nlp: &EquilibriumNlp, settings: &EquilibriumSettings, start: Start) -> Vec<f64> {
    let team = &nlp.team;
    match start {
        Start::Formation => {
            let yaw = settings.yaw.unwrap_or(0.0);
            let eq = [30.0, 20.0, 10.0, 0.0]
                .iter()
                .find_map(|deg| symmetric_formation(team, f64::to_radians(*deg), [0.0; 3], yaw).ok());
            match eq {
                Some(eq) => nlp.pack(&eq.state, &eq.input),
                None => random_start(nlp, &mut Draws::Middle),
            }
        }
        // `solve_from` has no guess to start from: the formation stands in.
        Start::Warm => start_point(nlp, settings, Start::Formation),
        Start::Random(k) => {
            // Each draw has its own stream, so start k is the same whatever ran before.
            let mut rng = SplitMix64(settings.seed ^ (k as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93));
            random_start(nlp, &mut Draws::Seeded(&mut rng))
        }
    }
}

/// Solves the program once from `start` and checks the answer: `Ok` only when the
/// solver converged and `|f(x, u)|_inf <= 1e-9` and every bound and constraint holds to
/// 1e-9.
pub fn solve_from(
    team: &Team,
    settings: &EquilibriumSettings,
    start: Start,
) -> Result<EquilibriumSolution, EquilibriumError> {
    check(team, settings)?;
    let nlp = EquilibriumNlp::new(team, settings);
    let z0 = start_point(&nlp, settings, start);
    solve_point(team, settings, nlp, z0, start)
}

/// One solve from a given state and thrusts (a warm start: the answer to a nearby
/// problem, say before the load's mass or `d_min` changed), checked and recovered as
/// [`solve_from`] does. The barrier parameter starts small (`1e-6`), as a warm start
/// near the answer allows; the recovery stages use the settings as given.
pub fn solve_warm(
    team: &Team,
    settings: &EquilibriumSettings,
    guess: &Equilibrium,
) -> Result<EquilibriumSolution, EquilibriumError> {
    check(team, settings)?;
    let lay = team.layout();
    if guess.state.len() != lay.state_len() || guess.input.len() != lay.input_len() {
        return Err(EquilibriumError::Settings {
            field: "warm start",
            reason: format!(
                "it has {} state and {} input entries; a team of {} needs {} and {}",
                guess.state.len(),
                guess.input.len(),
                team.n(),
                lay.state_len(),
                lay.input_len()
            ),
        });
    }
    let nlp = EquilibriumNlp::new(team, settings);
    let z0 = nlp.pack(&guess.state, &guess.input);
    let warm = EquilibriumSettings {
        solver: SolverSettings {
            mu_init: Some(1e-6),
            ..settings.solver.clone()
        },
        ..settings.clone()
    };
    solve_point(team, &warm, nlp, z0, Start::Warm)
}

/// Most quadrotors the equilibrium program takes (its dense derivatives and the
/// solver's work grow as n^3 or faster; see README's team-size table).
pub const MAX_TEAM: usize = 32;
/// Most random starts of [`find_equilibrium`].
pub const MAX_RESTARTS: usize = 10_000;

/// The solve, recovery stages and check shared by [`solve_from`] and [`solve_warm`].
fn solve_point(
    team: &Team,
    settings: &EquilibriumSettings,
    nlp: EquilibriumNlp,
    z0: Vec<f64>,
    start: Start,
) -> Result<EquilibriumSolution, EquilibriumError> {
    let clock = std::time::Instant::now();
    let (mut info, mut nlp) = solve(nlp, &z0, &settings.solver);
    let (mut equilibrium, mut residual, mut violation) = verify(&nlp, &info);
    // A solve that stopped near a solution (acceptable level, or a restoration failure
    // at a feasible point) is resumed from where it stopped, at most twice.
    let mut iterations = info.iterations;
    let done =
        |info: &SolveInfo, r: f64, v: f64| info.status.converged() && r <= VERIFY_TOL && v <= VERIFY_TOL;
    // Recovery, in order, until one passes the check: resume a solve that stopped near a
    // solution (acceptable level, or a restoration failure at a feasible point) from
    // where it stopped, at most twice; then a feasibility phase from the start (the same
    // constraints with a nearly flat objective, only a small weight on the thrusts to
    // keep it well posed) followed by the real objective from its answer, resumed the
    // same way; last, the start again under the adaptive barrier rule.
    let flat = EquilibriumSettings {
        weight_quad_position: 0.0,
        weight_load_position: 0.0,
        weight_input: 1e-3,
        ..settings.clone()
    };
    for phase in 0..2 {
        if phase == 1 && !done(&info, residual, violation) {
            let (phase1, _) = solve(EquilibriumNlp::new(team, &flat), &z0, &settings.solver);
            iterations += phase1.iterations;
            if !(phase1.constraint_violation < 1e-4) {
                break;
            }
            let (next, back) = solve(nlp, &phase1.x, &settings.solver);
            nlp = back;
            info = next;
            iterations += info.iterations;
            (equilibrium, residual, violation) = verify(&nlp, &info);
        }
        for _ in 0..2 {
            if done(&info, residual, violation) || !(violation.max(residual) < 1e-4) {
                break;
            }
            let z = info.x.clone();
            let (next, back) = solve(nlp, &z, &settings.solver);
            nlp = back;
            info = next;
            iterations += info.iterations;
            (equilibrium, residual, violation) = verify(&nlp, &info);
        }
    }
    // Last: the same start under the adaptive barrier rule (it solved every start the
    // stages above left: n = 4 start 3, n = 5 start 73, n = 7 start 55 of seed 0).
    // The rule is pounce's (the dense method's first try would repeat the failed
    // monotone solve exactly), so this stage runs on pounce, and not at all when only the
    // dense method is allowed.
    if !done(&info, residual, violation)
        && !settings.solver.adaptive_mu
        && settings.solver.backend != Backend::Dense
    {
        let adaptive = SolverSettings {
            adaptive_mu: true,
            backend: Backend::Pounce,
            ..settings.solver.clone()
        };
        let (next, back) = solve(nlp, &z0, &adaptive);
        nlp = back;
        info = next;
        iterations += info.iterations;
        (equilibrium, residual, violation) = verify(&nlp, &info);
    }
    let _ = &nlp;
    info.iterations = iterations;
    if info.status.converged() && residual <= VERIFY_TOL && violation <= VERIFY_TOL {
        Ok(EquilibriumSolution {
            equilibrium,
            cost: info.objective,
            residual,
            violation,
            start,
            starts_tried: 1,
            info,
            wall_time: clock.elapsed().as_secs_f64(),
        })
    } else {
        Err(EquilibriumError::NotFound {
            tried: 1,
            last: info.status,
            violation: violation.max(residual),
        })
    }
}

/// Finds an equilibrium by the paper's program: first from the closed-form formation,
/// then from up to `restarts` seeded random starts, until a solve converges and passes
/// the check of [`solve_from`]; with `best_of_all`, every start runs and the cheapest
/// verified answer wins.
pub fn find_equilibrium(
    team: &Team,
    settings: &EquilibriumSettings,
) -> Result<EquilibriumSolution, EquilibriumError> {
    check(team, settings)?;
    let clock = std::time::Instant::now();
    let mut best: Option<EquilibriumSolution> = None;
    let mut last = SolveStatus::Failed("no start tried".into());
    let mut smallest_violation = f64::INFINITY;
    let total = settings.restarts + 1;
    for k in 0..total {
        if crate::limits::interrupted() {
            last = SolveStatus::Failed("interrupted".into());
            break;
        }
        let start = if k == 0 {
            Start::Formation
        } else {
            Start::Random(k - 1)
        };
        match solve_from(team, settings, start) {
            Ok(mut sol) => {
                sol.starts_tried = k + 1;
                if best
                    .as_ref()
                    .is_none_or(|b| sol.cost < b.cost - 1e-12 * sol.cost.abs())
                {
                    best = Some(sol);
                }
                if !settings.best_of_all {
                    break;
                }
            }
            Err(EquilibriumError::NotFound {
                last: status,
                violation,
                ..
            }) => {
                last = status;
                smallest_violation = smallest_violation.min(violation);
            }
            Err(e) => return Err(e),
        }
    }
    match best {
        Some(mut b) => {
            if settings.best_of_all {
                b.starts_tried = total;
            }
            b.wall_time = clock.elapsed().as_secs_f64();
            Ok(b)
        }
        None => Err(EquilibriumError::NotFound {
            tried: total,
            last,
            violation: smallest_violation,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verification_sees_a_quaternion_that_is_not_unit() {
        let team = Team::open("paper3").unwrap();
        let settings = EquilibriumSettings::default();
        let sol = find_equilibrium(&team, &settings).unwrap();
        let nlp = EquilibriumNlp::new(&team, &settings);
        let mut z = nlp.pack(&sol.equilibrium.state, &sol.equilibrium.input);
        let info = |z: Vec<f64>| SolveInfo {
            status: SolveStatus::Solved,
            objective: 0.0,
            x: z,
            constraint_violation: 0.0,
            iterations: 0,
            wall_time: 0.0,
            solver: "test",
            multipliers: Default::default(),
            kkt_error: f64::NAN,
        };
        let (_, _, clean) = verify(&nlp, &info(z.clone()));
        assert!(clean <= VERIFY_TOL, "{clean:e}");
        // The same point with quadrotor 1's quaternion 10 % long: the state the check
        // returns is normalised, but the solver's point breaks the norm row by 0.21.
        z[QV + 3..QV + 7].iter_mut().for_each(|v| *v *= 1.1);
        let (_, _, broken) = verify(&nlp, &info(z));
        assert!((broken - 0.21).abs() < 1e-12, "{broken}");
    }

    /// Dense `(rows, cols)` matrix of triplets.
    fn dense(entries: &[(usize, usize)], values: &[f64], rows: usize, cols: usize) -> Vec<Vec<f64>> {
        let mut m = vec![vec![0.0; cols]; rows];
        for (&(r, c), v) in entries.iter().zip(values) {
            m[r][c] += v;
        }
        m
    }

    /// The balance rows are the simulator's equations at rest: `m_i dv_i/dt` and
    /// `J dω_i/dt` from [`Team::quad_rhs`] with zero velocities and rates and the cable
    /// taut, and the same cable force on the load, at random points (not equilibria).
    #[test]
    fn balance_rows_are_the_simulators_equations_at_rest() {
        let team = crate::Scenario::parse("[team]\ncount = 3\n")
            .unwrap()
            .team()
            .unwrap();
        let mut rng = SplitMix64(5);
        let mut worst = 0.0f64;
        for _ in 0..50 {
            let i = (rng.unit() * 3.0) as usize % 3;
            let mut z: [f64; GV] = std::array::from_fn(|_| rng.symmetric());
            z[2] += 1.5; // the quadrotor above the load, the cable stretched
            for v in &mut z[7..11] {
                *v = 1.0 + rng.unit();
            }
            let mut rows = vec![0.0; 10];
            let force = quad_rows(&team, i, Some(0.0), &z, &mut rows);
            let mut state = [0.0; crate::dynamics::QUAD_STATE];
            state[..7].copy_from_slice(&z[..7]);
            let mut rate = [0.0; crate::dynamics::QUAD_STATE];
            let u = [z[7], z[8], z[9], z[10]];
            let sim = team.quad_rhs(
                i,
                &state,
                &u,
                [z[11], z[12], z[13]],
                [0.0; 3],
                Some(true),
                &mut rate,
            );
            let quad = &team.quads()[i];
            for k in 0..3 {
                let scale = rows[k].abs().max(rows[3 + k].abs()).max(1.0);
                worst = worst.max((rows[k] - quad.mass * rate[7 + k]).abs() / scale);
                worst = worst.max((rows[3 + k] - quad.inertia[k] * rate[10 + k]).abs() / scale);
                worst = worst.max((force[k] - sim[k]).abs() / force[k].abs().max(1.0));
            }
        }
        // The same arithmetic up to the mass and inertia divided out and back in.
        assert!(worst < 1e-13, "rows and simulator differ by {worst:e}");
    }

    /// With the yaw free, random starts draw every quadrotor's yaw uniformly over the
    /// circle: of 300 starting yaws (100 starts of three), each quarter of the circle
    /// holds at least 15 % (uniform: 25 %; a draw over one radian about pi leaves two
    /// quarters empty).
    #[test]
    fn free_yaw_starts_draw_yaws_over_the_whole_circle() {
        let team = crate::Scenario::parse("[team]\ncount = 3\n")
            .unwrap()
            .team()
            .unwrap();
        let settings = EquilibriumSettings {
            yaw: None,
            ..Default::default()
        };
        let nlp = EquilibriumNlp::new(&team, &settings);
        let mut quarters = [0usize; 4];
        for k in 0..100 {
            let z = random_start(&nlp, &mut Draws::Seeded(&mut SplitMix64(k)));
            for i in 0..3 {
                let q: [f64; 4] = z[QV * i + 3..QV * i + 7].try_into().unwrap();
                let r = crate::math::quat_to_matrix(q);
                let yaw = r[1][0].atan2(r[0][0]);
                let quarter = ((yaw + std::f64::consts::PI) / std::f64::consts::FRAC_PI_2) as usize;
                quarters[quarter.min(3)] += 1;
            }
        }
        assert!(quarters.iter().all(|&c| c >= 45), "yaws per quarter {quarters:?}");
    }

    /// A rigid load's rows are its equations at rest: at random points (not
    /// equilibria) with every velocity and rate zero, the force rows are `m_L dv_L/dt`
    /// and the torque rows `J_L dω_L/dt` of [`Team::f`].
    #[test]
    fn rigid_load_rows_are_its_equations_at_rest() {
        let team = Team::open("box4").unwrap();
        let body = team.rigid_body().unwrap().clone();
        let settings = EquilibriumSettings::default();
        let nlp = EquilibriumNlp::new(&team, &settings);
        let lay = team.layout();
        let mut rng = SplitMix64(9);
        let mut worst = 0.0f64;
        for _ in 0..20 {
            // Off the balanced start by up to 0.1 in every entry, then each quadrotor
            // moved along its cable to stretch it by 1 to 5 %: taut, but not balanced.
            let n = team.n();
            let mut z = random_start(&nlp, &mut Draws::Seeded(&mut rng));
            z.iter_mut().for_each(|v| *v += 0.1 * rng.symmetric());
            for start in (0..n).map(|i| QV * i + 3).chain([QV * n + 3]) {
                let q: [f64; 4] = z[start..start + 4].try_into().unwrap();
                z[start..start + 4].copy_from_slice(&quat_normalize(q));
            }
            let r = crate::math::quat_to_matrix([z[QV * n + 3], z[QV * n + 4], z[QV * n + 5], z[QV * n + 6]]);
            for (i, ri) in body.attachments.iter().enumerate() {
                let anchor: [f64; 3] =
                    std::array::from_fn(|k| z[QV * n + k] + (0..3).map(|j| r[k][j] * ri[j]).sum::<f64>());
                let d: [f64; 3] = std::array::from_fn(|k| z[QV * i + k] - anchor[k]);
                let len = team.cables[i].length * (1.01 + 0.04 * rng.unit()) / crate::math::norm(d);
                for k in 0..3 {
                    z[QV * i + k] = anchor[k] + len * d[k];
                }
            }
            let mut rows = vec![0.0; nlp.num_constraints()];
            nlp.constraints(&z, &mut rows);
            let (x, u) = nlp.unpack(&z);
            assert!(team.stretches(&x).iter().all(|s| *s > 0.0));
            let mut dx = vec![0.0; lay.state_len()];
            team.f(&x, &u, &mut dx);
            let load = &rows[nlp.rows * team.n()..];
            let (dv, dw) = (&dx[lay.load_velocity()], &dx[lay.load_rate().unwrap()]);
            for k in 0..3 {
                worst = worst.max((load[k] - team.load.mass * dv[k]).abs() / load[k].abs().max(1.0));
                worst = worst.max((load[3 + k] - body.inertia[k] * dw[k]).abs() / load[3 + k].abs().max(1.0));
            }
        }
        assert!(worst < 1e-12, "rows and simulator differ by {worst:e}");
    }

    /// The Jacobian and the Lagrangian Hessian (with every structurally left-out entry)
    /// against central differences of the constraints and of the Lagrangian gradient.
    #[test]
    fn derivatives_match_central_differences() {
        let point = crate::Scenario::parse("[team]\ncount = 3\n")
            .unwrap()
            .team()
            .unwrap();
        let rigid = Team::open("box4").unwrap();
        for (team, yaw) in [
            (&point, Some(0.3)),
            (&point, None),
            (&rigid, Some(0.3)),
            (&rigid, None),
        ] {
            let settings = EquilibriumSettings {
                yaw,
                ..EquilibriumSettings::default()
            };
            let nlp = EquilibriumNlp::new(team, &settings);
            let mut rng = SplitMix64(11);
            // A random start, moved off its balanced point (and the load's quaternion
            // off unit length) so no row is at a special value.
            let mut z = random_start(&nlp, &mut Draws::Seeded(&mut rng));
            z.iter_mut().for_each(|v| *v += 0.05 * rng.symmetric());
            let (nv, m) = (nlp.num_variables(), nlp.num_constraints());
            let lambda: Vec<f64> = (0..m).map(|_| rng.symmetric()).collect();
            let sigma = 0.7;
            let mut jv = vec![0.0; nlp.jac.len()];
            nlp.jacobian_values(&z, &mut jv);
            let jac = dense(&nlp.jac, &jv, m, nv);
            let mut hv = vec![0.0; nlp.hess.len()];
            nlp.hessian_values(&z, sigma, &lambda, &mut hv);
            let hess = dense(&nlp.hess, &hv, nv, nv);
            let lagrangian_gradient = |z: &[f64]| {
                let mut g = vec![0.0; nv];
                nlp.gradient(z, &mut g);
                let mut jv = vec![0.0; nlp.jac.len()];
                nlp.jacobian_values(z, &mut jv);
                let mut out: Vec<f64> = g.iter().map(|v| sigma * v).collect();
                for (&(r, c), v) in nlp.jac.iter().zip(&jv) {
                    out[c] += lambda[r] * v;
                }
                out
            };
            let h = 1e-6;
            let (mut jac_err, mut hess_err) = (0.0f64, 0.0f64);
            for v in 0..nv {
                let (mut zp, mut zm) = (z.clone(), z.clone());
                zp[v] += h;
                zm[v] -= h;
                let (mut cp, mut cm) = (vec![0.0; m], vec![0.0; m]);
                nlp.constraints(&zp, &mut cp);
                nlp.constraints(&zm, &mut cm);
                for r in 0..m {
                    let fd = (cp[r] - cm[r]) / (2.0 * h);
                    jac_err = jac_err.max((fd - jac[r][v]).abs() / fd.abs().max(1.0));
                }
                let (gp, gm) = (lagrangian_gradient(&zp), lagrangian_gradient(&zm));
                for w in 0..nv {
                    let fd = (gp[w] - gm[w]) / (2.0 * h);
                    let exact = if w >= v { hess[w][v] } else { hess[v][w] };
                    hess_err = hess_err.max((fd - exact).abs() / fd.abs().max(1.0));
                }
            }
            // Central differences with h = 1e-6: truncation ~h^2, rounding ~1e-16 / h.
            let name = team.name();
            assert!(jac_err < 1e-6, "{name}, yaw {yaw:?}: Jacobian error {jac_err:e}");
            assert!(hess_err < 1e-6, "{name}, yaw {yaw:?}: Hessian error {hess_err:e}");
        }
    }
}
