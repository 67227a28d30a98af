//! One NMPC control step: shooting and sensitivities of every interval, the
//! QP, the update. Each sample takes a controller warmed up along its own closed loop
//! (the load 10 cm off, 50 Hz, five steps) and times the sixth step from the state the
//! loop reached. Growth in N (10, 20, 40 for paper3) and in n (2, 3, 4, 6 and box4 at
//! N = 20). Run with `cargo bench -p slung --bench mpc`; the per-step breakdown
//! (linearisation, QP, iterations) is printed once per case. `closed_loop` times a whole
//! 2 s run at 100 Hz (the load 5 cm off, paper3 and box4) and prints the run's own median
//! step, its parts, and how many QPs were one Riccati pass (no bound reached).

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
    run(team, nodes, 50.0, 0.1, 0.1)
}

/// A controller holding the equilibrium after a closed loop of `t_final` at `rate` from
/// the load `offset` off in x, and the time and state the loop reached.
fn run(team: &Team, nodes: usize, rate: f64, offset: f64, t_final: f64) -> (Nmpc, f64, Vec<f64>) {
    let eq = find_equilibrium(team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let lay = team.layout();
    let make = || {
        let hold = SampledTrajectory::hold(lay, &eq.state, &eq.input).unwrap();
        let settings = NmpcSettings {
            nodes,
            ..NmpcSettings::default()
        };
        Nmpc::new(team, hold, settings).unwrap()
    };
    let nmpc = make();
    let flight = Flight::new(
        &FlightSpec {
            control_rate: Some(rate),
            ..FlightSpec::default()
        },
        team,
    )
    .unwrap();
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start] += offset;
    let settings = SimSettings {
        t_final,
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

/// A whole 2 s closed loop at 100 Hz from the load 5 cm off (N = 20).
#[divan::bench(args = ["paper3", "box4"], sample_count = 3)]
fn closed_loop(bencher: Bencher, name: &str) {
    let team = team(name);
    let (probe, _, _) = run(&team, 20, 100.0, 0.05, 2.0);
    let steps = probe.step_breakdown();
    let median = |f: &dyn Fn(&slung::mpc::StepTime) -> f64| {
        let mut v: Vec<f64> = steps.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let single = steps.iter().filter(|s| s.qp_iterations == 1).count();
    println!(
        "{name} closed loop: {} steps, median {:.2} ms (linearisation {:.2} ms, QP {:.2} ms), worst {:.2} ms; {single} QPs in one Riccati pass",
        steps.len(),
        1e3 * median(&|s| s.total),
        1e3 * median(&|s| s.linearize),
        1e3 * median(&|s| s.qp),
        1e3 * steps.iter().map(|s| s.total).fold(0.0, f64::max),
    );
    bencher.bench_local(|| black_box(run(&team, 20, 100.0, 0.05, 2.0)));
}

/// One step with the clearance rows against the same step without them: paper3 holding
/// the load 15 cm from a short post, the load pushed towards it at 1.1 m/s (the suite's
/// `clearance_rows_keep_the_load_off_a_post`); each controller warmed along its own
/// closed loop for 0.1 s at 50 Hz, when the load is closest and the rows bind.
#[divan::bench(args = [false, true])]
fn clearance_rows(bencher: Bencher, rows: bool) {
    let team = Team::open("paper3").unwrap();
    let env = std::sync::Arc::new(
        slung::world::Environment::parse(
            "[[obstacle]]\nkind = \"cylinder\"\ncenter = [-0.2, 0.0, 0.0]\nradius = 0.05\nheight = 0.3\n",
        )
        .unwrap(),
    );
    let warm = || {
        let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
        let lay = team.layout();
        let hold = SampledTrajectory::hold(lay, &eq.state, &eq.input).unwrap();
        let settings = NmpcSettings {
            clearance: rows.then(|| slung::mpc::ClearanceRows::new(env.clone(), 0.02)),
            ..NmpcSettings::default()
        };
        let nmpc = Nmpc::new(&team, hold, settings).unwrap();
        let flight = Flight::new(
            &FlightSpec {
                control_rate: Some(50.0),
                ..FlightSpec::default()
            },
            &team,
        )
        .unwrap();
        let mut x0 = eq.state.clone();
        x0[lay.load_velocity().start] = -1.1;
        let settings = SimSettings {
            t_final: 0.1,
            sample_dt: 0.02,
            ..SimSettings::default()
        };
        let trace = fly(&team, &nmpc, &x0, &settings, &flight, None).unwrap();
        (nmpc, *trace.times.last().unwrap(), trace.final_state().to_vec())
    };
    bencher
        .with_inputs(warm)
        .bench_local_values(|(nmpc, t, x)| black_box(nmpc.step(t, &x)));
}
