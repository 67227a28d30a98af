//! The primal-dual active-set path for programs whose every row bounds one input: the
//! NMPC's rotor boxes, the rows left when its tension band is dropped.
//!
//! Each pass fixes the inputs of the current active set at their bounds and solves the
//! rest of the program by one Riccati pass (the fixed inputs' columns moved into the
//! affine terms); the fixed inputs' multipliers come from the Lagrangian's gradient in
//! `u` with the pass's costates. The next set holds the free inputs beyond a bound and
//! the fixed inputs whose multiplier is positive (Hintermüller, Ito and Kunisch's
//! semismooth Newton step for boxes). A set the step leaves unchanged is optimal: every
//! free input inside its box, every fixed one pushing on its bound. Warm from the
//! unconstrained answer this takes a few passes where the interior point takes tens of
//! iterations; it is bounded by [`MAX_PASSES`] and its answer is accepted only when the
//! interior point's own KKT test passes on it, so a cycling or inaccurate set falls back
//! to the interior point.

use super::{
    Iterate, OcpQp, OcpSolution, Pattern, QpMethod, QpSettings, QpStatus, Residuals, Scales, Sides, gemtv,
    gemv, interior, rows_at,
};

/// Passes (each one Riccati factorisation) before the interior point takes over.
pub(super) const MAX_PASSES: usize = 12;

/// One side of an input's box: the bound and the row (its index, `|coefficient|`, and
/// whether it is the row's upper side) that gives it.
#[derive(Clone, Copy, Debug)]
struct Bound {
    value: f64,
    row: Option<(usize, f64, bool)>,
}

/// Each input's box at each stage, gathered from rows that each bound one input.
pub(super) struct Boxes {
    lo: Vec<Vec<Bound>>,
    hi: Vec<Vec<Bound>>,
    /// Whether every row is such a row (the active set applies).
    pub(super) complete: bool,
}

impl Boxes {
    /// The boxes, or `None` when one is empty (the interior point then reports the
    /// program as it is). Rows that involve a state or more than one input are left out
    /// (and the boxes are not [`Boxes::complete`]).
    pub(super) fn of(qp: &OcpQp, pat: &[Pattern]) -> Option<Self> {
        let mut complete = true;
        let mut lo = Vec::with_capacity(qp.stages.len());
        let mut hi = Vec::with_capacity(qp.stages.len());
        for (s, p) in qp.stages.iter().zip(pat) {
            let nu = s.r.nrows();
            let mut l = vec![
                Bound {
                    value: f64::NEG_INFINITY,
                    row: None
                };
                nu
            ];
            let mut h = vec![
                Bound {
                    value: f64::INFINITY,
                    row: None
                };
                nu
            ];
            for i in 0..s.lower.len() {
                let (lower, upper) = (s.lower[i], s.upper[i]);
                let &[j] = p.cu[i].as_slice() else {
                    // A zero row is vacuous when its interval holds 0 (`check` has made
                    // sure it is an interval).
                    complete &= p.cu[i].is_empty() && p.cx[i].is_empty() && lower <= 0.0 && 0.0 <= upper;
                    continue;
                };
                if !p.cx[i].is_empty() {
                    complete = false;
                    continue;
                }
                let c = s.cu[(i, j)];
                // `c u` in [lower, upper]: u's lower side from the row's lower side when
                // `c > 0`, from its upper side otherwise.
                let (from_lo, from_hi) = if c > 0.0 {
                    ((lower / c, false), (upper / c, true))
                } else {
                    ((upper / c, true), (lower / c, false))
                };
                if from_lo.0 > l[j].value {
                    l[j] = Bound {
                        value: from_lo.0,
                        row: Some((i, c.abs(), from_lo.1)),
                    };
                }
                if from_hi.0 < h[j].value {
                    h[j] = Bound {
                        value: from_hi.0,
                        row: Some((i, c.abs(), from_hi.1)),
                    };
                }
            }
            if l.iter().zip(&h).any(|(l, h)| l.value > h.value) {
                return None;
            }
            lo.push(l);
            hi.push(h);
        }
        Some(Self { lo, hi, complete })
    }
}

impl Boxes {
    /// Input `j`'s box at stage `k`.
    pub(super) fn of_input(&self, k: usize, j: usize) -> (f64, f64) {
        (self.lo[k][j].value, self.hi[k][j].value)
    }
}

/// Where an input is: free, or fixed at its lower or upper bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum At {
    Free,
    Lower,
    Upper,
}

/// The program with the inputs of `set` fixed at their bounds, solved by one Riccati
/// pass (`qp` has no rows here; its stages are changed for the pass and restored).
fn solve_fixed(qp: &mut OcpQp, settings: &QpSettings, boxes: &Boxes, set: &[Vec<At>]) -> OcpSolution {
    let n = qp.stages.len();
    let mut fixed: Vec<Vec<f64>> = Vec::with_capacity(n - 1);
    let mut saved = Vec::new();
    for (k, at_k) in set.iter().enumerate().take(n - 1) {
        let v: Vec<f64> = at_k
            .iter()
            .enumerate()
            .map(|(j, at)| match at {
                At::Free => 0.0,
                At::Lower => boxes.lo[k][j].value,
                At::Upper => boxes.hi[k][j].value,
            })
            .collect();
        if at_k.iter().any(|a| *a != At::Free) {
            let s = &mut qp.stages[k];
            let (_, b, c) = s.dynamics.as_mut().expect("checked");
            saved.push((
                k,
                b.clone(),
                s.s.clone(),
                s.r.clone(),
                s.qv.clone(),
                s.rv.clone(),
                c.clone(),
            ));
            // u = w + v, v the fixed values: its terms move into r, q and b, and w's
            // fixed entries are held at zero by a unit curvature alone.
            gemv(&mut s.rv, &s.r, &v, true);
            gemtv(&mut s.qv, &s.s, &v, true);
            gemv(c, b, &v, true);
            for (j, at) in at_k.iter().enumerate() {
                if *at != At::Free {
                    b.col_mut(j).fill(0.0);
                    s.s.row_mut(j).fill(0.0);
                    s.r.row_mut(j).fill(0.0);
                    s.r.col_mut(j).fill(0.0);
                    s.r[(j, j)] = 1.0;
                    s.rv[j] = 0.0;
                }
            }
        }
        fixed.push(v);
    }
    let mut sol = interior(qp, settings);
    for (k, b, s_, r, qv, rv, c) in saved {
        let s = &mut qp.stages[k];
        let dynamics = s.dynamics.as_mut().expect("checked");
        (dynamics.1, dynamics.2) = (b, c);
        (s.s, s.r, s.qv, s.rv) = (s_, r, qv, rv);
    }
    if sol.status == QpStatus::Solved {
        for (k, v) in fixed.iter().enumerate() {
            for (j, at) in set[k].iter().enumerate() {
                if *at != At::Free {
                    sol.u[k][j] = v[j];
                }
            }
        }
    }
    sol
}

/// The gradient of the Lagrangian in `u_k` without the rows' terms: `R u + S x + r + B^T pi`.
fn input_gradient(qp: &OcpQp, sol: &OcpSolution, k: usize) -> Vec<f64> {
    let s = &qp.stages[k];
    let (_, b, _) = s.dynamics.as_ref().expect("checked");
    let mut g = s.rv.clone();
    gemv(&mut g, &s.r, &sol.u[k], true);
    gemv(&mut g, &s.s, &sol.x[k], true);
    gemtv(&mut g, b, &sol.pi[k], true);
    g
}

/// The active-set solve from the unconstrained answer `free` (which breaks some row),
/// `pat` the rows' pattern. The rows are moved out of `qp` for the passes and back.
/// `None` when it did not reach a set that passes the KKT test within [`MAX_PASSES`].
pub(super) fn solve(
    qp: &mut OcpQp,
    pat: &[Pattern],
    settings: &QpSettings,
    boxes: &Boxes,
    free: &OcpSolution,
) -> Option<OcpSolution> {
    let rows = super::take_rows(qp);
    let found = passes(qp, settings, boxes, free);
    super::put_rows(qp, rows);
    let Settled {
        sol,
        set,
        mult,
        passes,
    } = found?;
    let lambda = multipliers(qp, boxes, &set, &mult);
    let mut u = sol.u;
    u.push(Vec::new());
    kkt_checked(qp, pat, settings, (sol.x, u, sol.pi), lambda, passes)
}

/// Where the passes stopped: the last pass's answer, the set, its fixed inputs'
/// multipliers and the passes taken.
struct Settled {
    sol: OcpSolution,
    set: Vec<Vec<At>>,
    mult: Vec<Vec<f64>>,
    passes: usize,
}

/// The passes (`qp` without its rows) until the set stays.
fn passes(qp: &mut OcpQp, settings: &QpSettings, boxes: &Boxes, free: &OcpSolution) -> Option<Settled> {
    let n = qp.stages.len();
    let tol_of = |b: f64| 1e-12 * (1.0 + b.abs());
    // The first set: the unconstrained answer's inputs beyond a bound.
    let mut set: Vec<Vec<At>> = (0..n - 1)
        .map(|k| {
            free.u[k]
                .iter()
                .enumerate()
                .map(|(j, u)| {
                    let (l, h) = (boxes.lo[k][j].value, boxes.hi[k][j].value);
                    if *u > h + tol_of(h) {
                        At::Upper
                    } else if *u < l - tol_of(l) {
                        At::Lower
                    } else {
                        At::Free
                    }
                })
                .collect()
        })
        .collect();
    for pass in 1..=MAX_PASSES {
        let sol = solve_fixed(qp, settings, boxes, &set);
        if sol.status != QpStatus::Solved {
            return None;
        }
        let mut changed = false;
        let mut mult: Vec<Vec<f64>> = Vec::with_capacity(n - 1);
        for (k, set_k) in set.iter_mut().enumerate() {
            let g = input_gradient(qp, &sol, k);
            let mut m = vec![0.0; g.len()];
            for j in 0..g.len() {
                let (l, h) = (boxes.lo[k][j].value, boxes.hi[k][j].value);
                let u = sol.u[k][j];
                let next = match set_k[j] {
                    // The multiplier of `u <= h` is `-g`, of `u >= l` is `g`.
                    At::Upper => {
                        m[j] = -g[j];
                        if m[j] < 0.0 { At::Free } else { At::Upper }
                    }
                    At::Lower => {
                        m[j] = g[j];
                        if m[j] < 0.0 { At::Free } else { At::Lower }
                    }
                    At::Free if u > h + tol_of(h) => At::Upper,
                    At::Free if u < l - tol_of(l) => At::Lower,
                    At::Free => At::Free,
                };
                changed |= next != set_k[j];
                set_k[j] = next;
            }
            mult.push(m);
        }
        if !changed {
            return Some(Settled {
                sol,
                set,
                mult,
                passes: pass,
            });
        }
    }
    None
}

/// The rows' multipliers `(lower, upper)` of the fixed inputs' multipliers `mult`
/// (each on the row that gives its bound, divided by the row's coefficient).
fn multipliers(qp: &OcpQp, boxes: &Boxes, set: &[Vec<At>], mult: &[Vec<f64>]) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut lambda: Vec<(Vec<f64>, Vec<f64>)> = qp
        .stages
        .iter()
        .map(|s| (vec![0.0; s.ng()], vec![0.0; s.ng()]))
        .collect();
    for (k, set_k) in set.iter().enumerate() {
        for (j, at) in set_k.iter().enumerate() {
            let bound = match at {
                At::Free => continue,
                At::Lower => boxes.lo[k][j],
                At::Upper => boxes.hi[k][j],
            };
            let (row, c, upper_side) = bound.row.expect("a fixed input has a finite bound");
            let l = mult[k][j] / c;
            if upper_side {
                lambda[k].1[row] = l;
            } else {
                lambda[k].0[row] = l;
            }
        }
    }
    lambda
}

/// States, inputs (the last stage's empty) and dynamics multipliers.
type Primal = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<Vec<f64>>);

/// The answer and its rows' multipliers `(lower, upper)`, if it passes the interior
/// point's KKT test on the whole program.
fn kkt_checked(
    qp: &OcpQp,
    pat: &[Pattern],
    settings: &QpSettings,
    (x, u, pi): Primal,
    lambda: Vec<(Vec<f64>, Vec<f64>)>,
    passes: usize,
) -> Option<OcpSolution> {
    let st = &qp.stages;
    let n = st.len();
    let mut sides = Vec::with_capacity(n);
    for (k, (l_l, l_u)) in lambda.into_iter().enumerate() {
        let s = &st[k];
        let mut g = vec![0.0; s.ng()];
        rows_at(s, &pat[k], &x[k], &u[k], &mut g);
        let mut d = Sides::default();
        // An active side's slack is zero: what the row misses by is the bound residual.
        for (i, gi) in g.iter().enumerate() {
            let (lo, hi) = (s.lower[i].is_finite(), s.upper[i].is_finite());
            d.s_l.push(if lo && l_l[i] == 0.0 {
                (gi - s.lower[i]).max(0.0)
            } else {
                0.0
            });
            d.s_u.push(if hi && l_u[i] == 0.0 {
                (s.upper[i] - gi).max(0.0)
            } else {
                0.0
            });
        }
        (d.l_l, d.l_u) = (l_l, l_u);
        sides.push(d);
    }
    let iterate = Iterate { x, u, pi, sides };
    let mut res = Residuals::zeros(st);
    let (mut g, mut w) = (Vec::new(), Vec::new());
    iterate.residuals(st, pat, &mut res, &mut g, &mut w);
    let [stat, stat_scaled, dynr, bnd] = res.norms(st);
    let scales = Scales::of(qp);
    // Complementary by construction: an active side's slack is zero, an inactive side's
    // multiplier too (and the set's multipliers are not negative, or it would have
    // changed).
    let mu = 0.0;
    let solved = stat_scaled <= settings.tol
        && dynr <= settings.tol * scales.primal
        && bnd <= settings.tol * scales.primal;
    if !solved {
        return None;
    }
    let objective = iterate.objective(st);
    let Iterate { x, mut u, pi, sides } = iterate;
    u.truncate(n - 1);
    Some(OcpSolution {
        status: QpStatus::Solved,
        x,
        u,
        pi,
        lambda: sides.into_iter().map(|d| (d.l_l, d.l_u)).collect(),
        objective,
        iterations: 1 + passes,
        method: QpMethod::ActiveSet { passes },
        residuals: [stat, dynr, bnd, mu],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    #[test]
    fn a_row_on_two_inputs_is_not_a_box() {
        let mut st = super::super::OcpStage::new(2, 2);
        st.cx = Mat::zeros(1, 2);
        st.cu = Mat::zeros(1, 2);
        st.cu[(0, 0)] = 1.0;
        st.cu[(0, 1)] = 1.0;
        st.lower = vec![0.0];
        st.upper = vec![1.0];
        let qp = OcpQp {
            x0: vec![0.0; 2],
            stages: vec![st],
        };
        let pat: Vec<Pattern> = qp.stages.iter().map(Pattern::of).collect();
        assert!(!Boxes::of(&qp, &pat).expect("not empty").complete);
    }
}
