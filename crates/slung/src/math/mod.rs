//! Small math shared by every model: a scalar trait that both `f64` and num-dual
//! numbers satisfy, 3-vectors and unit quaternions on plain arrays, the SO(3)
//! exponential and logarithm, and a finite-difference Jacobian checker.
//!
//! Quaternions are `[w, x, y, z]` (MODEL.md's order) and rotate body vectors into the
//! world frame: `v_W = q * v_B * conj(q)`.

use num_dual::DualNum;

mod dual_vec;
mod jet;
pub use dual_vec::DualVec;
pub use jet::{Jet, vec3 as jet3};

/// A real scalar the models are generic over: `f64` itself, any num-dual number built
/// on `f64` (`Dual64`, hyper-duals, ...), or [`DualVec`] (many derivative directions in
/// one pass), so Jacobians and Hessian blocks come from the same code the simulator
/// runs. The operations are the ones the models use.
pub trait Scalar:
    Copy
    + std::fmt::Debug
    + From<f64>
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
    + std::ops::Add<f64, Output = Self>
    + std::ops::Sub<f64, Output = Self>
    + std::ops::Mul<f64, Output = Self>
    + std::ops::Div<f64, Output = Self>
    + std::ops::AddAssign
    + std::ops::SubAssign
    + std::ops::MulAssign
    + std::ops::DivAssign
{
    /// The plain value.
    fn re(&self) -> f64;
    /// Square root.
    fn sqrt(&self) -> Self;
    /// `1 / self`.
    fn recip(&self) -> Self;
    /// Sine.
    fn sin(&self) -> Self;
    /// Cosine.
    fn cos(&self) -> Self;
    /// `atan2(self, x)`.
    fn atan2(&self, x: Self) -> Self;
    /// `self^n`.
    fn powi(&self, n: i32) -> Self;
    /// Natural logarithm.
    fn ln(&self) -> Self;
    /// Exponential.
    fn exp(&self) -> Self;
}

impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {
    #[inline(always)]
    fn re(&self) -> f64 {
        num_dual::DualStruct::re(self)
    }
    #[inline(always)]
    fn sqrt(&self) -> Self {
        DualNum::sqrt(self)
    }
    #[inline(always)]
    fn recip(&self) -> Self {
        DualNum::recip(self)
    }
    #[inline(always)]
    fn sin(&self) -> Self {
        DualNum::sin(self)
    }
    #[inline(always)]
    fn cos(&self) -> Self {
        DualNum::cos(self)
    }
    #[inline(always)]
    fn atan2(&self, x: Self) -> Self {
        DualNum::atan2(self, x)
    }
    #[inline(always)]
    fn powi(&self, n: i32) -> Self {
        DualNum::powi(self, n)
    }
    #[inline(always)]
    fn ln(&self) -> Self {
        DualNum::ln(self)
    }
    #[inline(always)]
    fn exp(&self) -> Self {
        DualNum::exp(self)
    }
}

/// `values` as dual numbers with the derivative seeded in entry `k`: one pass of a
/// function through them gives its derivative along `e_k`.
pub fn dual_seeded<const N: usize>(values: &[f64; N], k: usize) -> [num_dual::Dual64; N] {
    std::array::from_fn(|j| num_dual::Dual64::new(values[j], if j == k { 1.0 } else { 0.0 }))
}

/// `values` as hyper-dual numbers with `eps1` seeded in entry `a` and `eps2` in `b`: one
/// pass gives the second derivative `d^2 / dv_a dv_b` in `eps1eps2`.
pub fn hyper_dual_seeded<const N: usize>(
    values: &[f64; N],
    a: usize,
    b: usize,
) -> [num_dual::HyperDual64; N] {
    std::array::from_fn(|k| {
        let mut h = num_dual::HyperDual64::from(values[k]);
        if k == a {
            h.eps1 = 1.0;
        }
        if k == b {
            h.eps2 = 1.0;
        }
        h
    })
}

/// A scalar from an `f64` constant.
#[inline(always)]
pub fn constant<T: Scalar>(v: f64) -> T {
    T::from(v)
}

/// `a + b`.
#[inline(always)]
pub fn add<T: Scalar>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
#[inline(always)]
pub fn sub<T: Scalar>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `s a` for a scalar `s`.
#[inline(always)]
pub fn scale<T: Scalar>(a: [T; 3], s: T) -> [T; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// Dot product.
#[inline(always)]
pub fn dot<T: Scalar>(a: [T; 3], b: [T; 3]) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Cross product `a x b`.
#[inline(always)]
pub fn cross<T: Scalar>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Euclidean norm.
#[inline(always)]
pub fn norm<T: Scalar>(a: [T; 3]) -> T {
    dot(a, a).sqrt()
}

/// Hamilton product `p * q` of quaternions `[w, x, y, z]`.
#[inline(always)]
pub fn quat_mul<T: Scalar>(p: [T; 4], q: [T; 4]) -> [T; 4] {
    [
        p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
        p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
        p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
        p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
    ]
}

/// Conjugate (the inverse of a unit quaternion).
#[inline(always)]
pub fn quat_conj<T: Scalar>(q: [T; 4]) -> [T; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}

/// The body z axis in the world frame, `R(q) e3`, for a unit quaternion.
#[inline(always)]
pub fn quat_z_axis<T: Scalar>(q: [T; 4]) -> [T; 3] {
    let [w, x, y, z] = q;
    [
        (x * z + w * y) * 2.0,
        (y * z - w * x) * 2.0,
        constant::<T>(1.0) - (x * x + y * y) * 2.0,
    ]
}

/// Rotation matrix `R(q)` (body to world, row-major) of a unit quaternion.
#[inline(always)]
pub fn quat_to_matrix<T: Scalar>(q: [T; 4]) -> [[T; 3]; 3] {
    let [w, x, y, z] = q;
    let one = constant::<T>(1.0);
    [
        [
            one - (y * y + z * z) * 2.0,
            (x * y - w * z) * 2.0,
            (x * z + w * y) * 2.0,
        ],
        [
            (x * y + w * z) * 2.0,
            one - (x * x + z * z) * 2.0,
            (y * z - w * x) * 2.0,
        ],
        [
            (x * z - w * y) * 2.0,
            (y * z + w * x) * 2.0,
            one - (x * x + y * y) * 2.0,
        ],
    ]
}

/// The rotation `R = [b1 b2 b3]` with body z axis `b3` (unit) and roll-pitch-yaw
/// (Z-Y-X) yaw `psi`: `y_c = (-sin psi, cos psi, 0)`, `b1 = normalize(y_c x b3)`,
/// `b2 = b3 x b1` (MODEL.md "Flat outputs"; defined while `b3` is above the horizon).
pub fn rotation_from_z_yaw(b3: [f64; 3], psi: f64) -> [[f64; 3]; 3] {
    let yc = [-psi.sin(), psi.cos(), 0.0];
    let b1 = cross(yc, b3);
    let b1 = scale(b1, 1.0 / norm(b1));
    let b2 = cross(b3, b1);
    [
        [b1[0], b2[0], b3[0]],
        [b1[1], b2[1], b3[1]],
        [b1[2], b2[2], b3[2]],
    ]
}

/// The arithmetic [`matrix_to_quat`] needs: `f64`, and [`Jet`]s (so the quaternion's
/// derivatives follow from the rotation's).
pub trait RotationScalar:
    Copy + std::ops::Add<Output = Self> + std::ops::Sub<Output = Self> + std::ops::Div<Output = Self>
{
    /// The plain value (picks Shepperd's branch).
    fn value(&self) -> f64;
    /// Square root.
    fn sqrt(&self) -> Self;
    /// `self * k`.
    fn times(&self, k: f64) -> Self;
    /// `self + k`.
    fn plus(&self, k: f64) -> Self;
}

impl RotationScalar for f64 {
    fn value(&self) -> f64 {
        *self
    }
    fn sqrt(&self) -> Self {
        f64::sqrt(*self)
    }
    fn times(&self, k: f64) -> Self {
        self * k
    }
    fn plus(&self, k: f64) -> Self {
        self + k
    }
}

impl<const N: usize> RotationScalar for Jet<N> {
    fn value(&self) -> f64 {
        Jet::value(self)
    }
    fn sqrt(&self) -> Self {
        Jet::sqrt(self)
    }
    fn times(&self, k: f64) -> Self {
        *self * k
    }
    fn plus(&self, k: f64) -> Self {
        *self + k
    }
}

/// Unit quaternion of a rotation matrix (body to world), with `w >= 0`.
///
/// Shepperd's method: it picks the largest of the four candidate pivots, so it is
/// accurate for every rotation. Generic so that jets carry derivatives through it.
pub fn matrix_to_quat<T: RotationScalar>(r: [[T; 3]; 3]) -> [T; 4] {
    let v = |i: usize, j: usize| r[i][j].value();
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr.value() >= v(0, 0).max(v(1, 1)).max(v(2, 2)) {
        let s = tr.plus(1.0).sqrt().times(2.0);
        [
            s.times(0.25),
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
        ]
    } else if v(0, 0) >= v(1, 1) && v(0, 0) >= v(2, 2) {
        let s = (r[0][0] - r[1][1] - r[2][2]).plus(1.0).sqrt().times(2.0);
        [
            (r[2][1] - r[1][2]) / s,
            s.times(0.25),
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
        ]
    } else if v(1, 1) >= v(2, 2) {
        let s = (r[1][1] - r[0][0] - r[2][2]).plus(1.0).sqrt().times(2.0);
        [
            (r[0][2] - r[2][0]) / s,
            (r[0][1] + r[1][0]) / s,
            s.times(0.25),
            (r[1][2] + r[2][1]) / s,
        ]
    } else {
        let s = (r[2][2] - r[0][0] - r[1][1]).plus(1.0).sqrt().times(2.0);
        [
            (r[1][0] - r[0][1]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            s.times(0.25),
        ]
    };
    if q[0].value() < 0.0 {
        q.map(|c| c.times(-1.0))
    } else {
        q
    }
}

/// `q / |q|`.
#[inline]
pub fn quat_normalize(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    q.map(|v| v / n)
}

/// The SO(3) exponential as a unit quaternion: the rotation by angle `|v|` about `v`.
///
/// Uses Taylor series below `|v|^2 = 1e-6`, so it is smooth (and exactly
/// differentiable by dual numbers) at `v = 0`.
pub fn quat_exp<T: Scalar>(v: [T; 3]) -> [T; 4] {
    let th2 = dot(v, v);
    let (cw, s) = if th2.re() < 1e-6 {
        // cos(t/2) and sin(t/2)/t as series in t^2, error below 1e-20.
        let t4 = th2 * th2;
        (
            constant::<T>(1.0) - th2 * (1.0 / 8.0) + t4 * (1.0 / 384.0),
            constant::<T>(0.5) - th2 * (1.0 / 48.0) + t4 * (1.0 / 3840.0),
        )
    } else {
        let th = th2.sqrt();
        let half = th * 0.5;
        (half.cos(), half.sin() / th)
    };
    [cw, v[0] * s, v[1] * s, v[2] * s]
}

/// The quaternion of Z-Y-X angles `[roll, pitch, yaw]` (rad): `Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn quat_from_rpy(rpy: [f64; 3]) -> [f64; 4] {
    let [r, p, y] = rpy;
    let qz = quat_exp([0.0, 0.0, y]);
    let qy = quat_exp([0.0, p, 0.0]);
    let qx = quat_exp([r, 0.0, 0.0]);
    quat_mul(quat_mul(qz, qy), qx)
}

/// The Z-Y-X angles `[roll, pitch, yaw]` (rad) of a unit quaternion (the inverse of
/// [`quat_from_rpy`] for pitch within 90 degrees).
pub fn rpy_from_quat(q: [f64; 4]) -> [f64; 3] {
    let r = quat_to_matrix(q);
    [
        r[2][1].atan2(r[2][2]),
        (-r[2][0]).clamp(-1.0, 1.0).asin(),
        r[1][0].atan2(r[0][0]),
    ]
}

/// The SO(3) logarithm of a unit quaternion: the rotation vector `v` with
/// `quat_exp(v) = ±q` and `|v| <= pi`.
pub fn quat_log<T: Scalar>(q: [T; 4]) -> [T; 3] {
    // Use the representative with w >= 0 (the shorter rotation).
    let q = if q[0].re() < 0.0 { q.map(|v| -v) } else { q };
    let s2 = q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    let k = if s2.re() < 1e-12 {
        // 2 atan(s / w) / s for small s, as a series in s^2 / w^2.
        let w = q[0];
        let r = s2 / (w * w);
        (constant::<T>(2.0) - r * (2.0 / 3.0) + r * r * (2.0 / 5.0)) / w
    } else {
        let s = s2.sqrt();
        s.atan2(q[0]) * 2.0 / s
    };
    [q[1] * k, q[2] * k, q[3] * k]
}

/// Checks a Jacobian against central finite differences.
///
/// `f` maps `x` (length `n`) to an output of length `m`; `jac` is row-major `m x n`.
/// Returns the largest entry-wise error `|J - J_fd|` divided by `max(1, |J|_max)`,
/// with step `h_j = step * max(1, |x_j|)`.
pub fn finite_difference_error(
    mut f: impl FnMut(&[f64], &mut [f64]),
    x: &[f64],
    m: usize,
    jac: &[f64],
    step: f64,
) -> f64 {
    let n = x.len();
    assert_eq!(jac.len(), m * n, "jacobian must be m x n");
    let mut xp = x.to_vec();
    let (mut fp, mut fm) = (vec![0.0; m], vec![0.0; m]);
    let jmax = jac.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let mut worst = 0.0f64;
    for j in 0..n {
        let h = step * x[j].abs().max(1.0);
        xp[j] = x[j] + h;
        f(&xp, &mut fp);
        xp[j] = x[j] - h;
        f(&xp, &mut fm);
        xp[j] = x[j];
        for i in 0..m {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            worst = worst.max((jac[i * n + j] - fd).abs() / jmax);
        }
    }
    worst
}

/// SplitMix64: a small, seeded generator (deterministic on every platform).
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in `[-1, 1)`.
    pub fn symmetric(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }
}

/// A standard normal draw (Box-Muller, one value per two uniforms).
pub fn normal(rng: &mut SplitMix64) -> f64 {
    let u1 = 1.0 - rng.unit(); // in (0, 1]
    let u2 = rng.unit();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_log_round_trip() {
        for v in [[0.3f64, -0.2, 0.9], [1e-5, 2e-5, -1e-6], [0.0, 0.0, 3.0]] {
            let w = quat_log(quat_exp(v));
            for k in 0..3 {
                assert!((w[k] - v[k]).abs() < 1e-12, "{v:?} -> {w:?}");
            }
        }
    }

    #[test]
    fn matrix_round_trip() {
        let q = quat_exp([0.4, -1.1, 2.0]);
        let back = matrix_to_quat(quat_to_matrix(q));
        let q = if q[0] < 0.0 { q.map(|v| -v) } else { q };
        for k in 0..4 {
            assert!((back[k] - q[k]).abs() < 1e-14);
        }
        let r = quat_to_matrix(q);
        let z = quat_z_axis(q);
        for k in 0..3 {
            assert!((r[k][2] - z[k]).abs() < 1e-15);
        }
    }
}
