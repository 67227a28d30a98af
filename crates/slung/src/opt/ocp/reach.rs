//! A quick certificate of infeasibility: a row that no inputs within their boxes can
//! bring into its interval from `x_0`, every other row ignored.
//!
//! Row `i` at stage `k` reads `c^T x_k + d^T u_k`; with `w_k = c` and `w_j = A_j^T w_{j+1}`
//! it is `w_0^T x_0 + sum_j (w_{j+1}^T b_j + (B_j^T w_{j+1})^T u_j) + d^T u_k`, whose
//! range over the boxes is exact term by term. An NMPC's tension band is the case: a
//! cable going slack at the first nodes whatever the rotors do, which the interior
//! point would take its whole iteration budget of growing multipliers to call
//! infeasible. Each row costs `k` products with `A^T`, so only the first
//! [`REACH_STAGES`] stages are looked at.

use super::active::Boxes;
use super::{OcpQp, Pattern, gemtv};

/// Stages after the first whose rows are checked.
pub(super) const REACH_STAGES: usize = 4;

/// The range of `g^T u` over stage `k`'s input boxes (a side infinite where a box is).
fn range(g: &[f64], boxes: &Boxes, k: usize) -> (f64, f64) {
    let mut out = (0.0, 0.0);
    for (j, gj) in g.iter().enumerate() {
        if *gj == 0.0 {
            continue;
        }
        let (lo, hi) = boxes.of_input(k, j);
        let (a, b) = (gj * lo, gj * hi);
        out.0 += a.min(b);
        out.1 += a.max(b);
    }
    out
}

/// The first `(stage, row)` whose interval cannot be reached, if any: a zero row at any
/// stage, any other row among stages `1 ..= REACH_STAGES`.
pub(super) fn unreachable_row(qp: &OcpQp, pat: &[Pattern], boxes: &Boxes) -> Option<(usize, usize)> {
    let st = &qp.stages;
    // A zero row whose interval leaves out 0, at any stage.
    for (k, (s, p)) in st.iter().zip(pat).enumerate() {
        for i in 0..s.lower.len() {
            if p.cx[i].is_empty() && p.cu[i].is_empty() && !(s.lower[i] <= 0.0 && 0.0 <= s.upper[i]) {
                return Some((k, i));
            }
        }
    }
    for k in 1..st.len().min(REACH_STAGES + 1) {
        let s = &st[k];
        for i in 0..s.lower.len() {
            if pat[k].cx[i].is_empty() {
                continue;
            }
            let mut w: Vec<f64> = (0..s.q.nrows()).map(|j| s.cx[(i, j)]).collect();
            let d: Vec<f64> = (0..s.r.nrows()).map(|j| s.cu[(i, j)]).collect();
            let (mut lo, mut hi) = range(&d, boxes, k);
            for j in (0..k).rev() {
                let (a, b, c) = st[j].dynamics.as_ref().expect("checked");
                let fixed: f64 = w.iter().zip(c).map(|(w, c)| w * c).sum();
                let mut g = vec![0.0; b.ncols()];
                gemtv(&mut g, b, &w, false);
                let (l, h) = range(&g, boxes, j);
                (lo, hi) = (lo + fixed + l, hi + fixed + h);
                let mut next = vec![0.0; a.ncols()];
                gemtv(&mut next, a, &w, false);
                w = next;
            }
            let at_x0: f64 = w.iter().zip(&qp.x0).map(|(w, x)| w * x).sum();
            (lo, hi) = (lo + at_x0, hi + at_x0);
            // A margin of rounding: only a clear miss is a certificate.
            let (lower, upper) = (s.lower[i], s.upper[i]);
            let missed = |reach: f64, bound: f64| 1e-9 * (1.0 + reach.abs() + bound.abs());
            if (hi.is_finite() && hi < lower - missed(hi, lower))
                || (lo.is_finite() && lo > upper + missed(lo, upper))
            {
                return Some((k, i));
            }
        }
    }
    None
}
