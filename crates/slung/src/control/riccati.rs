//! Riccati equations: the continuous-time algebraic Riccati equation by the matrix sign
//! function with Newton–Kleinman refinement, Lyapunov equations by the sign function, and
//! the Riccati differential equation.

use faer::linalg::solvers::DenseSolveCore;
use faer::prelude::*;
use faer::{Mat, MatRef, Scale, Side};

/// Why an LQR problem was refused or could not be solved.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LqrError {
    /// Matrix dimensions do not agree.
    #[error("matrix `{what}` is {got_rows}x{got_cols}, expected {rows}x{cols}")]
    Shape {
        /// Which matrix.
        what: &'static str,
        /// Rows expected.
        rows: usize,
        /// Columns expected.
        cols: usize,
        /// Rows given.
        got_rows: usize,
        /// Columns given.
        got_cols: usize,
    },
    /// A weight has NaN or infinite entries, or is not symmetric.
    #[error("weight `{what}` must be finite and symmetric")]
    NotSymmetric {
        /// `Q`, `R` or `Qf`.
        what: &'static str,
    },
    /// `R` must be positive definite.
    #[error(
        "R is not positive definite (smallest eigenvalue {min_eigenvalue:e}); every input needs a positive weight"
    )]
    RNotPositiveDefinite {
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// `Q` (or `Qf`) must be positive semidefinite.
    #[error("{what} is not positive semidefinite (smallest eigenvalue {min_eigenvalue:e})")]
    NotPositiveSemidefinite {
        /// `Q` or `Qf`.
        what: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// No stabilising solution: `(A, B)` is not stabilisable or `(A, Q)` has an
    /// unobservable mode on the imaginary axis.
    #[error(
        "no stabilising Riccati solution: {detail} ((A, B) must be stabilisable and Q must see every marginal mode)"
    )]
    NotStabilizable {
        /// What the solver found.
        detail: String,
    },
    /// The Riccati differential equation could not be integrated.
    #[error("the Riccati differential equation failed: {detail}")]
    Integration {
        /// What happened.
        detail: String,
    },
}

/// A solution of the CARE `A^T S + S A - S B R^-1 B^T S + Q = 0`.
#[derive(Clone, Debug)]
pub struct CareSolution {
    /// The stabilising solution `S` (symmetric, positive semidefinite).
    pub s: Mat<f64>,
    /// The gain `K = R^-1 B^T S`.
    pub k: Mat<f64>,
    /// `|A^T S + S A - S G S + Q|_F / (|A^T S|_F + |S A|_F + |S G S|_F + |Q|_F)`.
    pub residual: f64,
    /// Sign-function iterations.
    pub sign_iterations: usize,
    /// Newton–Kleinman refinement steps taken after the sign function.
    pub newton_steps: usize,
    /// Largest real part of the closed-loop eigenvalues of `A - B K` (negative: stable).
    pub max_closed_loop_real: f64,
}

impl CareSolution {
    /// Whether every closed-loop eigenvalue is in the open left half plane.
    pub fn stable(&self) -> bool {
        self.max_closed_loop_real < 0.0
    }
}

fn check_shape(what: &'static str, m: MatRef<'_, f64>, rows: usize, cols: usize) -> Result<(), LqrError> {
    if m.nrows() == rows && m.ncols() == cols {
        Ok(())
    } else {
        Err(LqrError::Shape {
            what,
            rows,
            cols,
            got_rows: m.nrows(),
            got_cols: m.ncols(),
        })
    }
}

fn check_symmetric(what: &'static str, m: MatRef<'_, f64>) -> Result<(), LqrError> {
    let finite = (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)].is_finite()));
    let scale = m.norm_max().max(f64::MIN_POSITIVE);
    if finite && (m - m.transpose()).norm_max() <= 1e-12 * scale {
        Ok(())
    } else {
        Err(LqrError::NotSymmetric { what })
    }
}

fn min_eigenvalue(m: MatRef<'_, f64>) -> f64 {
    m.self_adjoint_eigenvalues(Side::Lower)
        .map(|e| e.iter().copied().fold(f64::INFINITY, f64::min))
        .unwrap_or(f64::NAN)
}

/// Checks `Q` (PSD) and `R` (PD) for an `n`-state, `m`-input problem.
pub(crate) fn check_weights(
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
    n: usize,
    m: usize,
) -> Result<(), LqrError> {
    check_shape("Q", q, n, n)?;
    check_shape("R", r, m, m)?;
    check_symmetric("Q", q)?;
    check_symmetric("R", r)?;
    let rmin = min_eigenvalue(r);
    if !(rmin > 1e-14 * r.norm_max()) {
        return Err(LqrError::RNotPositiveDefinite { min_eigenvalue: rmin });
    }
    check_psd("Q", q)
}

/// Checks that a symmetric weight is positive semidefinite (to rounding).
pub(crate) fn check_psd(what: &'static str, q: MatRef<'_, f64>) -> Result<(), LqrError> {
    check_symmetric(what, q)?;
    let qmin = min_eigenvalue(q);
    if !(qmin >= -1e-12 * q.norm_max().max(1.0)) {
        return Err(LqrError::NotPositiveSemidefinite {
            what,
            min_eigenvalue: qmin,
        });
    }
    Ok(())
}

/// `G = B R^-1 B^T` and `R^-1 B^T`.
pub(crate) fn gain_factors(b: MatRef<'_, f64>, r: MatRef<'_, f64>) -> (Mat<f64>, Mat<f64>) {
    let chol = r.llt(Side::Lower).expect("R checked positive definite");
    let rinv_bt = chol.solve(b.transpose());
    (b * &rinv_bt, rinv_bt)
}

/// Symmetric part `(M + M^T) / 2`.
pub(crate) fn symmetrize(m: &Mat<f64>) -> Mat<f64> {
    Scale(0.5) * (m + m.transpose())
}

/// Relative residual of the CARE at `S` (see [`CareSolution::residual`]), `G = B R^-1 B^T`.
pub fn care_residual(a: MatRef<'_, f64>, g: MatRef<'_, f64>, q: MatRef<'_, f64>, s: MatRef<'_, f64>) -> f64 {
    let sa = s * a;
    let sgs = s * g * s;
    let res = sa.transpose() + &sa - &sgs + q;
    res.norm_l2() / (2.0 * sa.norm_l2() + sgs.norm_l2() + q.norm_l2()).max(f64::MIN_POSITIVE)
}

/// The inverse and `log|det M|`, by LU with partial pivoting; `None` if singular.
fn inverse_logdet(m: MatRef<'_, f64>) -> Option<(Mat<f64>, f64)> {
    let lu = m.partial_piv_lu();
    let u = lu.U();
    let mut logdet = 0.0;
    for i in 0..u.nrows() {
        let d = u[(i, i)].abs();
        if d == 0.0 || !d.is_finite() {
            return None;
        }
        logdet += d.ln();
    }
    let inv = lu.inverse();
    let finite = (0..inv.ncols()).all(|j| (0..inv.nrows()).all(|i| inv[(i, j)].is_finite()));
    finite.then_some((inv, logdet))
}

/// Solves the Lyapunov equation `F^T X + X F + C = 0` for a stable `F` by the scaled
/// sign-function iteration (Roberts): `F_k -> -I`, `X = C_∞ / 2`. `None` if `F` is
/// not stable (the iteration does not converge to `-I`).
pub fn solve_lyapunov(f: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Option<Mat<f64>> {
    let n = f.nrows();
    let mut fk = f.to_owned();
    let mut ck = c.to_owned();
    let mut scaling = true;
    for _ in 0..100 {
        let (finv, logdet) = inverse_logdet(fk.as_ref())?;
        let s = if scaling { (-logdet / n as f64).exp() } else { 1.0 };
        let next = Scale(0.5 * s) * &fk + Scale(0.5 / s) * &finv;
        ck = Scale(0.5 * s) * &ck + Scale(0.5 / s) * (finv.transpose() * &ck * &finv);
        let change = (&next - &fk).norm_l2() / next.norm_l2();
        fk = next;
        if change < 1e-2 {
            scaling = false;
        }
        if change < 1e-14 {
            break;
        }
    }
    if (&fk + Mat::<f64>::identity(n, n)).norm_max() > 1e-8 {
        return None; // not stable: the sign is not -I
    }
    Some(symmetrize(&(Scale(0.5) * &ck)))
}

/// Largest real part of the eigenvalues of `m` (NaN if the eigensolver fails).
pub fn max_real_eigenvalue(m: MatRef<'_, f64>) -> f64 {
    m.eigenvalues()
        .map(|e| e.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max))
        .unwrap_or(f64::NAN)
}

/// Solves the continuous-time algebraic Riccati equation
/// `A^T S + S A - S B R^-1 B^T S + Q = 0` for its stabilising solution.
///
/// Method: the matrix sign function of the Hamiltonian `H = [A, -G; -Q, -A^T]`
/// (`G = B R^-1 B^T`) by Newton's iteration with determinantal scaling; `S` from the
/// stable invariant subspace, `[W12; W22 + I] S = -[W11 + I; W21]`, by least squares;
/// then Newton–Kleinman steps (each a Lyapunov solve) while they reduce the residual.
/// The closed loop `A - B K` is checked through its eigenvalues.
///
/// Preconditions: `R` positive definite, `Q` positive semidefinite and symmetric (else
/// [`LqrError`] names the matrix). Fails with [`LqrError::NotStabilizable`] when `H` has
/// eigenvalues on the imaginary axis or the closed loop is not stable.
pub fn solve_care(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<CareSolution, LqrError> {
    let n = a.nrows();
    check_shape("A", a, n, n)?;
    let m = b.ncols();
    check_shape("B", b, n, m)?;
    check_weights(q, r, n, m)?;
    let (g, rinv_bt) = gain_factors(b, r);
    let not_stab = |detail: String| LqrError::NotStabilizable { detail };

    // The sign of the Hamiltonian.
    let mut z = Mat::<f64>::zeros(2 * n, 2 * n);
    z.as_mut().submatrix_mut(0, 0, n, n).copy_from(a);
    z.as_mut().submatrix_mut(0, n, n, n).copy_from(-&g);
    z.as_mut().submatrix_mut(n, 0, n, n).copy_from(-q);
    z.as_mut().submatrix_mut(n, n, n, n).copy_from(-a.transpose());
    let mut scaling = true;
    let mut iterations = 0;
    let mut converged = false;
    for _ in 0..100 {
        iterations += 1;
        let Some((zinv, logdet)) = inverse_logdet(z.as_ref()) else {
            return Err(not_stab("the Hamiltonian has an eigenvalue at zero".into()));
        };
        let s = if scaling {
            (-logdet / (2 * n) as f64).exp()
        } else {
            1.0
        };
        let next = Scale(0.5 * s) * &z + Scale(0.5 / s) * &zinv;
        let change = (&next - &z).norm_l2() / next.norm_l2();
        z = next;
        if change < 1e-2 {
            scaling = false;
        }
        if change < 1e-13 {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(not_stab(format!(
            "the sign iteration did not converge in {iterations} steps (eigenvalues on the imaginary axis)"
        )));
    }
    let id = Mat::<f64>::identity(n, n);
    let mut lhs = Mat::<f64>::zeros(2 * n, n);
    lhs.as_mut()
        .submatrix_mut(0, 0, n, n)
        .copy_from(z.as_ref().submatrix(0, n, n, n));
    lhs.as_mut()
        .submatrix_mut(n, 0, n, n)
        .copy_from(z.as_ref().submatrix(n, n, n, n) + &id);
    let mut rhs = Mat::<f64>::zeros(2 * n, n);
    rhs.as_mut()
        .submatrix_mut(0, 0, n, n)
        .copy_from(-(z.as_ref().submatrix(0, 0, n, n) + &id));
    rhs.as_mut()
        .submatrix_mut(n, 0, n, n)
        .copy_from(-z.as_ref().submatrix(n, 0, n, n));
    let qr = lhs.qr();
    let rr = qr.R();
    let diag: Vec<f64> = (0..n).map(|i| rr[(i, i)].abs()).collect();
    let (lo, hi) = diag
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), d| (lo.min(*d), hi.max(*d)));
    if !(lo > 1e-13 * hi) {
        return Err(not_stab(
            "the stable invariant subspace is not a graph (rank-deficient)".into(),
        ));
    }
    let mut s = symmetrize(&qr.solve_lstsq(&rhs));

    // Newton–Kleinman refinement while the residual is above 1e-12 and it helps.
    let mut residual = care_residual(a, g.as_ref(), q, s.as_ref());
    let mut newton_steps = 0;
    while residual > 1e-12 && newton_steps < 4 {
        let k = &rinv_bt * &s;
        let acl = a - b * &k;
        let c = q + k.transpose() * r * &k;
        let Some(next) = solve_lyapunov(acl.as_ref(), c.as_ref()) else {
            break;
        };
        let next_res = care_residual(a, g.as_ref(), q, next.as_ref());
        if !(next_res < residual) {
            break;
        }
        s = next;
        residual = next_res;
        newton_steps += 1;
    }
    let k = &rinv_bt * &s;
    let acl = a - b * &k;
    let max_real = max_real_eigenvalue(acl.as_ref());
    if !(max_real < 0.0) {
        return Err(not_stab(format!(
            "the closed loop has an eigenvalue with real part {max_real:e}"
        )));
    }
    Ok(CareSolution {
        s,
        k,
        residual,
        sign_iterations: iterations,
        newton_steps,
        max_closed_loop_real: max_real,
    })
}
