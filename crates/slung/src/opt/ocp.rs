//! A structured QP solver for optimal-control problems (issue 19): a primal-dual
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

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};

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
    /// Iterations taken.
    pub iterations: usize,
    /// Largest residual of stationarity, of the equalities and of the bounds, and the
    /// average complementarity, at the end.
    pub residuals: [f64; 4],
}

fn col(v: &[f64]) -> Mat<f64> {
    Mat::from_fn(v.len(), 1, |i, _| v[i])
}
fn vecof(m: &Mat<f64>) -> Vec<f64> {
    (0..m.nrows()).map(|i| m[(i, 0)]).collect()
}
fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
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
        let finite = |m: &Mat<f64>| (0..m.nrows()).all(|i| (0..m.ncols()).all(|j| m[(i, j)].is_finite()));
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

/// `Cx x + Cu u` at one stage.
fn rows_at(st: &OcpStage, x: &[f64], u: &[f64]) -> Vec<f64> {
    (0..st.ng())
        .map(|i| {
            (0..st.nx()).map(|j| st.cx[(i, j)] * x[j]).sum::<f64>()
                + (0..st.nu()).map(|j| st.cu[(i, j)] * u[j]).sum::<f64>()
        })
        .collect()
}

/// The Riccati factorisation of one iteration.
struct Factor {
    /// `P_k` (k = 0 .. N).
    p: Vec<Mat<f64>>,
    /// `K_k` and the Cholesky factor of `R + B^T P B` (k = 0 .. N-1).
    k: Vec<Mat<f64>>,
    llt: Vec<faer::linalg::solvers::Llt<f64>>,
    /// `S~ + B^T P A`.
    rux: Vec<Mat<f64>>,
}

/// Solves the program. Never panics on bad input: sizes that do not fit give
/// [`QpStatus::BadInput`].
pub fn solve_ocp(qp: &OcpQp, settings: &QpSettings) -> OcpSolution {
    let n = qp.stages.len();
    let empty = |status| OcpSolution {
        status,
        x: Vec::new(),
        u: Vec::new(),
        pi: Vec::new(),
        lambda: Vec::new(),
        objective: f64::NAN,
        iterations: 0,
        residuals: [f64::NAN; 4],
    };
    if let Err(e) = check(qp) {
        return empty(QpStatus::BadInput(e));
    }
    let st = &qp.stages;
    // Start: the rollout with zero inputs; slacks at least 1 from the bounds.
    let mut x: Vec<Vec<f64>> = Vec::with_capacity(n);
    let mut u: Vec<Vec<f64>> = Vec::with_capacity(n);
    x.push(qp.x0.clone());
    for k in 0..n {
        u.push(vec![0.0; st[k].nu()]);
        if let Some((a, b, c)) = &st[k].dynamics {
            let next = vecof(&(a * col(&x[k]) + b * col(&u[k])))
                .iter()
                .zip(c)
                .map(|(v, c)| v + c)
                .collect();
            x.push(next);
        }
    }
    let mut pi: Vec<Vec<f64>> = (0..n - 1).map(|k| vec![0.0; st[k + 1].nx()]).collect();
    let mut sides: Vec<Sides> = st
        .iter()
        .zip(x.iter().zip(&u))
        .map(|(s, (xk, uk))| {
            let g = rows_at(s, xk, uk);
            let mut d = Sides::default();
            for (i, gi) in g.iter().enumerate() {
                d.s_l.push(if s.lower[i].is_finite() {
                    (gi - s.lower[i]).max(1.0)
                } else {
                    0.0
                });
                d.l_l.push(if s.lower[i].is_finite() { 1.0 } else { 0.0 });
                d.s_u.push(if s.upper[i].is_finite() {
                    (s.upper[i] - gi).max(1.0)
                } else {
                    0.0
                });
                d.l_u.push(if s.upper[i].is_finite() { 1.0 } else { 0.0 });
            }
            d
        })
        .collect();
    let sides_count: usize = st
        .iter()
        .map(|s| {
            s.lower.iter().filter(|v| v.is_finite()).count()
                + s.upper.iter().filter(|v| v.is_finite()).count()
        })
        .sum();
    let scale = 1.0
        + st.iter()
            .map(|s| inf_norm(&s.qv).max(inf_norm(&s.rv)))
            .fold(0.0f64, f64::max);
    let mut status = QpStatus::MaxIterations;
    let mut iterations = 0;
    let mut residuals = [f64::INFINITY; 4];
    let mut best_primal = f64::INFINITY;
    let mut stalled = 0;
    for it in 0..=settings.max_iterations {
        // Residuals.
        let mut r_stat: Vec<(Vec<f64>, Vec<f64>)> = Vec::with_capacity(n);
        let mut r_dyn: Vec<Vec<f64>> = Vec::with_capacity(n);
        let mut r_bounds: Vec<(Vec<f64>, Vec<f64>)> = Vec::with_capacity(n);
        for k in 0..n {
            let s = &st[k];
            let (xk, uk) = (col(&x[k]), col(&u[k]));
            let mut rx = vecof(&(&s.q * &xk + s.s.transpose() * &uk));
            let mut ru = vecof(&(&s.r * &uk + &s.s * &xk));
            rx.iter_mut().zip(&s.qv).for_each(|(a, b)| *a += b);
            ru.iter_mut().zip(&s.rv).for_each(|(a, b)| *a += b);
            if let Some((a, b, c)) = &s.dynamics {
                let p = col(&pi[k]);
                vecof(&(a.transpose() * &p))
                    .iter()
                    .zip(rx.iter_mut())
                    .for_each(|(v, r)| *r += v);
                vecof(&(b.transpose() * &p))
                    .iter()
                    .zip(ru.iter_mut())
                    .for_each(|(v, r)| *r += v);
                let next: Vec<f64> = vecof(&(a * &xk + b * &uk))
                    .iter()
                    .zip(c)
                    .zip(&x[k + 1])
                    .map(|((v, c), x1)| v + c - x1)
                    .collect();
                r_dyn.push(next);
            }
            if k > 0 {
                rx.iter_mut().zip(&pi[k - 1]).for_each(|(r, p)| *r -= p);
            }
            let d = &sides[k];
            let g = rows_at(s, &x[k], &u[k]);
            let mut rl = vec![0.0; s.ng()];
            let mut rup = vec![0.0; s.ng()];
            let mut w = vec![0.0; s.ng()];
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
            let wv = col(&w);
            vecof(&(s.cx.transpose() * &wv))
                .iter()
                .zip(rx.iter_mut())
                .for_each(|(v, r)| *r += v);
            vecof(&(s.cu.transpose() * &wv))
                .iter()
                .zip(ru.iter_mut())
                .for_each(|(v, r)| *r += v);
            if k == 0 {
                // x_0 is fixed: its row is balanced by the initial condition's multiplier.
                rx.fill(0.0);
            }
            r_stat.push((rx, ru));
            r_bounds.push((rl, rup));
        }
        let comp: f64 = sides
            .iter()
            .map(|d| {
                d.s_l.iter().zip(&d.l_l).map(|(s, l)| s * l).sum::<f64>()
                    + d.s_u.iter().zip(&d.l_u).map(|(s, l)| s * l).sum::<f64>()
            })
            .sum();
        let mu = if sides_count > 0 {
            comp / sides_count as f64
        } else {
            0.0
        };
        let stat = r_stat
            .iter()
            .map(|(a, b)| inf_norm(a).max(inf_norm(b)))
            .fold(0.0f64, f64::max);
        let dynr = r_dyn.iter().map(|v| inf_norm(v)).fold(0.0f64, f64::max);
        let bnd = r_bounds
            .iter()
            .map(|(a, b)| inf_norm(a).max(inf_norm(b)))
            .fold(0.0f64, f64::max);
        residuals = [stat, dynr, bnd, mu];
        iterations = it;
        // The gap far below the residuals: an active side with a small multiplier would
        // otherwise stay `mu / lambda` away from its bound.
        if stat <= settings.tol * scale
            && dynr <= settings.tol * scale
            && bnd <= settings.tol * scale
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
        let lam_max = sides
            .iter()
            .map(|d| inf_norm(&d.l_l).max(inf_norm(&d.l_u)))
            .fold(0.0f64, f64::max);
        if primal > settings.tol * scale && stalled >= 10 && lam_max > 1e8 * scale {
            status = QpStatus::Infeasible;
            break;
        }
        if it == settings.max_iterations {
            if primal > 1e-6 * scale {
                status = QpStatus::Infeasible;
            }
            break;
        }
        // Factorise: the stage Hessians with G^T (lambda / s) G.
        let weights: Vec<Vec<f64>> = sides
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
            .collect();
        let factor = match factorize(st, &weights) {
            Ok(f) => f,
            Err(stage) => {
                status = QpStatus::NotConvex { stage };
                break;
            }
        };
        // The stage gradient of the reduced system for a complementarity target.
        let reduced = |tau_l: &dyn Fn(usize, usize) -> f64, tau_u: &dyn Fn(usize, usize) -> f64| {
            (0..n)
                .map(|k| {
                    let (s, d) = (&st[k], &sides[k]);
                    let (rl, rup) = &r_bounds[k];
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
                    let wv = col(&w);
                    let gx: Vec<f64> = vecof(&(s.cx.transpose() * &wv))
                        .iter()
                        .zip(&r_stat[k].0)
                        .map(|(a, b)| a + b)
                        .collect();
                    let gu: Vec<f64> = vecof(&(s.cu.transpose() * &wv))
                        .iter()
                        .zip(&r_stat[k].1)
                        .map(|(a, b)| a + b)
                        .collect();
                    (gx, gu)
                })
                .collect::<Vec<_>>()
        };
        // The slack and multiplier steps from the primal step, for a target.
        let recover = |dx: &[Vec<f64>],
                       du: &[Vec<f64>],
                       tau_l: &dyn Fn(usize, usize) -> f64,
                       tau_u: &dyn Fn(usize, usize) -> f64| {
            (0..n)
                .map(|k| {
                    let (s, d) = (&st[k], &sides[k]);
                    let (rl, rup) = &r_bounds[k];
                    let gd = rows_at(s, &dx[k], &du[k]);
                    let mut out = Sides {
                        s_l: vec![0.0; s.ng()],
                        l_l: vec![0.0; s.ng()],
                        s_u: vec![0.0; s.ng()],
                        l_u: vec![0.0; s.ng()],
                    };
                    for i in 0..s.ng() {
                        if s.lower[i].is_finite() {
                            out.s_l[i] = rl[i] + gd[i];
                            out.l_l[i] =
                                (tau_l(k, i) - d.s_l[i] * d.l_l[i] - d.l_l[i] * out.s_l[i]) / d.s_l[i];
                        }
                        if s.upper[i].is_finite() {
                            out.s_u[i] = rup[i] - gd[i];
                            out.l_u[i] =
                                (tau_u(k, i) - d.s_u[i] * d.l_u[i] - d.l_u[i] * out.s_u[i]) / d.s_u[i];
                        }
                    }
                    out
                })
                .collect::<Vec<_>>()
        };
        // The largest step keeping every slack and multiplier non-negative (infinite: none
        // blocks).
        let step_to_boundary = |ds: &[Sides]| {
            let mut alpha = f64::INFINITY;
            for (d, dd) in sides.iter().zip(ds) {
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
        };
        // Predictor (affine scaling).
        let zero = |_: usize, _: usize| 0.0;
        let g_aff = reduced(&zero, &zero);
        let (dx_a, du_a, _) = back_solve(st, &factor, &g_aff, &r_dyn);
        let ds_a = recover(&dx_a, &du_a, &zero, &zero);
        let alpha_a = step_to_boundary(&ds_a).min(1.0);
        let comp_aff: f64 = sides
            .iter()
            .zip(&ds_a)
            .map(|(d, dd)| {
                let part = |s: &[f64], l: &[f64], ds: &[f64], dl: &[f64]| {
                    s.iter()
                        .zip(l)
                        .zip(ds.iter().zip(dl))
                        .map(|((s, l), (ds, dl))| (s + alpha_a * ds) * (l + alpha_a * dl))
                        .sum::<f64>()
                };
                part(&d.s_l, &d.l_l, &dd.s_l, &dd.l_l) + part(&d.s_u, &d.l_u, &dd.s_u, &dd.l_u)
            })
            .sum();
        let sigma = if sides_count > 0 && mu > 0.0 {
            ((comp_aff / sides_count as f64) / mu).clamp(0.0, 1.0).powi(3)
        } else {
            0.0
        };
        // Corrector: the centring target and Mehrotra's second-order term.
        let tau_l = |k: usize, i: usize| sigma * mu - ds_a[k].s_l[i] * ds_a[k].l_l[i];
        let tau_u = |k: usize, i: usize| sigma * mu - ds_a[k].s_u[i] * ds_a[k].l_u[i];
        let g = reduced(&tau_l, &tau_u);
        let (dx, du, dpi) = back_solve(st, &factor, &g, &r_dyn);
        let ds = recover(&dx, &du, &tau_l, &tau_u);
        let alpha = (0.995 * step_to_boundary(&ds)).min(1.0);
        let _ = alpha_a;
        for k in 0..n {
            x[k].iter_mut().zip(&dx[k]).for_each(|(a, d)| *a += alpha * d);
            u[k].iter_mut().zip(&du[k]).for_each(|(a, d)| *a += alpha * d);
            let (d, dd) = (&mut sides[k], &ds[k]);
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
        for (p, d) in pi.iter_mut().zip(&dpi) {
            p.iter_mut().zip(d).for_each(|(a, b)| *a += alpha * b);
        }
    }
    let objective = st
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let (xk, uk) = (col(&x[k]), col(&u[k]));
            let quad = (xk.transpose() * &s.q * &xk)[(0, 0)] / 2.0
                + (uk.transpose() * &s.s * &xk)[(0, 0)]
                + (uk.transpose() * &s.r * &uk)[(0, 0)] / 2.0;
            quad + x[k].iter().zip(&s.qv).map(|(a, b)| a * b).sum::<f64>()
                + u[k].iter().zip(&s.rv).map(|(a, b)| a * b).sum::<f64>()
        })
        .sum();
    u.truncate(n - 1);
    OcpSolution {
        status,
        x,
        u,
        pi,
        lambda: sides.into_iter().map(|d| (d.l_l, d.l_u)).collect(),
        objective,
        iterations,
        residuals,
    }
}

/// The backward Riccati pass for the Hessians with `G^T W G` added: `Err(stage)` where
/// `R + B^T P B` is not positive definite.
fn factorize(st: &[OcpStage], weights: &[Vec<f64>]) -> Result<Factor, usize> {
    let n = st.len();
    let hess = |k: usize| {
        let s = &st[k];
        let w = &weights[k];
        let wcx = Mat::from_fn(s.ng(), s.nx(), |i, j| w[i] * s.cx[(i, j)]);
        let wcu = Mat::from_fn(s.ng(), s.nu(), |i, j| w[i] * s.cu[(i, j)]);
        (
            &s.q + s.cx.transpose() * &wcx,
            &s.s + s.cu.transpose() * &wcx,
            &s.r + s.cu.transpose() * &wcu,
        )
    };
    let mut p = vec![Mat::zeros(0, 0); n];
    let mut k_gain = Vec::with_capacity(n);
    let mut llt = Vec::with_capacity(n);
    let mut rux_all = Vec::with_capacity(n);
    p[n - 1] = hess(n - 1).0;
    for k in (0..n - 1).rev() {
        let (a, b, _) = st[k].dynamics.as_ref().expect("checked");
        let (q, s, r) = hess(k);
        let pn = &p[k + 1];
        let pb = pn * b;
        let ruu = &r + b.transpose() * &pb;
        let rux = &s + pb.transpose() * a;
        let f = ruu.llt(Side::Lower).map_err(|_| k)?;
        let gain = -f.solve(&rux);
        let pa = pn * a;
        let mut pk = &q + a.transpose() * &pa + rux.transpose() * &gain;
        // Symmetric to rounding; kept exactly so.
        for i in 0..pk.nrows() {
            for j in 0..i {
                let v = 0.5 * (pk[(i, j)] + pk[(j, i)]);
                pk[(i, j)] = v;
                pk[(j, i)] = v;
            }
        }
        p[k] = pk;
        k_gain.push(gain);
        llt.push(f);
        rux_all.push(rux);
    }
    k_gain.reverse();
    llt.reverse();
    rux_all.reverse();
    Ok(Factor {
        p,
        k: k_gain,
        llt,
        rux: rux_all,
    })
}

/// The LQ step for stage gradients `g` and dynamics residuals `r_dyn` with the
/// factorisation: `(dx, du, dpi)`, `dx_0 = 0`.
type Step = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<Vec<f64>>);

fn back_solve(st: &[OcpStage], f: &Factor, g: &[(Vec<f64>, Vec<f64>)], r_dyn: &[Vec<f64>]) -> Step {
    let n = st.len();
    let mut pvec: Vec<Mat<f64>> = vec![Mat::zeros(0, 1); n];
    let mut kff: Vec<Mat<f64>> = vec![Mat::zeros(0, 1); n.saturating_sub(1)];
    pvec[n - 1] = col(&g[n - 1].0);
    for k in (0..n - 1).rev() {
        let (a, b, _) = st[k].dynamics.as_ref().expect("checked");
        let t = &f.p[k + 1] * col(&r_dyn[k]) + &pvec[k + 1];
        let ru = col(&g[k].1) + b.transpose() * &t;
        let kk = -f.llt[k].solve(&ru);
        pvec[k] = col(&g[k].0) + a.transpose() * &t + f.rux[k].transpose() * &kk;
        kff[k] = kk;
    }
    let mut dx = vec![vec![0.0; st[0].nx()]];
    let mut du = Vec::with_capacity(n);
    let mut dpi = Vec::with_capacity(n.saturating_sub(1));
    for k in 0..n - 1 {
        let (a, b, _) = st[k].dynamics.as_ref().expect("checked");
        let xk = col(&dx[k]);
        let uk = &f.k[k] * &xk + &kff[k];
        let next = a * &xk + b * &uk + col(&r_dyn[k]);
        dpi.push(vecof(&(&f.p[k + 1] * &next + &pvec[k + 1])));
        du.push(vecof(&uk));
        dx.push(vecof(&next));
    }
    du.push(Vec::new());
    (dx, du, dpi)
}
