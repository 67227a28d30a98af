//! Dual numbers with `W` derivative directions at once: one pass of a [`Scalar`]
//! function through them gives `W` columns of its Jacobian for the price of one value
//! and `W` derivative lanes (fixed-size arrays the compiler vectorises), where `W`
//! passes of `Dual64` would compute the value `W` times. The value is computed by the
//! same operations as in `f64`, so it is the `f64` function's to the bit. The NMPC's
//! sensitivities of an RK4 interval take 6 passes of `DualVec<9>` for paper3 instead of
//! 54 of `Dual64`.

use super::Scalar;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// A value and its derivatives along `W` directions.
///
/// ```
/// use slung::math::{DualVec, Scalar};
/// // f(x, y) = x y + sin x at (2, 3): gradient (3 + cos 2, 2).
/// let x = DualVec::<2>::seeded(2.0, 0);
/// let y = DualVec::<2>::seeded(3.0, 1);
/// let f = x * y + x.sin();
/// assert_eq!(f.re, 6.0 + 2f64.sin());
/// assert_eq!(f.eps, [3.0 + 2f64.cos(), 2.0]);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DualVec<const W: usize> {
    /// The value.
    pub re: f64,
    /// The derivative along each direction.
    pub eps: [f64; W],
}

impl<const W: usize> DualVec<W> {
    /// The value `re` with derivatives `eps`.
    #[inline(always)]
    pub fn new(re: f64, eps: [f64; W]) -> Self {
        Self { re, eps }
    }

    /// The variable `re` along direction `k` (its derivative 1 there, 0 elsewhere; no
    /// direction if `k >= W`).
    #[inline(always)]
    pub fn seeded(re: f64, k: usize) -> Self {
        let mut eps = [0.0; W];
        if k < W {
            eps[k] = 1.0;
        }
        Self { re, eps }
    }

    /// `f(re)` with derivative `df` (the chain rule).
    #[inline(always)]
    fn chain(self, f: f64, df: f64) -> Self {
        Self {
            re: f,
            eps: self.eps.map(|e| e * df),
        }
    }
}

impl<const W: usize> From<f64> for DualVec<W> {
    #[inline(always)]
    fn from(re: f64) -> Self {
        Self { re, eps: [0.0; W] }
    }
}

impl<const W: usize> Add for DualVec<W> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self {
            re: self.re + o.re,
            eps: std::array::from_fn(|k| self.eps[k] + o.eps[k]),
        }
    }
}

impl<const W: usize> Sub for DualVec<W> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self {
            re: self.re - o.re,
            eps: std::array::from_fn(|k| self.eps[k] - o.eps[k]),
        }
    }
}

impl<const W: usize> Mul for DualVec<W> {
    type Output = Self;
    // The product rule adds.
    #[allow(clippy::suspicious_arithmetic_impl)]
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Self {
            re: self.re * o.re,
            eps: std::array::from_fn(|k| self.eps[k] * o.re + o.eps[k] * self.re),
        }
    }
}

impl<const W: usize> Div for DualVec<W> {
    type Output = Self;
    // The quotient rule subtracts and multiplies.
    #[allow(clippy::suspicious_arithmetic_impl)]
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        // The value by a true division, so that it is f64's to the bit.
        let inv = 1.0 / o.re;
        let q = self.re / o.re;
        Self {
            re: q,
            eps: std::array::from_fn(|k| (self.eps[k] - o.eps[k] * q) * inv),
        }
    }
}

impl<const W: usize> Neg for DualVec<W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self {
            re: -self.re,
            eps: self.eps.map(|e| -e),
        }
    }
}

impl<const W: usize> Add<f64> for DualVec<W> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: f64) -> Self {
        Self {
            re: self.re + o,
            eps: self.eps,
        }
    }
}

impl<const W: usize> Sub<f64> for DualVec<W> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: f64) -> Self {
        Self {
            re: self.re - o,
            eps: self.eps,
        }
    }
}

impl<const W: usize> Mul<f64> for DualVec<W> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        Self {
            re: self.re * o,
            eps: self.eps.map(|e| e * o),
        }
    }
}

impl<const W: usize> Div<f64> for DualVec<W> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: f64) -> Self {
        Self {
            re: self.re / o,
            eps: self.eps.map(|e| e / o),
        }
    }
}

macro_rules! assign {
    ($trait:ident, $method:ident, $op:tt) => {
        impl<const W: usize> $trait for DualVec<W> {
            #[inline(always)]
            fn $method(&mut self, o: Self) {
                *self = *self $op o;
            }
        }
    };
}
assign!(AddAssign, add_assign, +);
assign!(SubAssign, sub_assign, -);
assign!(MulAssign, mul_assign, *);
assign!(DivAssign, div_assign, /);

impl<const W: usize> Scalar for DualVec<W> {
    #[inline(always)]
    fn re(&self) -> f64 {
        self.re
    }
    #[inline(always)]
    fn sqrt(&self) -> Self {
        let s = self.re.sqrt();
        self.chain(s, 0.5 / s)
    }
    #[inline(always)]
    fn recip(&self) -> Self {
        let r = 1.0 / self.re;
        self.chain(r, -r * r)
    }
    #[inline(always)]
    fn sin(&self) -> Self {
        let (s, c) = self.re.sin_cos();
        self.chain(s, c)
    }
    #[inline(always)]
    fn cos(&self) -> Self {
        let (s, c) = self.re.sin_cos();
        self.chain(c, -s)
    }
    #[inline(always)]
    fn atan2(&self, x: Self) -> Self {
        // d atan2(y, x) = (x dy - y dx) / (x^2 + y^2).
        let (y, xr) = (self.re, x.re);
        let inv = 1.0 / (xr * xr + y * y);
        Self {
            re: y.atan2(xr),
            eps: std::array::from_fn(|k| (xr * self.eps[k] - y * x.eps[k]) * inv),
        }
    }
    #[inline(always)]
    fn powi(&self, n: i32) -> Self {
        match n {
            0 => Self::from(1.0),
            _ => self.chain(self.re.powi(n), f64::from(n) * self.re.powi(n - 1)),
        }
    }
    #[inline(always)]
    fn ln(&self) -> Self {
        self.chain(self.re.ln(), 1.0 / self.re)
    }
    #[inline(always)]
    fn exp(&self) -> Self {
        let e = self.re.exp();
        self.chain(e, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::Dual64;

    /// A function through every operation, generic in the scalar.
    fn f<T: Scalar>(x: T, y: T) -> T {
        let mut a = (x * y + x.sin() - y.cos() / x) * 1.5 - 0.25;
        a += (x * x + y * y).sqrt().recip();
        a -= y.atan2(x) + (-x + 2.0) / 3.0;
        a *= x - 0.5;
        a /= y + 4.0;
        a += (x * x).ln() * y.exp() + x.powi(3) - y.powi(-2) + x.powi(0);
        a
    }

    #[test]
    fn every_lane_is_a_dual64_pass() {
        let (x0, y0) = (0.7, -1.3);
        let v = f(DualVec::<3>::seeded(x0, 0), DualVec::<3>::seeded(y0, 1));
        let dx = f(Dual64::new(x0, 1.0), Dual64::from(y0));
        let dy = f(Dual64::from(x0), Dual64::new(y0, 1.0));
        assert_eq!(v.re, dx.re);
        assert_eq!(v.re, f(x0, y0), "the value is f64's to the bit");
        // The same rules with the quotient's and arctangent's terms grouped otherwise:
        // a few roundings apart over the function's dozen operations.
        assert!((v.eps[0] - dx.eps).abs() <= 1e-14 * dx.eps.abs());
        assert!((v.eps[1] - dy.eps).abs() <= 1e-14 * dy.eps.abs());
        assert_eq!(v.eps[2], 0.0);
    }
}
