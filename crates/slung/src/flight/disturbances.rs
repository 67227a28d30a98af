//! The disturbances of a flight: seeded noise streams, Ornstein-Uhlenbeck gusts and
//! quadratic drag.

use super::{GUST_STEP, Noise, Wind};
use crate::dynamics::Layout;
pub use crate::math::normal;
use crate::math::{SplitMix64, quat_exp, quat_mul};

/// Independent random streams: one per measured quantity and one for the gusts, so
/// that noise on one quantity never changes another's samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stream {
    /// Position noise.
    Position = 0,
    /// Attitude noise.
    Attitude = 1,
    /// Velocity noise.
    Velocity = 2,
    /// Rate noise.
    Rate = 3,
    /// Gusts.
    Gust = 4,
}

impl Stream {
    /// The stream's generator for a seed.
    pub fn rng(self, seed: u64) -> SplitMix64 {
        SplitMix64(SplitMix64(seed ^ ((self as u64 + 1) << 56)).next_u64())
    }
}

/// The gusts: per axis an Ornstein-Uhlenbeck process with stationary standard
/// deviation `gust` and correlation time `gust_time`, drawn exactly at the knots
/// `k * GUST_STEP` (`g_{k+1} = a g_k + gust sqrt(1 - a^2) xi`, `a = exp(-GUST_STEP /
/// gust_time)`, `g_0` from the stationary law) and linear in between.
#[derive(Clone, Debug)]
pub struct Gusts {
    rng: SplitMix64,
    a: f64,
    kick: f64,
    k: u64,
    g0: [f64; 3],
    g1: [f64; 3],
}

impl Gusts {
    /// The gusts of `wind` for a seed.
    pub fn new(wind: &Wind, seed: u64) -> Self {
        let mut rng = Stream::Gust.rng(seed);
        let a = (-GUST_STEP / wind.gust_time).exp();
        let kick = wind.gust * (1.0 - a * a).sqrt();
        let g0 = [0; 3].map(|_| wind.gust * normal(&mut rng));
        let mut g = Self {
            rng,
            a,
            kick,
            k: 0,
            g0,
            g1: g0,
        };
        g.g1 = g.next_knot();
        g
    }
    fn next_knot(&mut self) -> [f64; 3] {
        let (a, kick, g) = (self.a, self.kick, self.g1);
        [0, 1, 2].map(|j| a * g[j] + kick * normal(&mut self.rng))
    }
    /// Moves on to the interval `[k, k + 1] * GUST_STEP` (never back).
    pub fn advance_to(&mut self, k: u64) {
        while self.k < k {
            self.g0 = self.g1;
            self.g1 = self.next_knot();
            self.k += 1;
        }
    }
    /// The gust at `t` within the current interval.
    pub fn at(&self, t: f64) -> [f64; 3] {
        let s = (t / GUST_STEP - self.k as f64).clamp(0.0, 1.0);
        [0, 1, 2].map(|j| self.g0[j] + s * (self.g1[j] - self.g0[j]))
    }
}

/// Adds the noise of `noise` to a team state in place, each quantity from its own
/// stream (bodies in layout order: quadrotors, then the load).
pub fn add_noise(lay: Layout, noise: &Noise, rngs: &mut [SplitMix64; 4], x: &mut [f64]) {
    let n = lay.n();
    let mut bodies_with =
        |sigma: f64, rng: &mut SplitMix64, ranges: &mut dyn Iterator<Item = std::ops::Range<usize>>| {
            if sigma > 0.0 {
                for r in ranges {
                    x[r].iter_mut().for_each(|v| *v += sigma * normal(rng));
                }
            }
        };
    let [rp, ra, rv, rw] = rngs;
    bodies_with(
        noise.position,
        rp,
        &mut (0..n).map(|i| lay.quad_position(i)).chain([lay.load_position()]),
    );
    bodies_with(
        noise.velocity,
        rv,
        &mut (0..n).map(|i| lay.quad_velocity(i)).chain([lay.load_velocity()]),
    );
    bodies_with(
        noise.rate,
        rw,
        &mut (0..n).map(|i| lay.quad_rate(i)).chain(lay.load_rate()),
    );
    if noise.attitude > 0.0 {
        for r in (0..n)
            .map(|i| lay.quad_quaternion(i))
            .chain(lay.load_quaternion())
        {
            let dq = quat_exp([0; 3].map(|_| noise.attitude * normal(ra)));
            let q: [f64; 4] = x[r.clone()].try_into().expect("quaternion block");
            x[r].copy_from_slice(&quat_mul(q, dq));
        }
    }
}

/// Adds `-c |v - w| (v - w) / m` to an acceleration.
pub(super) fn drag(c: f64, mass: f64, v: &[f64], w: [f64; 3], acc: &mut [f64]) {
    let r = [v[0] - w[0], v[1] - w[1], v[2] - w[2]];
    let s = c * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt() / mass;
    for j in 0..3 {
        acc[j] -= s * r[j];
    }
}
