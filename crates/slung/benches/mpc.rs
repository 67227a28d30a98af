//! One NMPC control step (issue 19): shooting and sensitivities of every interval, the
//! QP, the update. Each sample takes a controller warmed up along its own closed loop
//! (the load 10 cm off, 50 Hz, five steps) and times the sixth step from the state the
//! loop reached. Growth in N (10, 20, 40 for paper3) and in n (2, 3, 4, 6 and box4 at
//! N = 20). Run with `cargo bench -p slung --bench mpc`; the per-step breakdown
//! (linearisation, QP, iterations) is printed once per case.

use divan::{Bencher, black_box};
use slung::Team;
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::flight::{Flight, fly};
use slung::model::FlightSpec;
use slung::mpc::{Nmpc, NmpcSettings};
use slung::sim::SimSettings;
use slung::trajectory::SampledTrajectory;

mod common;
use common::team;

fn main() {
    divan::main();
}

/// A controller after five closed-loop steps, and the time and state of the sixth.
fn warmed(team: &Team, nodes: usize) -> (Nmpc, f64, Vec<f64>) {
    let eq = find_equilibrium(team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let lay = team.layout();
    let make = || {
        let hold = SampledTrajectory::constant(lay, &eq.state, &eq.input, 0.0, 1.0).unwrap();
        let settings = NmpcSettings {
            nodes,
            ..NmpcSettings::default()
        };
        Nmpc::new(team, hold, settings).unwrap()
    };
    let nmpc = make();
    let flight = Flight::new(
        &FlightSpec {
            control_rate: Some(50.0),
            ..FlightSpec::default()
        },
        team,
    )
    .unwrap();
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start] += 0.1;
    let settings = SimSettings {
        t_final: 0.1,
        sample_dt: 0.02,
        ..SimSettings::default()
    };
    let trace = fly(team, &nmpc, &x0, &settings, &flight, None).unwrap();
    let t = *trace.times.last().unwrap();
    (nmpc, t, trace.final_state().to_vec())
}

fn bench(bencher: Bencher, team: &Team, nodes: usize) {
    let (probe, t, x) = warmed(team, nodes);
    probe.step(t, &x);
    let b = *probe.step_breakdown().last().unwrap();
    println!(
        "{} N = {nodes}: linearisation {:.2} ms, QP {:.2} ms in {} iterations, total {:.2} ms",
        team.name(),
        1e3 * b.linearize,
        1e3 * b.qp,
        b.qp_iterations,
        1e3 * b.total
    );
    bencher
        .with_inputs(|| warmed(team, nodes))
        .bench_local_values(|(nmpc, t, x)| black_box(nmpc.step(t, &x)));
}

/// paper3, N = 10, 20, 40.
#[divan::bench(args = [10, 20, 40], sample_count = 20)]
fn horizon(bencher: Bencher, nodes: usize) {
    bench(bencher, &team("paper3"), nodes);
}

/// N = 20, teams of 2, 3, 4, 6 and the rigid box4.
#[divan::bench(args = ["n2", "n3", "n4", "n6", "box4"], sample_count = 10)]
fn team_size(bencher: Bencher, name: &str) {
    bench(bencher, &team(name), 20);
}
