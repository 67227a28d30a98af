//! The flat map for a rigid load (MODEL.md "Rigid-body loads", after Sreenath and Kumar
//! 2013): from the load's pose, `3 n - 6` internal forces and the yaws to every state and
//! rotor thrust, for any `n >= 3` cables tied at points that are not collinear.
//!
//! ```text
//! R_L = R_0 exp(hat(phi))                     (phi: the attitude chart, a jet)
//! hat(w_L) = R_L^T R_L'                        W = (R_L^T m_L (a_L + g e3), J_L w_L' + w_L x J_L w_L)
//! f = G^+ W + N lambda                         (body frame; G = [I ... I; hat(r_0) ... hat(r_{n-1})])
//! F_i = R_L f_i,  p_i = x_L + R_L r_i          then quadrotor i as in the point-load map, tied at p_i
//! ```
//!
//! The exponential is evaluated by its power series in `s = |phi|^2`, which is smooth at
//! `phi = 0` (a square root of a jet is not), so the whole chain is exact to rounding.
//! The load path and attitude need 6 derivatives: `w_L'` takes two of `phi`'s, the
//! quadrotor positions four more. `N` is an orthonormal basis of G's null space, so
//! `N lambda` is the internal (squeezing) part of the cable forces and `|lambda|` its size;
//! every mode here is independent of which basis `N` is.

use super::{FlatError, FlatJet, FlatPoint, JET_LEN, body_rate, quadrotor, undamped};
use crate::math::{Jet, jet3, quat_exp};
use crate::model::Team;
use faer::Mat;
use faer::linalg::solvers::Solve;

/// The constant maps of a rigid load's cable forces: `G^+` and an orthonormal basis `N` of
/// `G`'s null space (MODEL.md).
#[derive(Clone, Debug, PartialEq)]
pub struct Grasp {
    /// `G^+`, `3 n x 6`, row-major.
    pinv: Vec<[f64; 6]>,
    /// `N`, `3 n x (3 n - 6)`, row-major.
    null: Vec<Vec<f64>>,
    /// Attachment points `r_i` (m, body frame).
    attachments: Vec<[f64; 3]>,
}

fn hat(r: [f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]]
}

impl Grasp {
    /// For a team with a rigid load. Errors when the load is a point, when `n < 3`, or
    /// when the attachment points are collinear: then no cable forces make a torque
    /// about that line, the wrench cannot be chosen freely and the pose is not flat.
    pub fn new(team: &Team) -> Result<Self, FlatError> {
        let Some(body) = team.rigid_body() else {
            return Err(FlatError::Input(
                "the load is a point; a grasp map is for a rigid load".into(),
            ));
        };
        let n = team.n();
        if n < 3 {
            return Err(FlatError::Input(format!(
                "a rigid load on {n} cable(s) is not flat: its pose needs at least 3 taut cables (the cables of {n} cannot hold a torque about the line through their attachment points)"
            )));
        }
        let r = &body.attachments;
        let cols = 3 * n;
        // G, 6 x 3n.
        let g = Mat::<f64>::from_fn(6, cols, |row, col| {
            let (i, k) = (col / 3, col % 3);
            if row < 3 {
                f64::from(row == k)
            } else {
                hat(r[i])[row - 3][k]
            }
        });
        let gram = &g * g.transpose();
        let eig = gram
            .self_adjoint_eigen(faer::Side::Lower)
            .map_err(|e| FlatError::Input(format!("the grasp matrix's eigenvalues failed: {e:?}")))?;
        let values: Vec<f64> = (0..6).map(|k| eig.S().column_vector()[k]).collect();
        let largest = values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let smallest = values.iter().fold(f64::INFINITY, |a, v| a.min(*v));
        if !(smallest > 1e-10 * largest) {
            return Err(FlatError::Input(format!(
                "the rigid load's attachment points {r:?} are collinear (G G^T has eigenvalue {smallest:.3e}): no cable forces make a torque about their line, so the load's pose is not flat; tie the cables at three or more points that are not on one line"
            )));
        }
        // G^+ = G^T (G G^T)^-1.
        let llt = gram
            .llt(faer::Side::Lower)
            .map_err(|e| FlatError::Input(format!("G G^T is not positive definite: {e:?}")))?;
        let pinv_t = llt.solve(&g); // (G G^T)^-1 G, 6 x 3n
        let pinv = (0..cols)
            .map(|c| std::array::from_fn(|row| pinv_t[(row, c)]))
            .collect();
        // N: eigenvectors of G^T G with zero eigenvalue (the 3n - 6 smallest).
        let full = g.transpose() * &g;
        let eig = full
            .self_adjoint_eigen(faer::Side::Lower)
            .map_err(|e| FlatError::Input(format!("the grasp matrix's eigenvectors failed: {e:?}")))?;
        let mut order: Vec<usize> = (0..cols).collect();
        let s = eig.S().column_vector();
        order.sort_by(|a, b| s[*a].total_cmp(&s[*b]));
        let u = eig.U();
        let null = (0..cols)
            .map(|row| order[..cols - 6].iter().map(|&c| u[(row, c)]).collect())
            .collect();
        Ok(Self {
            pinv,
            null,
            attachments: r.clone(),
        })
    }

    /// Number of internal-force coordinates, `3 n - 6`.
    pub fn internal_len(&self) -> usize {
        self.null.first().map_or(0, Vec::len)
    }

    /// The internal part of body-frame cable forces `f` (one vector per cable): `N^T f`.
    pub fn internal_of(&self, forces: &[[f64; 3]]) -> Vec<f64> {
        (0..self.internal_len())
            .map(|c| {
                forces
                    .iter()
                    .flatten()
                    .zip(&self.null)
                    .map(|(f, row)| f * row[c])
                    .sum()
            })
            .collect()
    }

    /// Body-frame cable forces `G^+ W + N lambda`, for jets or plain numbers.
    fn forces<const L: usize>(&self, wrench: &[Jet<L>; 6], lambda: &[Jet<L>]) -> Vec<[Jet<L>; 3]> {
        let mut f = vec![[Jet::constant(0.0); 3]; self.attachments.len()];
        for (row, (p, nrow)) in self.pinv.iter().zip(&self.null).enumerate() {
            let mut v = Jet::constant(0.0);
            for (w, g) in wrench.iter().zip(p) {
                v = v + *w * *g;
            }
            for (l, g) in lambda.iter().zip(nrow) {
                v = v + *l * *g;
            }
            f[row / 3][row % 3] = v;
        }
        f
    }

    /// Attachment points (m, body frame).
    pub fn attachments(&self) -> &[[f64; 3]] {
        &self.attachments
    }
}

/// A tension band `[min, max]` kept by the least internal force, smoothed by a barrier.
///
/// `lambda(t)` minimises `1/2 |lambda|^2 - mu sum_i (ln(T_i - min) + ln(max - T_i))` at
/// each time, with `T_i = |f_i|` of `f = G^+ W + N lambda`. Guarantees: every tension
/// strictly inside the band wherever the plan exists (the barrier is infinite on the
/// band's edges, and a time where no `lambda` keeps the band is an error naming it);
/// `lambda` a smooth function of the wrench, so its derivatives are exact (by Newton's
/// method on jets: each step at the converged point's Hessian adds one exact order); and
/// the least internal force up to the smoothing `mu`: a cable that would leave the band
/// stays about `mu / |lambda|` inside it, and `lambda` changes over a wrench change of
/// about `sqrt(mu)` instead of with a kink (a per-sample QP would kink, and kinks in the
/// forces are steps in the rotors' moments).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TensionBand {
    /// Smallest tension (N), at least 0.
    pub min: f64,
    /// Largest tension (N).
    pub max: f64,
    /// `mu` (N^2). Default [`TensionBand::DEFAULT_SMOOTHING`].
    pub smoothing: f64,
}

impl TensionBand {
    /// Default `mu`, 0.05 N^2: for tensions of a few newtons, a cable held at a band
    /// edge stays about 0.01-0.05 N inside it.
    pub const DEFAULT_SMOOTHING: f64 = 0.05;

    /// `[min, max]` with the default smoothing.
    pub fn new(min: f64, max: f64) -> Self {
        Self {
            min,
            max,
            smoothing: Self::DEFAULT_SMOOTHING,
        }
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), FlatError> {
        if !(self.min >= 0.0 && self.max > self.min && self.max.is_finite()) {
            return Err(FlatError::Input(format!(
                "tension band [{}, {}] N: give 0 <= min < max, finite",
                self.min, self.max
            )));
        }
        if !(self.smoothing > 0.0 && self.smoothing.is_finite()) {
            return Err(FlatError::Input(format!(
                "tension band smoothing must be positive and finite, got {}",
                self.smoothing
            )));
        }
        Ok(())
    }
}

/// Where the internal forces of a rigid plan come from at one time.
#[derive(Clone, Debug, PartialEq)]
pub enum Internal {
    /// Given as jets (held or planned), `3 n - 6` of them.
    Given(Vec<FlatJet>),
    /// Chosen by a tension band, starting the search from `start` (internal forces that
    /// keep the band at the body-frame forces `start_forces`, the equilibrium's).
    Band {
        /// The band.
        band: TensionBand,
        /// Internal forces inside the band at the reference forces.
        start: Vec<f64>,
        /// `G^+ W` of the reference (body frame, `3 n`).
        start_wrench: [f64; 6],
    },
}

/// The flat outputs of a rigid load at one time.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidOutputs {
    /// `x_L` (to order 6).
    pub load: [FlatJet; 3],
    /// The chart's origin `R_0` (unit quaternion) and the rotation vector `phi` (to
    /// order 6): `R_L = R_0 exp(hat(phi))`.
    pub attitude: ([f64; 4], [FlatJet; 3]),
    /// The internal forces.
    pub internal: Internal,
    /// `psi_0 .. psi_{n-1}` (rad, to order 2).
    pub yaws: Vec<FlatJet>,
}

/// Horner evaluation of `sum_k coef(k) s^k` on a jet, `terms` terms.
fn series(s: FlatJet, terms: usize, coef: impl Fn(usize) -> f64) -> FlatJet {
    (0..terms)
        .rev()
        .fold(FlatJet::constant(0.0), |acc, k| acc * s + coef(k))
}

/// `q = (cos(|phi|/2), sin(|phi|/2) phi / |phi|)` as jets, by the series in `|phi|^2`
/// (for `|phi| <= pi`, 18 terms are exact to rounding).
pub fn quat_exp_jet(phi: [FlatJet; 3]) -> [FlatJet; 4] {
    let s = jet3::dot(phi, phi);
    let fact = |k: usize| (1..=k).fold(1.0, |a, j| a * j as f64);
    let sign = |k: usize| if k.is_multiple_of(2) { 1.0 } else { -1.0 };
    let c = series(s, 18, |k| sign(k) / (4f64.powi(k as i32) * fact(2 * k)));
    let d = series(s, 18, |k| {
        sign(k) / (2f64.powi(2 * k as i32 + 1) * fact(2 * k + 1))
    });
    [c, d * phi[0], d * phi[1], d * phi[2]]
}

/// `p q` with a constant `p`.
fn quat_mul_const(p: [f64; 4], q: [FlatJet; 4]) -> [FlatJet; 4] {
    let [a, b, c, d] = p;
    let [w, x, y, z] = q;
    [
        w * a - x * b - y * c - z * d,
        x * a + w * b + z * c - y * d,
        y * a - z * b + w * c + x * d,
        z * a + y * b - x * c + w * d,
    ]
}

/// The rotation matrix of a unit quaternion of jets.
fn quat_matrix(q: [FlatJet; 4]) -> [[FlatJet; 3]; 3] {
    let [w, x, y, z] = q;
    let one = FlatJet::constant(1.0);
    let two = |a: FlatJet, b: FlatJet| (a * b) * 2.0;
    [
        [
            one - two(y, y) - two(z, z),
            two(x, y) - two(w, z),
            two(x, z) + two(w, y),
        ],
        [
            two(x, y) + two(w, z),
            one - two(x, x) - two(z, z),
            two(y, z) - two(w, x),
        ],
        [
            two(x, z) - two(w, y),
            two(y, z) + two(w, x),
            one - two(x, x) - two(y, y),
        ],
    ]
}

fn mat_vec(r: &[[FlatJet; 3]; 3], v: [FlatJet; 3]) -> [FlatJet; 3] {
    std::array::from_fn(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

fn mat_t_vec(r: &[[FlatJet; 3]; 3], v: [FlatJet; 3]) -> [FlatJet; 3] {
    std::array::from_fn(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
}

/// The load's attitude, rate, acceleration and wrench as jets.
struct LoadJets {
    q: [FlatJet; 4],
    r: [[FlatJet; 3]; 3],
    w: [FlatJet; 3],
    dw: [FlatJet; 3],
    a_load: [FlatJet; 3],
    wrench: [FlatJet; 6],
}

fn load_jets(team: &Team, inertia: &[f64; 3], z: &RigidOutputs) -> LoadJets {
    use jet3::{add, cross, diff, scale};
    let k = |v: f64| FlatJet::constant(v);
    let (origin, phi) = z.attitude;
    let q = quat_mul_const(origin, quat_exp_jet(phi));
    let r = quat_matrix(q);
    let w = body_rate(&r);
    let dw = diff(w);
    let a_load = diff(diff(z.load));
    let force_world = scale(
        add(a_load, [k(0.0), k(0.0), k(team.gravity())]),
        k(team.load().mass),
    );
    let force_body = mat_t_vec(&r, force_world);
    let j = inertia.map(k);
    let jw = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
    let torque = add([j[0] * dw[0], j[1] * dw[1], j[2] * dw[2]], cross(w, jw));
    let wrench = [
        force_body[0],
        force_body[1],
        force_body[2],
        torque[0],
        torque[1],
        torque[2],
    ];
    LoadJets {
        q,
        r,
        w,
        dw,
        a_load,
        wrench,
    }
}

/// The band's internal forces (plain values) and the wrench at the outputs `z`, whose
/// `internal` must be [`Internal::Band`]: for tabulating warm starts along a plan.
pub(crate) fn band_point(
    team: &Team,
    grasp: &Grasp,
    z: &RigidOutputs,
    t: f64,
) -> Result<(Vec<f64>, [f64; 6]), FlatError> {
    let (
        Some(body),
        Internal::Band {
            band,
            start,
            start_wrench,
        },
    ) = (team.rigid_body(), &z.internal)
    else {
        return Err(FlatError::Input(
            "band_point needs a rigid load and a tension band".into(),
        ));
    };
    let wrench = load_jets(team, &body.inertia, z).wrench.map(|e| e.value());
    let lambda = band_value(grasp, band, &wrench, start, start_wrench, t)?;
    Ok((lambda, wrench))
}

/// The flat map for a rigid load at one time `t` (used in error messages).
pub fn rigid_flat_map(team: &Team, grasp: &Grasp, z: &RigidOutputs, t: f64) -> Result<FlatPoint, FlatError> {
    use jet3::{add, value};
    let n = team.n();
    let Some(body) = team.rigid_body() else {
        return Err(FlatError::Input("rigid_flat_map needs a rigid load".into()));
    };
    if z.yaws.len() != n || grasp.attachments.len() != n {
        return Err(FlatError::Shape(format!(
            "a team of {n} needs {n} yaws and a grasp of {n} cables, got {} and {}",
            z.yaws.len(),
            grasp.attachments.len()
        )));
    }
    undamped(team)?;
    let k = |v: f64| FlatJet::constant(v);
    let lay = team.layout();
    let LoadJets {
        q,
        r,
        w,
        dw,
        a_load,
        wrench,
    } = load_jets(team, &body.inertia, z);
    let lambda = match &z.internal {
        Internal::Given(l) => {
            if l.len() != grasp.internal_len() {
                return Err(FlatError::Shape(format!(
                    "{} internal forces given; {n} cables have {}",
                    l.len(),
                    grasp.internal_len()
                )));
            }
            l.clone()
        }
        Internal::Band {
            band,
            start,
            start_wrench,
        } => band_internal(grasp, band, &wrench, start, start_wrench, t)?,
    };
    let forces = grasp.forces(&wrench, &lambda);
    let mut point = FlatPoint::zeros(team);
    for (i, (force, attachment)) in forces.iter().zip(&grasp.attachments).enumerate() {
        let anchor = add(z.load, mat_vec(&r, attachment.map(k)));
        quadrotor(team, i, anchor, mat_vec(&r, *force), z.yaws[i], t, &mut point)?;
    }
    let quat = lay.load_quaternion().expect("rigid layout");
    let rate = lay.load_rate().expect("rigid layout");
    point.state[lay.load_position()].copy_from_slice(&value(z.load));
    point.state[quat.clone()].copy_from_slice(&q.map(|e| e.value()));
    point.state[lay.load_velocity()].copy_from_slice(&z.load.map(|e| e.derivative(1)));
    point.state[rate.clone()].copy_from_slice(&value(w));
    point.state_dot[lay.load_position()].copy_from_slice(&z.load.map(|e| e.derivative(1)));
    point.state_dot[quat].copy_from_slice(&q.map(|e| e.derivative(1)));
    point.state_dot[lay.load_velocity()].copy_from_slice(&value(a_load));
    point.state_dot[rate].copy_from_slice(&value(dw));
    Ok(point)
}

/// The attitude `R_0 exp(hat(phi))` at plain values, as a unit quaternion.
pub fn chart_quaternion(origin: [f64; 4], phi: [f64; 3]) -> [f64; 4] {
    crate::math::quat_mul(origin, quat_exp(phi))
}

/// A small symmetric matrix, row-major (`p x p`).
#[derive(Clone, Debug)]
struct Small {
    p: usize,
    a: Vec<f64>,
}

impl Small {
    fn identity(p: usize) -> Self {
        let mut a = vec![0.0; p * p];
        for i in 0..p {
            a[i * p + i] = 1.0;
        }
        Self { p, a }
    }
    /// The Cholesky factor of `A + shift I` (lower, row-major), `None` unless positive
    /// definite.
    fn cholesky(&self, shift: f64) -> Option<Vec<f64>> {
        let p = self.p;
        let mut l = vec![0.0; p * p];
        for i in 0..p {
            for j in 0..=i {
                let mut v = self.a[i * p + j] + if i == j { shift } else { 0.0 };
                for k in 0..j {
                    v -= l[i * p + k] * l[j * p + k];
                }
                if i == j {
                    if !(v > 0.0) {
                        return None;
                    }
                    l[i * p + i] = v.sqrt();
                } else {
                    l[i * p + j] = v / l[j * p + j];
                }
            }
        }
        Some(l)
    }
}

/// Solves `L L^T x = b` in place.
fn cholesky_solve(l: &[f64], b: &mut [f64]) {
    let p = b.len();
    for i in 0..p {
        let v = b[i] - (0..i).map(|k| l[i * p + k] * b[k]).sum::<f64>();
        b[i] = v / l[i * p + i];
    }
    for i in (0..p).rev() {
        let v = b[i] - (i + 1..p).map(|k| l[k * p + i] * b[k]).sum::<f64>();
        b[i] = v / l[i * p + i];
    }
}

/// Value, gradient and Hessian of the band's barrier objective at plain values: `a` the
/// body forces `G^+ W` (3 n), `lambda` the internal forces. `None` outside the band.
fn band_step(grasp: &Grasp, band: &TensionBand, a: &[f64], lambda: &[f64]) -> Option<(f64, Vec<f64>, Small)> {
    let p = lambda.len();
    let mu = band.smoothing;
    let mut value = 0.5 * lambda.iter().map(|l| l * l).sum::<f64>();
    let mut grad = lambda.to_vec();
    let mut hess = Small::identity(p);
    let mut nu = vec![0.0; p];
    for i in 0..grasp.attachments.len() {
        let rows = &grasp.null[3 * i..3 * i + 3];
        let f: [f64; 3] = std::array::from_fn(|k| {
            a[3 * i + k] + rows[k].iter().zip(lambda).map(|(g, l)| g * l).sum::<f64>()
        });
        let t = crate::math::norm(f);
        let (lo, hi) = (t - band.min, band.max - t);
        if !(lo > 0.0 && hi > 0.0) {
            return None;
        }
        value -= mu * (lo.ln() + hi.ln());
        let u = f.map(|v| v / t);
        // d T / d lambda = N_i^T u; d^2 T = N_i^T (I - u u^T) N_i / T.
        for (c, v) in nu.iter_mut().enumerate() {
            *v = (0..3).map(|k| rows[k][c] * u[k]).sum();
        }
        let c1 = mu * (1.0 / hi - 1.0 / lo);
        let c2 = mu * (1.0 / (lo * lo) + 1.0 / (hi * hi));
        for a in 0..p {
            grad[a] += c1 * nu[a];
            for b in 0..p {
                let nn: f64 = (0..3).map(|k| rows[k][a] * rows[k][b]).sum();
                hess.a[a * p + b] += c2 * nu[a] * nu[b] + c1 * (nn - nu[a] * nu[b]) / t;
            }
        }
    }
    Some((value, grad, hess))
}

/// The Cholesky factor of `H`, shifted by a multiple of `I` (Levenberg) until positive
/// definite.
fn factor(hess: &Small) -> Vec<f64> {
    let mut shift = 0.0;
    loop {
        if let Some(l) = hess.cholesky(shift) {
            return l;
        }
        shift = if shift == 0.0 { 1e-8 } else { shift * 10.0 };
    }
}

/// Damped Newton on the barrier from a point inside the band; `None` when it leaves
/// the band or does not converge in 100 steps. Stops one full step after the Newton
/// decrement falls below `1e-12 max(1, |objective|)`.
fn band_solve(grasp: &Grasp, band: &TensionBand, a: &[f64], start: &[f64]) -> Option<Vec<f64>> {
    let mut lambda = start.to_vec();
    let (mut value, mut grad, mut hess) = band_step(grasp, band, a, &lambda)?;
    for _ in 0..100 {
        let mut d = grad.clone();
        cholesky_solve(&factor(&hess), &mut d);
        let decrement: f64 = d.iter().zip(&grad).map(|(x, y)| x * y).sum();
        if decrement.abs() < 1e-12 * value.abs().max(1.0) {
            // Below the objective's rounding a line search cannot judge; Newton is in its
            // quadratic phase, so one full step lands at rounding.
            let last: Vec<f64> = lambda.iter().zip(&d).map(|(l, d)| l - d).collect();
            return Some(if band_step(grasp, band, a, &last).is_some() {
                last
            } else {
                lambda
            });
        }
        let mut step = 1.0;
        loop {
            let trial: Vec<f64> = lambda.iter().zip(&d).map(|(l, d)| l - step * d).collect();
            if let Some((v, g, h)) = band_step(grasp, band, a, &trial)
                && v <= value - 1e-4 * step * decrement
            {
                (lambda, value, grad, hess) = (trial, v, g, h);
                break;
            }
            step *= 0.5;
            if step < 1e-10 {
                return (decrement.abs() < 1e-10).then_some(lambda);
            }
        }
    }
    None
}

/// The band's internal forces at one time, as jets.
fn band_internal(
    grasp: &Grasp,
    band: &TensionBand,
    wrench: &[FlatJet; 6],
    start: &[f64],
    start_wrench: &[f64; 6],
    t: f64,
) -> Result<Vec<FlatJet>, FlatError> {
    let lambda = band_value(grasp, band, &wrench.map(|e| e.value()), start, start_wrench, t)?;
    let target = plain_forces(grasp, &wrench.map(|e| e.value()));
    // Jets: Newton steps at the converged Hessian, each one more exact order.
    let (_, _, hess) = band_step(grasp, band, &target, &lambda).ok_or_else(|| {
        FlatError::Input(format!(
            "the tension band's internal forces reach the band's edge at t = {t:.4} s; widen the band or raise its smoothing"
        ))
    })?;
    let l = hess.cholesky(0.0).ok_or_else(|| {
        FlatError::Input(format!(
            "the tension band's internal forces are not a strict minimum at t = {t:.4} s; widen the band"
        ))
    })?;
    let mut jets: Vec<FlatJet> = lambda.iter().map(|l| FlatJet::constant(*l)).collect();
    for _ in 1..JET_LEN {
        let g = band_gradient_jets(grasp, band, wrench, &jets);
        for c in 1..JET_LEN {
            let mut d: Vec<f64> = g.iter().map(|e| e.0[c]).collect();
            cholesky_solve(&l, &mut d);
            for (jet, v) in jets.iter_mut().zip(&d) {
                jet.0[c] -= v;
            }
        }
    }
    Ok(jets)
}

/// `G^+ W` at plain values (3 n).
fn plain_forces(grasp: &Grasp, w: &[f64; 6]) -> Vec<f64> {
    grasp
        .forces(&w.map(Jet::<1>::constant), &[])
        .iter()
        .flat_map(|f| f.map(|e| e.value()))
        .collect()
}

/// The band's internal forces at the wrench `wrench` (plain values), by continuation
/// from `start`, which keeps the band at `start_wrench`.
fn band_value(
    grasp: &Grasp,
    band: &TensionBand,
    wrench: &[f64; 6],
    start: &[f64],
    start_wrench: &[f64; 6],
    t: f64,
) -> Result<Vec<f64>, FlatError> {
    let cables = grasp.attachments.len();
    let target = plain_forces(grasp, wrench);
    let from = plain_forces(grasp, start_wrench);
    // Continuation from the reference forces (where `start` keeps the band) to these,
    // halving the step where Newton leaves the band.
    let (mut s, mut ds, mut lambda) = (0.0f64, 1.0f64, start.to_vec());
    while s < 1.0 {
        let next = (s + ds).min(1.0);
        let a: Vec<f64> = from
            .iter()
            .zip(&target)
            .map(|(f, t)| f + next * (t - f))
            .collect();
        match band_solve(grasp, band, &a, &lambda) {
            Some(l) => {
                (s, lambda) = (next, l);
                ds = (2.0 * ds).min(1.0);
            }
            None if ds > 1.0 / 1024.0 => ds /= 2.0,
            None => {
                return Err(FlatError::Input(format!(
                    "no internal forces keep every tension within [{}, {}] N at t = {t:.4} s ({cables} cables); widen the band or slow the plan down",
                    band.min, band.max
                )));
            }
        }
    }
    Ok(lambda)
}

/// The barrier objective's gradient with jets (the same formula as [`band_step`]).
fn band_gradient_jets(
    grasp: &Grasp,
    band: &TensionBand,
    wrench: &[FlatJet; 6],
    lambda: &[FlatJet],
) -> Vec<FlatJet> {
    let forces = grasp.forces(wrench, lambda);
    let mu = band.smoothing;
    let mut grad = lambda.to_vec();
    for (i, f) in forces.iter().enumerate() {
        let rows = &grasp.null[3 * i..3 * i + 3];
        let t = jet3::norm(*f);
        let c1 = ((t * -1.0 + band.max).recip() - (t + -band.min).recip()) * mu;
        let u = jet3::scale(*f, t.recip());
        for (a, g) in grad.iter_mut().enumerate() {
            *g = *g + c1 * (u[0] * rows[0][a] + u[1] * rows[1][a] + u[2] * rows[2][a]);
        }
    }
    grad
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shifted Cholesky factor is that of `A + shift I`: an indefinite matrix
    /// (eigenvalues -1 and 3) has none unshifted, and shifted by 1.5 its factor
    /// reproduces `A + 1.5 I` to rounding; the Levenberg loop's factor is positive.
    #[test]
    fn the_shifted_cholesky_is_that_of_a_plus_shift_i() {
        let a = Small {
            p: 2,
            a: vec![1.0, 2.0, 2.0, 1.0],
        };
        assert!(a.cholesky(0.0).is_none());
        let l = a.cholesky(1.5).expect("positive definite");
        for i in 0..2 {
            for j in 0..2 {
                let llt: f64 = (0..2).map(|k| l[i * 2 + k] * l[j * 2 + k]).sum();
                let want = a.a[i * 2 + j] + if i == j { 1.5 } else { 0.0 };
                assert!((llt - want).abs() < 1e-15, "{i} {j}: {llt} {want}");
            }
        }
        let l = factor(&a);
        assert!(l[0] > 0.0 && l[3] > 0.0);
    }
}
