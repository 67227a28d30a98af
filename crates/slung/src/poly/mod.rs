//! Piecewise polynomials on local time, and minimum-derivative planning through
//! waypoints (the load path and tension paths of the flatness planner, paper IV-C).
//!
//! Segment `k` spans `[t_k, t_{k+1}]` with length `h_k` and is the polynomial
//! `p_k(t) = sum_j c_kj s^j` in the local time `s = (t - t_k) / h_k` in `[0, 1]`, so its
//! conditioning does not depend on where time zero is (the paper's global-time monomials
//! lose digits as `t` grows).

mod band;
mod plan;

pub use plan::{
    FixedDerivative, MAX_DEGREE, MAX_WAYPOINTS, Objective, PlanError, PlanSettings, SampledBound, plan,
};

/// A vector-valued piecewise polynomial of one degree on local time per segment.
///
/// ```
/// use slung::poly::PiecewisePolynomial;
/// // One segment on [1, 3] of p(s) = s^2 in local time s = (t - 1) / 2, one dimension.
/// let p = PiecewisePolynomial::new(vec![1.0, 3.0], 2, 1, vec![0.0, 0.0, 1.0]).unwrap();
/// assert_eq!(p.value(2.0), vec![0.25]);
/// assert_eq!(p.derivative(2.0, 1), vec![0.5]); // 2 s / h
/// assert_eq!(p.derivative(2.0, 2), vec![0.5]); // 2 / h^2
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct PiecewisePolynomial {
    times: Vec<f64>,
    degree: usize,
    dim: usize,
    /// `coeffs[(k * dim + d) * (degree + 1) + j]`: segment `k`, dimension `d`, power `j`.
    coeffs: Vec<f64>,
}

/// `j! / (j - r)!` (zero when `r > j`).
pub(crate) fn falling(j: usize, r: usize) -> f64 {
    if r > j {
        return 0.0;
    }
    ((j - r + 1)..=j).fold(1.0, |a, v| a * v as f64)
}

impl PiecewisePolynomial {
    /// From knot times (at least two, strictly increasing), the degree, the dimension and
    /// the coefficients in the layout `[(segment * dim + d) * (degree + 1) + power]`.
    pub fn new(times: Vec<f64>, degree: usize, dim: usize, coeffs: Vec<f64>) -> Result<Self, PlanError> {
        plan::check_times(&times)?;
        if dim == 0 {
            return Err(PlanError::Input(
                "a polynomial needs at least one dimension".into(),
            ));
        }
        let want = (times.len() - 1) * dim * (degree + 1);
        if coeffs.len() != want || coeffs.iter().any(|c| !c.is_finite()) {
            return Err(PlanError::Input(format!(
                "{} segments of degree {degree} in {dim} dimensions need {want} finite coefficients, got {}",
                times.len() - 1,
                coeffs.len()
            )));
        }
        Ok(Self {
            times,
            degree,
            dim,
            coeffs,
        })
    }

    /// The constant `value` on `[start, end]`.
    pub fn constant(value: &[f64], start: f64, end: f64) -> Result<Self, PlanError> {
        Self::new(vec![start, end], 0, value.len(), value.to_vec())
    }

    /// Knot times.
    pub fn times(&self) -> &[f64] {
        &self.times
    }
    /// Degree of every segment.
    pub fn degree(&self) -> usize {
        self.degree
    }
    /// Dimension of the value.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Number of segments.
    pub fn segments(&self) -> usize {
        self.times.len() - 1
    }
    /// First time.
    pub fn start(&self) -> f64 {
        self.times[0]
    }
    /// Last time.
    pub fn end(&self) -> f64 {
        self.times[self.times.len() - 1]
    }
    /// Coefficients of segment `k`, dimension `d`, by power (local time).
    pub fn coefficients(&self, k: usize, d: usize) -> &[f64] {
        let m = self.degree + 1;
        &self.coeffs[(k * self.dim + d) * m..(k * self.dim + d + 1) * m]
    }

    /// The segment holding `t` (clamped to the first and last) and its local time.
    fn locate(&self, t: f64) -> (usize, f64) {
        crate::trajectory::segment(&self.times, t)
    }

    /// Derivatives of orders `0 ..= max_order` at `t` on segment `k` and local time `s`.
    fn derivatives_on(&self, k: usize, s: f64, max_order: usize, out: &mut [f64]) {
        let h = self.times[k + 1] - self.times[k];
        for r in 0..=max_order {
            let scale = h.powi(-(r as i32));
            for d in 0..self.dim {
                let c = self.coefficients(k, d);
                // Horner on the r-th derivative's coefficients.
                let mut acc = 0.0;
                for j in (r..=self.degree).rev() {
                    acc = acc * s + c[j] * falling(j, r);
                }
                out[r * self.dim + d] = acc * scale;
            }
        }
    }

    /// Derivatives of orders `0 ..= max_order` at `t` (clamped to `[start, end]`), into
    /// `out[order * dim + d]`.
    pub fn derivatives_into(&self, t: f64, max_order: usize, out: &mut [f64]) {
        let (k, s) = self.locate(t);
        self.derivatives_on(k, s, max_order, out);
    }

    /// The `order`-th derivative at `t` (clamped to `[start, end]`).
    pub fn derivative(&self, t: f64, order: usize) -> Vec<f64> {
        let mut all = vec![0.0; (order + 1) * self.dim];
        self.derivatives_into(t, order, &mut all);
        all[order * self.dim..].to_vec()
    }

    /// The value at `t` (clamped to `[start, end]`).
    pub fn value(&self, t: f64) -> Vec<f64> {
        self.derivative(t, 0)
    }

    /// The largest jump of any derivative of order `0 ..= order` across the interior
    /// knots, relative to `max(1, |derivative|)`: zero (to rounding) for a path with that
    /// many continuous derivatives.
    pub fn continuity_error(&self, order: usize) -> f64 {
        let len = (order + 1) * self.dim;
        let (mut left, mut right) = (vec![0.0; len], vec![0.0; len]);
        let mut worst = 0.0f64;
        for k in 1..self.segments() {
            self.derivatives_on(k - 1, 1.0, order, &mut left);
            self.derivatives_on(k, 0.0, order, &mut right);
            for (a, b) in left.iter().zip(&right) {
                worst = worst.max((a - b).abs() / a.abs().max(b.abs()).max(1.0));
            }
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_follow_the_chain_rule() {
        // p(s) = 1 + 2 s + 3 s^3 on [2, 6] (h = 4).
        let p = PiecewisePolynomial::new(vec![2.0, 6.0], 3, 1, vec![1.0, 2.0, 0.0, 3.0]).unwrap();
        let t = 3.0;
        let s = 0.25;
        assert!((p.value(t)[0] - (1.0 + 2.0 * s + 3.0 * s * s * s)).abs() < 1e-15);
        assert!((p.derivative(t, 1)[0] - (2.0 + 9.0 * s * s) / 4.0).abs() < 1e-15);
        assert!((p.derivative(t, 2)[0] - 18.0 * s / 16.0).abs() < 1e-15);
        assert!((p.derivative(t, 3)[0] - 18.0 / 64.0).abs() < 1e-15);
        assert_eq!(p.derivative(t, 4)[0], 0.0);
        assert!(PiecewisePolynomial::new(vec![2.0, 2.0], 3, 1, vec![0.0; 4]).is_err());
        assert!(PiecewisePolynomial::new(vec![0.0, 1.0], 3, 1, vec![0.0; 3]).is_err());
    }
}
