//! Shared helpers for the integration tests: a seeded generator and test states.

use slung::{Team, symmetric_formation};

/// The library's seeded generator.
pub use slung::math::SplitMix64 as Rng;

/// A formation at 30 degrees, with every entry perturbed by up to `scale` (positions,
/// velocities, rates; quaternions by a small rotation), renormalised.
pub fn perturbed_formation(team: &Team, seed: u64, scale: f64) -> (Vec<f64>, Vec<f64>) {
    let eq = symmetric_formation(team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let lay = team.layout();
    let mut rng = Rng(seed);
    let mut x = eq.state.clone();
    for v in x.iter_mut() {
        *v += scale * rng.symmetric();
    }
    lay.normalize_quaternions(&mut x);
    let u = eq
        .input
        .iter()
        .map(|u| u * (1.0 + 0.2 * rng.symmetric()))
        .collect();
    (x, u)
}
