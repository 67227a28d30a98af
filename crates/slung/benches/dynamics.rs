//! Foundation benchmarks: one derivative evaluation, and 10 s runs
//! of `paper3` under hover feedforward. Run with `cargo bench -p slung --bench dynamics`.

use divan::{Bencher, black_box};
use slung::ode::Integrator;
use slung::pipeline::SlackDrop;
use slung::sim::{SimSettings, simulate};
use slung::{HoverController, Scenario, Team, symmetric_formation};

fn main() {
    divan::main();
}

fn team(n: usize) -> Team {
    Scenario::parse(&format!("name = \"bench{n}\"\n[team]\ncount = {n}\n"))
        .unwrap()
        .team()
        .unwrap()
}

/// One evaluation of `f(x, u)` at a taut, moving state.
#[divan::bench(args = [3, 10])]
fn derivative(bencher: Bencher, n: usize) {
    let team = team(n);
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let mut x = eq.state.clone();
    let lay = team.layout();
    for i in 0..n {
        x[lay.quad_velocity(i)].copy_from_slice(&[0.1, -0.2, 0.05]);
        x[lay.quad_rate(i)].copy_from_slice(&[0.3, 0.1, -0.2]);
    }
    let mut dx = vec![0.0; lay.state_len()];
    bencher.bench_local(|| {
        team.f(black_box(&x), black_box(&eq.input), &mut dx);
        black_box(&dx);
    });
}

fn ten_seconds(integrator: Integrator, slack_start: bool) -> impl FnMut() {
    let team = Team::open("paper3").unwrap();
    let drop = SlackDrop {
        rise: if slack_start { 0.3 } else { 0.0 },
        ..SlackDrop::default()
    };
    let (x0, hover): (Vec<f64>, HoverController) = drop.start(&team).unwrap();
    let settings = SimSettings {
        t_final: 10.0,
        integrator,
        sample_dt: 0.01,
    };
    move || {
        let trace = simulate(&team, &hover, black_box(&x0), &settings, None).unwrap();
        black_box(trace.final_state()[0]);
    }
}

/// 10 s of `paper3` under hover feedforward, RK4 at 1 kHz, samples at 100 Hz.
#[divan::bench(args = ["formation", "slack_drop"], sample_count = 30)]
fn run_10s_rk4_1khz(bencher: Bencher, start: &str) {
    let mut run = ten_seconds(Integrator::Rk4 { dt: 1e-3 }, start == "slack_drop");
    bencher.bench_local(&mut run);
}

/// 10 s of `paper3` under hover feedforward, adaptive at rtol = atol = 1e-8.
#[divan::bench(args = ["formation", "slack_drop"], sample_count = 30)]
fn run_10s_adaptive_1e8(bencher: Bencher, start: &str) {
    let adaptive = Integrator::adaptive(1e-8, 1e-8);
    let mut run = ten_seconds(adaptive, start == "slack_drop");
    bencher.bench_local(&mut run);
}

/// 10 s of a point load (`paper4`) against a rigid one (`box4`, the same four quadrotors
/// and cables) under hover feedforward from the formation, RK4 at 1 kHz: the price of
/// the load's rotation and of tying each cable at an attachment point.
#[divan::bench(args = ["paper4", "box4"], sample_count = 30)]
fn run_10s_rk4_1khz_load(bencher: Bencher, scenario: &str) {
    let team = Team::open(scenario).unwrap();
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let settings = SimSettings {
        t_final: 10.0,
        integrator: Integrator::Rk4 { dt: 1e-3 },
        sample_dt: 0.01,
    };
    let hover = eq.hover();
    bencher.bench_local(|| {
        let trace = simulate(&team, &hover, black_box(&eq.state), &settings, None).unwrap();
        black_box(trace.final_state()[0]);
    });
}

/// 10 s of the `paper3` LQR catch (load dropped 0.3 m onto slack
/// cables, adaptive at 1e-8) in the ideal simulator against the same catch with every
/// flight condition on (`scenarios/flight/outdoor.toml` plus a rotor at 90 % from
/// t = 5 s): the discrete LQR with integral action, and the paper's gain held.
#[divan::bench(args = ["ideal", "outdoor_dlqr", "outdoor_paper_lqr"], sample_count = 30)]
fn lqr_catch_10s_conditions(bencher: Bencher, case: &str) {
    use slung::control::discrete::{DiscreteLqrController, dlqr_integral};
    use slung::control::{Controller, LqrController, LqrWeights, lqr};
    use slung::flight::{Fault, FaultKind, Flight, fly};
    let team = Team::open("paper3").unwrap();
    let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let lay = team.layout();
    let w = LqrWeights::paper(lay);
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start + 2] += 0.3;
    let settings = SimSettings::default();
    let mut flight = Flight::new(
        &slung::model::FlightFile::parse(include_str!("../../../scenarios/flight/outdoor.toml")).unwrap(),
        &team,
    )
    .unwrap();
    flight.faults.push(Fault {
        t: 5.0,
        kind: FaultKind::Rotor {
            quad: 1,
            rotor: 2,
            efficiency: 0.9,
        },
    });
    let continuous = lqr(&team, &eq.state, &eq.input, &w).unwrap();
    let digital = dlqr_integral(&team, &eq.state, &eq.input, &w, 100.0, 1e4).unwrap();
    bencher.bench_local(|| {
        let c: Box<dyn Controller> = match case {
            "outdoor_dlqr" => Box::new(DiscreteLqrController::new(&digital, &team, flight.latency)),
            _ => Box::new(LqrController::new(&continuous, &team)),
        };
        let trace = if case == "ideal" {
            simulate(&team, &c, &x0, &settings, None).unwrap()
        } else {
            fly(&team, &c, &x0, &settings, &flight, None).unwrap()
        };
        black_box(trace.len());
    });
}

/// One call of the geometric controller (load law, the allocation's
/// active set, every quadrotor's SE(3) law) at a perturbed state, against one LQR call.
#[divan::bench(args = [3, 6], sample_count = 50)]
fn geometric_control_step(bencher: Bencher, n: usize) {
    use slung::control::Controller;
    use slung::control::geometric::{GeometricController, GeometricGains};
    let team = team(n);
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let lay = team.layout();
    let hold = slung::trajectory::SampledTrajectory::hold(lay, &eq.state, &eq.input).unwrap();
    let c = GeometricController::new(&team, hold, GeometricGains::default()).unwrap();
    let mut x = eq.state.clone();
    x[lay.load_position().start] += 0.05;
    let mut u = vec![0.0; lay.input_len()];
    bencher.bench_local(|| {
        c.control(black_box(0.5), black_box(&x), &mut u);
        black_box(&u);
    });
}

/// One LQR call at the same state, for scale.
#[divan::bench(args = [3, 6], sample_count = 50)]
fn lqr_control_step(bencher: Bencher, n: usize) {
    use slung::control::{Controller, LqrController, LqrWeights, lqr};
    let team = team(n);
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let lay = team.layout();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(lay)).unwrap();
    let c = LqrController::new(&design, &team);
    let mut x = eq.state.clone();
    x[lay.load_position().start] += 0.05;
    let mut u = vec![0.0; lay.input_len()];
    bencher.bench_local(|| {
        c.control(black_box(0.5), black_box(&x), &mut u);
        black_box(&u);
    });
}

/// The allocation alone, four cables: free (no bound active) and with
/// a floor active, force only and with a rigid load's torque rows.
#[divan::bench(args = ["force", "force_floor", "wrench", "wrench_floor"], sample_count = 50)]
fn allocation(bencher: Bencher, case: &str) {
    use slung::control::geometric::allocate_wrench;
    let q: Vec<[f64; 3]> = [
        [0.3, 0.0, 0.95],
        [0.0, 0.3, 0.95],
        [-0.3, 0.0, 0.95],
        [0.0, -0.3, 0.95],
    ]
    .to_vec();
    let arms = [
        [0.4, 0.0, 0.1],
        [0.0, 0.25, 0.1],
        [-0.4, 0.0, 0.1],
        [0.0, -0.25, 0.1],
    ];
    let mu_ref: Vec<[f64; 3]> = q.iter().map(|v| v.map(|c| 3.0 * c)).collect();
    let force = if case.ends_with("floor") {
        [-60.0, 0.0, 11.0]
    } else {
        [0.5, -0.3, 11.0]
    };
    let arms = case.starts_with("wrench").then_some(&arms[..]);
    bencher.bench_local(|| {
        black_box(allocate_wrench(
            &mu_ref,
            &q,
            arms,
            black_box(force),
            [0.2, -0.1, 0.05],
            0.2,
            20.0,
        ));
    });
}
