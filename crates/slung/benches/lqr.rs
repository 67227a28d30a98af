//! LQR benchmarks: linearisation, infinite-horizon synthesis and 10 s
//! finite-horizon synthesis, n = 3 and 10, and the loop check. Run with `cargo bench -p
//! slung --bench lqr`.

use divan::{Bencher, black_box};
use slung::control::{LqrWeights, RiccatiMethod, RiccatiSettings, finite_horizon_lqr, lqr};
use slung::linearize::linearize;
use slung::{Equilibrium, Scenario, Team, symmetric_formation};

fn main() {
    divan::main();
}

fn setup(n: usize) -> (Team, Equilibrium, LqrWeights) {
    let team = Scenario::parse(&format!("[team]\ncount = {n}\n"))
        .unwrap()
        .team()
        .unwrap();
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let w = LqrWeights::paper(team.layout());
    (team, eq, w)
}

/// A and B in the error state by dual numbers.
#[divan::bench(args = [3, 10])]
fn linearization(bencher: Bencher, n: usize) {
    let (team, eq, _) = setup(n);
    bencher.bench_local(|| black_box(linearize(&team, black_box(&eq.state), &eq.input)));
}

/// Linearise and solve the CARE (sign function, refinement, closed-loop eigenvalues).
#[divan::bench(args = [3, 10], sample_count = 20)]
fn infinite_horizon(bencher: Bencher, n: usize) {
    let (team, eq, w) = setup(n);
    bencher.bench_local(|| black_box(lqr(&team, black_box(&eq.state), &eq.input, &w).unwrap()));
}

/// 10 s finite horizon with the default final cost S(T) = S_inf (S(t) = S_inf exactly).
#[divan::bench(args = [3, 10], sample_count = 20)]
fn finite_horizon_10s_default(bencher: Bencher, n: usize) {
    let (team, eq, w) = setup(n);
    let s = RiccatiSettings::default();
    bencher.bench_local(|| {
        black_box(finite_horizon_lqr(&team, &eq.state, &eq.input, &w, None, 10.0, &s).unwrap())
    });
}

/// 10 s finite horizon from S(T) = Q, exact knot-to-knot propagation (1,000 knots).
#[divan::bench(args = [3, 10], sample_count = 10)]
fn finite_horizon_10s_from_q(bencher: Bencher, n: usize) {
    let (team, eq, w) = setup(n);
    let s = RiccatiSettings::default();
    bencher.bench_local(|| {
        black_box(finite_horizon_lqr(&team, &eq.state, &eq.input, &w, Some(w.q.as_ref()), 10.0, &s).unwrap())
    });
}

/// 10 s finite horizon from S(T) = Q, the Riccati ODE integrated backward by
/// Dormand–Prince at 1e-8 (1,000 knots).
#[divan::bench(args = [3, 10], sample_count = 3)]
fn finite_horizon_10s_from_q_integrated(bencher: Bencher, n: usize) {
    let (team, eq, w) = setup(n);
    let s = RiccatiSettings {
        method: RiccatiMethod::Integrate,
        ..RiccatiSettings::default()
    };
    bencher.bench_local(|| {
        black_box(finite_horizon_lqr(&team, &eq.state, &eq.input, &w, Some(w.q.as_ref()), 10.0, &s).unwrap())
    });
}

/// The loop check of the paper's LQR held at 100 Hz about paper3's formation (a stable
/// loop): the radius only, and with the margins (extra delay, lowest rate, gain margin
/// by bisection).
#[divan::bench(args = [false, true], sample_count = 10)]
fn loop_check(bencher: Bencher, margins: bool) {
    let (team, eq, _) = setup(3);
    let spec = slung::model::FlightFile::parse("[flight]\ncontrol_rate = 100.0\n").unwrap();
    let settings = slung::registry::DesignSettings {
        flight: Some(slung::flight::Flight::new(&spec, &team).unwrap()),
        ..Default::default()
    };
    bencher.bench_local(|| {
        black_box(
            slung::loopcheck::check_loop(slung::ControllerKind::Lqr, &team, &eq, &settings, margins).unwrap(),
        )
    });
}
