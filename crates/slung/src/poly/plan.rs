//! Minimum-derivative paths through waypoints.
//!
//! Minimise `sum_k integral |p_k^(r)(t)|^2 dt` (snap, `r = 4`, by default) over
//! piecewise polynomials of a chosen degree that pass through every waypoint, have
//! `continuity` continuous derivatives at interior waypoints, and meet any fixed
//! derivatives (rest at both ends by default). With equalities only this is the KKT
//! system `[H A^T; A 0] [c; lambda] = [0; b]`, solved directly (full-pivoting LU and
//! iterative refinement), the same matrix for every dimension; sampled bounds on any
//! derivative make it a QP for Clarabel.

use faer::Mat;
use faer::prelude::*;

use super::{PiecewisePolynomial, falling};
use crate::opt::{Cone, ConicProgram, solve_conic};

/// Most waypoints of one plan (the KKT system is banded, so the planner's own work
/// grows linearly; 10,000 waypoints factor in about a second).
pub const MAX_WAYPOINTS: usize = 10_000;
/// Highest polynomial degree (the shifted Legendre basis's coefficients reach 1e14 at
/// degree 25, beyond which the monomial form loses the digits the flat map needs).
pub const MAX_DEGREE: usize = 25;

/// What the planner minimises.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Objective {
    /// The integral of the squared derivative of this order (4 = snap).
    Derivative(usize),
    /// The paper's objective: the sum of squared coefficients of each segment's
    /// polynomial in global time `t`. Depends on where time zero is, and its constraint
    /// rows hold `t^p`, so high degrees far from `t = 0` are ill-conditioned (the planner
    /// then reports [`PlanError::IllPosed`] with the residual). For comparison only.
    GlobalCoefficients,
}

/// A derivative fixed at a waypoint (order 1 or more; order 0 is the waypoint itself).
/// At an interior waypoint it applies to the segment that starts there (and, through
/// continuity, to the one that ends there when `order <= continuity`).
#[derive(Clone, Debug, PartialEq)]
pub struct FixedDerivative {
    /// Waypoint index.
    pub waypoint: usize,
    /// Derivative order (`>= 1`).
    pub order: usize,
    /// The value, one per dimension.
    pub value: Vec<f64>,
}

/// Bounds `lower <= p^(order)(t) <= upper` (per dimension; infinite entries are absent)
/// at `samples` evenly spaced times in every segment, ends included.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledBound {
    /// Derivative order (0 = position corridor, 1 = velocity, ...).
    pub order: usize,
    /// Lower bound per dimension.
    pub lower: Vec<f64>,
    /// Upper bound per dimension.
    pub upper: Vec<f64>,
    /// Sample times per segment (at least 2).
    pub samples: usize,
}

/// Settings of [`plan`].
#[derive(Clone, Debug, PartialEq)]
pub struct PlanSettings {
    /// Polynomial degree of every segment. Default 13: rest-to-rest with 6 continuous
    /// derivatives needs 14 coefficients on a single segment (degree 7 cannot).
    pub degree: usize,
    /// Derivatives continuous at interior waypoints. Default 6 (the flat map needs the
    /// load path's 6th derivative).
    pub continuity: usize,
    /// The objective. Default `Derivative(4)` (minimum snap).
    pub objective: Objective,
    /// Fix derivatives `1 ..= continuity` to zero at the first and last waypoint (rest to
    /// rest) unless `fixed` sets them. Default true.
    pub rest_ends: bool,
    /// Further fixed derivatives.
    pub fixed: Vec<FixedDerivative>,
    /// Sampled inequality bounds (solved as a QP with Clarabel when present).
    pub bounds: Vec<SampledBound>,
}

impl Default for PlanSettings {
    fn default() -> Self {
        Self {
            degree: 13,
            continuity: 6,
            objective: Objective::Derivative(4),
            rest_ends: true,
            fixed: Vec::new(),
            bounds: Vec::new(),
        }
    }
}

/// Why a plan was refused or failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlanError {
    /// Waypoints, times or settings that cannot describe a plan.
    #[error("plan: {0}")]
    Input(String),
    /// More constraints than coefficients.
    #[error(
        "plan: degree {degree} gives {unknowns} coefficients for {constraints} constraints; use degree {needed} or more"
    )]
    DegreeTooLow {
        /// The degree asked for.
        degree: usize,
        /// Coefficients per dimension.
        unknowns: usize,
        /// Equality constraints per dimension.
        constraints: usize,
        /// The smallest degree with enough coefficients.
        needed: usize,
    },
    /// The constraints contradict each other or leave the objective without a unique
    /// minimum.
    #[error("plan: the constraints are contradictory or leave the path undetermined ({0})")]
    IllPosed(String),
    /// The QP with bounds has no solution (or Clarabel failed).
    #[error("plan: the bounds cannot be met ({0})")]
    Infeasible(String),
}

/// Checks knot times: at least two, finite, strictly increasing.
pub(crate) fn check_times(times: &[f64]) -> Result<(), PlanError> {
    if times.len() < 2 {
        return Err(PlanError::Input(format!(
            "at least two waypoints are needed, got {}",
            times.len()
        )));
    }
    if let Some(i) = (0..times.len()).find(|&i| !times[i].is_finite() || (i > 0 && times[i] <= times[i - 1]))
    {
        return Err(PlanError::Input(format!(
            "waypoint times must be finite and strictly increasing; waypoint {i} has t = {} after {}",
            crate::numfmt::Num(times[i]),
            crate::numfmt::Num(if i > 0 { times[i - 1] } else { f64::NAN })
        )));
    }
    Ok(())
}

/// One equality row: coefficients on the unknowns, and the right-hand side per dimension.
struct Row {
    entries: Vec<(usize, f64)>,
    rhs: Vec<f64>,
}

/// The row of `p_k^(r)(s) * h_k^r / r!` (derivative scaled to be of order one).
fn derivative_row(k: usize, s: f64, r: usize, degree: usize) -> Vec<(usize, f64)> {
    let m = degree + 1;
    let rf = falling(r, r);
    (r..=degree)
        .map(|j| (k * m + j, falling(j, r) * s.powi((j - r) as i32) / rf))
        .collect()
}

/// Plans a path through `values[k]` at `times[k]` (every waypoint has the same dimension).
///
/// ```
/// use slung::poly::{plan, PlanSettings};
/// // Rest to rest from 0 to 1 in 2 s: minimum snap, 6 continuous derivatives.
/// let p = plan(&[0.0, 2.0], &[vec![0.0], vec![1.0]], &PlanSettings::default()).unwrap();
/// assert!((p.value(1.0)[0] - 0.5).abs() < 1e-9); // symmetric
/// assert!(p.derivative(2.0, 3)[0].abs() < 1e-9); // at rest at the end
/// ```
///
/// Errors: fewer than two waypoints, times not increasing, values of mixed dimension or
/// not finite, fixed derivatives that repeat with different values or exceed the degree,
/// too low a degree, a singular KKT system, infeasible bounds.
pub fn plan(
    times: &[f64],
    values: &[Vec<f64>],
    settings: &PlanSettings,
) -> Result<PiecewisePolynomial, PlanError> {
    // The paper's objective puts powers of global time in the constraint rows, so its
    // KKT matrix spans too many orders of magnitude for partial pivoting: full pivoting
    // on the dense matrix (bounded to MAX_GLOBAL_WAYPOINTS).
    let kkt = match settings.objective {
        Objective::Derivative(_) => Kkt::Banded,
        Objective::GlobalCoefficients => {
            if times.len() > MAX_GLOBAL_WAYPOINTS {
                return Err(PlanError::Input(format!(
                    "{} waypoints; the paper's objective is solved densely and takes at most {MAX_GLOBAL_WAYPOINTS} (minimum snap takes {MAX_WAYPOINTS})",
                    times.len()
                )));
            }
            Kkt::Dense
        }
    };
    plan_with(times, values, settings, kkt)
}

/// Most waypoints of a plan with the paper's objective (a dense KKT system of about
/// 2,000 rows, a quarter of a second).
pub const MAX_GLOBAL_WAYPOINTS: usize = 60;

/// [`plan`] with the KKT system factored as `kkt` says (the dense factorisation is the
/// reference the banded one is tested against).
fn plan_with(
    times: &[f64],
    values: &[Vec<f64>],
    settings: &PlanSettings,
    kkt: Kkt,
) -> Result<PiecewisePolynomial, PlanError> {
    check_times(times)?;
    if values.len() != times.len() {
        return Err(PlanError::Input(format!(
            "{} waypoint times but {} waypoint values",
            times.len(),
            values.len()
        )));
    }
    let dim = values[0].len();
    if dim == 0 {
        return Err(PlanError::Input("waypoint values are empty".into()));
    }
    if let Some(k) = values
        .iter()
        .position(|v| v.len() != dim || v.iter().any(|x| !x.is_finite()))
    {
        return Err(PlanError::Input(format!(
            "waypoint {k}: expected {dim} finite values, got {:?}",
            values[k]
        )));
    }
    let degree = settings.degree;
    if times.len() > MAX_WAYPOINTS {
        return Err(PlanError::Input(format!(
            "{} waypoints; at most {MAX_WAYPOINTS} are supported in one plan",
            times.len()
        )));
    }
    if degree > MAX_DEGREE {
        return Err(PlanError::Input(format!(
            "degree {degree}; at most {MAX_DEGREE} is supported (the basis loses precision beyond it; 13 gives 6 continuous derivatives)"
        )));
    }
    if let Objective::Derivative(r) = settings.objective
        && (r == 0 || r > degree)
    {
        return Err(PlanError::Input(format!(
            "objective: derivative order {r} must be between 1 and the degree {degree}"
        )));
    }
    let segs = times.len() - 1;
    let m = degree + 1;
    let unknowns = segs * m;
    let fixed = fixed_derivatives(times.len(), dim, settings)?;

    // Equality rows: values at both ends of every segment, continuity, fixed derivatives.
    let mut rows = Vec::new();
    for k in 0..segs {
        rows.push(Row {
            entries: vec![(k * m, 1.0)],
            rhs: values[k].clone(),
        });
        rows.push(Row {
            entries: (0..m).map(|j| (k * m + j, 1.0)).collect(),
            rhs: values[k + 1].clone(),
        });
    }
    for k in 1..segs {
        let (ha, hb) = (times[k] - times[k - 1], times[k + 1] - times[k]);
        let h = ha.min(hb);
        for r in 1..=settings.continuity.min(degree) {
            // p_{k-1}^(r)(t_k) - p_k^(r)(t_k) = 0, scaled by h^r / r!.
            let mut entries: Vec<(usize, f64)> = derivative_row(k - 1, 1.0, r, degree)
                .into_iter()
                .map(|(i, v)| (i, v * (h / ha).powi(r as i32)))
                .collect();
            entries.extend(
                derivative_row(k, 0.0, r, degree)
                    .into_iter()
                    .map(|(i, v)| (i, -v * (h / hb).powi(r as i32))),
            );
            rows.push(Row {
                entries,
                rhs: vec![0.0; dim],
            });
        }
    }
    for f in &fixed {
        let (k, s) = if f.waypoint < segs {
            (f.waypoint, 0.0)
        } else {
            (segs - 1, 1.0)
        };
        let h = times[k + 1] - times[k];
        let scale = h.powi(f.order as i32) / falling(f.order, f.order);
        rows.push(Row {
            entries: derivative_row(k, s, f.order, degree),
            rhs: f.value.iter().map(|v| v * scale).collect(),
        });
    }
    if rows.len() > unknowns {
        return Err(PlanError::DegreeTooLow {
            degree,
            unknowns,
            constraints: rows.len(),
            needed: rows.len().div_ceil(segs) - 1,
        });
    }

    // Solve in a well-conditioned basis (see `Basis`), then map back to monomials.
    let basis = Basis::new(times, degree, settings.objective);
    let hessian = objective_hessian(times, &basis);
    let rows: Vec<Row> = rows
        .into_iter()
        .map(|r| Row {
            entries: basis.transform(&r.entries),
            rhs: r.rhs,
        })
        .collect();
    let z = if settings.bounds.is_empty() {
        solve_kkt(&hessian, &rows, unknowns, dim, kkt)?
    } else {
        solve_bounded(times, &hessian, &rows, &basis, unknowns, dim, settings)?
    };
    let coeffs: Vec<Vec<f64>> = z.iter().map(|z| basis.monomials(z)).collect();
    // Re-order from per-dimension columns to the polynomial's layout.
    let mut out = vec![0.0; segs * dim * m];
    for k in 0..segs {
        for d in 0..dim {
            for j in 0..m {
                out[(k * dim + d) * m + j] = coeffs[d][k * m + j];
            }
        }
    }
    PiecewisePolynomial::new(times.to_vec(), degree, dim, out)
}

/// The fixed derivatives: the user's, then rest at the ends where the user set nothing.
fn fixed_derivatives(
    count: usize,
    dim: usize,
    settings: &PlanSettings,
) -> Result<Vec<FixedDerivative>, PlanError> {
    let mut fixed: Vec<FixedDerivative> = Vec::new();
    for f in &settings.fixed {
        if f.waypoint >= count {
            return Err(PlanError::Input(format!(
                "fixed derivative: waypoint {} does not exist ({count} waypoints)",
                f.waypoint
            )));
        }
        if f.order == 0 || f.order > settings.degree {
            return Err(PlanError::Input(format!(
                "fixed derivative at waypoint {}: order {} must be between 1 and the degree {}",
                f.waypoint, f.order, settings.degree
            )));
        }
        if f.value.len() != dim || f.value.iter().any(|v| !v.is_finite()) {
            return Err(PlanError::Input(format!(
                "fixed derivative at waypoint {}: expected {dim} finite values, got {:?}",
                f.waypoint, f.value
            )));
        }
        match fixed
            .iter()
            .find(|g| g.waypoint == f.waypoint && g.order == f.order)
        {
            Some(g) if g.value != f.value => {
                return Err(PlanError::IllPosed(format!(
                    "derivative {} at waypoint {} is fixed twice, to {:?} and {:?}",
                    f.order, f.waypoint, g.value, f.value
                )));
            }
            Some(_) => {}
            None => fixed.push(f.clone()),
        }
    }
    if settings.rest_ends {
        for waypoint in [0, count - 1] {
            for order in 1..=settings.continuity.min(settings.degree) {
                if !fixed.iter().any(|g| g.waypoint == waypoint && g.order == order) {
                    fixed.push(FixedDerivative {
                        waypoint,
                        order,
                        value: vec![0.0; dim],
                    });
                }
            }
        }
    }
    Ok(fixed)
}

/// The basis the planner solves in, one matrix per segment.
///
/// For the objective `integral |p^(r)|^2` each segment is
/// `p(s) = sum_{j<r} b_j s^j + I^r(sum_k a_k L_k)(s)`, with `L_k` the orthonormal shifted
/// Legendre polynomials on `[0, 1]` and `I^r` the `r`-fold integral from 0: then
/// `p^(r) = sum_k a_k L_k` and the cost is `h^(1-2r) sum_k a_k^2`, a diagonal Hessian
/// (monomials give a Hilbert-like one, condition about 1e13 at degree 13). For the
/// paper's objective the variables are the global-time coefficients themselves, so its
/// Hessian is the identity (the ill-conditioning it has moves into the constraints).
struct Basis {
    /// Per segment: local monomial coefficients (rows, by power) of each basis
    /// function (columns).
    t: Vec<Mat<f64>>,
    /// The derivative order `r` the cost is on (0 for the paper's objective).
    r: usize,
}

impl Basis {
    fn new(times: &[f64], degree: usize, objective: Objective) -> Self {
        let m = degree + 1;
        let segs = times.len() - 1;
        match objective {
            Objective::Derivative(r) => {
                let mut t = Mat::<f64>::zeros(m, m);
                for j in 0..r {
                    t[(j, j)] = 1.0;
                }
                for k in 0..m - r {
                    // L_k = sqrt(2k+1) sum_i (-1)^(k+i) C(k,i) C(k+i,i) s^i; I^r s^i = s^(i+r) i!/(i+r)!.
                    let norm = ((2 * k + 1) as f64).sqrt();
                    for i in 0..=k {
                        let sign = if (k + i) % 2 == 0 { 1.0 } else { -1.0 };
                        let coef = sign * binomial(k, i) * binomial(k + i, i) * norm;
                        t[(i + r, r + k)] = coef / falling(i + r, r);
                    }
                }
                Self { t: vec![t; segs], r }
            }
            Objective::GlobalCoefficients => {
                // p(t0 + h s) = sum_p a_p (t0 + h s)^p: c_j = sum_p C(p, j) t0^(p-j) h^j a_p.
                let t = (0..segs)
                    .map(|k| {
                        let (t0, h) = (times[k], times[k + 1] - times[k]);
                        Mat::from_fn(m, m, |j, p| {
                            if p < j {
                                0.0
                            } else {
                                binomial(p, j) * t0.powi((p - j) as i32) * h.powi(j as i32)
                            }
                        })
                    })
                    .collect();
                Self { t, r: 0 }
            }
        }
    }

    /// A sparse row on monomial coefficients, rewritten on this basis.
    fn transform(&self, entries: &[(usize, f64)]) -> Vec<(usize, f64)> {
        let m = self.t[0].nrows();
        let mut segs: Vec<usize> = entries.iter().map(|(i, _)| i / m).collect();
        segs.dedup();
        let mut out = Vec::new();
        for k in segs {
            for col in 0..m {
                let v: f64 = entries
                    .iter()
                    .filter(|(i, _)| i / m == k)
                    .map(|&(i, v)| v * self.t[k][(i % m, col)])
                    .sum();
                if v != 0.0 {
                    out.push((k * m + col, v));
                }
            }
        }
        out
    }

    /// Monomial coefficients of every segment from basis coefficients.
    fn monomials(&self, z: &[f64]) -> Vec<f64> {
        let m = self.t[0].nrows();
        let mut c = vec![0.0; z.len()];
        for (k, t) in self.t.iter().enumerate() {
            for i in 0..m {
                c[k * m + i] = (0..m).map(|j| t[(i, j)] * z[k * m + j]).sum();
            }
        }
        c
    }
}

/// `C(n, k)`.
fn binomial(n: usize, k: usize) -> f64 {
    falling(n, k) / falling(k, k)
}

/// The objective's Hessian on the basis: diagonal, `h^(1-2r)` on the `a_k` (zero on the
/// low-order part) for `Derivative(r)`, the identity for the paper's objective; scaled
/// so its largest entry is one (the minimiser does not change).
fn objective_hessian(times: &[f64], basis: &Basis) -> Vec<Mat<f64>> {
    let m = basis.t[0].nrows();
    let r = basis.r;
    let weight = |h: f64| h.powi(1 - 2 * r as i32);
    let top = times
        .windows(2)
        .map(|w| weight(w[1] - w[0]))
        .fold(0.0f64, f64::max);
    times
        .windows(2)
        .map(|w| {
            Mat::from_fn(m, m, |i, j| {
                if i == j && i >= r {
                    weight(w[1] - w[0]) / top
                } else {
                    0.0
                }
            })
        })
        .collect()
}

/// How the KKT system is factored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kkt {
    /// Ordered segment by segment and factored as a banded matrix (partial pivoting):
    /// linear in the number of segments, and faster than the dense factorisation at
    /// every size measured (66 µs against 118 µs for 3 waypoints, 1.9 against 40 ms for
    /// 30).
    Banded,
    /// Dense with full pivoting: cubic; for the paper's ill-conditioned objective, and
    /// the reference the banded factorisation is tested against.
    Dense,
}

/// A factored KKT matrix: dense with full pivoting, or banded with partial pivoting.
enum Factor {
    Dense(faer::linalg::solvers::FullPivLu<f64>),
    /// The banded factor of the matrix reordered by `perm` (new index -> old index).
    Band {
        lu: super::band::BandLu,
        perm: Vec<usize>,
    },
}

impl Factor {
    /// Largest and smallest pivot magnitude.
    fn pivot_range(&self, size: usize) -> (f64, f64) {
        match self {
            Factor::Dense(lu) => {
                let u = lu.U();
                (0..size).fold((0.0f64, f64::INFINITY), |(a, b), i| {
                    let v = u[(i, i)].abs();
                    (a.max(v), b.min(v))
                })
            }
            Factor::Band { lu, .. } => lu.pivot_range(),
        }
    }

    /// Solves `K x = b` for one right-hand side.
    fn solve(&self, b: &[f64]) -> Vec<f64> {
        match self {
            Factor::Dense(lu) => {
                let rhs = Mat::from_fn(b.len(), 1, |i, _| b[i]);
                let x = lu.solve(&rhs);
                (0..b.len()).map(|i| x[(i, 0)]).collect()
            }
            Factor::Band { lu, perm } => {
                let mut y: Vec<f64> = perm.iter().map(|&old| b[old]).collect();
                lu.solve(&mut y);
                let mut x = vec![0.0; b.len()];
                for (new, &old) in perm.iter().enumerate() {
                    x[old] = y[new];
                }
                x
            }
        }
    }
}

/// The order that makes the KKT matrix banded: each segment's coefficients, then the
/// constraint rows whose last unknown lies in that segment.
fn band_order(rows: &[Row], segs: usize, m: usize) -> Vec<usize> {
    let unknowns = segs * m;
    let mut by_segment: Vec<Vec<usize>> = vec![Vec::new(); segs];
    for (i, row) in rows.iter().enumerate() {
        let last = row.entries.iter().map(|&(j, _)| j / m).max().unwrap_or(0);
        by_segment[last].push(unknowns + i);
    }
    let mut perm = Vec::with_capacity(unknowns + rows.len());
    for (k, own) in by_segment.iter().enumerate() {
        perm.extend(k * m..(k + 1) * m);
        perm.extend(own);
    }
    perm
}

/// Solves the equality-constrained problem for every dimension at once.
fn solve_kkt(
    hessian: &[Mat<f64>],
    rows: &[Row],
    unknowns: usize,
    dim: usize,
    kkt: Kkt,
) -> Result<Vec<Vec<f64>>, PlanError> {
    let m = hessian[0].nrows();
    let size = unknowns + rows.len();
    // The matrix as sorted, merged entries.
    let mut entries: Vec<(usize, usize, f64)> = Vec::new();
    for (k, b) in hessian.iter().enumerate() {
        for i in 0..m {
            for j in 0..m {
                if b[(i, j)] != 0.0 {
                    entries.push((k * m + i, k * m + j, b[(i, j)]));
                }
            }
        }
    }
    let mut rhs = vec![vec![0.0; size]; dim];
    for (i, row) in rows.iter().enumerate() {
        for &(j, v) in &row.entries {
            entries.push((unknowns + i, j, v));
            entries.push((j, unknowns + i, v));
        }
        for (col, v) in rhs.iter_mut().zip(&row.rhs) {
            col[unknowns + i] = *v;
        }
    }
    entries.sort_by_key(|&(i, j, _)| (i, j));
    entries.dedup_by(|b, a| {
        let same = a.0 == b.0 && a.1 == b.1;
        if same {
            a.2 += b.2;
        }
        same
    });
    // Symmetric equilibration D K D (rows and columns of unit largest entry): the
    // monomial blocks span many orders of magnitude.
    let mut big = vec![0.0f64; size];
    for &(i, _, v) in &entries {
        big[i] = big[i].max(v.abs());
    }
    let d: Vec<f64> = big
        .iter()
        .map(|&b| if b > 0.0 { 1.0 / b.sqrt() } else { 1.0 })
        .collect();
    for e in &mut entries {
        e.2 *= d[e.0] * d[e.1];
    }
    for col in &mut rhs {
        for (v, di) in col.iter_mut().zip(&d) {
            *v *= di;
        }
    }
    let factor = if kkt == Kkt::Dense {
        let mut kkt = Mat::<f64>::zeros(size, size);
        for &(i, j, v) in &entries {
            kkt[(i, j)] = v;
        }
        Factor::Dense(kkt.full_piv_lu())
    } else {
        let perm = band_order(rows, hessian.len(), m);
        let mut inverse = vec![0; size];
        for (new, &old) in perm.iter().enumerate() {
            inverse[old] = new;
        }
        let permuted: Vec<(usize, usize, f64)> = entries
            .iter()
            .map(|&(i, j, v)| (inverse[i], inverse[j], v))
            .collect();
        Factor::Band {
            lu: super::band::BandLu::new(size, &permuted),
            perm,
        }
    };
    let (big, small) = factor.pivot_range(size);
    // Numerically singular below eps; the residual check below catches the rest.
    if !(small > f64::EPSILON * big) {
        return Err(PlanError::IllPosed(format!(
            "the KKT matrix is singular (pivot ratio {:.1e}); remove repeated or conflicting constraints or add fixed derivatives",
            small / big
        )));
    }
    let residual = |b: &[f64], x: &[f64]| {
        let mut r = b.to_vec();
        for &(i, j, v) in &entries {
            r[i] -= v * x[j];
        }
        r
    };
    let mut out = Vec::with_capacity(dim);
    let mut worst = 0.0f64;
    let mut scale = 1.0f64;
    for b in &rhs {
        let mut x = factor.solve(b);
        // Two steps of iterative refinement.
        for _ in 0..2 {
            let dx = factor.solve(&residual(b, &x));
            x.iter_mut().zip(&dx).for_each(|(a, d)| *a += d);
        }
        worst = residual(b, &x).iter().fold(worst, |a, v| a.max(v.abs()));
        scale = b.iter().fold(scale, |a, v| a.max(v.abs()));
        out.push((0..unknowns).map(|i| d[i] * x[i]).collect());
    }
    // Contradictory constraints leave O(1) residuals; ill-conditioning (the paper's
    // objective) leaves about 1e-9.
    if !(worst <= 1e-8 * scale) {
        return Err(PlanError::IllPosed(format!(
            "KKT residual {worst:.1e} after refinement"
        )));
    }
    Ok(out)
}

/// Solves the problem with sampled bounds, one QP per dimension (Clarabel).
fn solve_bounded(
    times: &[f64],
    hessian: &[Mat<f64>],
    rows: &[Row],
    basis: &Basis,
    unknowns: usize,
    dim: usize,
    settings: &PlanSettings,
) -> Result<Vec<Vec<f64>>, PlanError> {
    let degree = settings.degree;
    let m = degree + 1;
    for (i, b) in settings.bounds.iter().enumerate() {
        if b.samples < 2 || b.lower.len() != dim || b.upper.len() != dim || b.order > degree {
            return Err(PlanError::Input(format!(
                "bound {i}: needs at least 2 samples, {dim} lower and {dim} upper values and order <= degree {degree}"
            )));
        }
        if let Some(d) =
            (0..dim).find(|&d| b.lower[d].is_nan() || b.upper[d].is_nan() || b.lower[d] > b.upper[d])
        {
            return Err(PlanError::Input(format!(
                "bound {i}, dimension {d}: lower {} above upper {}",
                b.lower[d], b.upper[d]
            )));
        }
    }
    let mut out = Vec::with_capacity(dim);
    for d in 0..dim {
        let mut prog = ConicProgram {
            n: unknowns,
            q: vec![0.0; unknowns],
            ..ConicProgram::default()
        };
        for (k, b) in hessian.iter().enumerate() {
            for i in 0..m {
                for j in i..m {
                    if b[(i, j)] != 0.0 {
                        prog.p.push((k * m + i, k * m + j, b[(i, j)]));
                    }
                }
            }
        }
        for (i, row) in rows.iter().enumerate() {
            prog.a.extend(row.entries.iter().map(|&(j, v)| (i, j, v)));
            prog.b.push(row.rhs[d]);
        }
        prog.cones.push(Cone::Zero(rows.len()));
        let mut count = 0;
        for bound in &settings.bounds {
            for k in 0..times.len() - 1 {
                let h = times[k + 1] - times[k];
                // Rows in units of the derivative (t-scaled).
                let scale = h.powi(-(bound.order as i32)) * falling(bound.order, bound.order);
                for s in 0..bound.samples {
                    let s = s as f64 / (bound.samples - 1) as f64;
                    let entries = basis.transform(&derivative_row(k, s, bound.order, degree));
                    for (sign, limit) in [(1.0, bound.upper[d]), (-1.0, -bound.lower[d])] {
                        if limit.is_finite() {
                            let row = rows.len() + count;
                            prog.a
                                .extend(entries.iter().map(|&(j, v)| (row, j, sign * v * scale)));
                            prog.b.push(limit);
                            count += 1;
                        }
                    }
                }
            }
        }
        prog.cones.push(Cone::Nonnegative(count));
        let info = solve_conic(&prog);
        if !info.status.converged() {
            return Err(PlanError::Infeasible(format!(
                "dimension {d}: Clarabel status {:?}",
                info.status
            )));
        }
        out.push(info.x);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_banded_factorisation_gives_the_dense_one_s_plan() {
        // 12 segments in 3 dimensions, uneven spacing.
        let times: Vec<f64> = (0..13).map(|k| k as f64 * 1.5 + 0.3 * (k as f64).sin()).collect();
        let values: Vec<Vec<f64>> = (0..13)
            .map(|k| {
                let s = k as f64;
                vec![s.cos(), (1.3 * s).sin(), 0.1 * s]
            })
            .collect();
        for objective in [
            Objective::Derivative(4),
            Objective::Derivative(3),
            Objective::Derivative(2),
        ] {
            let settings = PlanSettings {
                objective,
                ..PlanSettings::default()
            };
            let banded = plan_with(&times, &values, &settings, Kkt::Banded).unwrap();
            let dense = plan_with(&times, &values, &settings, Kkt::Dense).unwrap();
            let mut worst = [0.0f64; 5];
            for k in 0..=1200 {
                let t = times[0] + (times[12] - times[0]) * k as f64 / 1200.0;
                for (r, w) in worst.iter_mut().enumerate() {
                    let (a, b) = (banded.derivative(t, r), dense.derivative(t, r));
                    for d in 0..3 {
                        *w = w.max((a[d] - b[d]).abs() / (1.0 + b[d].abs()));
                    }
                }
            }
            println!("{objective:?}: banded vs dense, worst relative difference by order {worst:?}");
            // Both solve the same equilibrated system to rounding; the paths are read
            // from monomial coefficients that cancel (about 1e4 eps in the value, 3e-13
            // to 3e-12 seen), and each derivative order multiplies by about degree / h
            // (a factor of 4 to 12 seen per order).
            for (r, w) in worst.iter().enumerate() {
                assert!(
                    *w < 1e-11 * 10f64.powi(r as i32),
                    "{objective:?} order {r}: {w:e}"
                );
            }
        }
    }

    #[test]
    fn rest_to_rest_single_segment_is_the_degree_13_smoothstep() {
        // With all 14 conditions fixed the path is unique: the C6 "smoothstep".
        let p = plan(&[0.0, 1.0], &[vec![0.0], vec![1.0]], &PlanSettings::default()).unwrap();
        // S_6(t) = t^7 sum_{k=0}^{6} C(6+k, k) C(13, 6-k) (-t)^k.
        let c = [1716.0, -9009.0, 20020.0, -24024.0, 16380.0, -6006.0, 924.0];
        let mut worst = 0.0f64;
        for j in 0..=200 {
            let t = j as f64 / 200.0;
            let exact = t.powi(7) * c.iter().rev().fold(0.0, |a, ck| a * t + ck);
            worst = worst.max((p.value(t)[0] - exact).abs());
        }
        println!("smoothstep: worst error {worst:.1e}");
        // Seven coefficients of up to 2.4e4 that cancel, each solved to a few eps of its
        // size: up to about 7e-11 of rounding in the value (1.5e-11 seen).
        assert!(worst < 1e-10, "{worst:e}");
        let low = PlanSettings {
            degree: 7,
            ..PlanSettings::default()
        };
        assert!(matches!(
            plan(&[0.0, 1.0], &[vec![0.0], vec![1.0]], &low),
            Err(PlanError::DegreeTooLow { needed: 13, .. })
        ));
    }
}
