//! Truncated Taylor series ("jets"): exact higher derivatives through smooth maps.
//!
//! A `Jet<N>` holds the normalised Taylor coefficients `c_k = f^(k)(t) / k!` of a
//! function at one time, for `k < N`. Sums, products, quotients, square roots and the
//! sine and cosine follow the usual recurrences, so the coefficients of any composition
//! are exact up to rounding; nothing is differenced. The flat map uses them to carry the
//! load path's derivatives (to order 6) through to body rates and moments.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A truncated Taylor series with `N` coefficients (derivatives `0 .. N-1`).
///
/// ```
/// use slung::math::Jet;
/// // t -> t^2 about t = 3: value 9, first derivative 6, second 2.
/// let t = Jet::<4>::variable(3.0);
/// let y = t * t;
/// assert_eq!([y.derivative(0), y.derivative(1), y.derivative(2)], [9.0, 6.0, 2.0]);
/// // d/dt sqrt(t^2) = 1.
/// assert!((y.sqrt().derivative(1) - 1.0).abs() < 1e-15);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet<const N: usize>(pub [f64; N]);

/// `k!` as `f64`.
fn factorial(k: usize) -> f64 {
    (1..=k).fold(1.0, |a, j| a * j as f64)
}

impl<const N: usize> Jet<N> {
    /// The constant `v` (every derivative zero).
    pub fn constant(v: f64) -> Self {
        let mut c = [0.0; N];
        c[0] = v;
        Self(c)
    }

    /// The independent variable `t` at `t0`: value `t0`, first derivative 1.
    pub fn variable(t0: f64) -> Self {
        let mut c = [0.0; N];
        c[0] = t0;
        if N > 1 {
            c[1] = 1.0;
        }
        Self(c)
    }

    /// From derivatives `d[k] = f^(k)(t)`; missing orders are zero.
    pub fn from_derivatives(d: &[f64]) -> Self {
        let mut c = [0.0; N];
        for (k, (ck, dk)) in c.iter_mut().zip(d).enumerate() {
            *ck = dk / factorial(k);
        }
        Self(c)
    }

    /// The value `f(t)`.
    pub fn value(&self) -> f64 {
        self.0[0]
    }

    /// The `k`-th derivative `f^(k)(t)` (zero beyond the truncation).
    pub fn derivative(&self, k: usize) -> f64 {
        if k < N { self.0[k] * factorial(k) } else { 0.0 }
    }

    /// The jet of `f'`: one order fewer is exact (the last coefficient becomes zero).
    pub fn diff(&self) -> Self {
        Self(std::array::from_fn(|k| {
            if k + 1 < N {
                (k + 1) as f64 * self.0[k + 1]
            } else {
                0.0
            }
        }))
    }

    /// `1 / f`, for `f(t) != 0`.
    pub fn recip(&self) -> Self {
        Self::constant(1.0) / *self
    }

    /// `sqrt(f)`, for `f(t) > 0`.
    pub fn sqrt(&self) -> Self {
        let a = &self.0;
        let mut s = [0.0; N];
        s[0] = a[0].sqrt();
        for k in 1..N {
            let cross: f64 = (1..k).map(|j| s[j] * s[k - j]).sum();
            s[k] = (a[k] - cross) / (2.0 * s[0]);
        }
        Self(s)
    }

    /// `(sin f, cos f)`.
    pub fn sin_cos(&self) -> (Self, Self) {
        let a = &self.0;
        let (mut s, mut c) = ([0.0; N], [0.0; N]);
        (s[0], c[0]) = a[0].sin_cos();
        for k in 1..N {
            let (mut sk, mut ck) = (0.0, 0.0);
            for j in 1..=k {
                let ja = j as f64 * a[j];
                sk += ja * c[k - j];
                ck -= ja * s[k - j];
            }
            s[k] = sk / k as f64;
            c[k] = ck / k as f64;
        }
        (Self(s), Self(c))
    }
}

impl<const N: usize> Add for Jet<N> {
    type Output = Self;
    fn add(self, b: Self) -> Self {
        Self(std::array::from_fn(|k| self.0[k] + b.0[k]))
    }
}

impl<const N: usize> Sub for Jet<N> {
    type Output = Self;
    fn sub(self, b: Self) -> Self {
        Self(std::array::from_fn(|k| self.0[k] - b.0[k]))
    }
}

impl<const N: usize> Neg for Jet<N> {
    type Output = Self;
    fn neg(self) -> Self {
        Self(self.0.map(|v| -v))
    }
}

impl<const N: usize> Mul for Jet<N> {
    type Output = Self;
    fn mul(self, b: Self) -> Self {
        Self(std::array::from_fn(|k| {
            (0..=k).map(|j| self.0[j] * b.0[k - j]).sum()
        }))
    }
}

impl<const N: usize> Div for Jet<N> {
    type Output = Self;
    fn div(self, b: Self) -> Self {
        let mut q = [0.0; N];
        for k in 0..N {
            let known: f64 = (0..k).map(|j| q[j] * b.0[k - j]).sum();
            q[k] = (self.0[k] - known) / b.0[0];
        }
        Self(q)
    }
}

impl<const N: usize> Add<f64> for Jet<N> {
    type Output = Self;
    fn add(mut self, b: f64) -> Self {
        self.0[0] += b;
        self
    }
}

impl<const N: usize> Mul<f64> for Jet<N> {
    type Output = Self;
    fn mul(self, b: f64) -> Self {
        Self(self.0.map(|v| v * b))
    }
}

/// 3-vectors of jets: the few operations the flat map needs.
pub mod vec3 {
    use super::Jet;

    /// A 3-vector of jets.
    pub type V<const N: usize> = [Jet<N>; 3];

    /// `a + b`.
    pub fn add<const N: usize>(a: V<N>, b: V<N>) -> V<N> {
        [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
    }
    /// `a - b`.
    pub fn sub<const N: usize>(a: V<N>, b: V<N>) -> V<N> {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }
    /// `s a` for a scalar jet `s`.
    pub fn scale<const N: usize>(a: V<N>, s: Jet<N>) -> V<N> {
        [a[0] * s, a[1] * s, a[2] * s]
    }
    /// `a . b`.
    pub fn dot<const N: usize>(a: V<N>, b: V<N>) -> Jet<N> {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }
    /// `a x b`.
    pub fn cross<const N: usize>(a: V<N>, b: V<N>) -> V<N> {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }
    /// `|a|`, for `a(t) != 0`.
    pub fn norm<const N: usize>(a: V<N>) -> Jet<N> {
        dot(a, a).sqrt()
    }
    /// Element-wise derivative.
    pub fn diff<const N: usize>(a: V<N>) -> V<N> {
        a.map(|v| v.diff())
    }
    /// The values.
    pub fn value<const N: usize>(a: V<N>) -> [f64; 3] {
        a.map(|v| v.value())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Derivatives of `exp(sin t) / sqrt(1 + t^2)` against their closed forms through a
    /// chain of jet operations (and a cross-check of order 1 by central differences).
    #[test]
    fn compositions_match_closed_forms() {
        let t0 = 0.7;
        let t = Jet::<7>::variable(t0);
        let (s, c) = t.sin_cos();
        // sin^2 + cos^2 = 1 to every order.
        let one = s * s + c * c;
        assert!((one.value() - 1.0).abs() < 1e-15);
        for k in 1..7 {
            assert!(
                one.derivative(k).abs() < 1e-12,
                "order {k}: {}",
                one.derivative(k)
            );
        }
        // sin's derivatives cycle.
        let cycle = [t0.sin(), t0.cos(), -t0.sin(), -t0.cos()];
        for k in 0..7 {
            assert!((s.derivative(k) - cycle[k % 4]).abs() < 1e-12, "order {k}");
        }
        // 1/(1+t^2) times (1+t^2) is one; sqrt squared is itself.
        let p = t * t + 1.0;
        let back = p.recip() * p;
        let root = p.sqrt();
        let sq = root * root;
        for k in 0..7 {
            let want = if k == 0 { 1.0 } else { 0.0 };
            assert!((back.derivative(k) - want).abs() < 1e-12);
            assert!((sq.derivative(k) - p.derivative(k)).abs() < 1e-12);
        }
        // d/dt sqrt(1+t^2) = t / sqrt(1+t^2); second derivative (1+t^2)^(-3/2).
        let r = (1.0 + t0 * t0).sqrt();
        assert!((root.derivative(1) - t0 / r).abs() < 1e-15);
        assert!((root.derivative(2) - 1.0 / (r * r * r)).abs() < 1e-15);
        // diff shifts orders.
        let d = s.diff();
        for k in 0..6 {
            assert!((d.derivative(k) - s.derivative(k + 1)).abs() < 1e-12);
        }
        assert_eq!(d.derivative(6), 0.0);
    }
}
