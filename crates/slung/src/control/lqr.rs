//! LQR about an equilibrium (infinite and finite horizon) and time-varying LQR about a
//! nominal trajectory, all in MODEL.md's error state (section V of the paper).
//!
//! ```
//! use slung::{Team, symmetric_formation, control::{lqr, LqrWeights}};
//! let team = Team::open("paper3").unwrap();
//! let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let lqr = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
//! assert!(lqr.care.residual < 1e-9 && lqr.care.stable());
//! ```

use super::Controller;
use super::riccati::{CareSolution, LqrError, check_psd, check_weights, solve_care};
use crate::dynamics::Layout;
use crate::limits::{MAX_KNOTS, MAX_VALUES, check};
use crate::linearize::{Linearization, linearize};
use crate::model::Team;
use crate::numfmt::Num;
use crate::ode::{HybridOde, Integrator, Solver};
use crate::trajectory::{SampledTrajectory, Trajectory};
use faer::prelude::*;
use faer::{Mat, MatRef, Scale};
use std::cell::RefCell;
use std::sync::Arc;

/// Weights of the quadratic cost `∫ δ^T Q δ + δu^T R δu dt` in the error-state and
/// input layouts.
#[derive(Clone, Debug)]
pub struct LqrWeights {
    /// `(12n+6) x (12n+6)`, symmetric positive semidefinite.
    pub q: Mat<f64>,
    /// `4n x 4n`, symmetric positive definite.
    pub r: Mat<f64>,
}

impl LqrWeights {
    /// The paper's weights: `R = I`; `Q` = 10 on the position entries of every
    /// quadrotor and of the load, 1 on every other entry.
    pub fn paper(layout: Layout) -> Self {
        Self::diagonal(layout, 10.0, 1.0, 1.0)
    }

    /// Diagonal weights of the paper's shape: `position` on the position entries of
    /// every quadrotor and of the load, `other` on every other state entry, `input` on
    /// every rotor (`paper` is `10, 1, 1`).
    pub fn diagonal(layout: Layout, position: f64, other: f64, input: f64) -> Self {
        let ne = layout.error_len();
        let mut q = Mat::<f64>::identity(ne, ne) * Scale(other);
        let positions = (0..layout.n())
            .map(|i| layout.quad_error(i).start)
            .chain([layout.load_error().start]);
        for start in positions {
            for j in start..start + 3 {
                q[(j, j)] = position;
            }
        }
        let nu = layout.input_len();
        Self {
            q,
            r: Mat::<f64>::identity(nu, nu) * Scale(input),
        }
    }
}

/// An infinite-horizon LQR design about an equilibrium.
#[derive(Clone, Debug)]
pub struct Lqr {
    /// Nominal state.
    pub x_nom: Vec<f64>,
    /// Nominal input.
    pub u_nom: Vec<f64>,
    /// The linearisation it was built on.
    pub linearization: Linearization,
    /// The Riccati solution, gain and diagnostics.
    pub care: CareSolution,
}

/// Infinite-horizon LQR about `(x, u)`: linearise in the error state, solve the CARE.
pub fn lqr(team: &Team, x: &[f64], u: &[f64], weights: &LqrWeights) -> Result<Lqr, LqrError> {
    let linearization = linearize(team, x, u);
    let care = solve_care(
        linearization.a.as_ref(),
        linearization.b.as_ref(),
        weights.q.as_ref(),
        weights.r.as_ref(),
    )?;
    Ok(Lqr {
        x_nom: x.to_vec(),
        u_nom: u.to_vec(),
        linearization,
        care,
    })
}

/// `u = u_nom - K (x ⊖ x_nom)` with a constant gain, saturated to `[0, u_max]`.
#[derive(Clone, Debug)]
pub struct LqrController {
    layout: Layout,
    x_nom: Vec<f64>,
    u_nom: Vec<f64>,
    /// `u_max` of every rotor.
    u_max: Vec<f64>,
    /// K, row-major (4n rows).
    k: Vec<f64>,
    scratch: RefCell<Vec<f64>>,
}

/// Row-major copy of a matrix.
pub(crate) fn row_major(m: MatRef<'_, f64>) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
}

/// `u = clamp(u_nom - K δ, 0, u_max)` for a row-major `K`.
pub(crate) fn feedback(u: &mut [f64], u_nom: &[f64], k: &[f64], delta: &[f64], u_max: &[f64]) {
    let ne = delta.len();
    for (i, ui) in u.iter_mut().enumerate() {
        let row = &k[i * ne..(i + 1) * ne];
        let v = u_nom[i] - row.iter().zip(delta).map(|(a, b)| a * b).sum::<f64>();
        // NaN stays NaN (the simulator reports it).
        *ui = if v < 0.0 {
            0.0
        } else if v > u_max[i] {
            u_max[i]
        } else {
            v
        };
    }
}

impl LqrController {
    /// The controller of an infinite-horizon design for `team`.
    pub fn new(lqr: &Lqr, team: &Team) -> Self {
        Self::from_gain(team, &lqr.x_nom, &lqr.u_nom, lqr.care.k.as_ref())
    }

    /// A constant-gain controller about `(x_nom, u_nom)`.
    pub fn from_gain(team: &Team, x_nom: &[f64], u_nom: &[f64], k: MatRef<'_, f64>) -> Self {
        let layout = team.layout();
        assert_eq!(
            (k.nrows(), k.ncols()),
            (layout.input_len(), layout.error_len()),
            "gain shape"
        );
        Self {
            layout,
            x_nom: x_nom.to_vec(),
            u_nom: u_nom.to_vec(),
            u_max: team.rotor_limits(),
            k: row_major(k),
            scratch: RefCell::new(vec![0.0; layout.error_len()]),
        }
    }
}

impl Controller for LqrController {
    fn control(&self, _t: f64, x: &[f64], u: &mut [f64]) {
        let mut delta = self.scratch.borrow_mut();
        self.layout.difference(x, &self.x_nom, &mut delta);
        feedback(u, &self.u_nom, &self.k, &delta, &self.u_max);
    }
    fn name(&self) -> String {
        "LQR".into()
    }
}

/// How a time-invariant Riccati differential equation is solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RiccatiMethod {
    /// Exact propagation between knots (the default for constant `A`, `B`): with
    /// `Φ = exp(M h)`, `M = [-A, G; Q, A^T]`, every knot step is
    /// `S <- (Φ21 + Φ22 S)(Φ11 + Φ12 S)^-1` (the Davison–Maki form of the Hamiltonian
    /// flow, renormalised at each knot). No truncation error and no stiffness limit.
    Exact,
    /// The error-controlled Dormand–Prince integrator (always used for time-varying
    /// problems). Explicit, so its steps are bounded by the fastest closed-loop mode.
    Integrate,
}

/// Settings of the backward Riccati solution.
#[derive(Clone, Debug, PartialEq)]
pub struct RiccatiSettings {
    /// Relative tolerance of the Dormand–Prince integrator (default 1e-8).
    pub rtol: f64,
    /// Absolute tolerance (default 1e-8).
    pub atol: f64,
    /// Spacing of the stored knots of `S(t)` and `K(t)` (s, default 0.01); the
    /// integrator's own steps are error-controlled and land on every knot. Between
    /// knots the gain is interpolated linearly.
    pub knot_dt: f64,
    /// Method for time-invariant problems (default [`RiccatiMethod::Exact`]).
    pub method: RiccatiMethod,
}

impl Default for RiccatiSettings {
    fn default() -> Self {
        Self {
            rtol: 1e-8,
            atol: 1e-8,
            knot_dt: 0.01,
            method: RiccatiMethod::Exact,
        }
    }
}

/// `exp(M)` by scaling and squaring with a degree-16 Taylor polynomial: `M / 2^s` has
/// 1-norm at most 1/2, where the truncation error is below `0.5^17 / 17! ≈ 2e-20`.
pub fn expm(m: MatRef<'_, f64>) -> Mat<f64> {
    let n = m.nrows();
    let norm1 = (0..n)
        .map(|j| (0..n).map(|i| m[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let squarings = if norm1 > 0.5 {
        (norm1 / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let x = faer::Scale(0.5f64.powi(squarings)) * m;
    // Horner: I + X (I + X/2 (I + X/3 (...))).
    let id = Mat::<f64>::identity(n, n);
    let mut e = id.clone();
    for k in (1..=16).rev() {
        e = &id + faer::Scale(1.0 / k as f64) * (&x * &e);
    }
    for _ in 0..squarings {
        e = &e * &e;
    }
    e
}

/// The exact knot-to-knot propagation of [`RiccatiMethod::Exact`], backward from
/// `S(t_final) = Qf` over `count` equal knot intervals.
fn propagate(
    lin: &Linearization,
    weights: &LqrWeights,
    qf: MatRef<'_, f64>,
    t_final: f64,
    count: usize,
    keep_all: bool,
) -> Knots {
    let clock = std::time::Instant::now();
    let n = qf.nrows();
    let h = t_final / count as f64;
    let chol = weights
        .r
        .llt(faer::Side::Lower)
        .expect("R checked positive definite");
    let rinv_bt = chol.solve(lin.b.transpose());
    let g = &lin.b * &rinv_bt;
    let mut m = Mat::<f64>::zeros(2 * n, 2 * n);
    m.as_mut()
        .submatrix_mut(0, 0, n, n)
        .copy_from(faer::Scale(-h) * &lin.a);
    m.as_mut()
        .submatrix_mut(0, n, n, n)
        .copy_from(faer::Scale(h) * &g);
    m.as_mut()
        .submatrix_mut(n, 0, n, n)
        .copy_from(faer::Scale(h) * &weights.q);
    m.as_mut()
        .submatrix_mut(n, n, n, n)
        .copy_from(faer::Scale(h) * lin.a.transpose());
    let phi = expm(m.as_ref());
    // [X; Y] = [Φ11; Φ21] + [Φ12; Φ22] S in one product.
    let left = phi.as_ref().submatrix(0, 0, 2 * n, n);
    let right = phi.as_ref().submatrix(0, n, 2 * n, n);
    let mut s = qf.to_owned();
    let mut s_back = vec![s.clone()];
    let mut xy = Mat::<f64>::zeros(2 * n, n);
    for _ in 0..count {
        xy.copy_from(left);
        faer::linalg::matmul::matmul(
            xy.as_mut(),
            faer::Accum::Add,
            right,
            s.as_ref(),
            1.0,
            faer::Par::Seq,
        );
        let (x, y) = (
            xy.as_ref().submatrix(0, 0, n, n),
            xy.as_ref().submatrix(n, 0, n, n),
        );
        // S = Y X^-1, i.e. X^T S^T = Y^T.
        let st = x.transpose().partial_piv_lu().solve(y.transpose());
        s = Scale(0.5) * (&st + st.transpose());
        if keep_all {
            s_back.push(s.clone());
        }
    }
    // Knot i (from the end) is at t_final - i h; without keep_all, only both ends.
    let mut knots: Vec<(usize, Mat<f64>)> = if keep_all {
        s_back.into_iter().enumerate().collect()
    } else {
        vec![(0, s_back.swap_remove(0)), (count, s)]
    };
    let mut times = Vec::with_capacity(knots.len());
    let mut k_out = Vec::with_capacity(knots.len());
    let mut s_out = Vec::with_capacity(knots.len());
    while let Some((i, s)) = knots.pop() {
        times.push(if i == 0 { t_final } else { t_final - i as f64 * h });
        k_out.push(&rinv_bt * &s);
        s_out.push(s);
    }
    if let Some(t) = times.first_mut() {
        *t = 0.0;
    }
    let stats = RiccatiStats {
        steps: count as u64,
        wall_time: clock.elapsed().as_secs_f64(),
        ..Default::default()
    };
    (times, s_out, k_out, stats)
}

/// Counters of a Riccati integration.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RiccatiStats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub evals: u64,
    /// Linearisations (time-varying problems only).
    pub linearizations: u64,
    /// Wall time (s).
    pub wall_time: f64,
}

/// A finite-horizon or time-varying LQR design: the gain `K(t)`, the cost-to-go
/// `S(t)` at knots, and the nominal it was built about (as Drake's
/// `FiniteHorizonLinearQuadraticRegulator` returns them).
#[derive(Clone, Debug)]
pub struct TimeVaryingLqr {
    /// The nominal trajectory.
    pub nominal: Arc<dyn Trajectory + Send + Sync>,
    /// Knot times (increasing, uniform but for the last interval).
    pub times: Vec<f64>,
    /// Cost-to-go `S` at each knot.
    pub s: Vec<Mat<f64>>,
    /// Gain `K = R^-1 B^T S` at each knot.
    pub k: Vec<Mat<f64>>,
    /// False when nothing was propagated: a finite horizon about a fixed point with the
    /// default final cost `S(T) = S∞` is solved exactly by `S(t) = S∞` (two knots).
    pub propagated: bool,
    /// Integration counters.
    pub stats: RiccatiStats,
}

/// A sparse matrix as `(row, col, value)` triplets of its nonzero entries.
#[derive(Clone, Debug, Default)]
struct Triplets {
    rows: usize,
    cols: usize,
    entries: Vec<(usize, usize, f64)>,
}

impl Triplets {
    fn of(m: MatRef<'_, f64>) -> Self {
        let mut entries = Vec::new();
        for j in 0..m.ncols() {
            for i in 0..m.nrows() {
                if m[(i, j)] != 0.0 {
                    entries.push((i, j, m[(i, j)]));
                }
            }
        }
        Self {
            rows: m.nrows(),
            cols: m.ncols(),
            entries,
        }
    }

    /// `A + s (B - A)` for two matrices of the same sparsity or not (union of patterns).
    fn lerp(a: &Self, b: &Self, s: f64) -> Self {
        let mut dense = vec![0.0; a.rows * a.cols];
        for &(i, j, v) in &a.entries {
            dense[i + j * a.rows] += (1.0 - s) * v;
        }
        for &(i, j, v) in &b.entries {
            dense[i + j * a.rows] += s * v;
        }
        let entries = (0..a.cols)
            .flat_map(|j| (0..a.rows).map(move |i| (i, j)))
            .filter_map(|(i, j)| {
                let v = dense[i + j * a.rows];
                (v != 0.0).then_some((i, j, v))
            })
            .collect();
        Self {
            rows: a.rows,
            cols: a.cols,
            entries,
        }
    }
}

/// `A` and `B` of the linear system the Riccati equation is built on: constant, or
/// linearised along a nominal at grid times and interpolated linearly between them.
struct Coefficients {
    /// Grid times (one entry when constant).
    times: Vec<f64>,
    a: Vec<Triplets>,
    b: Vec<Triplets>,
}

impl Coefficients {
    fn at(&self, t: f64) -> (Triplets, Triplets) {
        let k = self.times.len();
        if k == 1 || t <= self.times[0] {
            return (self.a[0].clone(), self.b[0].clone());
        }
        if t >= self.times[k - 1] {
            return (self.a[k - 1].clone(), self.b[k - 1].clone());
        }
        let i = self.times.partition_point(|v| *v <= t) - 1;
        let s = (t - self.times[i]) / (self.times[i + 1] - self.times[i]);
        (
            Triplets::lerp(&self.a[i], &self.a[i + 1], s),
            Triplets::lerp(&self.b[i], &self.b[i + 1], s),
        )
    }
}

/// The Riccati differential equation in backward time `τ = t_f - t`,
/// `dS/dτ = A^T S + S A - (S B) R^-1 (S B)^T + Q`, on the packed upper triangle of
/// `S`; sparse `A` and `B`, and the rank-`4n` term through the Cholesky factor of `R`.
struct Rde<'a> {
    n: usize,
    t_final: f64,
    coefficients: &'a Coefficients,
    /// `L^-1` with `R = L L^T` (lower triangular), row-major `m x m`.
    l_inv: Vec<f64>,
    m: usize,
    /// `Q` packed like `S`.
    q_packed: Vec<f64>,
    /// Whether `R = I` (then `C = S B`).
    identity_r: bool,
    /// Scratch: `C C^T`.
    cct: Mat<f64>,
    /// Scratch: `S` unpacked, `S A`, `S B L^-T`.
    s: Vec<f64>,
    sa: Vec<f64>,
    c: Vec<f64>,
    sb: Vec<f64>,
}

/// Index of `(i, j)`, `i <= j`, in the packed upper triangle (column-major).
fn packed(i: usize, j: usize) -> usize {
    j * (j + 1) / 2 + i
}

impl<'a> Rde<'a> {
    fn new(
        n: usize,
        t_final: f64,
        coefficients: &'a Coefficients,
        q: MatRef<'a, f64>,
        r: MatRef<'a, f64>,
    ) -> Self {
        let m = r.nrows();
        let chol = r.llt(faer::Side::Lower).expect("R checked positive definite");
        let l = chol.L();
        // L^-1 by forward substitution, row-major.
        let mut l_inv = vec![0.0; m * m];
        for c in 0..m {
            for r in c..m {
                let mut acc = if r == c { 1.0 } else { 0.0 };
                for k in c..r {
                    acc -= l[(r, k)] * l_inv[k * m + c];
                }
                l_inv[r * m + c] = acc / l[(r, r)];
            }
        }
        let q_packed = (0..n).flat_map(|j| (0..=j).map(move |i| q[(i, j)])).collect();
        let identity_r = (0..m).all(|i| (0..m).all(|j| r[(i, j)] == if i == j { 1.0 } else { 0.0 }));
        Self {
            n,
            t_final,
            coefficients,
            l_inv,
            m,
            q_packed,
            identity_r,
            cct: Mat::zeros(n, n),
            s: vec![0.0; n * n],
            sa: vec![0.0; n * n],
            c: vec![0.0; n * m],
            sb: vec![0.0; n * m],
        }
    }
}

impl HybridOde for Rde<'_> {
    fn dim(&self) -> usize {
        self.n * (self.n + 1) / 2
    }
    fn num_guards(&self) -> usize {
        0
    }
    fn rhs(&mut self, tau: f64, y: &[f64], _modes: Option<&[bool]>, dy: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        let interpolated;
        let (a, b) = if self.coefficients.times.len() == 1 {
            (&self.coefficients.a[0], &self.coefficients.b[0])
        } else {
            interpolated = self.coefficients.at(self.t_final - tau);
            (&interpolated.0, &interpolated.1)
        };
        // Unpack S (column-major, symmetric).
        for j in 0..n {
            let col = &y[packed(0, j)..packed(0, j) + j + 1];
            self.s[j * n..j * n + j + 1].copy_from_slice(col);
            for (i, v) in col.iter().enumerate() {
                self.s[i * n + j] = *v;
            }
        }
        // S A: column j of the product gathers S[:, i] A[i, j].
        self.sa.fill(0.0);
        for &(i, j, v) in &a.entries {
            let (src, dst) = (&self.s[i * n..(i + 1) * n], &mut self.sa[j * n..(j + 1) * n]);
            dst.iter_mut().zip(src).for_each(|(d, s)| *d += s * v);
        }
        // S B (column-major n x m): column j gathers S[:, i] B[i, j].
        self.sb.fill(0.0);
        for &(i, j, v) in &b.entries {
            let (src, dst) = (&self.s[i * n..(i + 1) * n], &mut self.sb[j * n..(j + 1) * n]);
            dst.iter_mut().zip(src).for_each(|(d, s)| *d += s * v);
        }
        // C = S B L^-T (column-major n x m), so that C C^T = S B R^-1 B^T S.
        if self.identity_r {
            self.c.copy_from_slice(&self.sb);
        } else {
            self.c.fill(0.0);
            for k in 0..m {
                for l in 0..=k {
                    let w = self.l_inv[k * m + l];
                    let (src, dst) = (&self.sb[l * n..(l + 1) * n], &mut self.c[k * n..(k + 1) * n]);
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d += s * w);
                }
            }
        }
        let cm = MatRef::from_column_major_slice(&self.c, n, m);
        faer::linalg::matmul::matmul(
            self.cct.as_mut(),
            faer::Accum::Replace,
            cm,
            cm.transpose(),
            1.0,
            faer::Par::Seq,
        );
        // Upper triangle of S A + (S A)^T - C C^T + Q.
        let p = MatRef::from_column_major_slice(&self.sa, n, n);
        let total = p + p.transpose() - &self.cct;
        for j in 0..n {
            let (lo, hi) = (packed(0, j), packed(0, j) + j + 1);
            let col = &total.col_as_slice(j)[..=j];
            for ((o, t), q) in dy[lo..hi].iter_mut().zip(col).zip(&self.q_packed[lo..hi]) {
                *o = t + q;
            }
        }
    }
    fn guard(&self, _i: usize, _y: &[f64]) -> f64 {
        0.0
    }
}

fn check_settings(s: &RiccatiSettings) -> Result<(), LqrError> {
    let bad = |detail: String| Err(LqrError::Integration { detail });
    if !(s.knot_dt.is_finite() && s.knot_dt > 0.0) {
        return bad(format!(
            "knot_dt is {}; use a positive spacing such as 0.01 s",
            Num(s.knot_dt)
        ));
    }
    Integrator::adaptive(s.rtol, s.atol)
        .validate()
        .map_err(|e| LqrError::Integration {
            detail: e.to_string(),
        })
}

/// Knot times, `S` and `K` at them, and the counters.
type Knots = (Vec<f64>, Vec<Mat<f64>>, Vec<Mat<f64>>, RiccatiStats);

/// Integrates the Riccati equation backward from `t_final` to `t_start`, storing `S`
/// and `K` at knots.
fn integrate(
    coefficients: &Coefficients,
    weights: &LqrWeights,
    qf: MatRef<'_, f64>,
    t_start: f64,
    t_final: f64,
    settings: &RiccatiSettings,
    keep_all: bool,
) -> Result<Knots, LqrError> {
    let clock = std::time::Instant::now();
    let n = qf.nrows();
    let mut rde = Rde::new(n, t_final, coefficients, weights.q.as_ref(), weights.r.as_ref());
    let horizon = t_final - t_start;
    let knots = ((horizon / settings.knot_dt) - 1e-9).ceil().max(1.0) as usize;
    let pack =
        |s: MatRef<'_, f64>| -> Vec<f64> { (0..n).flat_map(|j| (0..=j).map(move |i| s[(i, j)])).collect() };
    let y0 = pack(qf);
    let method = Integrator::adaptive(settings.rtol, settings.atol);
    let to_err = |e: crate::ode::OdeError| LqrError::Integration {
        detail: e.to_string(),
    };
    let mut solver = Solver::new(method, &rde, 0.0, &y0).map_err(to_err)?;
    let mut taus = vec![0.0];
    let mut packed_s = vec![y0];
    for k in 1..=knots {
        let tau = if k == knots {
            horizon
        } else {
            k as f64 * settings.knot_dt
        };
        solver.advance(&mut rde, tau, &mut Vec::new()).map_err(to_err)?;
        if keep_all || k == knots {
            taus.push(tau);
            packed_s.push(solver.y().to_vec());
        }
    }
    // Forward time order; K = R^-1 B^T S.
    let chol = weights
        .r
        .llt(faer::Side::Lower)
        .expect("R checked positive definite");
    let mut times = Vec::with_capacity(taus.len());
    let mut s_out = Vec::with_capacity(taus.len());
    let mut k_out = Vec::with_capacity(taus.len());
    for (tau, y) in taus.iter().zip(&packed_s).rev() {
        let t = t_final - tau;
        let s = Mat::from_fn(n, n, |i, j| y[packed(i.min(j), i.max(j))]);
        let (_, b) = coefficients.at(t);
        let mut bt = Mat::<f64>::zeros(b.cols, b.rows);
        for &(i, j, v) in &b.entries {
            bt[(j, i)] = v;
        }
        k_out.push(chol.solve(&bt * &s));
        s_out.push(s);
        times.push(t);
    }
    let st = solver.stats();
    let stats = RiccatiStats {
        steps: st.steps,
        rejected: st.rejected,
        evals: st.evals,
        linearizations: coefficients.times.len() as u64,
        wall_time: clock.elapsed().as_secs_f64(),
    };
    Ok((times, s_out, k_out, stats))
}

/// Finite-horizon LQR about a fixed point `(x, u)` over `[0, horizon]`: the Riccati
/// differential equation `-dS/dt = A^T S + S A - S B R^-1 B^T S + Q`, `S(T) = Qf`,
/// integrated backward by the error-controlled Dormand–Prince method.
///
/// `qf = None` uses the infinite-horizon solution `S∞` where the CARE has one (then
/// `S(t) = S∞` throughout, returned without propagating: see
/// [`TimeVaryingLqr::propagated`]), else `Q`. The equation is integrated for
/// `Δ = S - S∞` when `S∞` exists, so its error control acts on the part that changes.
///
/// Every knot is kept: the horizon may hold at most [`MAX_KNOTS`] knots of `knot_dt`,
/// and their `S` and `K` at most [`MAX_VALUES`] values (for n = 3 about 220 s at
/// 0.01 s). [`finite_horizon_lqr_start`] keeps only `t = 0` and allows longer horizons.
pub fn finite_horizon_lqr(
    team: &Team,
    x: &[f64],
    u: &[f64],
    weights: &LqrWeights,
    qf: Option<MatRef<'_, f64>>,
    horizon: f64,
    settings: &RiccatiSettings,
) -> Result<TimeVaryingLqr, LqrError> {
    finite_horizon(team, x, u, weights, qf, horizon, settings, true)
}

/// `S(0)` and `K(0)` of [`finite_horizon_lqr`], without keeping the knots between
/// (memory independent of the horizon; at most [`MAX_KNOTS`] knots of work).
pub fn finite_horizon_lqr_start(
    team: &Team,
    x: &[f64],
    u: &[f64],
    weights: &LqrWeights,
    qf: Option<MatRef<'_, f64>>,
    horizon: f64,
    settings: &RiccatiSettings,
) -> Result<FiniteHorizonStart, LqrError> {
    let mut design = finite_horizon(team, x, u, weights, qf, horizon, settings, false)?;
    Ok(FiniteHorizonStart {
        s: design.s.swap_remove(0),
        k: design.k.swap_remove(0),
        propagated: design.propagated,
        stats: design.stats,
    })
}

/// What [`finite_horizon_lqr_start`] returns: the design at `t = 0`.
#[derive(Clone, Debug)]
pub struct FiniteHorizonStart {
    /// `S(0)`.
    pub s: Mat<f64>,
    /// `K(0) = R^-1 B^T S(0)`.
    pub k: Mat<f64>,
    /// As [`TimeVaryingLqr::propagated`].
    pub propagated: bool,
    /// Counters.
    pub stats: RiccatiStats,
}

/// Checks a horizon against the knot and memory limits.
fn check_knots(
    team: &Team,
    horizon: f64,
    settings: &RiccatiSettings,
    keep_all: bool,
) -> Result<usize, LqrError> {
    let what = format!(
        "a horizon of {} s at knot_dt = {} s",
        Num(horizon),
        Num(settings.knot_dt)
    );
    let knots = (horizon / settings.knot_dt - 1e-9).ceil().max(1.0);
    let too_large = |e: crate::limits::TooLarge| LqrError::Integration {
        detail: format!("{e}: shorten the horizon or space the knots further apart"),
    };
    check(what.clone(), knots, MAX_KNOTS, "knots").map_err(too_large)?;
    if keep_all {
        let lay = team.layout();
        let per = (lay.error_len() * (lay.error_len() + lay.input_len())) as f64;
        check(
            format!("{what} (S and K kept at every knot)"),
            knots * per,
            MAX_VALUES,
            "values",
        )
        .map_err(too_large)?;
    }
    Ok(knots as usize)
}

fn finite_horizon(
    team: &Team,
    x: &[f64],
    u: &[f64],
    weights: &LqrWeights,
    qf: Option<MatRef<'_, f64>>,
    horizon: f64,
    settings: &RiccatiSettings,
    keep_all: bool,
) -> Result<TimeVaryingLqr, LqrError> {
    if !(horizon.is_finite() && horizon > 0.0) {
        return Err(LqrError::Integration {
            detail: format!("horizon is {}; give a positive time (s)", Num(horizon)),
        });
    }
    check_problem(team, weights, settings)?;
    let count = check_knots(team, horizon, settings, keep_all)?;
    let clock = std::time::Instant::now();
    let lay = team.layout();
    let lin = linearize(team, x, u);
    let qf_given = qf;
    // S∞ is the default final cost (where it exists); not needed when Qf is given.
    let s_inf = if qf.is_none() {
        solve_care(
            lin.a.as_ref(),
            lin.b.as_ref(),
            weights.q.as_ref(),
            weights.r.as_ref(),
        )
        .ok()
        .map(|c| c.s)
    } else {
        None
    };
    let qf = match (qf, &s_inf) {
        (Some(qf), _) => qf.to_owned(),
        (None, Some(s)) => s.clone(),
        (None, None) => weights.q.clone(),
    };
    check_final_cost(qf.as_ref(), lay.error_len())?;
    let nominal =
        SampledTrajectory::constant(lay, x, u, 0.0, horizon).map_err(|e| LqrError::Integration {
            detail: e.to_string(),
        })?;
    if let (None, Some(s_inf)) = (qf_given, &s_inf) {
        // S(T) = S∞ solves the Riccati equation exactly: S(t) = S∞ for every t.
        let k = lqr_gain(&lin, weights, s_inf);
        let stats = RiccatiStats {
            wall_time: clock.elapsed().as_secs_f64(),
            ..Default::default()
        };
        return Ok(TimeVaryingLqr {
            nominal: Arc::new(nominal.clone()),
            times: vec![0.0, horizon],
            s: vec![s_inf.clone(); 2],
            k: vec![k; 2],
            propagated: false,
            stats,
        });
    }
    let (times, s, k, mut stats) = if settings.method == RiccatiMethod::Exact {
        propagate(&lin, weights, qf.as_ref(), horizon, count, keep_all)
    } else {
        let coefficients = Coefficients {
            times: vec![0.0],
            a: vec![Triplets::of(lin.a.as_ref())],
            b: vec![Triplets::of(lin.b.as_ref())],
        };
        integrate(
            &coefficients,
            weights,
            qf.as_ref(),
            0.0,
            horizon,
            settings,
            keep_all,
        )?
    };
    stats.wall_time = clock.elapsed().as_secs_f64();
    Ok(TimeVaryingLqr {
        nominal: Arc::new(nominal),
        times,
        s,
        k,
        propagated: true,
        stats,
    })
}

fn lqr_gain(lin: &Linearization, weights: &LqrWeights, s: &Mat<f64>) -> Mat<f64> {
    let chol = weights
        .r
        .llt(faer::Side::Lower)
        .expect("R checked positive definite");
    chol.solve(lin.b.transpose() * s)
}

/// Checks the final cost `Qf`: shape `n x n`, symmetric, positive semidefinite.
fn check_final_cost(qf: MatRef<'_, f64>, n: usize) -> Result<(), LqrError> {
    if qf.nrows() != n || qf.ncols() != n {
        return Err(LqrError::Shape {
            what: "Qf",
            rows: n,
            cols: n,
            got_rows: qf.nrows(),
            got_cols: qf.ncols(),
        });
    }
    check_psd("Qf", qf)
}

/// Checks the Riccati settings and the weights against the team's layouts.
fn check_problem(team: &Team, weights: &LqrWeights, settings: &RiccatiSettings) -> Result<(), LqrError> {
    check_settings(settings)?;
    let lay = team.layout();
    check_weights(
        weights.q.as_ref(),
        weights.r.as_ref(),
        lay.error_len(),
        lay.input_len(),
    )
}

/// Time-varying LQR about a nominal trajectory: linearise along it (at every stage of
/// the integrator, exactly), integrate the Riccati equation backward from its end with
/// `S(t_end) = Qf` (default `Q`), and store `K(t)` and `S(t)` at knots.
pub fn tvlqr<T: Trajectory + Clone + Send + Sync + 'static>(
    team: &Team,
    nominal: &T,
    weights: &LqrWeights,
    qf: Option<MatRef<'_, f64>>,
    settings: &RiccatiSettings,
) -> Result<TimeVaryingLqr, LqrError> {
    check_problem(team, weights, settings)?;
    let lay = team.layout();
    assert_eq!(nominal.layout(), lay, "nominal trajectory of another team");
    let qf = qf.map_or_else(|| weights.q.clone(), |m| m.to_owned());
    check_final_cost(qf.as_ref(), lay.error_len())?;
    let (t0, t1) = (nominal.start(), nominal.end());
    if !(t1 > t0) {
        return Err(LqrError::Integration {
            detail: "the nominal trajectory has zero duration".into(),
        });
    }
    // Linearise on the knot grid; the Riccati equation interpolates between.
    let clock = std::time::Instant::now();
    let count = check_knots(team, t1 - t0, settings, true)?;
    let mut coefficients = Coefficients {
        times: Vec::new(),
        a: Vec::new(),
        b: Vec::new(),
    };
    let mut x = vec![0.0; lay.state_len()];
    let mut u = vec![0.0; lay.input_len()];
    for k in 0..=count {
        let t = if k == count {
            t1
        } else {
            t0 + k as f64 * settings.knot_dt
        };
        nominal.state_input(t, &mut x, &mut u);
        let lin = linearize(team, &x, &u);
        coefficients.times.push(t);
        coefficients.a.push(Triplets::of(lin.a.as_ref()));
        coefficients.b.push(Triplets::of(lin.b.as_ref()));
    }
    let (times, s, k, mut stats) = integrate(&coefficients, weights, qf.as_ref(), t0, t1, settings, true)?;
    stats.wall_time = clock.elapsed().as_secs_f64();
    Ok(TimeVaryingLqr {
        nominal: Arc::new(nominal.clone()),
        times,
        s,
        k,
        propagated: true,
        stats,
    })
}

/// `u = u_nom(t) - K(t) (x ⊖ x_nom(t))`, saturated to `[0, u_max]`, with `K(t)`
/// interpolated linearly between knots; before the first knot and after the last the end
/// values hold.
#[derive(Clone, Debug)]
pub struct TvlqrController {
    nominal: Arc<dyn Trajectory + Send + Sync>,
    times: Vec<f64>,
    /// `u_max` of every rotor.
    u_max: Vec<f64>,
    /// Row-major gains, one per knot.
    k: Vec<Vec<f64>>,
    scratch: RefCell<TvScratch>,
}

/// Work space of [`TvlqrController::control`]: nominal state and input, error, gain.
#[derive(Clone, Debug)]
struct TvScratch {
    x_nom: Vec<f64>,
    u_nom: Vec<f64>,
    delta: Vec<f64>,
    k: Vec<f64>,
}

impl TvlqrController {
    /// The controller of a finite-horizon or time-varying design for `team`.
    pub fn new(design: &TimeVaryingLqr, team: &Team) -> Self {
        let lay = design.nominal.layout();
        assert_eq!(lay, team.layout(), "design for another team");
        Self {
            nominal: design.nominal.clone(),
            times: design.times.clone(),
            u_max: team.rotor_limits(),
            k: design.k.iter().map(|k| row_major(k.as_ref())).collect(),
            scratch: RefCell::new(TvScratch {
                x_nom: vec![0.0; lay.state_len()],
                u_nom: vec![0.0; lay.input_len()],
                delta: vec![0.0; lay.error_len()],
                k: vec![0.0; lay.input_len() * lay.error_len()],
            }),
        }
    }
}

impl Controller for TvlqrController {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        let mut guard = self.scratch.borrow_mut();
        let TvScratch {
            x_nom,
            u_nom,
            delta,
            k,
        } = &mut *guard;
        self.nominal.state_input(t, x_nom, u_nom);
        self.nominal.layout().difference(x, x_nom, delta);
        let last = self.times.len() - 1;
        let (i, s) = if t <= self.times[0] {
            (0, 0.0)
        } else if t >= self.times[last] {
            (last.saturating_sub(1), 1.0)
        } else {
            let i = self.times.partition_point(|v| *v <= t) - 1;
            (i, (t - self.times[i]) / (self.times[i + 1] - self.times[i]))
        };
        let j = (i + 1).min(last);
        for ((kk, a), b) in k.iter_mut().zip(&self.k[i]).zip(&self.k[j]) {
            *kk = a + s * (b - a);
        }
        feedback(u, u_nom, k, delta, &self.u_max);
    }
    fn name(&self) -> String {
        "time-varying LQR".into()
    }
}

/// TVLQR about a plan that ends at rest, with the final cost `S(T) = S_inf`, the
/// infinite-horizon solution at the plan's last state: the gains then end on the LQR
/// gain of that equilibrium, so holding them after the plan ends stabilises it. (With
/// `S(T) = Q` the held end gain `R^-1 B^T Q` need not stabilise; runs held past the end
/// drifted by millimetres.) Falls back to `S(T) = Q` when the last state is not an
/// equilibrium the CARE can be solved about.
pub fn tvlqr_to_rest<T: Trajectory + Clone + Send + Sync + 'static>(
    team: &Team,
    plan: &T,
    weights: &LqrWeights,
    riccati: &RiccatiSettings,
) -> Result<TimeVaryingLqr, LqrError> {
    let lay = team.layout();
    let (mut x, mut u) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
    plan.state_input(plan.end(), &mut x, &mut u);
    let at_rest = lqr(team, &x, &u, weights).ok().filter(|d| d.care.stable());
    tvlqr(
        team,
        plan,
        weights,
        at_rest.as_ref().map(|d| d.care.s.as_ref()),
        riccati,
    )
}
