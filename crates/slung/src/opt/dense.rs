//! A dense primal-dual interior-point method for small programs (a few hundred
//! variables and constraints at most), after Wächter and Biegler's Ipopt paper (2006):
//! slacks for the inequalities, the monotone barrier rule, inertia-corrected Newton
//! steps on the reduced KKT system (dense Bunch-Kaufman `L B L^T`, which also gives the
//! inertia), the fraction-to-the-boundary rule and a filter line search with a
//! second-order correction.
//!
//! It has no restoration phase: where the filter finds no acceptable step it stops with
//! a failed status, and [`super::solve`] falls back to the sparse solver. For programs
//! this small its work is a few hundred microseconds, against milliseconds of set-up
//! and sparse bookkeeping in the general solver.

use super::{Iteration, Multipliers, Nlp, Progress, SolveInfo, SolveStatus, SolverSettings, violation};
use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::lblt;
use faer::{Mat, Par};

/// Bounds beyond this magnitude are absent.
const NO_BOUND: f64 = 1.0e19;
/// Barrier decrease: `μ ← max(tol / 10, min(κ_μ μ, μ^θ_μ))` once `E_μ <= κ_ε μ`.
const KAPPA_EPS: f64 = 10.0;
const KAPPA_MU: f64 = 0.2;
const THETA_MU: f64 = 1.5;
/// Filter constants (Wächter and Biegler's defaults).
const GAMMA_THETA: f64 = 1e-5;
const GAMMA_PHI: f64 = 1e-8;
const S_THETA: f64 = 1.1;
const S_PHI: f64 = 2.3;
const DELTA: f64 = 1.0;
const ETA_PHI: f64 = 1e-8;
const GAMMA_ALPHA: f64 = 0.05;
/// Multipliers stay within a factor `κ_Σ` of `μ / gap`.
const KAPPA_SIGMA: f64 = 1e10;
/// Scaling of the optimality error (Ipopt's `s_max`).
const S_MAX: f64 = 100.0;
/// Distance the starting point keeps from its bounds.
const BOUND_PUSH: f64 = 1e-2;

/// The fixed data of one problem: bounds of the primal vector `p = [x; s]` (variables,
/// then one slack per inequality row) and which rows are equalities.
struct Shape {
    n: usize,
    m: usize,
    /// Bounds of `p`, `±INFINITY` where absent.
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Per constraint row: `Some(j)`, the index in `p` of its slack, for an inequality;
    /// `None` for an equality.
    slack: Vec<Option<usize>>,
    /// Right-hand sides of the equality rows (0 elsewhere).
    rhs: Vec<f64>,
    jac: Vec<(usize, usize)>,
    hess: Vec<(usize, usize)>,
}

impl Shape {
    fn new(nlp: &dyn Nlp) -> Result<Self, String> {
        let (n, m) = (nlp.num_variables(), nlp.num_constraints());
        let (mut xl, mut xu) = (vec![0.0; n], vec![0.0; n]);
        nlp.variable_bounds(&mut xl, &mut xu);
        let (mut cl, mut cu) = (vec![0.0; m], vec![0.0; m]);
        nlp.constraint_bounds(&mut cl, &mut cu);
        let clean = |v: f64, inf: f64| if v.abs() >= NO_BOUND { inf } else { v };
        let mut lo: Vec<f64> = xl.iter().map(|&v| clean(v, f64::NEG_INFINITY)).collect();
        let mut hi: Vec<f64> = xu.iter().map(|&v| clean(v, f64::INFINITY)).collect();
        let mut slack = vec![None; m];
        let mut rhs = vec![0.0; m];
        for k in 0..m {
            let (l, u) = (clean(cl[k], f64::NEG_INFINITY), clean(cu[k], f64::INFINITY));
            if l == u {
                rhs[k] = l;
            } else if l.is_finite() || u.is_finite() {
                slack[k] = Some(lo.len());
                lo.push(l);
                hi.push(u);
            } else {
                return Err(format!("constraint {k} has no finite bound"));
            }
        }
        for j in 0..lo.len() {
            if !(lo[j] < hi[j]) {
                return Err(format!(
                    "bounds of entry {j} are empty or fixed: [{}, {}]",
                    lo[j], hi[j]
                ));
            }
        }
        Ok(Self {
            n,
            m,
            lo,
            hi,
            slack,
            rhs,
            jac: nlp.jacobian_structure(),
            hess: nlp.hessian_structure(),
        })
    }

    fn np(&self) -> usize {
        self.lo.len()
    }
}

/// Objective, barrier and constraint values at one primal point.
struct Point {
    p: Vec<f64>,
    f: f64,
    /// Barrier objective `φ_μ`.
    phi: f64,
    /// Residual `d` of `c(x) - s = 0` (inequalities) and `c(x) = rhs` (equalities).
    d: Vec<f64>,
    /// `θ = |d|_1`.
    theta: f64,
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Shape {
    /// Evaluates objective and constraints at `p`; `None` where a value is not finite
    /// or `p` leaves the bounds' interior.
    fn point(&self, nlp: &dyn Nlp, p: Vec<f64>, mu: f64) -> Option<Point> {
        let x = &p[..self.n];
        let f = nlp.objective(x);
        let mut c = vec![0.0; self.m];
        nlp.constraints(x, &mut c);
        if !f.is_finite() || !finite(&c) {
            return None;
        }
        let mut phi = f;
        for (j, v) in p.iter().enumerate() {
            let (gl, gu) = (v - self.lo[j], self.hi[j] - v);
            if gl <= 0.0 || gu <= 0.0 {
                return None;
            }
            if gl.is_finite() {
                phi -= mu * gl.ln();
            }
            if gu.is_finite() {
                phi -= mu * gu.ln();
            }
        }
        let d: Vec<f64> = (0..self.m)
            .map(|k| match self.slack[k] {
                Some(j) => c[k] - p[j],
                None => c[k] - self.rhs[k],
            })
            .collect();
        let theta = d.iter().map(|v| v.abs()).sum();
        Some(Point { p, f, phi, d, theta })
    }
}

/// Bound multipliers of `p`: `zl` for lower, `zu` for upper bounds (zero where absent).
struct Duals {
    y: Vec<f64>,
    zl: Vec<f64>,
    zu: Vec<f64>,
}

/// Derivatives at the current point.
struct Derivs {
    grad: Vec<f64>,
    /// Jacobian, dense row-major `m × n`.
    jac: Vec<f64>,
}

/// Solves `nlp` from `x0` by the dense interior-point method.
pub(super) fn solve_dense(
    nlp: &dyn Nlp,
    x0: &[f64],
    settings: &SolverSettings,
    progress: &mut Option<Progress>,
) -> SolveInfo {
    let clock = std::time::Instant::now();
    let mut iterations = 0;
    let mut multipliers = Multipliers::default();
    let outcome = run(
        nlp,
        x0,
        settings,
        progress,
        &mut iterations,
        &clock,
        &mut multipliers,
    );
    let (status, x) = match outcome {
        Ok(x) => (SolveStatus::Solved, x),
        Err((status, x)) => (status, x),
    };
    let objective = nlp.objective(&x);
    SolveInfo {
        constraint_violation: violation(nlp, &x),
        status,
        x,
        objective,
        iterations,
        wall_time: clock.elapsed().as_secs_f64(),
        solver: "dense",
        multipliers,
        kkt_error: f64::NAN,
    }
}

type Outcome = Result<Vec<f64>, (SolveStatus, Vec<f64>)>;

fn run(
    nlp: &dyn Nlp,
    x0: &[f64],
    settings: &SolverSettings,
    progress: &mut Option<Progress>,
    iterations: &mut usize,
    clock: &std::time::Instant,
    multipliers: &mut Multipliers,
) -> Outcome {
    let fail = |why: String, x: &[f64]| Err((SolveStatus::Failed(why), x.to_vec()));
    let shape = match Shape::new(nlp) {
        Ok(s) => s,
        Err(e) => return fail(e, x0),
    };
    let (n, m, np) = (shape.n, shape.m, shape.np());
    // Start: x pushed inside its bounds, slacks at the constraint values pushed inside
    // theirs, bound multipliers 1, constraint multipliers 0.
    let mut p = vec![0.0; np];
    let mut c0 = vec![0.0; m];
    nlp.constraints(x0, &mut c0);
    p[..n].copy_from_slice(x0);
    for (slack, c) in shape.slack.iter().zip(&c0) {
        if let Some(j) = *slack {
            p[j] = *c;
        }
    }
    for (j, v) in p.iter_mut().enumerate() {
        let (l, u) = (shape.lo[j], shape.hi[j]);
        let width = u - l;
        let pl = if l.is_finite() {
            (BOUND_PUSH * l.abs().max(1.0)).min(BOUND_PUSH * width)
        } else {
            0.0
        };
        let pu = if u.is_finite() {
            (BOUND_PUSH * u.abs().max(1.0)).min(BOUND_PUSH * width)
        } else {
            0.0
        };
        *v = v.max(l + pl).min(u - pu);
    }
    let mut mu = settings.mu_init.unwrap_or(0.1);
    let Some(mut pt) = shape.point(nlp, p, mu) else {
        return fail(
            "the objective or constraints are not finite at the start".into(),
            x0,
        );
    };
    let mut duals = Duals {
        y: vec![0.0; m],
        zl: shape
            .lo
            .iter()
            .map(|l| if l.is_finite() { 1.0 } else { 0.0 })
            .collect(),
        zu: shape
            .hi
            .iter()
            .map(|u| if u.is_finite() { 1.0 } else { 0.0 })
            .collect(),
    };
    let theta_max = 1e4 * pt.theta.max(1.0);
    let theta_min = 1e-4 * pt.theta.max(1.0);
    let mut filter: Vec<(f64, f64)> = Vec::new();
    let mut last_delta_w = 0.0;
    let mut last_alpha = 0.0;
    let mut hess = vec![0.0; shape.hess.len()];
    let mut jac_values = vec![0.0; shape.jac.len()];
    loop {
        let x = &pt.p[..n];
        let mut der = Derivs {
            grad: vec![0.0; n],
            jac: vec![0.0; m * n],
        };
        nlp.gradient(x, &mut der.grad);
        nlp.jacobian_values(x, &mut jac_values);
        if !finite(&der.grad) || !finite(&jac_values) {
            return fail("derivatives not finite".into(), x);
        }
        for (&(r, col), v) in shape.jac.iter().zip(&jac_values) {
            der.jac[r * n + col] += v;
        }
        // The multipliers of this iterate, in the original program's terms (those of
        // the slacks are the constraints').
        *multipliers = Multipliers {
            constraints: duals.y.clone(),
            lower: duals.zl[..n].to_vec(),
            upper: duals.zu[..n].to_vec(),
        };
        // Optimality errors, overall and for the current barrier problem.
        let err = |mu: f64| optimality_error(&shape, &pt, &duals, &der, mu);
        let (e0, dual_inf) = err(0.0);
        let it = Iteration {
            iter: *iterations,
            objective: pt.f,
            primal_infeasibility: pt.d.iter().fold(0.0, |a: f64, v| a.max(v.abs())),
            dual_infeasibility: dual_inf,
            mu,
        };
        if settings.print_level > 0 {
            eprintln!(
                "dense ip {:4} f {:+.8e} inf_pr {:.2e} inf_du {:.2e} mu {:.1e} alpha {:.2e} delta_w {:.1e}",
                it.iter,
                it.objective,
                it.primal_infeasibility,
                it.dual_infeasibility,
                mu,
                last_alpha,
                last_delta_w
            );
        }
        if let Some(prog) = progress.as_mut() {
            prog(&it);
        }
        if e0 <= settings.tol && violation(nlp, x) <= settings.constraint_tol {
            return Ok(x.to_vec());
        }
        if *iterations >= settings.max_iterations {
            return Err((SolveStatus::MaxIterations, x.to_vec()));
        }
        if clock.elapsed().as_secs_f64() > settings.max_wall_time {
            return Err((SolveStatus::MaxTime, x.to_vec()));
        }
        if crate::limits::interrupted() {
            return Err((SolveStatus::Failed("interrupted".into()), x.to_vec()));
        }
        let floor = settings.tol / 10.0;
        let mut decreased = false;
        while mu > floor && err(mu).0 <= KAPPA_EPS * mu {
            mu = floor.max((KAPPA_MU * mu).min(mu.powf(THETA_MU)));
            decreased = true;
        }
        if decreased {
            filter.clear();
            // The same point with the new barrier term (finite: it was interior).
            match shape.point(nlp, pt.p.clone(), mu) {
                Some(p) => pt = p,
                None => return fail("barrier not finite".into(), x_of(&pt, n)),
            }
        }
        *iterations += 1;
        nlp.hessian_values(x_of(&pt, n), 1.0, &duals.y, &mut hess);
        if !finite(&hess) {
            return fail("Hessian not finite".into(), x_of(&pt, n));
        }
        let sys = Newton::new(&shape, &pt, &duals, &der, &hess, mu);
        let Some((step, delta_w)) = sys.solve(&shape, last_delta_w, &pt.d, mu) else {
            return fail("inertia correction failed".into(), x_of(&pt, n));
        };
        if delta_w > 0.0 {
            last_delta_w = delta_w;
        }
        let tau = (1.0 - mu).max(0.99);
        let alpha_max = boundary_step(&shape.lo, &shape.hi, &pt.p, &step.dp, tau);
        // Filter line search.
        let gd: f64 = sys.barrier_grad.iter().zip(&step.dp).map(|(g, d)| g * d).sum();
        let alpha_min = alpha_min(gd, pt.theta, theta_min);
        let tiny = step
            .dp
            .iter()
            .zip(&pt.p)
            .all(|(d, p)| d.abs() <= 10.0 * f64::EPSILON * (1.0 + p.abs()));
        let mut alpha = alpha_max;
        let mut accepted: Option<(Point, f64)> = None;
        let mut first = true;
        while alpha >= alpha_min || tiny {
            let trial_p: Vec<f64> = pt.p.iter().zip(&step.dp).map(|(p, d)| p + alpha * d).collect();
            let trial = shape.point(nlp, trial_p, mu);
            if let Some(t) = trial {
                if tiny {
                    accepted = Some((t, alpha));
                    break;
                }
                match acceptance(&pt, &t, gd, alpha, theta_min, theta_max, &filter) {
                    Some(augment) => {
                        accepted = Some((t, alpha));
                        if augment {
                            filter.push(filter_entry(&pt));
                        }
                        break;
                    }
                    None if first && t.theta >= pt.theta => {
                        // Second-order correction: one more Newton solve with the
                        // constraint residual of the trial point.
                        if let Some((t2, a2, augment)) = second_order(
                            nlp,
                            &shape,
                            &sys,
                            &pt,
                            &t,
                            alpha,
                            tau,
                            (gd, theta_min, theta_max, &filter),
                            mu,
                        ) {
                            if augment {
                                filter.push(filter_entry(&pt));
                            }
                            accepted = Some((t2, a2));
                            break;
                        }
                    }
                    None => {}
                }
            }
            first = false;
            alpha *= 0.5;
            if tiny {
                break;
            }
        }
        let Some((trial, alpha)) = accepted else {
            return fail("line search found no acceptable step".into(), x_of(&pt, n));
        };
        last_alpha = alpha;
        // Multipliers: y by the primal step, bound multipliers by their own, then kept
        // within a factor κ_Σ of μ / gap.
        let alpha_z = boundary_dual(&duals, &step, tau);
        for k in 0..m {
            duals.y[k] += alpha * step.dy[k];
        }
        for j in 0..np {
            let p = trial.p[j];
            if shape.lo[j].is_finite() {
                let gap = p - shape.lo[j];
                duals.zl[j] = clamp_dual(duals.zl[j] + alpha_z * step.dzl[j], mu, gap);
            }
            if shape.hi[j].is_finite() {
                let gap = shape.hi[j] - p;
                duals.zu[j] = clamp_dual(duals.zu[j] + alpha_z * step.dzu[j], mu, gap);
            }
        }
        pt = trial;
    }
}

fn x_of(pt: &Point, n: usize) -> &[f64] {
    &pt.p[..n]
}

/// The smallest step the line search tries before it gives up (Wächter and Biegler's
/// eq. (23)): `γ_α` times the least of `γ_θ`, `γ_φ θ / -∇φᵀd` and, near feasibility
/// (`θ <= θ_min`), the switching condition's `δ θ^s_θ / (-∇φᵀd)^s_φ`; `γ_α γ_θ` when
/// the step does not descend.
fn alpha_min(gd: f64, theta: f64, theta_min: f64) -> f64 {
    if gd < 0.0 {
        let base = GAMMA_THETA.min(GAMMA_PHI * theta / -gd);
        if theta <= theta_min {
            GAMMA_ALPHA * base.min(DELTA * theta.powf(S_THETA) / (-gd).powf(S_PHI))
        } else {
            GAMMA_ALPHA * base
        }
    } else {
        GAMMA_ALPHA * GAMMA_THETA
    }
}

/// A bound multiplier kept within a factor `κ_Σ` of the barrier's `μ / gap` (eq. (16)),
/// so that the primal-dual Hessian `Σ` never strays far from the primal barrier's.
fn clamp_dual(z: f64, mu: f64, gap: f64) -> f64 {
    z.clamp(mu / (KAPPA_SIGMA * gap), KAPPA_SIGMA * mu / gap)
}

/// The filter's entry for the current point (eq. (22)): the pair it must beat by a
/// margin, `((1 - γ_θ) θ, φ - γ_φ θ)`, so that later points improve on it by a
/// sufficient amount, not by rounding.
fn filter_entry(pt: &Point) -> (f64, f64) {
    ((1.0 - GAMMA_THETA) * pt.theta, pt.phi - GAMMA_PHI * pt.theta)
}

/// Filter acceptance of a trial point: `Some(augment)` when accepted (augment the filter
/// unless it was an Armijo step of the objective), `None` when rejected.
fn acceptance(
    cur: &Point,
    t: &Point,
    gd: f64,
    alpha: f64,
    theta_min: f64,
    theta_max: f64,
    filter: &[(f64, f64)],
) -> Option<bool> {
    if t.theta > theta_max {
        return None;
    }
    if filter.iter().any(|&(th, ph)| t.theta >= th && t.phi >= ph) {
        return None;
    }
    let switching = gd < 0.0 && alpha * (-gd).powf(S_PHI) > DELTA * cur.theta.powf(S_THETA);
    let slack = 10.0 * f64::EPSILON * cur.phi.abs();
    if switching && cur.theta <= theta_min {
        return (t.phi - slack <= cur.phi + ETA_PHI * alpha * gd).then_some(false);
    }
    let ok = t.theta <= (1.0 - GAMMA_THETA) * cur.theta || t.phi - slack <= cur.phi - GAMMA_PHI * cur.theta;
    ok.then_some(true)
}

/// A second-order corrected trial: the same matrix, the constraint residual replaced by
/// `α d(current) + d(trial)`, the step cut to the boundary rule and tested once more.
#[allow(clippy::too_many_arguments)]
fn second_order(
    nlp: &dyn Nlp,
    shape: &Shape,
    sys: &Newton,
    cur: &Point,
    trial: &Point,
    alpha: f64,
    tau: f64,
    (gd, theta_min, theta_max, filter): (f64, f64, f64, &[(f64, f64)]),
    mu: f64,
) -> Option<(Point, f64, bool)> {
    let d: Vec<f64> = cur.d.iter().zip(&trial.d).map(|(a, b)| alpha * a + b).collect();
    let soc = sys.resolve(shape, &d)?;
    let a = boundary_step(&shape.lo, &shape.hi, &cur.p, &soc.dp, tau);
    let p: Vec<f64> = cur.p.iter().zip(&soc.dp).map(|(p, d)| p + a * d).collect();
    let t = shape.point(nlp, p, mu)?;
    acceptance(cur, &t, gd, alpha, theta_min, theta_max, filter).map(|aug| (t, a.min(alpha), aug))
}

/// `(E_μ, unscaled dual infeasibility)`: the scaled optimality error of the barrier
/// problem with parameter `μ` (`μ = 0`: of the program itself).
fn optimality_error(shape: &Shape, pt: &Point, duals: &Duals, der: &Derivs, mu: f64) -> (f64, f64) {
    let (n, m, np) = (shape.n, shape.m, shape.np());
    let mut dual = 0.0f64;
    let mut grad_l = vec![0.0; np];
    grad_l[..n].copy_from_slice(&der.grad);
    for k in 0..m {
        let y = duals.y[k];
        if y != 0.0 {
            for (g, j) in grad_l[..n].iter_mut().zip(&der.jac[k * n..(k + 1) * n]) {
                *g += y * j;
            }
        }
        if let Some(j) = shape.slack[k] {
            grad_l[j] -= y;
        }
    }
    let mut compl = 0.0f64;
    let (mut znorm, mut nz) = (0.0, 0usize);
    for (j, g) in grad_l.iter().enumerate() {
        let g = g - duals.zl[j] + duals.zu[j];
        dual = dual.max(g.abs());
        if shape.lo[j].is_finite() {
            compl = compl.max(((pt.p[j] - shape.lo[j]) * duals.zl[j] - mu).abs());
            znorm += duals.zl[j].abs();
            nz += 1;
        }
        if shape.hi[j].is_finite() {
            compl = compl.max(((shape.hi[j] - pt.p[j]) * duals.zu[j] - mu).abs());
            znorm += duals.zu[j].abs();
            nz += 1;
        }
    }
    let ynorm: f64 = duals.y.iter().map(|v| v.abs()).sum();
    let s_d = (S_MAX.max((ynorm + znorm) / (m + nz).max(1) as f64)) / S_MAX;
    let s_c = (S_MAX.max(znorm / nz.max(1) as f64)) / S_MAX;
    let primal = pt.d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    ((dual / s_d).max(primal).max(compl / s_c), dual)
}

/// A primal-dual step.
struct Step {
    dp: Vec<f64>,
    dy: Vec<f64>,
    dzl: Vec<f64>,
    dzu: Vec<f64>,
}

/// The reduced Newton system at one iterate: `[W + Σ_x, Jᵀ; J, -D]` with the slacks
/// eliminated (`D = (Σ_s)⁻¹` on inequality rows, 0 on equalities), and what is needed
/// to recover the full step.
struct Newton {
    n: usize,
    m: usize,
    /// `W` (dense, full) plus `Σ_x`; the `Σ_s` of the slacks.
    kkt: Mat<f64>,
    sigma: Vec<f64>,
    /// `∇φ_μ` over `p`.
    barrier_grad: Vec<f64>,
    /// `r_p`: `∇φ_μ + [Jᵀ y; -y_I]`.
    residual: Vec<f64>,
    gaps: Vec<(f64, f64)>,
    duals_z: Vec<(f64, f64)>,
    mu: f64,
    /// The factorisation used for the last step (reused by the second-order correction).
    factor: std::cell::RefCell<Option<(Lblt, f64)>>,
}

impl Newton {
    fn new(shape: &Shape, pt: &Point, duals: &Duals, der: &Derivs, hess: &[f64], mu: f64) -> Self {
        let (n, m, np) = (shape.n, shape.m, shape.np());
        let mut kkt = Mat::<f64>::zeros(n + m, n + m);
        for (&(r, c), v) in shape.hess.iter().zip(hess) {
            kkt[(r.max(c), r.min(c))] += v;
        }
        for k in 0..m {
            for j in 0..n {
                kkt[(n + k, j)] = der.jac[k * n + j];
            }
        }
        let mut sigma = vec![0.0; np];
        let mut barrier_grad = vec![0.0; np];
        barrier_grad[..n].copy_from_slice(&der.grad);
        let mut gaps = vec![(f64::INFINITY, f64::INFINITY); np];
        let mut duals_z = vec![(0.0, 0.0); np];
        for j in 0..np {
            let (gl, gu) = (pt.p[j] - shape.lo[j], shape.hi[j] - pt.p[j]);
            gaps[j] = (gl, gu);
            duals_z[j] = (duals.zl[j], duals.zu[j]);
            if gl.is_finite() {
                sigma[j] += duals.zl[j] / gl;
                barrier_grad[j] -= mu / gl;
            }
            if gu.is_finite() {
                sigma[j] += duals.zu[j] / gu;
                barrier_grad[j] += mu / gu;
            }
        }
        let mut residual = barrier_grad.clone();
        for k in 0..m {
            let y = duals.y[k];
            for (r, j) in residual[..n].iter_mut().zip(&der.jac[k * n..(k + 1) * n]) {
                *r += y * j;
            }
            if let Some(j) = shape.slack[k] {
                residual[j] -= y;
            }
        }
        Self {
            n,
            m,
            kkt,
            sigma,
            barrier_grad,
            residual,
            gaps,
            duals_z,
            mu,
            factor: std::cell::RefCell::new(None),
        }
    }

    /// Factors with regularisation `δ_w` on the primal and `δ_c` on the dual block.
    fn factor(&self, shape: &Shape, delta_w: f64, delta_c: f64) -> (Lblt, Inertia) {
        let (n, m) = (self.n, self.m);
        let mut k = self.kkt.clone();
        for j in 0..n {
            k[(j, j)] += self.sigma[j] + delta_w;
        }
        for r in 0..m {
            let d = match shape.slack[r] {
                Some(j) => 1.0 / (self.sigma[j] + delta_w),
                None => 0.0,
            };
            k[(n + r, n + r)] = -(d + delta_c);
        }
        let lblt = Lblt::new(k);
        let inertia = lblt.inertia();
        (lblt, inertia)
    }

    /// The inertia-corrected step and the `δ_w` it needed.
    fn solve(&self, shape: &Shape, last_delta_w: f64, d: &[f64], mu: f64) -> Option<(Step, f64)> {
        let (n, m) = (self.n, self.m);
        let want = Inertia {
            positive: n,
            negative: m,
            zero: 0,
        };
        // Regularisation does not move the solution, only the step: after an iteration
        // that needed `δ_w > 0`, the smaller `δ_w / 3` is tried first rather than 0
        // (which would cost a second factorisation most times), until it is small.
        let mut delta_c = 0.0;
        let mut delta_w = first_delta_w(last_delta_w);
        let (mut lblt, mut inertia) = self.factor(shape, delta_w, 0.0);
        if inertia.zero > 0 {
            delta_c = 1e-8 * mu.powf(0.25);
            (lblt, inertia) = self.factor(shape, delta_w, delta_c);
        }
        if inertia != want {
            let grow;
            (delta_w, grow) = corrected_delta_w(delta_w, last_delta_w);
            loop {
                (lblt, inertia) = self.factor(shape, delta_w, delta_c);
                if inertia == want {
                    break;
                }
                if inertia.negative < m && inertia.positive >= n {
                    // The dual block is short of negative pivots: its entries are tiny
                    // against the primal block's (a degenerate active constraint beside
                    // an active bound). δ_w cannot help there; δ_c can.
                    delta_c = (10.0 * delta_c).max(1e-8 * mu.powf(0.25));
                    if delta_c > 1.0 {
                        return None;
                    }
                    continue;
                }
                delta_w *= grow;
                if delta_w > 1e40 {
                    return None;
                }
            }
        }
        *self.factor.borrow_mut() = Some((lblt, delta_w));
        self.resolve(shape, d).map(|s| (s, delta_w))
    }

    /// The step for constraint residual `d` with the last factorisation.
    fn resolve(&self, shape: &Shape, d: &[f64]) -> Option<Step> {
        let (n, m) = (self.n, self.m);
        let guard = self.factor.borrow();
        let (lblt, delta_w) = guard.as_ref()?;
        let mut rhs = Mat::<f64>::zeros(n + m, 1);
        for j in 0..n {
            rhs[(j, 0)] = -self.residual[j];
        }
        for r in 0..m {
            rhs[(n + r, 0)] = -match shape.slack[r] {
                Some(j) => d[r] + self.residual[j] / (self.sigma[j] + delta_w),
                None => d[r],
            };
        }
        lblt.solve_in_place(rhs.as_mut());
        let np = shape.np();
        let mut dp = vec![0.0; np];
        for j in 0..n {
            dp[j] = rhs[(j, 0)];
        }
        let dy: Vec<f64> = (0..m).map(|r| rhs[(n + r, 0)]).collect();
        for (slack, dy) in shape.slack.iter().zip(&dy) {
            if let Some(j) = *slack {
                dp[j] = (dy - self.residual[j]) / (self.sigma[j] + delta_w);
            }
        }
        if !finite(&dp) || !finite(&dy) {
            return None;
        }
        let mut dzl = vec![0.0; np];
        let mut dzu = vec![0.0; np];
        for j in 0..np {
            let ((gl, gu), (zl, zu)) = (self.gaps[j], self.duals_z[j]);
            if gl.is_finite() {
                dzl[j] = self.mu / gl - zl - zl / gl * dp[j];
            }
            if gu.is_finite() {
                dzu[j] = self.mu / gu - zu + zu / gu * dp[j];
            }
        }
        Some(Step { dp, dy, dzl, dzu })
    }
}

/// The first `δ_w` an iteration tries: a third of the last one that was needed while
/// that is above 1e-8 (a problem that needed regularisation usually needs it again,
/// and trying 0 first would cost a second factorisation most times), else none.
fn first_delta_w(last_delta_w: f64) -> f64 {
    if last_delta_w > 1e-8 {
        last_delta_w / 3.0
    } else {
        0.0
    }
}

/// The first corrected `δ_w` when the first try had the wrong inertia, and the factor
/// it then grows by (Wächter and Biegler's inertia correction, steps IC-3 and IC-4):
/// 1e-4 growing 100-fold when no iteration has needed any yet, else from a third of
/// the last one (8 times what was just tried, when that was not 0) growing 8-fold.
fn corrected_delta_w(tried: f64, last_delta_w: f64) -> (f64, f64) {
    if tried > 0.0 {
        (8.0 * tried, 8.0)
    } else if last_delta_w == 0.0 {
        (1e-4, 100.0)
    } else {
        ((last_delta_w / 3.0).max(1e-20), 8.0)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Inertia {
    positive: usize,
    negative: usize,
    zero: usize,
}

/// A Bunch-Kaufman factorisation `P A Pᵀ = L B Lᵀ` of a symmetric matrix (lower
/// triangle given), in place: `L` below the diagonal, `B`'s diagonal on it and its
/// subdiagonal apart. faer's sequential kernel with partial pivoting and blocks of 16,
/// which for matrices of this size is about 40 % faster than its defaults.
struct Lblt {
    a: Mat<f64>,
    sub: Diag<f64>,
    perm: Vec<usize>,
    inverse: Vec<usize>,
}

impl Lblt {
    fn params() -> lblt::factor::LbltParams {
        let mut params = <lblt::factor::LbltParams as faer::Auto<f64>>::auto();
        params.pivoting = lblt::factor::PivotingStrategy::Partial;
        params.block_size = 16;
        params
    }

    fn new(mut a: Mat<f64>) -> Self {
        let n = a.nrows();
        let mut sub = Diag::<f64>::zeros(n);
        let (mut perm, mut inverse) = (vec![0usize; n], vec![0usize; n]);
        let scratch =
            lblt::factor::cholesky_in_place_scratch::<usize, f64>(n, Par::Seq, Self::params().into());
        let mut mem = MemBuffer::new(scratch);
        lblt::factor::cholesky_in_place(
            a.as_mut(),
            sub.as_mut(),
            &mut perm,
            &mut inverse,
            Par::Seq,
            MemStack::new(&mut mem),
            Self::params().into(),
        );
        Self {
            a,
            sub,
            perm,
            inverse,
        }
    }

    /// Solves `A x = b` in place.
    fn solve_in_place(&self, rhs: faer::MatMut<'_, f64>) {
        let n = self.a.nrows();
        let perm = faer::perm::PermRef::new_checked(&self.perm, &self.inverse, n);
        let mut mem = MemBuffer::new(lblt::solve::solve_in_place_scratch::<usize, f64>(
            n,
            rhs.ncols(),
            Par::Seq,
        ));
        lblt::solve::solve_in_place_with_conj(
            self.a.as_ref(),
            self.a.diagonal(),
            self.sub.as_ref(),
            faer::Conj::No,
            perm,
            rhs,
            Par::Seq,
            MemStack::new(&mut mem),
        );
    }

    /// Inertia of `A` (that of `B`) from the 1×1 and 2×2 blocks of `B`.
    fn inertia(&self) -> Inertia {
        let (diag, sub) = (self.a.diagonal(), self.sub.as_ref());
        let size = diag.dim();
        let scale = (0..size).fold(0.0f64, |a, k| a.max(diag[k].abs()).max(sub[k].abs()));
        let tiny = 1e3 * f64::EPSILON * scale.max(1e-300);
        let mut out = Inertia {
            positive: 0,
            negative: 0,
            zero: 0,
        };
        let mut k = 0;
        while k < size {
            if sub[k] != 0.0 && k + 1 < size {
                // A 2x2 block's eigenvalues: of opposite signs when its determinant is
                // negative, else both of its diagonal's sign. (Unblocked Bunch-Kaufman
                // only takes blocks of negative determinant; faer's blocked kernel, on
                // matrices above its block size, also leaves ones with two negative
                // eigenvalues.)
                let det = diag[k] * diag[k + 1] - sub[k] * sub[k];
                if det < 0.0 {
                    out.positive += 1;
                    out.negative += 1;
                } else if det > 0.0 && diag[k] > 0.0 {
                    out.positive += 2;
                } else if det > 0.0 {
                    out.negative += 2;
                } else {
                    out.zero += 2;
                }
                k += 2;
            } else {
                let v = diag[k];
                if v.abs() <= tiny || !v.is_finite() {
                    out.zero += 1;
                } else if v > 0.0 {
                    out.positive += 1;
                } else {
                    out.negative += 1;
                }
                k += 1;
            }
        }
        out
    }
}

/// Largest `α ∈ (0, 1]` keeping `p + α dp` at least `1 - τ` of its gaps from the bounds.
fn boundary_step(lo: &[f64], hi: &[f64], p: &[f64], dp: &[f64], tau: f64) -> f64 {
    let mut a = 1.0f64;
    for j in 0..p.len() {
        if dp[j] < 0.0 && lo[j].is_finite() {
            a = a.min(-tau * (p[j] - lo[j]) / dp[j]);
        }
        if dp[j] > 0.0 && hi[j].is_finite() {
            a = a.min(tau * (hi[j] - p[j]) / dp[j]);
        }
    }
    a
}

/// The boundary rule for the bound multipliers (kept positive).
fn boundary_dual(duals: &Duals, step: &Step, tau: f64) -> f64 {
    let mut a = 1.0f64;
    for (z, dz) in duals
        .zl
        .iter()
        .zip(&step.dzl)
        .chain(duals.zu.iter().zip(&step.dzu))
    {
        if *dz < 0.0 && *z > 0.0 {
            a = a.min(-tau * z / dz);
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inertia read from the factorisation's blocks equals the eigenvalues' signs on
    /// seeded symmetric matrices of 2 to 69 rows (below and above the kernel's block of
    /// 16): dense random ones, KKT matrices `[H J^T; J -D]` whose small diagonal makes
    /// the factorisation take 2x2 pivots, and singular ones (a repeated row), whose zero
    /// eigenvalue is found; each with its negative. Blocks of negative determinant, and
    /// of positive determinant with either sign, all occur.
    #[test]
    fn the_inertia_is_the_eigenvalues_signs() {
        let mut rng = crate::math::SplitMix64(7);
        let (mut mixed, mut same, mut singular) = (0, [0, 0], 0);
        for case in 0..300 {
            let (n, m) = if case % 2 == 0 {
                (2 + case % 7, case % 4)
            } else {
                (10 + case % 37, 5 + case % 23)
            };
            let size = n + m;
            let kkt = case % 3 == 1;
            let mut a = Mat::<f64>::zeros(size, size);
            for i in 0..size {
                for j in 0..=i {
                    let v = rng.symmetric();
                    a[(i, j)] = if kkt && i >= n && j >= n && i != j { 0.0 } else { v };
                    a[(j, i)] = a[(i, j)];
                }
            }
            if kkt {
                for i in n..size {
                    a[(i, i)] = -1e-3 * (1.0 + rng.unit());
                }
                for j in 0..n {
                    a[(j, j)] *= 0.01;
                }
            }
            if case % 3 == 2 {
                // Row and column `size - 1` equal to row and column 0: singular.
                for j in 0..size {
                    a[(size - 1, j)] = a[(0, j)];
                }
                for i in 0..size {
                    a[(i, size - 1)] = a[(size - 1, i)];
                }
                a[(size - 1, size - 1)] = a[(0, 0)];
                a[(0, size - 1)] = a[(0, 0)];
                a[(size - 1, 0)] = a[(0, 0)];
            }
            for a in [a.clone(), -&a] {
                let eig = a
                    .self_adjoint_eigenvalues(faer::Side::Lower)
                    .expect("eigenvalues");
                let scale = eig.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let tiny = 1e-12 * scale;
                let want = Inertia {
                    positive: eig.iter().filter(|v| **v > tiny).count(),
                    negative: eig.iter().filter(|v| **v < -tiny).count(),
                    zero: eig.iter().filter(|v| v.abs() <= tiny).count(),
                };
                let f = Lblt::new(a.clone());
                let (diag, sub) = (f.a.diagonal(), f.sub.as_ref());
                let mut k = 0;
                while k < size {
                    if sub[k] != 0.0 && k + 1 < size {
                        let det = diag[k] * diag[k + 1] - sub[k] * sub[k];
                        if det < 0.0 {
                            mixed += 1;
                        } else if diag[k] > 0.0 {
                            same[0] += 1;
                        } else {
                            same[1] += 1;
                        }
                        k += 2;
                    } else {
                        k += 1;
                    }
                }
                assert_eq!(f.inertia(), want, "case {case}: eigenvalues {eig:?}");
                singular += usize::from(want.zero > 0);
            }
        }
        println!(
            "2x2 blocks: {mixed} of mixed signs, {same:?} both positive, both negative; {singular} singular"
        );
        assert!(
            mixed > 100 && same[0] > 0 && same[1] > 0 && singular > 50,
            "{mixed} {same:?} {singular}"
        );
    }

    fn point(theta: f64, phi: f64) -> Point {
        Point {
            p: vec![],
            f: phi,
            phi,
            d: vec![],
            theta,
        }
    }

    /// The filter's acceptance (Wächter and Biegler, section 2.3): near feasibility
    /// with a step satisfying the switching condition, the Armijo test on `φ` alone
    /// decides and the filter is not augmented; otherwise a point must cut `θ` by
    /// the factor `1 - γ_θ` or `φ` by `γ_φ θ`, and is then added (its entry carrying
    /// that margin); a point the filter dominates, or beyond `θ_max`, is refused.
    #[test]
    fn the_filter_accepts_by_the_papers_rules() {
        let (theta_min, theta_max) = (1e-4, 1e4);
        // A trial judged from `cur` with the step's `gd` and `alpha`.
        let judge = |cur: &Point, trial: Point, gd: f64, alpha: f64, filter: &[(f64, f64)]| {
            acceptance(cur, &trial, gd, alpha, theta_min, theta_max, filter)
        };
        // Switching: gd = -1, alpha = 1, theta = 1e-6: 1 * 1^2.3 > 1e-6^1.1.
        let cur = point(1e-6, 5.0);
        let armijo = 5.0 - ETA_PHI;
        assert_eq!(
            judge(&cur, point(1.0, armijo - 1e-9), -1.0, 1.0, &[]),
            Some(false)
        );
        assert_eq!(judge(&cur, point(0.0, armijo + 1e-9), -1.0, 1.0, &[]), None);
        // Not switching (the step's descent too small for theta = 1e-6 at alpha 1e-3,
        // gd = -1e-3): the sufficient-decrease rule on either measure, augmenting.
        let (gd, alpha): (f64, f64) = (-1e-3, 1e-3);
        assert!(alpha * (-gd).powf(S_PHI) < DELTA * cur.theta.powf(S_THETA));
        let cut = (1.0 - GAMMA_THETA) * cur.theta;
        assert_eq!(
            judge(&cur, point(cut * (1.0 - 1e-9), 9.0), gd, alpha, &[]),
            Some(true)
        );
        assert_eq!(judge(&cur, point(cut * (1.0 + 1e-9), 9.0), gd, alpha, &[]), None);
        let drop = cur.phi - GAMMA_PHI * cur.theta;
        assert_eq!(judge(&cur, point(2e-6, drop - 1e-9), gd, alpha, &[]), Some(true));
        // Within the rounding allowance of 10 ulps of |φ| above that decrease: accepted.
        let ulps = |k: f64| drop + k * f64::EPSILON * cur.phi.abs();
        assert_eq!(judge(&cur, point(2e-6, ulps(5.0)), gd, alpha, &[]), Some(true));
        assert_eq!(judge(&cur, point(2e-6, ulps(20.0)), gd, alpha, &[]), None);
        // Far from feasibility the switching condition is not enough for Armijo.
        let far = point(1.0, 5.0);
        assert_eq!(judge(&far, point(0.5, 5.0), -1.0, 1.0, &[]), Some(true));
        // The filter's entry and what it refuses: a point no better on both counts
        // than the entry, which is the current point less its margins.
        let entry = filter_entry(&far);
        assert_eq!(entry, ((1.0 - GAMMA_THETA) * 1.0, 5.0 - GAMMA_PHI * 1.0));
        let filter = [entry];
        let inside = point(entry.0 * (1.0 + 1e-9), entry.1 + 1e-12);
        assert!(judge(&point(2.0, 6.0), inside, 1.0, 1.0, &filter).is_none());
        let beside = point(entry.0 * (1.0 - 1e-9), 7.0);
        assert!(judge(&point(2.0, 6.0), beside, 1.0, 1.0, &filter).is_some());
        assert!(judge(&far, point(2e4, 0.0), -1.0, 1.0, &[]).is_none());
    }

    /// The line search's smallest step, eq. (23), at the three regimes.
    #[test]
    fn the_smallest_step_follows_the_paper() {
        // Ascent: gamma_alpha gamma_theta.
        assert_eq!(alpha_min(1.0, 0.5, 1e-4), GAMMA_ALPHA * GAMMA_THETA);
        // Descent far from feasibility: the least of gamma_theta and gamma_phi theta / -gd.
        assert_eq!(alpha_min(-1.0, 0.5, 1e-4), GAMMA_ALPHA * (GAMMA_PHI * 0.5));
        assert_eq!(alpha_min(-1e-4, 1e4, 1e-4), GAMMA_ALPHA * GAMMA_THETA);
        // Near feasibility the switching term joins.
        let (gd, theta): (f64, f64) = (-1e6, 1e-6);
        let switching = DELTA * theta.powf(S_THETA) / (-gd).powf(S_PHI);
        assert!(switching < GAMMA_PHI * theta / -gd);
        assert_eq!(alpha_min(gd, theta, 1e-4), GAMMA_ALPHA * switching);
        assert_eq!(
            alpha_min(gd, theta, 1e-7),
            GAMMA_ALPHA * (GAMMA_PHI * theta / -gd)
        );
    }

    /// The bound multipliers stay within `κ_Σ` of `μ / gap` on both sides, untouched
    /// inside.
    #[test]
    fn the_bound_multipliers_stay_near_the_barriers() {
        let (mu, gap) = (1e-3, 0.5);
        assert_eq!(clamp_dual(1.0, mu, gap), 1.0);
        assert_eq!(clamp_dual(1e-30, mu, gap), mu / (KAPPA_SIGMA * gap));
        assert_eq!(clamp_dual(1e30, mu, gap), KAPPA_SIGMA * mu / gap);
    }

    /// The inertia correction's schedule: none first unless the last iteration needed
    /// more than 1e-8 (then a third of it); when corrected, 1e-4 growing 100-fold for
    /// a problem that needed none yet, else 8 times what was tried, or a third of the
    /// last, growing 8-fold.
    #[test]
    fn the_inertia_correction_follows_its_schedule() {
        assert_eq!(first_delta_w(0.0), 0.0);
        assert_eq!(first_delta_w(1e-9), 0.0);
        assert_eq!(first_delta_w(3e-3), 1e-3);
        assert_eq!(corrected_delta_w(0.0, 0.0), (1e-4, 100.0));
        assert_eq!(corrected_delta_w(1e-3, 3e-3), (8e-3, 8.0));
        assert_eq!(corrected_delta_w(0.0, 3e-9), (1e-9, 8.0));
        assert_eq!(corrected_delta_w(0.0, 1e-300), (1e-20, 8.0));
    }
}
