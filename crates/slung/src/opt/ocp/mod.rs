//! A structured QP solver for optimal-control problems: a primal-dual
//! interior-point method (Mehrotra's predictor-corrector) whose Newton steps come from a
//! Riccati recursion over the stages, so the cost grows linearly with the horizon.
//!
//! The problem, stages `k = 0 .. N` (the last without input or dynamics):
//!
//! ```text
//! min  sum_k 1/2 [x;u]^T [Q S^T; S R] [x;u] + q^T x + r^T u
//! s.t. x_0 = x0,   x_{k+1} = A_k x_k + B_k u_k + b_k,
//!      lower_k <= Cx_k x_k + Cu_k u_k <= upper_k      (either side may be infinite)
//! ```
//!
//! Each inequality side gets a slack `s >= 0` and a multiplier `lambda >= 0`. With the
//! slacks and multipliers eliminated, the Newton system is an equality-constrained LQ
//! problem whose stage Hessians carry `G^T (lambda/s) G`; its backward Riccati pass
//! (`P_k`, the feedback `K_k`, the Cholesky factor of `R + B^T P B`) is done once per
//! iteration and reused by the predictor and the corrector, each a backward pass for the
//! affine terms and a forward rollout. `R + B^T P B` not positive definite means the
//! program is not convex on the dynamics' subspace ([`QpStatus::NotConvex`]).
//!
//! First, a program with rows is solved without them (one Riccati pass); when that
//! answer meets every row it is the solution, every multiplier zero, and the interior
//! point does not run. When it does not, and every row bounds one input (an NMPC's
//! rotor boxes), a primal-dual active set takes over from it (`ocp::active`): a few
//! Riccati passes with the active inputs fixed, its answer accepted only when it passes
//! the interior point's own KKT test. Otherwise a row no inputs within their boxes can
//! reach from `x_0` (`ocp::reach`) makes the program infeasible at once; the interior
//! point runs when none of these applies.

use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{solve_lower_triangular_in_place, solve_upper_triangular_in_place};
use faer::{Accum, Mat, MatRef, Par};

mod active;
mod reach;

/// One stage of the program (the last has `nu = 0` and no dynamics).
#[derive(Clone, Debug)]
pub struct OcpStage {
    /// `Q` (nx x nx).
    pub q: Mat<f64>,
    /// `S` (nu x nx).
    pub s: Mat<f64>,
    /// `R` (nu x nu).
    pub r: Mat<f64>,
    /// `q` (nx).
    pub qv: Vec<f64>,
    /// `r` (nu).
    pub rv: Vec<f64>,
    /// `(A, B, b)` to the next stage; `None` at the last.
    pub dynamics: Option<(Mat<f64>, Mat<f64>, Vec<f64>)>,
    /// `Cx` (ng x nx).
    pub cx: Mat<f64>,
    /// `Cu` (ng x nu).
    pub cu: Mat<f64>,
    /// Lower bounds of `Cx x + Cu u` (`-inf`: none).
    pub lower: Vec<f64>,
    /// Upper bounds (`+inf`: none).
    pub upper: Vec<f64>,
}

impl OcpStage {
    /// A stage of `nx` states and `nu` inputs with zero cost, no constraints and no
    /// dynamics (fill in what the stage has).
    pub fn new(nx: usize, nu: usize) -> Self {
        Self {
            q: Mat::zeros(nx, nx),
            s: Mat::zeros(nu, nx),
            r: Mat::zeros(nu, nu),
            qv: vec![0.0; nx],
            rv: vec![0.0; nu],
            dynamics: None,
            cx: Mat::zeros(0, nx),
            cu: Mat::zeros(0, nu),
            lower: Vec::new(),
            upper: Vec::new(),
        }
    }
    fn nx(&self) -> usize {
        self.q.nrows()
    }
    fn nu(&self) -> usize {
        self.r.nrows()
    }
    fn ng(&self) -> usize {
        self.lower.len()
    }
}

/// The program: the initial state and the stages.
#[derive(Clone, Debug)]
pub struct OcpQp {
    /// `x_0`.
    pub x0: Vec<f64>,
    /// Stages `0 .. N`.
    pub stages: Vec<OcpStage>,
}

/// How a solve ended.
#[derive(Clone, Debug, PartialEq)]
pub enum QpStatus {
    /// Every residual within the tolerance.
    Solved,
    /// The iteration limit, with the iterate primal feasible but not optimal to the tolerance.
    MaxIterations,
    /// No point meets the constraints: the primal residual stalled while the multipliers
    /// grew without bound.
    Infeasible,
    /// `R + B^T P B` was not positive definite at some stage: the program is not convex
    /// (or its Hessian is singular) on the dynamics' subspace.
    NotConvex {
        /// The stage.
        stage: usize,
    },
    /// Sizes that do not fit (named in the message).
    BadInput(String),
}

/// How a solve found its answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpMethod {
    /// One Riccati pass: the program has no rows, or its answer subject to the dynamics
    /// alone meets them (every multiplier zero).
    Riccati,
    /// Primal-dual active-set passes (every row bounds one input), each one Riccati pass
    /// with the active inputs fixed at their bounds, after the unconstrained pass.
    ActiveSet {
        /// The passes with inputs fixed.
        passes: usize,
    },
    /// The interior point.
    InteriorPoint,
    /// None: a row at `stage` no inputs within their boxes can reach from `x_0`, every
    /// other row ignored, so the program is [`QpStatus::Infeasible`] (the answer is the
    /// unconstrained one).
    Unreachable {
        /// The stage.
        stage: usize,
        /// The row.
        row: usize,
    },
}

/// Settings of [`solve_ocp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSettings {
    /// Tolerance on the scaled residuals (the average complementarity must fall to
    /// `1e-5` of it). Default 1e-10.
    pub tol: f64,
    /// Most iterations. Default 100.
    pub max_iterations: usize,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            tol: 1e-10,
            max_iterations: 100,
        }
    }
}

/// The answer of [`solve_ocp`].
#[derive(Clone, Debug)]
pub struct OcpSolution {
    /// How it ended.
    pub status: QpStatus,
    /// States `x_0 .. x_N`.
    pub x: Vec<Vec<f64>>,
    /// Inputs `u_0 .. u_{N-1}`.
    pub u: Vec<Vec<f64>>,
    /// Multipliers of the dynamics `pi_0 .. pi_{N-1}`.
    pub pi: Vec<Vec<f64>>,
    /// Multipliers of the lower and upper bounds, per stage (zero where a side is infinite).
    pub lambda: Vec<(Vec<f64>, Vec<f64>)>,
    /// The objective.
    pub objective: f64,
    /// Iterations taken: the interior point's, or the Riccati passes of the others.
    pub iterations: usize,
    /// How the answer was found.
    pub method: QpMethod,
    /// Largest residual of stationarity, of the equalities and of the bounds, and the
    /// average complementarity, at the end.
    pub residuals: [f64; 4],
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

/// `out = M x`, or `out += M x` (column by column: contiguous in faer's layout). The
/// matrix-vector kernels run under `pulp`'s dispatch, so that they are compiled for the
/// machine's vector instructions (the crate itself is built for baseline x86-64): a
/// [`pulp::WithSimd`] whose body is inlined into the dispatched function.
fn gemv(out: &mut [f64], m: &Mat<f64>, x: &[f64], add: bool) {
    pulp::Arch::new().dispatch(Kernel::Mv { out, m, x, add })
}

/// `out = M^T x`, or `out += M^T x` (a dot product per column).
fn gemtv(out: &mut [f64], m: &Mat<f64>, x: &[f64], add: bool) {
    pulp::Arch::new().dispatch(Kernel::Mtv { out, m, x, add })
}

/// The matrix-vector kernels, as one [`pulp::WithSimd`].
enum Kernel<'a> {
    Mv {
        out: &'a mut [f64],
        m: &'a Mat<f64>,
        x: &'a [f64],
        add: bool,
    },
    Mtv {
        out: &'a mut [f64],
        m: &'a Mat<f64>,
        x: &'a [f64],
        add: bool,
    },
}

impl pulp::WithSimd for Kernel<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        match self {
            Kernel::Mv { out, m, x, add } => {
                if !add {
                    out.fill(0.0);
                }
                for (j, xj) in x.iter().enumerate() {
                    if *xj != 0.0 {
                        for (o, v) in out.iter_mut().zip(m.col_as_slice(j)) {
                            *o += v * xj;
                        }
                    }
                }
            }
            Kernel::Mtv { out, m, x, add } => {
                for (j, o) in out.iter_mut().enumerate() {
                    let d = dot(m.col_as_slice(j), x);
                    if add {
                        *o += d;
                    } else {
                        *o = d;
                    }
                }
            }
        }
    }
}

/// `a . b` in eight independent partial sums (a single running sum is one long chain of
/// dependent additions; these vectorise).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// `dst = lhs * rhs` or `dst += alpha lhs * rhs` on views, one thread.
fn mm(dst: &mut Mat<f64>, add: bool, lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>, alpha: f64) {
    let accum = if add { Accum::Add } else { Accum::Replace };
    matmul(dst.as_mut(), accum, lhs, rhs, alpha, Par::Seq);
}

/// Cholesky factorisation in place (the lower triangle; the upper is zeroed): `false`
/// if the matrix is not positive definite.
fn cholesky(m: &mut Mat<f64>) -> bool {
    let n = m.nrows();
    for j in 0..n {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= m[(j, k)] * m[(j, k)];
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        m[(j, j)] = d;
        for i in j + 1..n {
            let mut v = m[(i, j)];
            for k in 0..j {
                v -= m[(i, k)] * m[(j, k)];
            }
            m[(i, j)] = v / d;
        }
        for i in 0..j {
            m[(i, j)] = 0.0;
        }
    }
    true
}

/// [`cholesky`], and when it fails, again with `delta I` added for `delta` from 1e-12 to
/// 1e-6 of the largest diagonal entry: late in an interior-point solve the barrier's
/// weights (`lambda / s` of active rows, up to 1e12 and more) make `R + B^T P B` lose
/// its definiteness to rounding alone; a program that is not convex has a negative
/// curvature of the data's own size and still fails.
fn cholesky_regularised(m: &mut Mat<f64>) -> bool {
    let keep = m.clone();
    if cholesky(m) {
        return true;
    }
    let size = (0..keep.nrows()).fold(0.0f64, |a, i| a.max(keep[(i, i)].abs()));
    for delta in [1e-12, 1e-10, 1e-8, 1e-6] {
        m.copy_from(&keep);
        for i in 0..m.nrows() {
            m[(i, i)] += delta * size;
        }
        if cholesky(m) {
            return true;
        }
    }
    false
}

/// Overwrites the columns of `y` with `L^{-1} y` (`l` lower triangular).
fn forward(l: &Mat<f64>, y: &mut Mat<f64>) {
    solve_lower_triangular_in_place(l.as_ref(), y.as_mut(), Par::Seq);
}

/// Overwrites the columns of `y` with `L^{-T} y`.
fn backward(l: &Mat<f64>, y: &mut Mat<f64>) {
    solve_upper_triangular_in_place(l.transpose(), y.as_mut(), Par::Seq);
}

/// `v = (L L^T)^{-1} v` for a vector.
fn llt_solve(l: &Mat<f64>, v: &mut [f64]) {
    let n = l.nrows();
    for i in 0..n {
        let mut s = v[i];
        for k in 0..i {
            s -= l[(i, k)] * v[k];
        }
        v[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = v[i];
        for k in i + 1..n {
            s -= l[(k, i)] * v[k];
        }
        v[i] = s / l[(i, i)];
    }
}

/// Per stage: the rows with a finite lower / upper side, their slacks and multipliers.
#[derive(Clone, Debug, Default)]
struct Sides {
    s_l: Vec<f64>,
    l_l: Vec<f64>,
    s_u: Vec<f64>,
    l_u: Vec<f64>,
}

/// Checks sizes and values.
fn check(qp: &OcpQp) -> Result<(), String> {
    let Some(first) = qp.stages.first() else {
        return Err("the program has no stages".into());
    };
    if qp.x0.len() != first.nx() {
        return Err(format!(
            "x0 has {} entries; stage 0 has {} states",
            qp.x0.len(),
            first.nx()
        ));
    }
    let n = qp.stages.len();
    for (k, st) in qp.stages.iter().enumerate() {
        let (nx, nu, ng) = (st.nx(), st.nu(), st.ng());
        let shape = |name: &str, m: &Mat<f64>, r: usize, c: usize| {
            if m.nrows() != r || m.ncols() != c {
                Err(format!(
                    "stage {k}: {name} is {} x {}, expected {r} x {c}",
                    m.nrows(),
                    m.ncols()
                ))
            } else {
                Ok(())
            }
        };
        shape("Q", &st.q, nx, nx)?;
        shape("S", &st.s, nu, nx)?;
        shape("Cx", &st.cx, ng, nx)?;
        shape("Cu", &st.cu, ng, nu)?;
        if st.qv.len() != nx || st.rv.len() != nu || st.upper.len() != ng {
            return Err(format!("stage {k}: q, r or the bounds have the wrong length"));
        }
        match (&st.dynamics, k + 1 < n) {
            (Some((a, b, c)), true) => {
                let next = qp.stages[k + 1].nx();
                shape("A", a, next, nx)?;
                shape("B", b, next, nu)?;
                if c.len() != next {
                    return Err(format!("stage {k}: b has {} entries, expected {next}", c.len()));
                }
            }
            (None, false) => {
                if nu != 0 {
                    return Err(format!(
                        "the last stage has {nu} inputs; it has none (no dynamics follow)"
                    ));
                }
            }
            (None, true) => return Err(format!("stage {k} has no dynamics but is not the last")),
            (Some(_), false) => return Err("the last stage has dynamics".into()),
        }
        for (i, (lo, hi)) in st.lower.iter().zip(&st.upper).enumerate() {
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(format!(
                    "stage {k} row {i}: bounds [{lo}, {hi}] are not an interval"
                ));
            }
        }
        // Without short-circuits, so the columns' tests vectorise.
        let finite = |m: &Mat<f64>| {
            (0..m.ncols()).fold(true, |ok, j| {
                ok & m.col_as_slice(j).iter().fold(true, |ok, v| ok & v.is_finite())
            })
        };
        let all_finite = finite(&st.q)
            && finite(&st.s)
            && finite(&st.r)
            && finite(&st.cx)
            && finite(&st.cu)
            && st.qv.iter().chain(&st.rv).all(|v| v.is_finite());
        if !all_finite {
            return Err(format!("stage {k}: a cost or constraint entry is not finite"));
        }
    }
    if !qp.x0.iter().all(|v| v.is_finite()) {
        return Err("x0 is not finite".into());
    }
    Ok(())
}

/// The non-zero entries of every row of `Cx` and `Cu` (products with structural zeros,
/// such as the NMPC's `Cx = 0`, are skipped).
struct Pattern {
    cx: Vec<Vec<usize>>,
    cu: Vec<Vec<usize>>,
}

impl Pattern {
    fn of(st: &OcpStage) -> Self {
        let rows = |m: &Mat<f64>| {
            (0..m.nrows())
                .map(|i| (0..m.ncols()).filter(|&j| m[(i, j)] != 0.0).collect())
                .collect()
        };
        Self {
            cx: rows(&st.cx),
            cu: rows(&st.cu),
        }
    }
}

/// `Cx x + Cu u` at one stage.
fn rows_at(st: &OcpStage, pat: &Pattern, x: &[f64], u: &[f64], out: &mut [f64]) {
    for (i, o) in out.iter_mut().enumerate() {
        *o = pat.cx[i].iter().map(|&j| st.cx[(i, j)] * x[j]).sum::<f64>()
            + pat.cu[i].iter().map(|&j| st.cu[(i, j)] * u[j]).sum::<f64>();
    }
}

/// `gx += Cx^T w`, `gu += Cu^T w`.
fn add_rows_t(st: &OcpStage, pat: &Pattern, w: &[f64], gx: &mut [f64], gu: &mut [f64]) {
    for (i, wi) in w.iter().enumerate() {
        if *wi != 0.0 {
            pat.cx[i].iter().for_each(|&j| gx[j] += st.cx[(i, j)] * wi);
            pat.cu[i].iter().for_each(|&j| gu[j] += st.cu[(i, j)] * wi);
        }
    }
}

/// The Riccati factorisation of one iteration, in buffers allocated once per solve.
struct Factor {
    /// `P_k` (k = 0 .. N).
    p: Vec<Mat<f64>>,
    /// `K_k` (k = 0 .. N-1).
    gain: Vec<Mat<f64>>,
    /// The Cholesky factor of `R + B^T P B`.
    chol: Vec<Mat<f64>>,
    /// `S~ + B^T P A`.
    rux: Vec<Mat<f64>>,
    /// `P_{k+1} A_k` and `P_{k+1} B_k` (scratch).
    pa: Vec<Mat<f64>>,
    pb: Vec<Mat<f64>>,
    /// `P_k^T` (scratch, resized to the stage's).
    transposed: Mat<f64>,
}

thread_local! {
    static FACTOR: std::cell::RefCell<Option<Factor>> = const { std::cell::RefCell::new(None) };
}

impl Factor {
    /// Whether the buffers have the shapes of `st`'s stages.
    fn fits(&self, st: &[OcpStage]) -> bool {
        let n = st.len();
        self.p.len() == n
            && st.iter().zip(&self.p).all(|(s, p)| p.nrows() == s.nx())
            && st[..n - 1].iter().enumerate().all(|(k, s)| {
                self.gain[k].nrows() == s.nu()
                    && self.pa[k].nrows() == st[k + 1].nx()
                    && self.pa[k].ncols() == s.nx()
            })
    }

    fn new(st: &[OcpStage]) -> Self {
        let n = st.len();
        let inner = &st[..n - 1];
        let next = |k: usize| st[k + 1].nx();
        Self {
            p: st.iter().map(|s| Mat::zeros(s.nx(), s.nx())).collect(),
            gain: inner.iter().map(|s| Mat::zeros(s.nu(), s.nx())).collect(),
            chol: inner.iter().map(|s| Mat::zeros(s.nu(), s.nu())).collect(),
            rux: inner.iter().map(|s| Mat::zeros(s.nu(), s.nx())).collect(),
            pa: inner
                .iter()
                .enumerate()
                .map(|(k, s)| Mat::zeros(next(k), s.nx()))
                .collect(),
            pb: inner
                .iter()
                .enumerate()
                .map(|(k, s)| Mat::zeros(next(k), s.nu()))
                .collect(),
            transposed: Mat::zeros(0, 0),
        }
    }
}

/// Per-stage vectors of one iteration: the stationarity residuals (x and u parts), the
/// dynamics residuals and the bound residuals (lower, upper).
struct Residuals {
    rx: Vec<Vec<f64>>,
    ru: Vec<Vec<f64>>,
    dynamics: Vec<Vec<f64>>,
    lower: Vec<Vec<f64>>,
    upper: Vec<Vec<f64>>,
}

/// A stage's rows: `Cx`, `Cu`, lower and upper sides.
type Rows = (Mat<f64>, Mat<f64>, Vec<f64>, Vec<f64>);

/// Moves every stage's rows out of `qp` (nothing copied).
fn take_rows(qp: &mut OcpQp) -> Vec<Rows> {
    qp.stages
        .iter_mut()
        .map(|s| {
            let (nx, nu) = (s.nx(), s.nu());
            (
                std::mem::replace(&mut s.cx, Mat::zeros(0, nx)),
                std::mem::replace(&mut s.cu, Mat::zeros(0, nu)),
                std::mem::take(&mut s.lower),
                std::mem::take(&mut s.upper),
            )
        })
        .collect()
}

/// Puts the rows of [`take_rows`] back.
fn put_rows(qp: &mut OcpQp, rows: Vec<Rows>) {
    for (s, (cx, cu, lower, upper)) in qp.stages.iter_mut().zip(rows) {
        (s.cx, s.cu, s.lower, s.upper) = (cx, cu, lower, upper);
    }
}

/// Whether `sol` meets every row of `qp` (`pat` the rows' pattern).
fn meets_rows(qp: &OcpQp, pat: &[Pattern], sol: &OcpSolution) -> bool {
    qp.stages.iter().enumerate().all(|(k, s)| {
        let mut g = vec![0.0; s.ng()];
        rows_at(s, &pat[k], &sol.x[k], sol.u.get(k).map_or(&[], |u| u), &mut g);
        g.iter()
            .zip(s.lower.iter().zip(&s.upper))
            .all(|(g, (lo, hi))| lo <= g && g <= hi)
    })
}

/// The answers that take no interior point, tried in turn with the rows moved out of
/// `qp` and back (nothing copied), from the program's minimiser subject to the dynamics
/// alone (one Riccati pass):
/// - if it meets every row, it is the solution, every multiplier zero (the KKT
///   conditions hold with no side active). Near a held reference, where no bound is
///   reached, this is most of an NMPC's QPs; otherwise it costs one extra factorisation;
/// - when every row bounds one input, the active-set passes of [`active`] from it;
/// - otherwise, a row no inputs within their boxes can reach ([`reach`]) makes the
///   program infeasible at once.
fn before_interior_point(qp: &mut OcpQp, settings: &QpSettings) -> Option<OcpSolution> {
    let pat: Vec<Pattern> = qp.stages.iter().map(Pattern::of).collect();
    let boxes = active::Boxes::of(qp, &pat)?;
    let rows = take_rows(qp);
    let mut sol = interior(qp, settings);
    put_rows(qp, rows);
    if sol.status != QpStatus::Solved {
        return None;
    }
    sol.lambda = qp
        .stages
        .iter()
        .map(|s| (vec![0.0; s.ng()], vec![0.0; s.ng()]))
        .collect();
    if meets_rows(qp, &pat, &sol) {
        return Some(sol);
    }
    if boxes.complete {
        return active::solve(qp, &pat, settings, &boxes, &sol);
    }
    if let Some((stage, row)) = reach::unreachable_row(qp, &pat, &boxes) {
        sol.status = QpStatus::Infeasible;
        sol.method = QpMethod::Unreachable { stage, row };
        return Some(sol);
    }
    None
}

/// Solves the program. Never panics on bad input: sizes that do not fit give
/// [`QpStatus::BadInput`]. A program with rows is copied once for
/// [`solve_ocp_in_place`].
pub fn solve_ocp(qp: &OcpQp, settings: &QpSettings) -> OcpSolution {
    if qp.stages.iter().any(|s| s.ng() > 0) {
        solve_ocp_in_place(&mut qp.clone(), settings)
    } else {
        solve_interior(qp, settings)
    }
}

/// [`solve_ocp`] on a program it may take apart and put back together (its rows moved out
/// for the passes without the interior point, then restored): no copy. `qp` is unchanged
/// on return.
pub fn solve_ocp_in_place(qp: &mut OcpQp, settings: &QpSettings) -> OcpSolution {
    if check(qp).is_err() {
        return solve_interior(qp, settings);
    }
    if qp.stages.iter().any(|s| s.ng() > 0)
        && let Some(sol) = before_interior_point(qp, settings)
    {
        return sol;
    }
    interior(qp, settings)
}

/// The interior point's iterate: states, inputs, dynamics multipliers and each row's
/// sides (slacks and multipliers).
struct Iterate {
    x: Vec<Vec<f64>>,
    u: Vec<Vec<f64>>,
    pi: Vec<Vec<f64>>,
    sides: Vec<Sides>,
}

/// A complementarity target per row and side: `tau(k, i)`.
type Target<'a> = &'a dyn Fn(usize, usize) -> f64;

impl Iterate {
    /// The start: the rollout with zero inputs; slacks at least 1 from the bounds,
    /// multipliers 1.
    fn start(qp: &OcpQp, pat: &[Pattern]) -> Self {
        let st = &qp.stages;
        let n = st.len();
        let mut x: Vec<Vec<f64>> = Vec::with_capacity(n);
        let u: Vec<Vec<f64>> = st.iter().map(|s| vec![0.0; s.nu()]).collect();
        x.push(qp.x0.clone());
        for k in 0..n - 1 {
            let (a, _, c) = st[k].dynamics.as_ref().expect("checked");
            let mut next = c.clone();
            gemv(&mut next, a, &x[k], true);
            x.push(next);
        }
        let pi: Vec<Vec<f64>> = (0..n - 1).map(|k| vec![0.0; st[k + 1].nx()]).collect();
        let mut g = Vec::new();
        let sides: Vec<Sides> = (0..n)
            .map(|k| {
                let s = &st[k];
                g.resize(s.ng(), 0.0);
                rows_at(s, &pat[k], &x[k], &u[k], &mut g);
                let mut d = Sides::default();
                for (i, gi) in g.iter().enumerate() {
                    let (lo, hi) = (s.lower[i].is_finite(), s.upper[i].is_finite());
                    d.s_l.push(if lo { (gi - s.lower[i]).max(1.0) } else { 0.0 });
                    d.l_l.push(if lo { 1.0 } else { 0.0 });
                    d.s_u.push(if hi { (s.upper[i] - gi).max(1.0) } else { 0.0 });
                    d.l_u.push(if hi { 1.0 } else { 0.0 });
                }
                d
            })
            .collect();
        Self { x, u, pi, sides }
    }

    /// Moves by `alpha` along a step.
    fn advance(&mut self, alpha: f64, (dx, du, dpi): &Step, ds: &[Sides]) {
        for k in 0..self.x.len() {
            self.x[k]
                .iter_mut()
                .zip(&dx[k])
                .for_each(|(a, d)| *a += alpha * d);
            self.u[k]
                .iter_mut()
                .zip(&du[k])
                .for_each(|(a, d)| *a += alpha * d);
            let (d, dd) = (&mut self.sides[k], &ds[k]);
            for (a, b) in d
                .s_l
                .iter_mut()
                .chain(d.l_l.iter_mut())
                .chain(d.s_u.iter_mut())
                .chain(d.l_u.iter_mut())
                .zip(dd.s_l.iter().chain(&dd.l_l).chain(&dd.s_u).chain(&dd.l_u))
            {
                *a += alpha * b;
            }
        }
        for (p, d) in self.pi.iter_mut().zip(dpi) {
            p.iter_mut().zip(d).for_each(|(a, b)| *a += alpha * b);
        }
    }

    /// The full Newton step of a problem without sides (exact for the LQ problem).
    fn advance_primal(&mut self, (dx, du, dpi): &Step) {
        for k in 0..self.x.len() {
            self.x[k].iter_mut().zip(&dx[k]).for_each(|(a, d)| *a += d);
            self.u[k].iter_mut().zip(&du[k]).for_each(|(a, d)| *a += d);
        }
        for (p, d) in self.pi.iter_mut().zip(dpi) {
            p.iter_mut().zip(d).for_each(|(a, b)| *a += b);
        }
    }

    /// The residuals of the KKT conditions at this iterate, into `res` (`g` and `w` are
    /// scratch space).
    fn residuals(
        &self,
        st: &[OcpStage],
        pat: &[Pattern],
        res: &mut Residuals,
        g: &mut Vec<f64>,
        w: &mut Vec<f64>,
    ) {
        let (x, u, pi) = (&self.x, &self.u, &self.pi);
        for k in 0..st.len() {
            let s = &st[k];
            let (rx, ru) = (&mut res.rx[k], &mut res.ru[k]);
            rx.copy_from_slice(&s.qv);
            ru.copy_from_slice(&s.rv);
            gemv(rx, &s.q, &x[k], true);
            gemtv(rx, &s.s, &u[k], true);
            gemv(ru, &s.r, &u[k], true);
            gemv(ru, &s.s, &x[k], true);
            if let Some((a, b, c)) = &s.dynamics {
                gemtv(rx, a, &pi[k], true);
                gemtv(ru, b, &pi[k], true);
                let next = &mut res.dynamics[k];
                next.iter_mut()
                    .zip(c)
                    .zip(&x[k + 1])
                    .for_each(|((r, c), x1)| *r = c - x1);
                gemv(next, a, &x[k], true);
                gemv(next, b, &u[k], true);
            }
            if k > 0 {
                rx.iter_mut().zip(&pi[k - 1]).for_each(|(r, p)| *r -= p);
            }
            let d = &self.sides[k];
            g.resize(s.ng(), 0.0);
            rows_at(s, &pat[k], &x[k], &u[k], g);
            w.clear();
            w.resize(s.ng(), 0.0);
            let (rl, rup) = (&mut res.lower[k], &mut res.upper[k]);
            for i in 0..s.ng() {
                if s.lower[i].is_finite() {
                    rl[i] = g[i] - s.lower[i] - d.s_l[i];
                    w[i] -= d.l_l[i];
                }
                if s.upper[i].is_finite() {
                    rup[i] = s.upper[i] - g[i] - d.s_u[i];
                    w[i] += d.l_u[i];
                }
            }
            add_rows_t(s, &pat[k], w, rx, ru);
            if k == 0 {
                // x_0 is fixed: its row is balanced by the initial condition's multiplier.
                rx.fill(0.0);
            }
        }
    }

    /// The complementarity `sum s lambda` over every side.
    fn complementarity(&self) -> f64 {
        self.sides
            .iter()
            .map(|d| {
                d.s_l.iter().zip(&d.l_l).map(|(s, l)| s * l).sum::<f64>()
                    + d.s_u.iter().zip(&d.l_u).map(|(s, l)| s * l).sum::<f64>()
            })
            .sum()
    }

    /// The complementarity after a step of `alpha` along `ds`.
    fn complementarity_after(&self, ds: &[Sides], alpha: f64) -> f64 {
        self.sides
            .iter()
            .zip(ds)
            .map(|(d, dd)| {
                let part = |s: &[f64], l: &[f64], ds: &[f64], dl: &[f64]| {
                    s.iter()
                        .zip(l)
                        .zip(ds.iter().zip(dl))
                        .map(|((s, l), (ds, dl))| (s + alpha * ds) * (l + alpha * dl))
                        .sum::<f64>()
                };
                part(&d.s_l, &d.l_l, &dd.s_l, &dd.l_l) + part(&d.s_u, &d.l_u, &dd.s_u, &dd.l_u)
            })
            .sum()
    }

    /// The barrier's weights `lambda / s` per row: `G^T W G` joins the stage Hessians.
    fn weights(&self, st: &[OcpStage]) -> Vec<Vec<f64>> {
        self.sides
            .iter()
            .zip(st)
            .map(|(d, s)| {
                (0..s.ng())
                    .map(|i| {
                        let mut w = 0.0;
                        if s.lower[i].is_finite() {
                            w += d.l_l[i] / d.s_l[i];
                        }
                        if s.upper[i].is_finite() {
                            w += d.l_u[i] / d.s_u[i];
                        }
                        w
                    })
                    .collect()
            })
            .collect()
    }

    /// The stage gradients of the reduced system for a complementarity target.
    fn reduced(
        &self,
        st: &[OcpStage],
        pat: &[Pattern],
        res: &Residuals,
        tau_l: Target<'_>,
        tau_u: Target<'_>,
    ) -> Vec<(Vec<f64>, Vec<f64>)> {
        (0..st.len())
            .map(|k| {
                let (s, d) = (&st[k], &self.sides[k]);
                let (rl, rup) = (&res.lower[k], &res.upper[k]);
                let w: Vec<f64> = (0..s.ng())
                    .map(|i| {
                        let mut w = 0.0;
                        if s.lower[i].is_finite() {
                            w -= (tau_l(k, i) - d.s_l[i] * d.l_l[i] - d.l_l[i] * rl[i]) / d.s_l[i];
                        }
                        if s.upper[i].is_finite() {
                            w += (tau_u(k, i) - d.s_u[i] * d.l_u[i] - d.l_u[i] * rup[i]) / d.s_u[i];
                        }
                        w
                    })
                    .collect();
                let (mut gx, mut gu) = (res.rx[k].clone(), res.ru[k].clone());
                add_rows_t(s, &pat[k], &w, &mut gx, &mut gu);
                (gx, gu)
            })
            .collect()
    }

    /// The slack and multiplier steps that go with a primal step, for a target.
    fn recover(
        &self,
        st: &[OcpStage],
        pat: &[Pattern],
        res: &Residuals,
        (dx, du): (&[Vec<f64>], &[Vec<f64>]),
        tau_l: Target<'_>,
        tau_u: Target<'_>,
    ) -> Vec<Sides> {
        (0..st.len())
            .map(|k| {
                let (s, d) = (&st[k], &self.sides[k]);
                let (rl, rup) = (&res.lower[k], &res.upper[k]);
                let mut gd = vec![0.0; s.ng()];
                rows_at(s, &pat[k], &dx[k], &du[k], &mut gd);
                let mut out = Sides {
                    s_l: vec![0.0; s.ng()],
                    l_l: vec![0.0; s.ng()],
                    s_u: vec![0.0; s.ng()],
                    l_u: vec![0.0; s.ng()],
                };
                for i in 0..s.ng() {
                    if s.lower[i].is_finite() {
                        out.s_l[i] = rl[i] + gd[i];
                        out.l_l[i] = (tau_l(k, i) - d.s_l[i] * d.l_l[i] - d.l_l[i] * out.s_l[i]) / d.s_l[i];
                    }
                    if s.upper[i].is_finite() {
                        out.s_u[i] = rup[i] - gd[i];
                        out.l_u[i] = (tau_u(k, i) - d.s_u[i] * d.l_u[i] - d.l_u[i] * out.s_u[i]) / d.s_u[i];
                    }
                }
                out
            })
            .collect()
    }

    /// The largest step keeping every slack and multiplier non-negative (infinite: none
    /// blocks).
    fn step_to_boundary(&self, ds: &[Sides]) -> f64 {
        let mut alpha = f64::INFINITY;
        for (d, dd) in self.sides.iter().zip(ds) {
            for (v, dv) in d
                .s_l
                .iter()
                .chain(&d.l_l)
                .chain(&d.s_u)
                .chain(&d.l_u)
                .zip(dd.s_l.iter().chain(&dd.l_l).chain(&dd.s_u).chain(&dd.l_u))
            {
                if *dv < 0.0 && *v > 0.0 {
                    alpha = alpha.min(-v / dv);
                }
            }
        }
        alpha
    }

    /// The program's objective at this iterate.
    fn objective(&self, st: &[OcpStage]) -> f64 {
        let (x, u) = (&self.x, &self.u);
        let mut objective = 0.0;
        for (k, s) in st.iter().enumerate() {
            let mut t = vec![0.0; s.nx()];
            gemv(&mut t, &s.q, &x[k], false);
            let mut su = vec![0.0; s.nu()];
            gemv(&mut su, &s.s, &x[k], false);
            let mut ru = vec![0.0; s.nu()];
            gemv(&mut ru, &s.r, &u[k], false);
            let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
            objective += dot(&x[k], &t) / 2.0 + dot(&u[k], &su) + dot(&u[k], &ru) / 2.0;
            objective += dot(&x[k], &s.qv) + dot(&u[k], &s.rv);
        }
        objective
    }
}

/// The scales the convergence tests compare with: stationarity per component against
/// its own linear cost (a large penalty on one variable, a constraint's slack say, must
/// not loosen the others); the primal residuals against the data they are made of.
struct Scales {
    dual: f64,
    primal: f64,
    sides: usize,
}

impl Scales {
    fn of(qp: &OcpQp) -> Self {
        let st = &qp.stages;
        let sides = st
            .iter()
            .map(|s| {
                s.lower.iter().filter(|v| v.is_finite()).count()
                    + s.upper.iter().filter(|v| v.is_finite()).count()
            })
            .sum();
        let dual = 1.0
            + st.iter()
                .map(|s| inf_norm(&s.qv).max(inf_norm(&s.rv)))
                .fold(0.0f64, f64::max);
        let finite_norm = |v: &[f64]| {
            v.iter()
                .filter(|x| x.is_finite())
                .fold(0.0f64, |a, x| a.max(x.abs()))
        };
        let primal = 1.0
            + st.iter()
                .map(|s| {
                    let b = s.dynamics.as_ref().map_or(0.0, |(_, _, c)| inf_norm(c));
                    b.max(finite_norm(&s.lower)).max(finite_norm(&s.upper))
                })
                .fold(inf_norm(&qp.x0), f64::max);
        Self { dual, primal, sides }
    }
}

impl Residuals {
    fn zeros(st: &[OcpStage]) -> Self {
        let n = st.len();
        Self {
            rx: st.iter().map(|s| vec![0.0; s.nx()]).collect(),
            ru: st.iter().map(|s| vec![0.0; s.nu()]).collect(),
            dynamics: (0..n - 1).map(|k| vec![0.0; st[k + 1].nx()]).collect(),
            lower: st.iter().map(|s| vec![0.0; s.ng()]).collect(),
            upper: st.iter().map(|s| vec![0.0; s.ng()]).collect(),
        }
    }

    /// Stationarity (absolute and per component against its linear cost), dynamics and
    /// bound residuals.
    fn norms(&self, st: &[OcpStage]) -> [f64; 4] {
        let max_of = |v: &[Vec<f64>]| v.iter().map(|v| inf_norm(v)).fold(0.0f64, f64::max);
        let stat = max_of(&self.rx).max(max_of(&self.ru));
        let relative = |r: &[Vec<f64>], x_part: bool| {
            r.iter()
                .zip(st)
                .flat_map(|(v, s)| {
                    let g = if x_part { &s.qv } else { &s.rv };
                    v.iter().zip(g).map(|(r, g)| r.abs() / (1.0 + g.abs()))
                })
                .fold(0.0f64, f64::max)
        };
        let stat_scaled = relative(&self.rx, true).max(relative(&self.ru, false));
        [
            stat,
            stat_scaled,
            max_of(&self.dynamics),
            max_of(&self.lower).max(max_of(&self.upper)),
        ]
    }
}

/// [`interior`] on a program [`check`]ed first.
fn solve_interior(qp: &OcpQp, settings: &QpSettings) -> OcpSolution {
    match check(qp) {
        Ok(()) => interior(qp, settings),
        Err(e) => OcpSolution {
            status: QpStatus::BadInput(e),
            x: Vec::new(),
            u: Vec::new(),
            pi: Vec::new(),
            lambda: Vec::new(),
            objective: f64::NAN,
            iterations: 0,
            method: QpMethod::InteriorPoint,
            residuals: [f64::NAN; 4],
        },
    }
}

/// The interior point itself (see the module documentation): Mehrotra's predictor and
/// corrector on the Riccati factorisation of the barrier's reduced system, on a program
/// whose sizes and entries [`check`] has passed.
pub(super) fn interior(qp: &OcpQp, settings: &QpSettings) -> OcpSolution {
    let st = &qp.stages;
    let pat: Vec<Pattern> = st.iter().map(Pattern::of).collect();
    let mut iterate = Iterate::start(qp, &pat);
    let scales = Scales::of(qp);
    // The factorisation's buffers of the previous solve on this thread, if they fit
    // (an NMPC solves programs of one shape at every step).
    let mut factor = FACTOR
        .with(|c| c.borrow_mut().take())
        .filter(|f| f.fits(st))
        .unwrap_or_else(|| Factor::new(st));
    let mut res = Residuals::zeros(st);
    let mut status = QpStatus::MaxIterations;
    let mut iterations = 0;
    let mut residuals = [f64::INFINITY; 4];
    let mut best_primal = f64::INFINITY;
    let mut stalled = 0;
    let (mut g, mut w) = (Vec::new(), Vec::new());
    for it in 0..=settings.max_iterations {
        iterate.residuals(st, &pat, &mut res, &mut g, &mut w);
        let comp = iterate.complementarity();
        let mu = if scales.sides > 0 {
            comp / scales.sides as f64
        } else {
            0.0
        };
        let [stat, stat_scaled, dynr, bnd] = res.norms(st);
        residuals = [stat, dynr, bnd, mu];
        iterations = it;
        // The gap far below the residuals: an active side with a small multiplier would
        // otherwise stay `mu / lambda` away from its bound.
        if stat_scaled <= settings.tol
            && dynr <= settings.tol * scales.primal
            && bnd <= settings.tol * scales.primal
            && mu <= 1e-5 * settings.tol
        {
            status = QpStatus::Solved;
            break;
        }
        let primal = dynr.max(bnd);
        if primal < 0.9 * best_primal {
            best_primal = primal;
            stalled = 0;
        } else {
            stalled += 1;
        }
        let lam_max = iterate
            .sides
            .iter()
            .map(|d| inf_norm(&d.l_l).max(inf_norm(&d.l_u)))
            .fold(0.0f64, f64::max);
        if primal > settings.tol * scales.primal && stalled >= 10 && lam_max > 1e8 * scales.dual {
            status = QpStatus::Infeasible;
            break;
        }
        if it == settings.max_iterations {
            if primal > 1e-6 * scales.primal {
                status = QpStatus::Infeasible;
            }
            break;
        }
        if let Err(stage) = factorize(st, &pat, &iterate.weights(st), &mut factor) {
            status = QpStatus::NotConvex { stage };
            break;
        }
        // Predictor (affine scaling).
        let zero = |_: usize, _: usize| 0.0;
        let g_aff = iterate.reduced(st, &pat, &res, &zero, &zero);
        let step_a = back_solve(st, &factor, &g_aff, &res.dynamics);
        if scales.sides == 0 {
            // No sides: the predictor is the Newton step of the LQ problem, exact.
            iterate.advance_primal(&step_a);
            continue;
        }
        let ds_a = iterate.recover(st, &pat, &res, (&step_a.0, &step_a.1), &zero, &zero);
        let alpha_a = iterate.step_to_boundary(&ds_a).min(1.0);
        let comp_aff = iterate.complementarity_after(&ds_a, alpha_a);
        let sigma = if scales.sides > 0 && mu > 0.0 {
            ((comp_aff / scales.sides as f64) / mu).clamp(0.0, 1.0).powi(3)
        } else {
            0.0
        };
        // Corrector: the centring target and Mehrotra's second-order term.
        let tau_l = |k: usize, i: usize| sigma * mu - ds_a[k].s_l[i] * ds_a[k].l_l[i];
        let tau_u = |k: usize, i: usize| sigma * mu - ds_a[k].s_u[i] * ds_a[k].l_u[i];
        let g_cor = iterate.reduced(st, &pat, &res, &tau_l, &tau_u);
        let step = back_solve(st, &factor, &g_cor, &res.dynamics);
        let ds = iterate.recover(st, &pat, &res, (&step.0, &step.1), &tau_l, &tau_u);
        let alpha = (0.995 * iterate.step_to_boundary(&ds)).min(1.0);
        iterate.advance(alpha, &step, &ds);
    }
    let objective = iterate.objective(st);
    let Iterate { x, mut u, pi, sides } = iterate;
    u.truncate(st.len() - 1);
    FACTOR.with(|c| *c.borrow_mut() = Some(factor));
    OcpSolution {
        status,
        x,
        u,
        pi,
        lambda: sides.into_iter().map(|d| (d.l_l, d.l_u)).collect(),
        objective,
        iterations,
        method: if scales.sides == 0 {
            QpMethod::Riccati
        } else {
            QpMethod::InteriorPoint
        },
        residuals,
    }
}

/// `H += G_a^T W G_b` over the non-zero pattern (`G_a`, `G_b` each `Cx` or `Cu`).
fn add_weighted(
    h: &mut Mat<f64>,
    w: &[f64],
    (ga, pa): (&Mat<f64>, &[Vec<usize>]),
    (gb, pb): (&Mat<f64>, &[Vec<usize>]),
) {
    for (i, wi) in w.iter().enumerate() {
        if *wi == 0.0 {
            continue;
        }
        for &r in &pa[i] {
            let v = wi * ga[(i, r)];
            for &c in &pb[i] {
                h[(r, c)] += v * gb[(i, c)];
            }
        }
    }
}

/// The backward Riccati pass for the Hessians with `G^T W G` added, into `f`:
/// `Err(stage)` where `R + B^T P B` is not positive definite.
fn factorize(st: &[OcpStage], pat: &[Pattern], weights: &[Vec<f64>], f: &mut Factor) -> Result<(), usize> {
    let n = st.len();
    let last = n - 1;
    f.p[last].copy_from(&st[last].q);
    let (s, p, w) = (&st[last], &pat[last], &weights[last]);
    add_weighted(&mut f.p[last], w, (&s.cx, &p.cx), (&s.cx, &p.cx));
    for k in (0..n - 1).rev() {
        let (s, p, w) = (&st[k], &pat[k], &weights[k]);
        let (a, b, _) = s.dynamics.as_ref().expect("checked");
        let (head, tail) = f.p.split_at_mut(k + 1);
        let (pk, pn) = (&mut head[k], &tail[0]);
        let (pa, pb) = (&mut f.pa[k], &mut f.pb[k]);
        mm(pa, false, pn.as_ref(), a.as_ref(), 1.0);
        mm(pb, false, pn.as_ref(), b.as_ref(), 1.0);
        let ruu = &mut f.chol[k];
        ruu.copy_from(&s.r);
        add_weighted(ruu, w, (&s.cu, &p.cu), (&s.cu, &p.cu));
        mm(ruu, true, b.transpose(), pb.as_ref(), 1.0);
        let rux = &mut f.rux[k];
        rux.copy_from(&s.s);
        add_weighted(rux, w, (&s.cu, &p.cu), (&s.cx, &p.cx));
        mm(rux, true, b.transpose(), pa.as_ref(), 1.0);
        if !cholesky_regularised(ruu) {
            return Err(k);
        }
        // Y = L^{-1} Rux; P_k = Q~ + A^T P A - Y^T Y; K = -L^{-T} Y.
        let y = &mut f.gain[k];
        y.copy_from(&*rux);
        forward(ruu, y);
        pk.copy_from(&s.q);
        add_weighted(pk, w, (&s.cx, &p.cx), (&s.cx, &p.cx));
        mm(pk, true, a.transpose(), pa.as_ref(), 1.0);
        mm(pk, true, y.transpose(), y.as_ref(), -1.0);
        // Symmetric to rounding; kept exactly so (the mean of each pair, by columns).
        let pt = &mut f.transposed;
        if pt.nrows() != pk.nrows() {
            *pt = Mat::zeros(pk.nrows(), pk.nrows());
        }
        pt.copy_from(pk.transpose());
        for j in 0..pk.ncols() {
            for (a, b) in pk.col_as_slice_mut(j).iter_mut().zip(pt.col_as_slice(j)) {
                *a = 0.5 * (*a + *b);
            }
        }
        backward(ruu, y);
        for j in 0..y.ncols() {
            y.col_as_slice_mut(j).iter_mut().for_each(|v| *v = -*v);
        }
    }
    Ok(())
}

/// The LQ step for stage gradients `g` and dynamics residuals `r_dyn` with the
/// factorisation: `(dx, du, dpi)`, `dx_0 = 0`.
type Step = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<Vec<f64>>);

fn back_solve(st: &[OcpStage], f: &Factor, g: &[(Vec<f64>, Vec<f64>)], r_dyn: &[Vec<f64>]) -> Step {
    let n = st.len();
    let mut pvec: Vec<Vec<f64>> = vec![Vec::new(); n];
    let mut kff: Vec<Vec<f64>> = vec![Vec::new(); n - 1];
    pvec[n - 1] = g[n - 1].0.clone();
    for k in (0..n - 1).rev() {
        let (a, b, _) = st[k].dynamics.as_ref().expect("checked");
        let mut t = pvec[k + 1].clone();
        gemv(&mut t, &f.p[k + 1], &r_dyn[k], true);
        let mut kk = g[k].1.clone();
        gemtv(&mut kk, b, &t, true);
        llt_solve(&f.chol[k], &mut kk);
        kk.iter_mut().for_each(|v| *v = -*v);
        let mut pv = g[k].0.clone();
        gemtv(&mut pv, a, &t, true);
        gemtv(&mut pv, &f.rux[k], &kk, true);
        pvec[k] = pv;
        kff[k] = kk;
    }
    let mut dx = vec![vec![0.0; st[0].nx()]];
    let mut du = Vec::with_capacity(n);
    let mut dpi = Vec::with_capacity(n - 1);
    for k in 0..n - 1 {
        let (a, b, _) = st[k].dynamics.as_ref().expect("checked");
        let mut uk = kff[k].clone();
        gemv(&mut uk, &f.gain[k], &dx[k], true);
        let mut next = r_dyn[k].clone();
        gemv(&mut next, a, &dx[k], true);
        gemv(&mut next, b, &uk, true);
        let mut pi = pvec[k + 1].clone();
        gemv(&mut pi, &f.p[k + 1], &next, true);
        dpi.push(pi);
        du.push(uk);
        dx.push(next);
    }
    du.push(Vec::new());
    (dx, du, dpi)
}
