//! Multiple shooting: the taut-cable model's tensions, RK4 over an interval, Jacobians
//! by `DualVec` passes, the separation rows and the cost's Gauss-Newton terms.

use crate::control::loopmodel::LoopModel;
use crate::dynamics::{CableModes, Layout};
use crate::math::{DualVec, Scalar, quat_conj, quat_exp, quat_log, quat_mul};
use crate::model::Team;
use faer::Mat;

/// Derivative directions per pass of the sensitivities.
pub(super) const LANES: usize = 9;
pub(super) type Lanes = DualVec<LANES>;

/// Every cable's tension on the taut branch of MODEL.md's law (`K (len - L) + c d.dv /
/// len`, not clipped at zero), generic in the scalar.
pub(super) fn taut_tensions<T: Scalar>(team: &Team, x: &[T]) -> Vec<T> {
    use crate::math::quat_to_matrix;
    let lay = team.layout();
    let (xl, vl) = (lay.load_position().start, lay.load_velocity().start);
    let body = team
        .rigid_body()
        .zip(lay.load_quaternion().map(|q| q.start))
        .zip(lay.load_rate().map(|w| w.start));
    let rot = body.map(|((_, q), _)| quat_to_matrix([x[q], x[q + 1], x[q + 2], x[q + 3]]));
    team.cables()
        .iter()
        .enumerate()
        .map(|(i, cable)| {
            let (p, v) = (lay.quad_position(i).start, lay.quad_velocity(i).start);
            let mut anchor = [x[xl], x[xl + 1], x[xl + 2]];
            let mut anchor_v = [x[vl], x[vl + 1], x[vl + 2]];
            if let (Some(((b, _), w)), Some(r)) = (body, rot) {
                let ri = b.attachments[i];
                let w = [x[w], x[w + 1], x[w + 2]];
                let wxr = [
                    w[1] * ri[2] - w[2] * ri[1],
                    w[2] * ri[0] - w[0] * ri[2],
                    w[0] * ri[1] - w[1] * ri[0],
                ];
                for a in 0..3 {
                    for c in 0..3 {
                        anchor[a] += r[a][c] * ri[c];
                        anchor_v[a] += r[a][c] * wxr[c];
                    }
                }
            }
            let d: [T; 3] = std::array::from_fn(|a| x[p + a] - anchor[a]);
            let dv: [T; 3] = std::array::from_fn(|a| x[v + a] - anchor_v[a]);
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let rate = (d[0] * dv[0] + d[1] * dv[1] + d[2] * dv[2]) / len;
            (len - cable.length) * cable.stiffness + rate * cable.damping
        })
        .collect()
}

/// RK4 steps of the taut-cable dynamics over an interval `h` from `x` with `u` held,
/// `ceil(h / max_step)` of them, generic in the scalar; `disturbance` (empty, or the
/// accelerations of [`crate::control::loopmodel::LoopModel::disturbance`]) is added to
/// the velocities' derivatives.
pub(super) fn rk4<T: Scalar>(
    team: &Team,
    h: f64,
    max_step: f64,
    disturbance: &[f64],
    x: &[T],
    u: &[T],
) -> Vec<T> {
    let steps = (h / max_step - 1e-9).ceil().max(1.0) as usize;
    let h = h / steps as f64;
    let taut = vec![true; team.n()];
    let modes = CableModes::Fixed(&taut);
    let d = x.len();
    let zero = T::from(0.0);
    // One buffer each for the stages and the point they are taken at.
    let (mut y, mut k, mut acc, mut at) = (x.to_vec(), vec![zero; d], vec![zero; d], vec![zero; d]);
    for _ in 0..steps {
        // k1 at y; then k2, k3 at y + c h k; k4 at y + h k3; acc sums the weights.
        team.f_modes(&y, u, modes, &mut k);
        if !disturbance.is_empty() {
            LoopModel::add_disturbance(team, disturbance, &mut k);
        }
        for i in 0..d {
            acc[i] = k[i];
            at[i] = y[i] + k[i] * (0.5 * h);
        }
        team.f_modes(&at, u, modes, &mut k);
        if !disturbance.is_empty() {
            LoopModel::add_disturbance(team, disturbance, &mut k);
        }
        for i in 0..d {
            acc[i] += k[i] * 2.0;
            at[i] = y[i] + k[i] * (0.5 * h);
        }
        team.f_modes(&at, u, modes, &mut k);
        if !disturbance.is_empty() {
            LoopModel::add_disturbance(team, disturbance, &mut k);
        }
        for i in 0..d {
            acc[i] += k[i] * 2.0;
            at[i] = y[i] + k[i] * h;
        }
        team.f_modes(&at, u, modes, &mut k);
        if !disturbance.is_empty() {
            LoopModel::add_disturbance(team, disturbance, &mut k);
        }
        for i in 0..d {
            y[i] += (acc[i] + k[i]) * (h / 6.0);
        }
    }
    y
}

/// `f(w)` and its Jacobian at `w` (`f`'s length x `w`'s), in passes of [`LANES`]
/// directions: each pass seeds the next `LANES` entries of `w`.
pub(super) fn jacobian<F: FnMut(&[Lanes]) -> Vec<Lanes>>(w: &[f64], mut f: F) -> (Vec<f64>, Mat<f64>) {
    let (mut value, mut jac) = (Vec::new(), Mat::zeros(0, w.len()));
    for first in (0..w.len()).step_by(LANES) {
        let seeded: Vec<Lanes> = w
            .iter()
            .enumerate()
            .map(|(i, v)| Lanes::seeded(*v, i.wrapping_sub(first)))
            .collect();
        let out = f(&seeded);
        if first == 0 {
            value = out.iter().map(|o| o.re).collect();
            jac = Mat::zeros(out.len(), w.len());
        }
        for (lane, c) in (first..(first + LANES).min(w.len())).enumerate() {
            for (r, o) in out.iter().enumerate() {
                jac[(r, c)] = o.eps[lane];
            }
        }
    }
    (value, jac)
}

/// Every pair `i < j` of quadrotors at `x`: their distance and the unit vector from `j`
/// to `i`.
pub(super) fn separation_rows(team: &Team, x: &[f64]) -> Vec<(usize, usize, f64, [f64; 3])> {
    let lay = team.layout();
    let mut out = Vec::new();
    for i in 0..team.n() {
        for j in i + 1..team.n() {
            let (pi, pj) = (&x[lay.quad_position(i)], &x[lay.quad_position(j)]);
            let d: [f64; 3] = std::array::from_fn(|a| pi[a] - pj[a]);
            let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            out.push((i, j, dist, d.map(|v| v / dist)));
        }
    }
    out
}

/// The Gauss-Newton terms of a weight `w` on the error `e = x ⊖ x_ref` at node `x`, in
/// the node's own perturbation `d` (`x ⊕ d`): the gradient `J^T w e` and Hessian
/// `J^T w J` with `J = d((x ⊕ d) ⊖ x_ref)/dd` at 0. `J` is the identity but for one
/// 3 x 3 block per body (the rotation error's inverse right Jacobian, by dual numbers),
/// so the products touch those rows and columns alone. With `J = I` instead, the
/// iterations' fixed point would not be the horizon problem's optimum once an attitude
/// error is present.
pub(super) fn gauss_newton(lay: Layout, w: Mat<f64>, x: &[f64], x_ref: &[f64]) -> (Mat<f64>, Vec<f64>) {
    use crate::dynamics::QUAD_STATE;
    let ne = lay.error_len();
    let mut e = vec![0.0; ne];
    lay.difference(x, x_ref, &mut e);
    let blocks: Vec<(usize, [[f64; 3]; 3])> = (0..lay.rigid_blocks())
        .map(|i| {
            let s = QUAD_STATE * i;
            let q: [DualVec<3>; 4] = std::array::from_fn(|k| x[s + 3 + k].into());
            let qr: [DualVec<3>; 4] = std::array::from_fn(|k| x_ref[s + 3 + k].into());
            let d = std::array::from_fn(|k| DualVec::seeded(0.0, k));
            let err = quat_log(quat_mul(quat_conj(qr), quat_mul(q, quat_exp(d))));
            (
                12 * i + 3,
                std::array::from_fn(|r| std::array::from_fn(|c| err[r].eps[c])),
            )
        })
        .collect();
    // v = J^T w e; h = J^T (w J).
    let mut v: Vec<f64> = (0..ne).map(|i| (0..ne).map(|j| w[(i, j)] * e[j]).sum()).collect();
    // In place: the blocks' columns (w J), then their rows (J^T (w J)).
    let mut h = w;
    for (c, b) in &blocks {
        let part: Vec<f64> = (0..3).map(|r| (0..3).map(|k| b[k][r] * v[c + k]).sum()).collect();
        v[*c..c + 3].copy_from_slice(&part);
        for i in 0..ne {
            let row: [f64; 3] = std::array::from_fn(|k| h[(i, c + k)]);
            for r in 0..3 {
                h[(i, c + r)] = (0..3).map(|k| row[k] * b[k][r]).sum();
            }
        }
    }
    for (c, b) in &blocks {
        for j in 0..ne {
            let col: [f64; 3] = std::array::from_fn(|k| h[(c + k, j)]);
            for r in 0..3 {
                h[(c + r, j)] = (0..3).map(|k| b[k][r] * col[k]).sum();
            }
        }
    }
    (h, v)
}
