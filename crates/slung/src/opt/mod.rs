//! The only place that talks to numerical optimisation solvers: the project's own NLP
//! trait and a backend on `pounce-rs` (a pure-Rust port of Ipopt: interior point, exact
//! Hessians, sparse).
//!
//! Problems implement [`Nlp`] (bounds, objective, gradient, constraints, sparse Jacobian
//! and Lagrangian-Hessian triplets); [`solve`] runs the interior-point method and returns
//! a [`SolveInfo`] with a [`SolveStatus`] and diagnostics, never a bare answer.
//!
//! Small programs (see [`Backend`]) go first to the project's own dense interior-point
//! method (`dense`), whose per-iteration work is a dense factorisation of a matrix of
//! a hundred rows or so; when it does not converge, pounce solves from the same start.

mod dense;
pub mod ocp;

use pounce_rs::prelude::*;
use std::cell::RefCell;
use std::rc::Rc;

/// "Infinity" for bounds.
pub const INF: f64 = 2.0e19;

/// A smooth nonlinear program `min f(x)` s.t. `c_l <= c(x) <= c_u`, `x_l <= x <= x_u`.
pub trait Nlp {
    /// Number of variables.
    fn num_variables(&self) -> usize;
    /// Number of constraints.
    fn num_constraints(&self) -> usize;
    /// Variable bounds (use `±INF` for none).
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]);
    /// Constraint bounds (equal for an equality).
    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]);
    /// Objective.
    fn objective(&self, x: &[f64]) -> f64;
    /// Objective gradient.
    fn gradient(&self, x: &[f64], grad: &mut [f64]);
    /// Constraint values.
    fn constraints(&self, x: &[f64], c: &mut [f64]);
    /// `(row, col)` of every structurally nonzero Jacobian entry.
    fn jacobian_structure(&self) -> Vec<(usize, usize)>;
    /// Jacobian values in the order of [`Nlp::jacobian_structure`].
    fn jacobian_values(&self, x: &[f64], values: &mut [f64]);
    /// `(row, col)`, `row >= col`, of the lower triangle of the Lagrangian Hessian.
    fn hessian_structure(&self) -> Vec<(usize, usize)>;
    /// Values of `σ ∇²f + Σ λ_k ∇²c_k` in the order of [`Nlp::hessian_structure`].
    fn hessian_values(&self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]);
}

/// Interior-point settings (every default written out).
#[derive(Clone, Debug, PartialEq)]
pub struct SolverSettings {
    /// Convergence tolerance on the scaled KKT error (default 1e-10).
    pub tol: f64,
    /// Largest acceptable constraint violation at convergence (default 1e-11).
    pub constraint_tol: f64,
    /// Iteration limit (default 300).
    pub max_iterations: usize,
    /// Wall-time limit per solve (s, default 10).
    pub max_wall_time: f64,
    /// Solver output: 0 silent (default) to 12 verbose (pounce's levels; the dense method
    /// prints one line per iteration on stderr at any level above 0).
    pub print_level: i32,
    /// The adaptive barrier-parameter strategy instead of the monotone one (default
    /// false). Collocation needs it: with the monotone rule, early steps that the filter
    /// accepts on the barrier term alone wreck feasibility. pounce only: the dense method
    /// always uses the monotone rule.
    pub adaptive_mu: bool,
    /// Iterative refinement inside the sparse factorisation's back-solves (default
    /// true). The interior-point method refines the full Newton system itself; on large
    /// KKT systems turning the inner refinement off saves about a third of each iteration.
    /// pounce only.
    pub refine_linear_solves: bool,
    /// Initial barrier parameter (default: the solver's, 0.1). Small values suit warm
    /// starts near the answer.
    pub mu_init: Option<f64>,
    /// Which interior-point implementation runs (default [`Backend::Auto`]).
    pub backend: Backend,
}

/// The interior-point implementation behind [`solve`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// The dense method for programs with at most [`DENSE_LIMIT`] variables plus
    /// constraints, pounce if it does not converge (or for larger programs).
    Auto,
    /// The dense method alone (no fallback; any size).
    Dense,
    /// pounce alone.
    Pounce,
}

/// Variables plus constraints up to which [`Backend::Auto`] tries the dense method.
pub const DENSE_LIMIT: usize = 300;

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            tol: 1e-10,
            constraint_tol: 1e-11,
            max_iterations: 300,
            max_wall_time: 10.0,
            print_level: 0,
            adaptive_mu: false,
            refine_linear_solves: true,
            mu_init: None,
            backend: Backend::Auto,
        }
    }
}

/// How a solve ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SolveStatus {
    /// Converged to the requested tolerances.
    Solved,
    /// Converged only to the solver's "acceptable" tolerances.
    Acceptable,
    /// The solver decided the constraints cannot be met.
    Infeasible,
    /// The iteration limit was reached.
    MaxIterations,
    /// The wall-time limit was reached.
    MaxTime,
    /// Anything else, with the solver's own status.
    Failed(String),
}

impl SolveStatus {
    /// Solved or acceptable.
    pub fn converged(&self) -> bool {
        matches!(self, SolveStatus::Solved | SolveStatus::Acceptable)
    }
}

/// Outcome and diagnostics of one solve.
#[derive(Clone, Debug)]
pub struct SolveInfo {
    /// How it ended.
    pub status: SolveStatus,
    /// Final iterate (the starting point if the solver returned none).
    pub x: Vec<f64>,
    /// Final objective.
    pub objective: f64,
    /// Largest violation of a constraint or bound at `x`, measured here.
    pub constraint_violation: f64,
    /// Interior-point iterations (of every backend that ran).
    pub iterations: usize,
    /// Wall time (s).
    pub wall_time: f64,
    /// Which solver produced the final iterate: `"dense"` (the dense interior-point
    /// method), `"pounce"`, `"clarabel"`, or `"closed form"`.
    pub solver: &'static str,
    /// The solver's multipliers at `x` (empty where it gave none).
    pub multipliers: Multipliers,
    /// The KKT error of the original program at `x` and [`SolveInfo::multipliers`],
    /// measured here by [`kkt_error`] (NaN where there are no multipliers). A converged
    /// status with this above [`KKT_LIMIT`] is not called [`SolveStatus::Solved`].
    pub kkt_error: f64,
}

/// Lagrange multipliers in the convention `L = f + λ^T c - z_L^T (x - x_L) + z_U^T (x - x_U)`
/// (Ipopt's): stationarity is `∇f + J^T λ - z_L + z_U = 0`, `λ_k >= 0` where the upper
/// bound of constraint `k` is active and `<= 0` where its lower one is.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Multipliers {
    /// `λ`, one per constraint.
    pub constraints: Vec<f64>,
    /// `z_L`, one per variable (zero where there is no lower bound).
    pub lower: Vec<f64>,
    /// `z_U`, one per variable.
    pub upper: Vec<f64>,
}

/// Largest KKT error ([`kkt_error`]) of an answer called [`SolveStatus::Solved`].
pub const KKT_LIMIT: f64 = 1e-6;

/// The KKT error of `nlp` at `x` with multipliers `mult`, as Ipopt scales it: the
/// largest of the stationarity `|∇f + J^T λ - z_L + z_U|_inf / s_d`, the complementarity
/// of every bound and inequality (`z (x - x_L)`, `λ (c_U - c)`, ... over `s_c`) and any
/// multiplier of the wrong sign, with `s_d = max(100, mean |multiplier|) / 100` and
/// `s_c` the same over the bound multipliers. Feasibility is [`violation`]'s. NaN when
/// the multipliers do not match the program's sizes.
pub fn kkt_error(nlp: &dyn Nlp, x: &[f64], mult: &Multipliers) -> f64 {
    let (n, m) = (nlp.num_variables(), nlp.num_constraints());
    if x.len() != n || mult.constraints.len() != m || mult.lower.len() != n || mult.upper.len() != n {
        return f64::NAN;
    }
    let (mut xl, mut xu) = (vec![0.0; n], vec![0.0; n]);
    nlp.variable_bounds(&mut xl, &mut xu);
    let (mut cl, mut cu) = (vec![0.0; m], vec![0.0; m]);
    nlp.constraint_bounds(&mut cl, &mut cu);
    let mut c = vec![0.0; m];
    nlp.constraints(x, &mut c);
    let mut grad = vec![0.0; n];
    nlp.gradient(x, &mut grad);
    let structure = nlp.jacobian_structure();
    let mut values = vec![0.0; structure.len()];
    nlp.jacobian_values(x, &mut values);
    for (&(r, col), v) in structure.iter().zip(&values) {
        grad[col] += mult.constraints[r] * v;
    }
    let finite = |b: f64| b.abs() < INF;
    let (mut stationarity, mut complementarity, mut sign) = (0.0f64, 0.0f64, 0.0f64);
    let (mut znorm, mut nz) = (0.0, 0usize);
    for j in 0..n {
        let (zl, zu) = (mult.lower[j], mult.upper[j]);
        stationarity = stationarity.max((grad[j] - zl + zu).abs());
        for (z, gap, bounded) in [
            (zl, x[j] - xl[j], finite(xl[j])),
            (zu, xu[j] - x[j], finite(xu[j])),
        ] {
            if bounded {
                complementarity = complementarity.max((z * gap).abs());
                znorm += z.abs();
                nz += 1;
            }
            if z < 0.0 || (!bounded && z != 0.0) {
                sign = sign.max(z.abs());
            }
        }
    }
    for k in 0..m {
        let lam = mult.constraints[k];
        if cl[k] == cu[k] {
            continue;
        }
        let (gap, bounded) = if lam > 0.0 {
            (cu[k] - c[k], finite(cu[k]))
        } else {
            (c[k] - cl[k], finite(cl[k]))
        };
        if bounded {
            complementarity = complementarity.max((lam * gap).abs());
        } else {
            sign = sign.max(lam.abs());
        }
    }
    let lnorm: f64 = mult.constraints.iter().map(|v| v.abs()).sum();
    let s_d = 100f64.max((lnorm + znorm) / (m + nz).max(1) as f64) / 100.0;
    let s_c = 100f64.max(znorm / nz.max(1) as f64) / 100.0;
    let e = (stationarity / s_d).max(complementarity / s_c).max(sign / s_d);
    if e.is_nan() { f64::INFINITY } else { e }
}

/// Largest violation of the bounds and constraints of `nlp` at `x`.
pub fn violation(nlp: &dyn Nlp, x: &[f64]) -> f64 {
    let (n, m) = (nlp.num_variables(), nlp.num_constraints());
    let (mut xl, mut xu) = (vec![0.0; n], vec![0.0; n]);
    nlp.variable_bounds(&mut xl, &mut xu);
    let (mut cl, mut cu) = (vec![0.0; m], vec![0.0; m]);
    nlp.constraint_bounds(&mut cl, &mut cu);
    let mut c = vec![0.0; m];
    nlp.constraints(x, &mut c);
    let over = |v: f64, l: f64, u: f64| (l - v).max(v - u).max(0.0);
    let vx = x
        .iter()
        .zip(xl.iter().zip(&xu))
        .map(|(v, (l, u))| over(*v, *l, *u));
    let vc = c
        .iter()
        .zip(cl.iter().zip(&cu))
        .map(|(v, (l, u))| over(*v, *l, *u));
    vx.chain(vc)
        .fold(0.0, |a, v| if v.is_nan() { f64::INFINITY } else { a.max(v) })
}

/// One interior-point iteration, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iteration {
    /// Iteration number.
    pub iter: usize,
    /// Objective.
    pub objective: f64,
    /// Primal infeasibility (largest constraint violation, as the solver scales it).
    pub primal_infeasibility: f64,
    /// Dual infeasibility.
    pub dual_infeasibility: f64,
    /// Barrier parameter.
    pub mu: f64,
}

/// A per-iteration callback.
pub type Progress = Box<dyn FnMut(&Iteration) + Send>;

struct Adapter<N> {
    nlp: N,
    x0: Vec<f64>,
    jac: Vec<(usize, usize)>,
    hess: Vec<(usize, usize)>,
    result: Option<(Vec<f64>, f64, Multipliers)>,
    progress: Option<Progress>,
}

impl<N: Nlp> TNLP for Adapter<N> {
    fn get_nlp_info(&mut self) -> Option<NlpInfo> {
        Some(NlpInfo {
            n: self.nlp.num_variables() as Index,
            m: self.nlp.num_constraints() as Index,
            nnz_jac_g: self.jac.len() as Index,
            nnz_h_lag: self.hess.len() as Index,
            index_style: IndexStyle::C,
        })
    }
    fn get_bounds_info(&mut self, b: BoundsInfo<'_>) -> bool {
        self.nlp.variable_bounds(b.x_l, b.x_u);
        self.nlp.constraint_bounds(b.g_l, b.g_u);
        true
    }
    fn get_starting_point(&mut self, sp: StartingPoint<'_>) -> bool {
        sp.x.copy_from_slice(&self.x0);
        true
    }
    fn eval_f(&mut self, x: &[f64], _new_x: bool) -> Option<f64> {
        let f = self.nlp.objective(x);
        f.is_finite().then_some(f)
    }
    fn eval_grad_f(&mut self, x: &[f64], _new_x: bool, g: &mut [f64]) -> bool {
        self.nlp.gradient(x, g);
        g.iter().all(|v| v.is_finite())
    }
    fn eval_g(&mut self, x: &[f64], _new_x: bool, g: &mut [f64]) -> bool {
        self.nlp.constraints(x, g);
        g.iter().all(|v| v.is_finite())
    }
    fn eval_jac_g(&mut self, x: Option<&[f64]>, _new_x: bool, mode: SparsityRequest<'_>) -> bool {
        match mode {
            SparsityRequest::Structure { irow, jcol } => {
                for (k, (r, c)) in self.jac.iter().enumerate() {
                    irow[k] = *r as Index;
                    jcol[k] = *c as Index;
                }
                true
            }
            SparsityRequest::Values { values } => match x {
                Some(x) => {
                    self.nlp.jacobian_values(x, values);
                    values.iter().all(|v| v.is_finite())
                }
                None => false,
            },
        }
    }
    fn eval_h(
        &mut self,
        x: Option<&[f64]>,
        _new_x: bool,
        obj_factor: f64,
        lambda: Option<&[f64]>,
        _new_lambda: bool,
        mode: SparsityRequest<'_>,
    ) -> bool {
        match mode {
            SparsityRequest::Structure { irow, jcol } => {
                for (k, (r, c)) in self.hess.iter().enumerate() {
                    irow[k] = *r as Index;
                    jcol[k] = *c as Index;
                }
                true
            }
            SparsityRequest::Values { values } => match (x, lambda) {
                (Some(x), Some(l)) => {
                    self.nlp.hessian_values(x, obj_factor, l, values);
                    values.iter().all(|v| v.is_finite())
                }
                _ => false,
            },
        }
    }
    fn intermediate_callback(&mut self, stats: pounce_rs::IterStats, _d: &IpoptData, _q: &IpoptCq) -> bool {
        if let Some(p) = self.progress.as_mut() {
            p(&Iteration {
                iter: stats.iter.max(0) as usize,
                objective: stats.obj_value,
                primal_infeasibility: stats.inf_pr,
                dual_infeasibility: stats.inf_du,
                mu: stats.mu,
            });
        }
        // False asks the solver to stop (Ipopt's user-requested stop).
        !crate::limits::interrupted()
    }
    fn finalize_solution(&mut self, sol: Solution<'_>, _d: &IpoptData, _q: &IpoptCq) {
        let multipliers = Multipliers {
            constraints: sol.lambda.to_vec(),
            lower: sol.z_l.to_vec(),
            upper: sol.z_u.to_vec(),
        };
        self.result = Some((sol.x.to_vec(), sol.obj_value, multipliers));
    }
}

/// The thread pool the interior-point solver runs in. Its sparse factorisation asks
/// rayon for parallel work; for problems of this size the hand-offs between threads cost
/// more than they save, so every solve runs inside a one-thread pool, where rayon's joins
/// execute inline. (Independent solves can still run in parallel on other pools.)
fn solver_pool() -> Option<&'static rayon::ThreadPool> {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    POOL.get_or_init(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().ok())
        .as_ref()
}

/// Solves `nlp` from `x0` by the interior-point method.
///
/// The returned [`SolveInfo::constraint_violation`] is measured here, on the final
/// iterate, so a caller can check the answer independently of the solver's report.
pub fn solve<N: Nlp + Send + 'static>(nlp: N, x0: &[f64], settings: &SolverSettings) -> (SolveInfo, N) {
    solve_with_progress(nlp, x0, settings, None)
}

/// [`solve`], calling `progress` after every iteration.
pub fn solve_with_progress<N: Nlp + Send + 'static>(
    nlp: N,
    x0: &[f64],
    settings: &SolverSettings,
    progress: Option<Progress>,
) -> (SolveInfo, N) {
    solve_here(nlp, x0, settings, progress)
}

fn solve_here<N: Nlp + Send + 'static>(
    nlp: N,
    x0: &[f64],
    settings: &SolverSettings,
    mut progress: Option<Progress>,
) -> (SolveInfo, N) {
    assert_eq!(x0.len(), nlp.num_variables(), "starting point length");
    let size = nlp.num_variables() + nlp.num_constraints();
    let dense_first = match settings.backend {
        Backend::Auto => size <= DENSE_LIMIT,
        Backend::Dense => true,
        Backend::Pounce => false,
    };
    if !dense_first {
        let (info, nlp) = solve_pounce(nlp, x0, settings, progress);
        return (checked(info, &nlp), nlp);
    }
    let info = checked(dense::solve_dense(&nlp, x0, settings, &mut progress), &nlp);
    if info.status.converged() || settings.backend == Backend::Dense {
        return (info, nlp);
    }
    let (mut fallback, nlp) = solve_pounce(nlp, x0, settings, progress);
    fallback.iterations += info.iterations;
    fallback.wall_time += info.wall_time;
    (checked(fallback, &nlp), nlp)
}

/// Largest constraint violation a converged answer may have, measured here on the
/// original program (the solvers' own tests are on scaled quantities).
pub const VIOLATION_LIMIT: f64 = 1e-6;

/// The answer judged on the original program, whatever the solver said: a converged
/// status whose constraints are violated by more than [`VIOLATION_LIMIT`] becomes a
/// failure saying so; otherwise it is [`SolveStatus::Solved`] when the KKT error
/// ([`kkt_error`]) is within [`KKT_LIMIT`] and [`SolveStatus::Acceptable`] when not (a
/// solver's "solved" that the re-check does not confirm, or its "acceptable" one).
fn checked(mut info: SolveInfo, nlp: &dyn Nlp) -> SolveInfo {
    info.kkt_error = kkt_error(nlp, &info.x, &info.multipliers);
    if !info.status.converged() {
        return info;
    }
    if !(info.constraint_violation <= VIOLATION_LIMIT) {
        info.status = SolveStatus::Failed(format!(
            "{:?} reported by {}, but a constraint is violated by {:e} (more than {VIOLATION_LIMIT:e})",
            info.status, info.solver, info.constraint_violation
        ));
    } else if info.kkt_error <= KKT_LIMIT {
        info.status = SolveStatus::Solved;
    } else {
        info.status = SolveStatus::Acceptable;
    }
    info
}

/// pounce, in [`solver_pool`].
fn solve_pounce<N: Nlp + Send + 'static>(
    nlp: N,
    x0: &[f64],
    settings: &SolverSettings,
    progress: Option<Progress>,
) -> (SolveInfo, N) {
    match solver_pool() {
        Some(pool) => pool.install(|| solve_pounce_here(nlp, x0, settings, progress)),
        None => solve_pounce_here(nlp, x0, settings, progress),
    }
}

fn solve_pounce_here<N: Nlp + 'static>(
    nlp: N,
    x0: &[f64],
    settings: &SolverSettings,
    progress: Option<Progress>,
) -> (SolveInfo, N) {
    let clock = std::time::Instant::now();
    let jac = nlp.jacobian_structure();
    let hess = nlp.hessian_structure();
    let adapter = Rc::new(RefCell::new(Adapter {
        nlp,
        x0: x0.to_vec(),
        jac,
        hess,
        result: None,
        progress,
    }));
    let mut app = IpoptApplication::new();
    let opts = app.options_mut();
    // Options the solver registers: an error here is a bug in the names, not bad input.
    let ok = opts.set_numeric_value("tol", settings.tol, true, false).is_ok()
        && opts
            .set_numeric_value("constr_viol_tol", settings.constraint_tol, true, false)
            .is_ok()
        && opts
            .set_integer_value("max_iter", settings.max_iterations as Index, true, false)
            .is_ok()
        && opts
            .set_numeric_value("max_wall_time", settings.max_wall_time, true, false)
            .is_ok()
        && opts
            .set_integer_value("print_level", settings.print_level as Index, true, false)
            .is_ok()
        && opts.set_string_value("sb", "yes", true, false).is_ok();
    assert!(ok, "pounce rejected a solver option");
    if let Some(mu) = settings.mu_init {
        let ok = opts.set_numeric_value("mu_init", mu, true, false).is_ok();
        assert!(ok, "pounce rejected mu_init");
    }
    if settings.adaptive_mu {
        let ok = opts
            .set_string_value("mu_strategy", "adaptive", true, false)
            .is_ok();
        assert!(ok, "pounce rejected mu_strategy");
    }
    if !settings.refine_linear_solves {
        let ok = opts.set_string_value("feral_refine", "no", true, false).is_ok();
        assert!(ok, "pounce rejected feral_refine");
    }
    let status = app.optimize_tnlp(Rc::clone(&adapter) as Rc<RefCell<dyn TNLP>>);
    let iterations = app.statistics().iteration_count.max(0) as usize;
    drop(app);
    let adapter = Rc::try_unwrap(adapter)
        .ok()
        .expect("the solver released the problem")
        .into_inner();
    let (x, objective, multipliers) = adapter
        .result
        .unwrap_or_else(|| (x0.to_vec(), adapter.nlp.objective(x0), Multipliers::default()));
    let status = match status {
        ApplicationReturnStatus::SolveSucceeded => SolveStatus::Solved,
        ApplicationReturnStatus::SolvedToAcceptableLevel => SolveStatus::Acceptable,
        ApplicationReturnStatus::InfeasibleProblemDetected => SolveStatus::Infeasible,
        ApplicationReturnStatus::MaximumIterationsExceeded => SolveStatus::MaxIterations,
        ApplicationReturnStatus::MaximumWallTimeExceeded
        | ApplicationReturnStatus::MaximumCpuTimeExceeded => SolveStatus::MaxTime,
        other => SolveStatus::Failed(format!("{other:?}")),
    };
    let constraint_violation = violation(&adapter.nlp, &x);
    let info = SolveInfo {
        status,
        x,
        objective,
        constraint_violation,
        iterations,
        wall_time: clock.elapsed().as_secs_f64(),
        solver: "pounce",
        multipliers,
        kkt_error: f64::NAN,
    };
    (info, adapter.nlp)
}

/// A cone of a conic program (Clarabel's form `A x + s = b`, `s ∈ K`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cone {
    /// `s = 0` (equalities), of this dimension.
    Zero(usize),
    /// `s >= 0`, of this dimension.
    Nonnegative(usize),
    /// `s_0 >= |s_1..|`, of this dimension.
    SecondOrder(usize),
}

/// A convex quadratic program with conic constraints:
/// `min x^T P x / 2 + q^T x` s.t. `A x + s = b`, `s ∈ K`. Matrices as `(row, col, value)`
/// triplets; `P` upper triangle.
#[derive(Clone, Debug, Default)]
pub struct ConicProgram {
    /// Variables.
    pub n: usize,
    /// `P` (upper triangle).
    pub p: Vec<(usize, usize, f64)>,
    /// `q`.
    pub q: Vec<f64>,
    /// `A` (rows = total cone dimension).
    pub a: Vec<(usize, usize, f64)>,
    /// `b`.
    pub b: Vec<f64>,
    /// Cones, in row order.
    pub cones: Vec<Cone>,
    /// Clarabel's gap and feasibility tolerances (default: Clarabel's own, 1e-8); a
    /// reference solution for a test asks for more.
    pub tolerance: Option<f64>,
}

/// Solves a conic program with Clarabel (interior point). The status is `Solved` only
/// for a full-accuracy solution; infeasibility certificates give `Infeasible`.
pub fn solve_conic(prog: &ConicProgram) -> SolveInfo {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
    let clock = std::time::Instant::now();
    let m = prog.b.len();
    let triplets = |t: &[(usize, usize, f64)], rows: usize| {
        let (i, j, v) = (
            t.iter().map(|e| e.0).collect(),
            t.iter().map(|e| e.1).collect(),
            t.iter().map(|e| e.2).collect(),
        );
        CscMatrix::new_from_triplets(rows, prog.n, i, j, v)
    };
    let p = triplets(&prog.p, prog.n);
    let a = triplets(&prog.a, m);
    let cones: Vec<SupportedConeT<f64>> = prog
        .cones
        .iter()
        .map(|c| match *c {
            Cone::Zero(d) => SupportedConeT::ZeroConeT(d),
            Cone::Nonnegative(d) => SupportedConeT::NonnegativeConeT(d),
            Cone::SecondOrder(d) => SupportedConeT::SecondOrderConeT(d),
        })
        .collect();
    let mut settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    if let Some(t) = prog.tolerance {
        settings.tol_gap_abs = t;
        settings.tol_gap_rel = t;
        settings.tol_feas = t;
        settings.tol_ktratio = t.min(settings.tol_ktratio);
    }
    let failed = |detail: String| SolveInfo {
        status: SolveStatus::Failed(detail),
        x: vec![0.0; prog.n],
        objective: f64::NAN,
        constraint_violation: f64::INFINITY,
        iterations: 0,
        wall_time: clock.elapsed().as_secs_f64(),
        solver: "clarabel",
        multipliers: Multipliers::default(),
        kkt_error: f64::NAN,
    };
    let mut solver = match DefaultSolver::new(&p, &prog.q, &a, &prog.b, &cones, settings) {
        Ok(s) => s,
        Err(e) => return failed(e.to_string()),
    };
    solver.solve();
    let sol = &solver.solution;
    let status = match sol.status {
        SolverStatus::Solved => SolveStatus::Solved,
        SolverStatus::AlmostSolved => SolveStatus::Acceptable,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => SolveStatus::Infeasible,
        SolverStatus::MaxIterations => SolveStatus::MaxIterations,
        SolverStatus::MaxTime => SolveStatus::MaxTime,
        other => SolveStatus::Failed(format!("{other:?}")),
    };
    SolveInfo {
        status,
        x: sol.x.clone(),
        objective: sol.obj_val,
        constraint_violation: sol.r_prim,
        iterations: sol.iterations as usize,
        wall_time: clock.elapsed().as_secs_f64(),
        solver: "clarabel",
        multipliers: Multipliers::default(),
        // Clarabel's own dual residual (of the conic program, a convex one).
        kkt_error: sol.r_dual,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min (x0 - 1)^2 + (x1 - 2)^2 s.t. x0^2 + x1^2 <= 1 and x0 >= `x0_min`.
    struct Disk {
        x0_min: f64,
    }
    impl Nlp for Disk {
        fn num_variables(&self) -> usize {
            2
        }
        fn num_constraints(&self) -> usize {
            1
        }
        fn variable_bounds(&self, l: &mut [f64], u: &mut [f64]) {
            l.fill(-INF);
            l[0] = self.x0_min;
            u.fill(INF);
        }
        fn constraint_bounds(&self, l: &mut [f64], u: &mut [f64]) {
            l[0] = -INF;
            u[0] = 1.0;
        }
        fn objective(&self, x: &[f64]) -> f64 {
            (x[0] - 1.0).powi(2) + (x[1] - 2.0).powi(2)
        }
        fn gradient(&self, x: &[f64], g: &mut [f64]) {
            g[0] = 2.0 * (x[0] - 1.0);
            g[1] = 2.0 * (x[1] - 2.0);
        }
        fn constraints(&self, x: &[f64], c: &mut [f64]) {
            c[0] = x[0] * x[0] + x[1] * x[1];
        }
        fn jacobian_structure(&self) -> Vec<(usize, usize)> {
            vec![(0, 0), (0, 1)]
        }
        fn jacobian_values(&self, x: &[f64], v: &mut [f64]) {
            v[0] = 2.0 * x[0];
            v[1] = 2.0 * x[1];
        }
        fn hessian_structure(&self) -> Vec<(usize, usize)> {
            vec![(0, 0), (1, 1)]
        }
        fn hessian_values(&self, _x: &[f64], sigma: f64, l: &[f64], v: &mut [f64]) {
            v[0] = 2.0 * sigma + 2.0 * l[0];
            v[1] = 2.0 * sigma + 2.0 * l[0];
        }
    }

    /// Hock and Schittkowski's problem 71 (Ipopt's own example):
    /// min x0 x3 (x0 + x1 + x2) + x2 s.t. x0 x1 x2 x3 >= 25, |x|^2 = 40, 1 <= x <= 5.
    struct Hs071;
    impl Nlp for Hs071 {
        fn num_variables(&self) -> usize {
            4
        }
        fn num_constraints(&self) -> usize {
            2
        }
        fn variable_bounds(&self, l: &mut [f64], u: &mut [f64]) {
            l.fill(1.0);
            u.fill(5.0);
        }
        fn constraint_bounds(&self, l: &mut [f64], u: &mut [f64]) {
            (l[0], u[0]) = (25.0, INF);
            (l[1], u[1]) = (40.0, 40.0);
        }
        fn objective(&self, x: &[f64]) -> f64 {
            x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]
        }
        fn gradient(&self, x: &[f64], g: &mut [f64]) {
            g[0] = x[3] * (2.0 * x[0] + x[1] + x[2]);
            g[1] = x[0] * x[3];
            g[2] = x[0] * x[3] + 1.0;
            g[3] = x[0] * (x[0] + x[1] + x[2]);
        }
        fn constraints(&self, x: &[f64], c: &mut [f64]) {
            c[0] = x[0] * x[1] * x[2] * x[3];
            c[1] = x.iter().map(|v| v * v).sum();
        }
        fn jacobian_structure(&self) -> Vec<(usize, usize)> {
            (0..2).flat_map(|r| (0..4).map(move |c| (r, c))).collect()
        }
        fn jacobian_values(&self, x: &[f64], v: &mut [f64]) {
            let p: f64 = x.iter().product();
            for k in 0..4 {
                v[k] = p / x[k];
                v[4 + k] = 2.0 * x[k];
            }
        }
        fn hessian_structure(&self) -> Vec<(usize, usize)> {
            (0..4).flat_map(|r| (0..=r).map(move |c| (r, c))).collect()
        }
        fn hessian_values(&self, x: &[f64], sigma: f64, l: &[f64], v: &mut [f64]) {
            let mut k = 0;
            for r in 0..4 {
                for c in 0..=r {
                    // Objective: d2/dx0^2 = 2 x3, d2/dx0 dxj = x3 (j = 1, 2),
                    // d2/dx0 dx3 = 2 x0 + x1 + x2, d2/dxj dx3 = x0 (j = 1, 2).
                    let obj = match (r, c) {
                        (0, 0) => 2.0 * x[3],
                        (1, 0) | (2, 0) => x[3],
                        (3, 0) => 2.0 * x[0] + x[1] + x[2],
                        (3, 1) | (3, 2) => x[0],
                        _ => 0.0,
                    };
                    let product = if r == c {
                        0.0
                    } else {
                        (0..4).filter(|&j| j != r && j != c).map(|j| x[j]).product()
                    };
                    let sphere = if r == c { 2.0 } else { 0.0 };
                    v[k] = sigma * obj + l[0] * product + l[1] * sphere;
                    k += 1;
                }
            }
        }
    }

    /// min -x^2 + 0.1 x on [-1, 1], no constraints: negative curvature everywhere.
    struct Concave;
    impl Nlp for Concave {
        fn num_variables(&self) -> usize {
            1
        }
        fn num_constraints(&self) -> usize {
            0
        }
        fn variable_bounds(&self, l: &mut [f64], u: &mut [f64]) {
            (l[0], u[0]) = (-1.0, 1.0);
        }
        fn constraint_bounds(&self, _l: &mut [f64], _u: &mut [f64]) {}
        fn objective(&self, x: &[f64]) -> f64 {
            -x[0] * x[0] + 0.1 * x[0]
        }
        fn gradient(&self, x: &[f64], g: &mut [f64]) {
            g[0] = -2.0 * x[0] + 0.1;
        }
        fn constraints(&self, _x: &[f64], _c: &mut [f64]) {}
        fn jacobian_structure(&self) -> Vec<(usize, usize)> {
            Vec::new()
        }
        fn jacobian_values(&self, _x: &[f64], _v: &mut [f64]) {}
        fn hessian_structure(&self) -> Vec<(usize, usize)> {
            vec![(0, 0)]
        }
        fn hessian_values(&self, _x: &[f64], sigma: f64, _l: &[f64], v: &mut [f64]) {
            v[0] = -2.0 * sigma;
        }
    }

    fn on(backend: Backend) -> SolverSettings {
        SolverSettings {
            backend,
            ..SolverSettings::default()
        }
    }

    const BACKENDS: [Backend; 3] = [Backend::Dense, Backend::Pounce, Backend::Auto];

    #[test]
    fn every_backend_solves_a_small_program_to_its_known_answer() {
        let s5 = 5f64.sqrt();
        for backend in BACKENDS {
            let (info, _) = solve(Disk { x0_min: -INF }, &[0.0, 0.0], &on(backend));
            assert_eq!(info.status, SolveStatus::Solved, "{backend:?}");
            // Converged to tol 1e-10: the point is right to about that.
            assert!(
                (info.x[0] - 1.0 / s5).abs() < 1e-8 && (info.x[1] - 2.0 / s5).abs() < 1e-8,
                "{backend:?}: {:?}",
                info.x
            );
            assert!((info.objective - (s5 - 1.0).powi(2)).abs() < 1e-8);
            assert!(info.constraint_violation < 1e-10 && info.iterations > 0);
            // A program this small is solved by the dense method under Auto.
            let expected = if backend == Backend::Pounce {
                "pounce"
            } else {
                "dense"
            };
            assert_eq!(info.solver, expected);
        }
    }

    #[test]
    fn every_backend_solves_hs071() {
        // The published solution (Hock and Schittkowski; Ipopt's documentation).
        let best = [1.0, 4.742_999_64, 3.821_149_98, 1.379_408_29];
        for backend in BACKENDS {
            let (info, _) = solve(Hs071, &[1.0, 5.0, 5.0, 1.0], &on(backend));
            assert_eq!(info.status, SolveStatus::Solved, "{backend:?}");
            for (x, b) in info.x.iter().zip(best) {
                assert!((x - b).abs() < 1e-7, "{backend:?}: {:?}", info.x);
            }
            assert!((info.objective - 17.014_017_1).abs() < 1e-6, "{}", info.objective);
            // pounce, like Ipopt, relaxes the bounds by 1e-8 relative while it iterates, so
            // its answer may sit just past x0 >= 1; the dense method stays inside.
            let limit = if backend == Backend::Dense { 1e-12 } else { 1e-9 };
            assert!(
                info.constraint_violation < limit,
                "{backend:?}: {:e}",
                info.constraint_violation
            );
        }
    }

    #[test]
    fn dense_method_follows_negative_curvature_to_a_bound() {
        let (info, _) = solve(Concave, &[0.0], &on(Backend::Dense));
        assert_eq!(info.status, SolveStatus::Solved);
        // The gradient at 0 points to -1, the better of the two bound minima.
        assert!((info.x[0] + 1.0).abs() < 1e-8, "{:?}", info.x);
    }

    #[test]
    fn an_infeasible_program_is_never_reported_solved() {
        // x0 >= 2 leaves no point in the unit disk.
        for backend in BACKENDS {
            let (info, _) = solve(Disk { x0_min: 2.0 }, &[2.5, 0.0], &on(backend));
            assert!(!info.status.converged(), "{backend:?}: {:?}", info.status);
            assert!(info.constraint_violation > 1.0, "{}", info.constraint_violation);
        }
    }
}
