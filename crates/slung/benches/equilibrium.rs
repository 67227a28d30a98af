//! Equilibrium-program benchmarks: one solve from the closed-form
//! formation (also with pounce alone), from a seeded random start and over 100 random
//! starts, and warm-started from the answer to a nearby problem (cold for comparison),
//! n = 3, 6, 10; and the point load `paper4` against the rigid `box4`.
//! Run with `cargo bench -p slung --bench equilibrium`.

use divan::{Bencher, black_box};
use slung::Scenario;
use slung::equilibrium::{EquilibriumSettings, Start, solve_from};

fn main() {
    divan::main();
}

fn team(n: usize) -> slung::Team {
    Scenario::parse(&format!("[team]\ncount = {n}\n"))
        .unwrap()
        .team()
        .unwrap()
}

/// From the closed-form formation (the default first start).
#[divan::bench(args = [3, 6, 10], sample_count = 20)]
fn from_formation(bencher: Bencher, n: usize) {
    let team = team(n);
    let s = EquilibriumSettings::default();
    bencher.bench_local(|| black_box(solve_from(&team, &s, Start::Formation).unwrap().cost));
}

/// From the formation with pounce alone (the sparse solver), for the ratio.
#[divan::bench(args = [3, 6, 10], sample_count = 20)]
fn pounce_from_formation(bencher: Bencher, n: usize) {
    let team = team(n);
    let s = EquilibriumSettings {
        solver: slung::opt::SolverSettings {
            backend: slung::opt::Backend::Pounce,
            ..Default::default()
        },
        ..EquilibriumSettings::default()
    };
    bencher.bench_local(|| black_box(solve_from(&team, &s, Start::Formation).unwrap().cost));
}

/// From random start 1 of seed 0 (one that solves for every n here).
#[divan::bench(args = [3, 6, 10], sample_count = 20)]
fn from_random(bencher: Bencher, n: usize) {
    let team = team(n);
    let s = EquilibriumSettings::default();
    bencher.bench_local(|| {
        black_box(
            solve_from(&team, &s, Start::Random(1))
                .map(|s| s.cost)
                .unwrap_or(f64::NAN),
        )
    });
}

/// Over many random starts: each call takes the next of seeded starts 0..100 in turn,
/// so the median is over starts, not one start's repeats.
#[divan::bench(args = [3, 6, 10], sample_count = 100)]
fn over_random_starts(bencher: Bencher, n: usize) {
    let team = team(n);
    let s = EquilibriumSettings::default();
    let next = std::cell::Cell::new(0);
    bencher.bench_local(|| {
        let k = next.replace((next.get() + 1) % 100);
        black_box(
            solve_from(&team, &s, Start::Random(k))
                .map(|s| s.cost)
                .unwrap_or(f64::NAN),
        )
    });
}

/// Warm-started: the answer for the default load (0.5 kg) as the start of the problem
/// with a 10 % heavier load (a scenario edited, or a load picked up).
#[divan::bench(args = [3, 6, 10], sample_count = 20)]
fn warm_heavier_load(bencher: Bencher, n: usize) {
    let light = team(n);
    let heavy = Scenario::parse(&format!("[team]\ncount = {n}\n[load]\nmass = 0.55\n"))
        .unwrap()
        .team()
        .unwrap();
    let s = EquilibriumSettings::default();
    let guess = solve_from(&light, &s, Start::Formation).unwrap().equilibrium;
    bencher.bench_local(|| black_box(slung::equilibrium::solve_warm(&heavy, &s, &guess).unwrap().cost));
}

/// Cold, the same heavier-load problem by `find_equilibrium` (formation first, then
/// random starts until one verifies), for comparison.
#[divan::bench(args = [3, 6, 10], sample_count = 20)]
fn cold_heavier_load(bencher: Bencher, n: usize) {
    let heavy = Scenario::parse(&format!("[team]\ncount = {n}\n[load]\nmass = 0.55\n"))
        .unwrap()
        .team()
        .unwrap();
    let s = EquilibriumSettings::default();
    bencher.bench_local(|| black_box(slung::equilibrium::find_equilibrium(&heavy, &s).unwrap().cost));
}

/// A point load (`paper4`) against a rigid one (`box4`, the same four quadrotors, the
/// load's quaternion among the variables and its torque balance among the rows), each
/// from its formation start.
#[divan::bench(args = ["paper4", "box4"], sample_count = 30)]
fn point_against_rigid(bencher: Bencher, name: &str) {
    let team = slung::Team::open(name).unwrap();
    let s = EquilibriumSettings::default();
    bencher.bench_local(|| black_box(solve_from(&team, &s, Start::Formation).unwrap().cost));
}
