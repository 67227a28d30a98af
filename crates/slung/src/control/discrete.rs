//! Controllers that know they are digital: the zero-order-hold discretisation of a
//! linearisation, the discrete-time algebraic Riccati equation (DARE) by the
//! structure-preserving doubling algorithm, discrete LQR about an equilibrium, and its
//! controller, which predicts the state across the measurement latency from the
//! commands it has held; time-varying LQR on the same grid about a nominal trajectory.
//!
//! ```
//! use slung::control::{LqrWeights, discrete::dlqr};
//! let team = slung::Team::open("paper3").unwrap();
//! let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let d = dlqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout()), 100.0).unwrap();
//! assert!(d.dare.residual < 1e-9 && d.dare.spectral_radius < 1.0);
//! ```

use super::lqr::{LqrWeights, feedback, row_major};
use super::riccati::{LqrError, check_weights, symmetrize};
use crate::control::Controller;
use crate::dynamics::Layout;
use crate::linearize::linearize;
use crate::model::Team;
use crate::trajectory::Trajectory;
use faer::prelude::*;
use faer::{Mat, MatRef, Scale};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::sync::Arc;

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

/// The integral of [`dlqr_integral`]'s controller grows only while the load is within
/// this distance of its equilibrium (m): conditional integration, so that a large
/// transient (a catch from slack cables) does not wind it up.
pub const INTEGRAL_ZONE: f64 = 0.1;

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
    /// that `X` tends to the CARE's `S` as the rate grows). With integral action it is
    /// the augmented system's, and `K`'s last 3 columns act on the integral.
    pub dare: DareSolution,
    /// The weight of the integral of the load's position error, when the design has
    /// integral action ([`dlqr_integral`]).
    pub integral: Option<f64>,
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
        integral: None,
    })
}

/// [`dlqr`] with integral action on the load's position: the state is augmented with
/// `ξ_{k+1} = ξ_k + h (x_L - x_L*)` and `ξ` weighted by `weight` (per s^2 m^2, times
/// `h` as `Q`), so that a constant disturbance (a steady wind, a wrong load mass, a weak
/// rotor) leaves no offset in the load's position at rest.
pub fn dlqr_integral(
    team: &Team,
    x: &[f64],
    u: &[f64],
    weights: &LqrWeights,
    rate: f64,
    weight: f64,
) -> Result<DiscreteLqr, LqrError> {
    if !(weight.is_finite() && weight > 0.0) {
        return Err(LqrError::NotPositiveSemidefinite {
            what: "the integral weight",
            min_eigenvalue: weight,
        });
    }
    let plain = dlqr(team, x, u, weights, rate)?;
    let h = 1.0 / rate;
    let lay = team.layout();
    let (ne, m) = (lay.error_len(), lay.input_len());
    let l = lay.load_error().start;
    let mut phi = Mat::<f64>::zeros(ne + 3, ne + 3);
    phi.as_mut().submatrix_mut(0, 0, ne, ne).copy_from(&plain.phi);
    let mut gamma = Mat::<f64>::zeros(ne + 3, m);
    gamma.as_mut().submatrix_mut(0, 0, ne, m).copy_from(&plain.gamma);
    let mut q = Mat::<f64>::zeros(ne + 3, ne + 3);
    q.as_mut()
        .submatrix_mut(0, 0, ne, ne)
        .copy_from(Scale(h) * &weights.q);
    for j in 0..3 {
        phi[(ne + j, ne + j)] = 1.0;
        phi[(ne + j, l + j)] = h;
        q[(ne + j, ne + j)] = weight * h;
    }
    let dare = solve_dare(
        phi.as_ref(),
        gamma.as_ref(),
        q.as_ref(),
        (Scale(h) * &weights.r).as_ref(),
    )?;
    Ok(DiscreteLqr {
        dare,
        integral: Some(weight),
        ..plain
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
    held: RefCell<Held>,
    /// With integral action: its gain (row-major, 4n x 3) and the integral so far.
    integral: Option<(Vec<f64>, RefCell<[f64; 3]>)>,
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
            u_max: team.rotor_limits(),
            k: row_major(d.dare.k.as_ref().submatrix(0, 0, d.gamma.ncols(), d.phi.nrows())),
            rate: d.rate,
            latency,
            full: (d.phi.clone(), d.gamma.clone()),
            part: zoh(d.a.as_ref(), d.b.as_ref(), rem.max(0.0)),
            held: RefCell::new(Held::default()),
            integral: d.integral.map(|_| {
                let k = d.dare.k.as_ref();
                (
                    row_major(k.submatrix(0, d.phi.nrows(), k.nrows(), 3)),
                    RefCell::new([0.0; 3]),
                )
            }),
        }
    }
}

/// The pieces of held command between a measurement and control instant `k` at
/// `rate` with `latency`: `(j, partial)`, command `j` held over a whole period or (the
/// first piece, when the latency is not a whole number of periods) over its remainder.
/// Before `latency` has passed since `t = 0`, the measurement is of `t = 0`.
fn pieces(k: u64, rate: f64, latency: f64) -> Vec<(u64, bool)> {
    let h = 1.0 / rate;
    let lat = latency.min(k as f64 * h);
    if lat <= 0.0 {
        return Vec::new();
    }
    let s0 = k as f64 * h - lat;
    let first = (s0 * rate + 1e-9).floor() as u64;
    let partial = (first + 1) as f64 * h - s0 < h * (1.0 - 1e-9);
    std::iter::once((first, partial))
        .chain((first + 1..k).map(|j| (j, false)))
        .collect()
}

/// `z <- Φ z + Γ du`.
fn carry(z: &mut [f64], phi: MatRef<'_, f64>, gamma: MatRef<'_, f64>, du: &[f64]) {
    let next = phi * faer::ColRef::from_slice(z) + gamma * faer::ColRef::from_slice(du);
    for (zi, v) in z.iter_mut().zip(next.iter()) {
        *zi = *v;
    }
}

/// The commands a controller held, by control instant (only as many as a prediction
/// across the latency can need).
#[derive(Debug, Default)]
struct Held {
    by_instant: BTreeMap<u64, Vec<f64>>,
}

impl Held {
    fn get(&self, j: u64) -> Option<&Vec<f64>> {
        self.by_instant.get(&j)
    }
    fn insert(&mut self, k: u64, u: &[f64], rate: f64, latency: f64) {
        self.by_instant.insert(k, u.to_vec());
        let keep = (latency * rate).ceil() as usize + 2;
        while self.by_instant.len() > keep {
            self.by_instant.pop_first();
        }
    }
}

impl Controller for DiscreteLqrController {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        let k = (t * self.rate).round().max(0.0) as u64;
        let mut z = vec![0.0; self.layout.error_len()];
        self.layout.difference(x, &self.x_nom, &mut z);
        let mut held = self.held.borrow_mut();
        let mut du = vec![0.0; self.u_nom.len()];
        for (j, partial) in pieces(k, self.rate, self.latency) {
            let uj = held.get(j).unwrap_or(&self.u_nom);
            for (d, (a, b)) in du.iter_mut().zip(uj.iter().zip(&self.u_nom)) {
                *d = a - b;
            }
            let (phi, gamma) = if partial { &self.part } else { &self.full };
            carry(&mut z, phi.as_ref(), gamma.as_ref(), &du);
        }
        match &self.integral {
            None => feedback(u, &self.u_nom, &self.k, &z, &self.u_max),
            Some((ki, xi)) => {
                let mut xi = xi.borrow_mut();
                // The feedforward carries the integral's share: u_nom - Ki ξ.
                let shifted: Vec<f64> = self
                    .u_nom
                    .iter()
                    .enumerate()
                    .map(|(i, u0)| u0 - (0..3).map(|j| ki[3 * i + j] * xi[j]).sum::<f64>())
                    .collect();
                feedback(u, &shifted, &self.k, &z, &self.u_max);
                // Conditional integration (anti-windup): only near the equilibrium, so
                // that a catch from slack cables does not wind the integral up.
                let l = self.layout.load_error().start;
                let off = (z[l] * z[l] + z[l + 1] * z[l + 1] + z[l + 2] * z[l + 2]).sqrt();
                if off < INTEGRAL_ZONE {
                    for j in 0..3 {
                        xi[j] += z[l + j] / self.rate;
                    }
                }
            }
        }
        held.insert(k, u, self.rate, self.latency);
    }
    fn name(&self) -> String {
        if self.integral.is_some() {
            format!("discrete LQR with integral action at {} Hz", self.rate)
        } else if self.latency > 0.0 {
            format!(
                "discrete LQR at {} Hz, predicting across {} s",
                self.rate, self.latency
            )
        } else {
            format!("discrete LQR at {} Hz", self.rate)
        }
    }
}

/// Time-varying discrete LQR about a nominal trajectory on the grid `t_k = start + k /
/// rate`: each period's linearisation at its midpoint, held over the period (zero-order
/// hold), and the Riccati difference equation `X_k = Q h + Φ_k^T X_{k+1} (Φ_k - Γ_k
/// K_k)`, `K_k = (R h + Γ_k^T X_{k+1} Γ_k)^-1 Γ_k^T X_{k+1} Φ_k`, backward from the
/// DARE's solution at the nominal's end (its rest), or `Q h` when there is none.
#[derive(Clone)]
pub struct DiscreteTvlqr {
    /// The nominal.
    pub nominal: Arc<dyn Trajectory + Send + Sync>,
    /// Control rate (Hz).
    pub rate: f64,
    /// Gains at the instants `0..=N` (`K_N`: the end's DARE gain, held after).
    pub k: Vec<Mat<f64>>,
    /// `(A, B)` of each period (the last: at the end), for prediction.
    pub ab: Vec<(Mat<f64>, Mat<f64>)>,
    /// `(Φ, Γ)` of each period.
    pub zoh: Vec<(Mat<f64>, Mat<f64>)>,
    /// The DARE at the end, when it has a stabilising solution.
    pub end: Option<DareSolution>,
}

impl std::fmt::Debug for DiscreteTvlqr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DiscreteTvlqr")
            .field("rate", &self.rate)
            .field("instants", &self.k.len())
            .finish()
    }
}

/// Designs [`DiscreteTvlqr`] about `nominal` at `rate` Hz.
pub fn discrete_tvlqr<T: Trajectory + Clone + Send + Sync + 'static>(
    team: &Team,
    nominal: &T,
    weights: &LqrWeights,
    rate: f64,
) -> Result<DiscreteTvlqr, LqrError> {
    use crate::limits::{MAX_KNOTS, MAX_VALUES, check};
    let lay = team.layout();
    assert_eq!(nominal.layout(), lay, "nominal trajectory of another team");
    check_weights(
        weights.q.as_ref(),
        weights.r.as_ref(),
        lay.error_len(),
        lay.input_len(),
    )?;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(LqrError::Integration {
            detail: format!("the control rate must be positive and finite, got {rate}"),
        });
    }
    let (t0, t1, h) = (nominal.start(), nominal.end(), 1.0 / rate);
    let periods = ((t1 - t0) * rate - 1e-9).ceil().max(1.0);
    let (ne, m) = (lay.error_len() as f64, lay.input_len() as f64);
    let too_large = |e: crate::limits::TooLarge| LqrError::Integration {
        detail: format!("{e}: use a slower rate or a shorter nominal"),
    };
    let what = format!("{} s at {rate} Hz", t1 - t0);
    check(what.clone(), periods, MAX_KNOTS, "instants").map_err(too_large)?;
    check(what, periods * (3.0 * ne * (ne + m)), MAX_VALUES, "values").map_err(too_large)?;
    let n = periods as usize;
    let (qh, rh) = (Scale(h) * &weights.q, Scale(h) * &weights.r);
    let (mut x, mut u) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
    let mut ab = Vec::with_capacity(n + 1);
    let mut zohs = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = if k == n {
            t1
        } else {
            (t0 + (k as f64 + 0.5) * h).min(t1)
        };
        nominal.state_input(t, &mut x, &mut u);
        let lin = linearize(team, &x, &u);
        zohs.push(zoh(lin.a.as_ref(), lin.b.as_ref(), h));
        ab.push((lin.a, lin.b));
    }
    let (phi_n, gamma_n) = &zohs[n];
    let end = solve_dare(phi_n.as_ref(), gamma_n.as_ref(), qh.as_ref(), rh.as_ref()).ok();
    let mut xk = end.as_ref().map_or_else(|| qh.clone(), |d| d.x.clone());
    let gain = |x: &Mat<f64>, phi: &Mat<f64>, gamma: &Mat<f64>| {
        let xg = x * gamma;
        (&rh + gamma.transpose() * &xg)
            .partial_piv_lu()
            .solve(xg.transpose() * phi)
    };
    let mut k = vec![Mat::<f64>::zeros(0, 0); n + 1];
    k[n] = gain(&xk, phi_n, gamma_n);
    for j in (0..n).rev() {
        let (phi, gamma) = &zohs[j];
        let kj = gain(&xk, phi, gamma);
        xk = symmetrize(&(&qh + phi.transpose() * &xk * (phi - gamma * &kj)));
        k[j] = kj;
    }
    Ok(DiscreteTvlqr {
        nominal: Arc::new(nominal.clone()),
        rate,
        k,
        ab,
        zoh: zohs,
        end,
    })
}

/// The law of [`DiscreteTvlqr`] at its instants: `u_k = clamp(u_nom(t_k) - K_k z_k, 0,
/// u_max)`, `z_k` the measured error carried across the latency as in
/// [`DiscreteLqrController`] by each period's own `(Φ, Γ)`; after the nominal's end the
/// end gain holds its final state.
#[derive(Debug)]
pub struct DiscreteTvlqrController {
    design: DiscreteTvlqr,
    layout: Layout,
    u_max: Vec<f64>,
    k: Vec<Vec<f64>>,
    latency: f64,
    /// `(Φ, Γ)` of each period over the latency's remainder.
    part: Vec<(Mat<f64>, Mat<f64>)>,
    held: RefCell<Held>,
}

impl DiscreteTvlqrController {
    /// The controller of a design, for a measurement `latency` (s).
    pub fn new(design: &DiscreteTvlqr, team: &Team, latency: f64) -> Self {
        let h = 1.0 / design.rate;
        let rem = (latency - (latency / h + 1e-9).floor() * h).max(0.0);
        let part = if rem > 0.0 {
            design
                .ab
                .iter()
                .map(|(a, b)| zoh(a.as_ref(), b.as_ref(), rem))
                .collect()
        } else {
            Vec::new()
        };
        Self {
            design: design.clone(),
            layout: team.layout(),
            u_max: team.rotor_limits(),
            k: design.k.iter().map(|k| row_major(k.as_ref())).collect(),
            latency,
            part,
            held: RefCell::new(Held::default()),
        }
    }
    fn nominal_at(&self, j: u64, x: &mut [f64], u: &mut [f64]) {
        let d = &self.design;
        d.nominal.state_input(d.nominal.start() + j as f64 / d.rate, x, u);
    }
}

impl Controller for DiscreteTvlqrController {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        let d = &self.design;
        let k = ((t - d.nominal.start()) * d.rate).round().max(0.0) as u64;
        let last = d.k.len() - 1;
        let at = |j: u64| (j as usize).min(last);
        let (mut xn, mut un) = (
            vec![0.0; self.layout.state_len()],
            vec![0.0; self.layout.input_len()],
        );
        let mut held = self.held.borrow_mut();
        let steps = pieces(k, d.rate, self.latency);
        // The error is taken against the nominal at the measurement's time.
        let t_k = k as f64 / d.rate;
        let s0 = t_k - self.latency.min(t_k);
        d.nominal.state_input(d.nominal.start() + s0, &mut xn, &mut un);
        let mut z = vec![0.0; self.layout.error_len()];
        self.layout.difference(x, &xn, &mut z);
        let mut du = vec![0.0; un.len()];
        for (j, partial) in steps {
            self.nominal_at(j, &mut xn, &mut un);
            let uj = held.get(j).unwrap_or(&un);
            for (dd, (a, b)) in du.iter_mut().zip(uj.iter().zip(&un)) {
                *dd = a - b;
            }
            let (phi, gamma) = if partial { &self.part[at(j)] } else { &d.zoh[at(j)] };
            carry(&mut z, phi.as_ref(), gamma.as_ref(), &du);
        }
        self.nominal_at(k, &mut xn, &mut un);
        feedback(u, &un, &self.k[at(k)], &z, &self.u_max);
        held.insert(k, u, d.rate, self.latency);
    }
    fn name(&self) -> String {
        format!("discrete time-varying LQR at {} Hz", self.design.rate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::LqrWeights;

    fn m(v: f64) -> Mat<f64> {
        Mat::from_fn(1, 1, |_, _| v)
    }

    /// paper3 at rest with every cable vertical: each quadrotor level above the load at
    /// its stretched cable's length, carrying a third of the load's weight.
    fn hover(team: &Team) -> (Vec<f64>, Vec<f64>) {
        let lay = team.layout();
        let (n, g) = (team.n(), team.gravity());
        let tension = team.load().mass * g / n as f64;
        let mut x = vec![0.0; lay.state_len()];
        let mut u = vec![0.0; lay.input_len()];
        for (i, (q, c)) in team.quads().iter().zip(team.cables()).enumerate() {
            x[lay.quad_position(i).start + 2] = c.length + tension / c.stiffness;
            x[lay.quad_quaternion(i).start] = 1.0;
            u[4 * i..4 * i + 4].fill((q.mass * g + tension) / 4.0);
        }
        (x, u)
    }

    /// The relative residual of a scalar DARE away from its solution, by hand:
    /// `(x - a^2 x + a^2 b^2 x^2 / (r + b^2 x) - q) / (|x| + a^2 |x| + |corr| + |q|)`.
    #[test]
    fn the_dare_residual_is_the_relative_one() {
        let (a, b, q, r, x): (f64, f64, f64, f64, f64) = (1.2, 0.5, 2.0, 0.3, 7.0);
        let corr = a * a * b * b * x * x / (r + b * b * x);
        let want = (x - a * a * x + corr - q).abs() / (x + a * a * x + corr + q);
        let got = dare_residual(
            m(a).as_ref(),
            m(b).as_ref(),
            m(q).as_ref(),
            m(r).as_ref(),
            m(x).as_ref(),
        );
        assert!((got - want).abs() < 1e-15, "{got} vs {want}");
    }

    /// The pieces of held command between a measurement and control instant `k`: a
    /// latency of one and a half periods is a half period of command `k - 2`, then a
    /// whole one of `k - 1`; two whole periods are two whole commands; before the
    /// latency has passed, the measurement is of `t = 0`.
    #[test]
    fn the_latency_is_cut_into_the_commands_held() {
        assert_eq!(pieces(10, 100.0, 0.015), vec![(8, true), (9, false)]);
        assert_eq!(pieces(10, 100.0, 0.02), vec![(8, false), (9, false)]);
        assert_eq!(pieces(1, 100.0, 0.015), vec![(0, false)]);
        assert_eq!(pieces(5, 100.0, 0.0), vec![]);
    }

    /// A rate that is not positive is refused by name; the controller's name says what
    /// it predicts across.
    #[test]
    fn rates_and_names() {
        let team = Team::open("paper3").unwrap();
        let (x, u) = hover(&team);
        let w = LqrWeights::paper(team.layout());
        let err = dlqr(&team, &x, &u, &w, 0.0).unwrap_err();
        assert!(err.to_string().contains("control rate must be positive"), "{err}");
        let d = dlqr(&team, &x, &u, &w, 100.0).unwrap();
        assert_eq!(
            DiscreteLqrController::new(&d, &team, 0.0).name(),
            "discrete LQR at 100 Hz"
        );
        assert!(
            DiscreteLqrController::new(&d, &team, 0.01)
                .name()
                .contains("predicting across 0.01 s")
        );
    }

    /// Integral action only integrates within `INTEGRAL_ZONE` of the equilibrium: from a
    /// load 0.2 m off in x and in y (0.28 m in all), or in z, the commands stay the same
    /// call after call; 5 cm off in x or in z they change as the integral grows.
    #[test]
    fn the_integral_winds_only_near_the_equilibrium() {
        let team = Team::open("paper3").unwrap();
        let lay = team.layout();
        let (x0, u0) = hover(&team);
        let w = LqrWeights::paper(lay);
        let d = dlqr_integral(&team, &x0, &u0, &w, 100.0, 1e4).unwrap();
        let commands = |dx: f64, dy: f64, dz: f64| {
            let c = DiscreteLqrController::new(&d, &team, 0.0);
            let mut x = x0.clone();
            for (j, v) in [dx, dy, dz].into_iter().enumerate() {
                x[lay.load_position().start + j] += v;
            }
            let mut u = vec![vec![0.0; lay.input_len()]; 3];
            for (k, uk) in u.iter_mut().enumerate() {
                c.control(k as f64 / 100.0, &x, uk);
            }
            u
        };
        for (dx, dy, dz) in [(0.2, 0.2, 0.0), (0.0, 0.0, 0.2)] {
            let far = commands(dx, dy, dz);
            assert_eq!(far[0], far[2], "{dx} {dy} {dz}");
        }
        for (dx, dy, dz) in [(0.05, 0.0, 0.0), (0.0, 0.0, 0.05)] {
            let near = commands(dx, dy, dz);
            assert_ne!(near[0], near[2], "{dx} {dy} {dz}");
        }
    }
}
