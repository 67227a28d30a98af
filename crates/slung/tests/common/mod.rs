//! Shared helpers for the integration tests: a seeded generator and test states.
#![allow(dead_code)] // each test binary uses a different subset

use slung::{Team, symmetric_formation};

/// SplitMix64: a tiny seeded generator, so tests need no extra dependency.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// A formation at 30 degrees, with every entry perturbed by up to `scale` (positions,
/// velocities, rates; quaternions by a small rotation), renormalised.
pub fn perturbed_formation(team: &Team, seed: u64, scale: f64) -> (Vec<f64>, Vec<f64>) {
    let eq = symmetric_formation(team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let lay = team.layout();
    let mut rng = Rng(seed);
    let mut x = eq.state.clone();
    for v in x.iter_mut() {
        *v += scale * rng.sym();
    }
    lay.normalize_quaternions(&mut x);
    let u = eq.input.iter().map(|u| u * (1.0 + 0.2 * rng.sym())).collect();
    (x, u)
}
