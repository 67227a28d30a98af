//! Controllers that know they are digital: the zero-order-hold discretisation of a
//! linearisation, the discrete-time algebraic Riccati equation (DARE) by the
//! structure-preserving doubling algorithm, discrete LQR about an equilibrium, and its
//! controller, which predicts the state across the measurement latency from the
//! commands it has held.
//!
//! ```
//! use slung::control::{LqrWeights, discrete::dlqr};
//! let team = slung::Team::open("paper3").unwrap();
//! let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let d = dlqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout()), 100.0).unwrap();
//! assert!(d.dare.residual < 1e-9 && d.dare.spectral_radius < 1.0);
//! ```

use super::lqr::{LqrWeights, feedback, rotor_limits, row_major};
use super::riccati::{LqrError, check_weights, symmetrize};
use crate::control::Controller;
use crate::dynamics::Layout;
use crate::linearize::linearize;
use crate::model::Team;
use faer::prelude::*;
use faer::{Mat, MatRef, Scale};
use std::cell::RefCell;
use std::collections::BTreeMap;

/// `(Φ, Γ)` of the zero-order hold over `h`: `Φ = exp(A h)`, `Γ = ∫_0^h exp(A s) ds B`,
/// both from one exponential of `[[A, B], [0, 0]] h`.
pub fn zoh(a: MatRef<'_, f64>, b: MatRef<'_, f64>, h: f64) -> (Mat<f64>, Mat<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut z = Mat::<f64>::zeros(n + m, n + m);
    z.as_mut().submatrix_mut(0, 0, n, n).copy_from(Scale(h) * a);
    z.as_mut().submatrix_mut(0, n, n, m).copy_from(Scale(h) * b);
    let e = super::lqr::expm(z.as_ref());
    (
        e.as_ref().submatrix(0, 0, n, n).to_owned(),
        e.as_ref().submatrix(0, n, n, m).to_owned(),
    )
}

/// A solution of the DARE `X = Φ^T X Φ - Φ^T X Γ (R + Γ^T X Γ)^-1 Γ^T X Φ + Q`.
#[derive(Clone, Debug)]
pub struct DareSolution {
    /// The stabilising solution (symmetric, positive semidefinite).
    pub x: Mat<f64>,
    /// `K = (R + Γ^T X Γ)^-1 Γ^T X Φ`.
    pub k: Mat<f64>,
    /// `|X - Φ^T X Φ + Φ^T X Γ K - Q|_F` over the sum of the terms' norms.
    pub residual: f64,
    /// Doubling steps.
    pub iterations: usize,
    /// Spectral radius of `Φ - Γ K` (below 1: stable).
    pub spectral_radius: f64,
}

/// Relative residual of the DARE at `X` (see [`DareSolution::residual`]).
pub fn dare_residual(
    phi: MatRef<'_, f64>,
    gamma: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
    x: MatRef<'_, f64>,
) -> f64 {
    let xg = x * gamma;
    let s = r + gamma.transpose() * &xg;
    let k = s.partial_piv_lu().solve(xg.transpose() * phi);
    let ftxf = phi.transpose() * x * phi;
    let corr = phi.transpose() * &xg * &k;
    let res = x - &ftxf + &corr - q;
    res.norm_l2() / (x.norm_l2() + ftxf.norm_l2() + corr.norm_l2() + q.norm_l2()).max(f64::MIN_POSITIVE)
}

/// Solves the DARE for its stabilising solution by the structure-preserving doubling
/// algorithm (Chu, Fan, Lin 2005): with `A_0 = Φ`, `G_0 = Γ R^-1 Γ^T`, `H_0 = Q` and
/// `W = I + G_k H_k`, `A_{k+1} = A_k W^-1 A_k`, `G_{k+1} = G_k + A_k W^-1 G_k A_k^T`,
/// `H_{k+1} = H_k + A_k^T H_k W^-1 A_k`; `H_k -> X` quadratically. Checked: `Q`, `R`
/// as [`super::solve_care`], the closed loop's spectral radius below 1.
pub fn solve_dare(
    phi: MatRef<'_, f64>,
    gamma: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<DareSolution, LqrError> {
    let n = phi.nrows();
    let m = gamma.ncols();
    check_weights(q, r, n, m)?;
    let (g0, _) = super::riccati::gain_factors(gamma, r);
    let id = Mat::<f64>::identity(n, n);
    let (mut a, mut g, mut h) = (phi.to_owned(), g0, q.to_owned());
    let mut iterations = 0;
    let mut converged = false;
    for _ in 0..100 {
        iterations += 1;
        let w = &id + &g * &h;
        let lu = w.partial_piv_lu();
        let wa = lu.solve(&a);
        let wg = lu.solve(&g);
        let next_h = symmetrize(&(&h + a.transpose() * &h * &wa));
        let next_g = symmetrize(&(&g + &a * &wg * a.transpose()));
        a = &a * &wa;
        let change = (&next_h - &h).norm_l2() / next_h.norm_l2().max(f64::MIN_POSITIVE);
        (g, h) = (next_g, next_h);
        if !change.is_finite() {
            break;
        }
        if change < 1e-15 || a.norm_l2() < 1e-300 {
            converged = true;
            break;
        }
    }
    let not_stab = |detail: String| LqrError::NotStabilizable { detail };
    if !converged {
        return Err(not_stab(format!(
            "the doubling iteration did not converge in {iterations} steps (a mode on the unit circle)"
        )));
    }
    let x = h;
    let xg = &x * gamma;
    let s = r + gamma.transpose() * &xg;
    let k = s.partial_piv_lu().solve(xg.transpose() * phi);
    let closed = phi - gamma * &k;
    let spectral_radius = closed
        .eigenvalues()
        .map(|e| e.iter().map(|z| z.norm()).fold(0.0, f64::max))
        .unwrap_or(f64::NAN);
    if !(spectral_radius < 1.0) {
        return Err(not_stab(format!(
            "the closed loop's spectral radius is {spectral_radius}"
        )));
    }
    let residual = dare_residual(phi, gamma, q, r, x.as_ref());
    Ok(DareSolution {
        x,
        k,
        residual,
        iterations,
        spectral_radius,
    })
}

/// A discrete-time LQR design about `(x_nom, u_nom)` at a control rate.
#[derive(Clone, Debug)]
pub struct DiscreteLqr {
    /// Nominal state.
    pub x_nom: Vec<f64>,
    /// Nominal input.
    pub u_nom: Vec<f64>,
    /// Control rate (Hz).
    pub rate: f64,
    /// The continuous linearisation `(A, B)` it was built on.
    pub a: Mat<f64>,
    /// See [`DiscreteLqr::a`].
    pub b: Mat<f64>,
    /// `Φ, Γ` over one period.
    pub phi: Mat<f64>,
    /// See [`DiscreteLqr::phi`].
    pub gamma: Mat<f64>,
    /// The DARE with the continuous weights integrated over a period (`Q h`, `R h`, so
    /// that `X` tends to the CARE's `S` as the rate grows).
    pub dare: DareSolution,
}

/// Discrete LQR for a controller running at `rate` Hz with its output held: the
/// zero-order-hold discretisation of the linearisation about `(x, u)` and the DARE.
pub fn dlqr(
    team: &Team,
    x: &[f64],
    u: &[f64],
    weights: &LqrWeights,
    rate: f64,
) -> Result<DiscreteLqr, LqrError> {
    if !(rate.is_finite() && rate > 0.0) {
        return Err(LqrError::Integration {
            detail: format!("the control rate must be positive and finite, got {rate}"),
        });
    }
    let h = 1.0 / rate;
    let lin = linearize(team, x, u);
    let (phi, gamma) = zoh(lin.a.as_ref(), lin.b.as_ref(), h);
    let dare = solve_dare(
        phi.as_ref(),
        gamma.as_ref(),
        (Scale(h) * &weights.q).as_ref(),
        (Scale(h) * &weights.r).as_ref(),
    )?;
    Ok(DiscreteLqr {
        x_nom: x.to_vec(),
        u_nom: u.to_vec(),
        rate,
        a: lin.a,
        b: lin.b,
        phi,
        gamma,
        dare,
    })
}

/// The discrete LQR law at its control instants `t_k = k / rate`:
/// `u_k = clamp(u_nom - K z_k, 0, u_max)`, where `z_k` is the measured error state
/// carried across the latency by the linear model and the commands this controller
/// held (`z <- exp(A r) z + Γ(r) (u_j - u_nom)` piece by piece; no latency: `z_k` is
/// the measurement). Call it only at its instants, as [`crate::flight::fly`] does with
/// a control rate; at other times it answers as at the nearest instant, from the same
/// history.
#[derive(Debug)]
pub struct DiscreteLqrController {
    layout: Layout,
    x_nom: Vec<f64>,
    u_nom: Vec<f64>,
    u_max: Vec<f64>,
    k: Vec<f64>,
    rate: f64,
    latency: f64,
    /// `(Φ, Γ)` over a whole period and over the latency's remainder.
    full: (Mat<f64>, Mat<f64>),
    part: (Mat<f64>, Mat<f64>),
    /// Commands held, by control instant.
    held: RefCell<BTreeMap<u64, Vec<f64>>>,
}

impl DiscreteLqrController {
    /// The controller of a design, for a measurement `latency` (s).
    pub fn new(d: &DiscreteLqr, team: &Team, latency: f64) -> Self {
        let h = 1.0 / d.rate;
        let rem = latency - (latency / h + 1e-9).floor() * h;
        Self {
            layout: team.layout(),
            x_nom: d.x_nom.clone(),
            u_nom: d.u_nom.clone(),
            u_max: rotor_limits(team),
            k: row_major(d.dare.k.as_ref()),
            rate: d.rate,
            latency,
            full: (d.phi.clone(), d.gamma.clone()),
            part: zoh(d.a.as_ref(), d.b.as_ref(), rem.max(0.0)),
            held: RefCell::new(BTreeMap::new()),
        }
    }
}

impl Controller for DiscreteLqrController {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        let h = 1.0 / self.rate;
        let k = (t * self.rate).round().max(0.0) as u64;
        let mut z = vec![0.0; self.layout.error_len()];
        self.layout.difference(x, &self.x_nom, &mut z);
        let mut held = self.held.borrow_mut();
        // The measurement is of `s0 = t_k - min(latency, t_k)`; the commands held since
        // then are those of instants j with t_j in [s0 - h, t_k).
        let lat = self.latency.min(k as f64 * h);
        if lat > 0.0 {
            let s0 = k as f64 * h - lat;
            let first = (s0 * self.rate + 1e-9).floor() as u64;
            let mut du = vec![0.0; self.u_nom.len()];
            let mut step = |z: &mut Vec<f64>, (phi, gamma): &(Mat<f64>, Mat<f64>), j: u64| {
                let uj = held.get(&j).unwrap_or(&self.u_nom);
                for (d, (a, b)) in du.iter_mut().zip(uj.iter().zip(&self.u_nom)) {
                    *d = a - b;
                }
                let zc = faer::ColRef::from_slice(z);
                let ducol = faer::ColRef::from_slice(&du);
                let next = phi * zc + gamma * ducol;
                for (zi, v) in z.iter_mut().zip(next.iter()) {
                    *zi = *v;
                }
            };
            // The first piece: from s0 to the next instant (a whole period when s0 is
            // an instant).
            let partial = (first + 1) as f64 * h - s0;
            if partial < h * (1.0 - 1e-9) {
                step(&mut z, &self.part, first);
            } else {
                step(&mut z, &self.full, first);
            }
            for j in first + 1..k {
                step(&mut z, &self.full, j);
            }
        }
        feedback(u, &self.u_nom, &self.k, &z, &self.u_max);
        held.insert(k, u.to_vec());
        // Only the commands a later prediction can need are kept.
        let keep = (self.latency * self.rate).ceil() as u64 + 2;
        while held.len() as u64 > keep {
            held.pop_first();
        }
    }
    fn name(&self) -> String {
        if self.latency > 0.0 {
            format!(
                "discrete LQR at {} Hz, predicting across {} s",
                self.rate, self.latency
            )
        } else {
            format!("discrete LQR at {} Hz", self.rate)
        }
    }
}
