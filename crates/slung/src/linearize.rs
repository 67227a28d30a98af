//! Linearisation in MODEL.md's error state (`12 n + 6`), by dual numbers through the
//! same `f` the simulator integrates.
//!
//! About a nominal `(x_n, u_n)` write `x = x_n ⊕ δ`, `u = u_n + δu`. The error state
//! obeys `dδ/dt = G(δ, δu)` with, per block,
//!
//! - positions, velocities, body rates and the load: `dδ/dt = f(x, u) - f(x_n, u_n)`;
//! - rotation `R = R_n exp(hat(δθ))`: `dδθ/dt = J_r(δθ)^-1 (w - exp(δθ)^T w_n)`, with `w`
//!   the perturbed body rate and `J_r` the right Jacobian of SO(3), so
//!   `dδθ/dt ≈ δw - w_n × δθ` to first order.
//!
//! `A = ∂G/∂δ` and `B = ∂G/∂δu` at `δ = 0, δu = 0`. Linearising with the quaternion in
//! the state instead leaves the unit-norm direction uncontrollable, which is why the
//! paper's infinite-horizon LQR failed; in the error state it is well posed.
//!
//! ```
//! use slung::{Team, symmetric_formation, linearize::linearize};
//! let team = Team::open("paper3").unwrap();
//! let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let lin = linearize(&team, &eq.state, &eq.input);
//! assert_eq!((lin.a.nrows(), lin.b.ncols()), (42, 12));
//! ```

use crate::dynamics::{Layout, QUAD_ERROR, QUAD_STATE};
use crate::math::{Scalar, constant, cross, dot, quat_conj, quat_exp, quat_mul};
use crate::model::Team;
use faer::Mat;
use num_dual::Dual64;

/// `A`, `B` of the error-state dynamics about a nominal state and input.
#[derive(Clone, Debug)]
pub struct Linearization {
    /// `∂(dδ/dt)/∂δ`, `(12n+6) x (12n+6)`.
    pub a: Mat<f64>,
    /// `∂(dδ/dt)/∂δu`, `(12n+6) x 4n`.
    pub b: Mat<f64>,
}

/// `J_r(φ)^-1 v = v + φ×v / 2 + c(|φ|) φ×(φ×v)`, `c(θ) = 1/θ^2 - (1 + cos θ)/(2 θ sin θ)`
/// (a series below `θ^2 = 1e-4`, so it is smooth at `φ = 0`).
fn right_jacobian_inverse_times<T: Scalar>(phi: [T; 3], v: [T; 3]) -> [T; 3] {
    let th2 = dot(phi, phi);
    let k = if th2.re() < 1e-4 {
        constant::<T>(1.0 / 12.0) + th2 * (1.0 / 720.0) + th2 * th2 * (1.0 / 30240.0)
    } else {
        let th = th2.sqrt();
        th2.recip() - (th.cos() + 1.0) / (th * th.sin() * 2.0)
    };
    let pv = cross(phi, v);
    let ppv = cross(phi, pv);
    [
        v[0] + pv[0] * 0.5 + ppv[0] * k,
        v[1] + pv[1] * 0.5 + ppv[1] * k,
        v[2] + pv[2] * 0.5 + ppv[2] * k,
    ]
}

/// The error-state vector field `G(δ, δu)` about `(x_n, u_n)` (module docs), into `out`
/// (`12 n + 6`). `f_nom = f(x_n, u_n)`. Generic, so dual numbers give `A` and `B`.
pub fn error_rhs<T: Scalar>(
    team: &Team,
    x_nom: &[f64],
    u_nom: &[f64],
    f_nom: &[f64],
    delta: &[T],
    du: &[T],
    out: &mut [T],
) {
    let lay = team.layout();
    let mut x = vec![constant::<T>(0.0); lay.state_len()];
    lay.retract(x_nom, delta, &mut x);
    let u: Vec<T> = u_nom.iter().zip(du).map(|(a, d)| *d + *a).collect();
    let mut dx = vec![constant::<T>(0.0); lay.state_len()];
    team.f(&x, &u, &mut dx);
    // Every body with an attitude (the quadrotors, a rigid load): dx, dtheta, dv, dw.
    for i in 0..lay.rigid_blocks() {
        let (s, e) = (QUAD_STATE * i, QUAD_ERROR * i);
        for k in 0..3 {
            out[e + k] = dx[s + k] - f_nom[s + k];
            out[e + 6 + k] = dx[s + 7 + k] - f_nom[s + 7 + k];
            out[e + 9 + k] = dx[s + 10 + k] - f_nom[s + 10 + k];
        }
        let phi = [delta[e + 3], delta[e + 4], delta[e + 5]];
        let w = [x[s + 10], x[s + 11], x[s + 12]];
        let wn = [
            constant::<T>(x_nom[s + 10]),
            constant(x_nom[s + 11]),
            constant(x_nom[s + 12]),
        ];
        // exp(δθ)^T w_n: rotate w_n by the inverse of the error rotation.
        let e_q = quat_exp(phi);
        let r = quat_mul(
            quat_mul(quat_conj(e_q), [constant(0.0), wn[0], wn[1], wn[2]]),
            e_q,
        );
        let rel = [w[0] - r[1], w[1] - r[2], w[2] - r[3]];
        out[e + 3..e + 6].copy_from_slice(&right_jacobian_inverse_times(phi, rel));
    }
    if lay.load_quaternion().is_none() {
        // A point load: dx, dv.
        let (s, e) = (QUAD_STATE * lay.n(), QUAD_ERROR * lay.n());
        for k in 0..6 {
            out[e + k] = dx[s + k] - f_nom[s + k];
        }
    }
}

/// Linearises the team about `(x, u)` (any state, taut or slack cables; an equilibrium
/// or a point on a trajectory) in the error state, exactly, by forward-mode dual numbers:
/// one pass per column of `[A B]`.
pub fn linearize(team: &Team, x: &[f64], u: &[f64]) -> Linearization {
    let lay: Layout = team.layout();
    assert_eq!(x.len(), lay.state_len(), "state length");
    assert_eq!(u.len(), lay.input_len(), "input length");
    let (ne, nu) = (lay.error_len(), lay.input_len());
    let mut f_nom = vec![0.0; lay.state_len()];
    team.f(x, u, &mut f_nom);
    let mut a = Mat::zeros(ne, ne);
    let mut b = Mat::zeros(ne, nu);
    let mut delta = vec![Dual64::from(0.0); ne];
    let mut du = vec![Dual64::from(0.0); nu];
    let mut out = vec![Dual64::from(0.0); ne];
    for j in 0..ne + nu {
        if j < ne {
            delta[j] = Dual64::new(0.0, 1.0);
        } else {
            du[j - ne] = Dual64::new(0.0, 1.0);
        }
        error_rhs(team, x, u, &f_nom, &delta, &du, &mut out);
        for (i, d) in out.iter().enumerate() {
            if j < ne {
                a[(i, j)] = d.eps;
            } else {
                b[(i, j - ne)] = d.eps;
            }
        }
        if j < ne {
            delta[j] = Dual64::from(0.0);
        } else {
            du[j - ne] = Dual64::from(0.0);
        }
    }
    Linearization { a, b }
}
