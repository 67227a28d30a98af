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
use crate::math::{Scalar, SplitMix64, constant, dot, quat_normalize, quat_z_axis, sub};
use crate::model::Team;
use crate::opt::{Backend, INF, Nlp, SolveInfo, SolveStatus, SolverSettings, solve};
use num_dual::{Dual64, HyperDual64};
use std::collections::BTreeMap;

mod settings;
mod solve;
use settings::check;
pub use settings::{EquilibriumError, EquilibriumSettings, EquilibriumSolution, Start};
pub use solve::{MAX_RESTARTS, MAX_TEAM, VERIFY_TOL, find_equilibrium, solve_from, solve_warm};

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
        let ri = body.attachments[i].map(constant::<T>);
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
        let r00 = constant::<T>(1.0) - (q[2] * q[2] + q[3] * q[3]) * 2.0;
        let r10 = (q[1] * q[2] + q[0] * q[3]) * 2.0;
        rows[7] = r00 * s - r10 * co;
        rows[8] = r00 * co + r10 * s;
        k = 9;
    }
    rows[k] = len2;
    let torque = match &rigid {
        None => [constant::<T>(0.0); 3],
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
