//! The structured QP solver: one QP of the NMPC's kind, the team's
//! linearisation about hover discretised by zero-order hold over a 1 s horizon, the
//! paper's LQR weights at every stage, every rotor within `[0, u_max]` about the hover
//! thrusts, from the load 0.3 m off. Growth in N (10, 20, 40 for paper3) and in n (2, 3,
//! 4, 6 and box4 at N = 20). No bound binds there, so the solver's answer is one Riccati
//! pass; `*_binding` start the load 3 m off, where rotor bounds bind and the interior
//! point runs. Run with `cargo bench -p slung --bench ocp`.

use divan::{Bencher, black_box};
use faer::Mat;
use slung::Team;
use slung::control::LqrWeights;
use slung::control::discrete::zoh;
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::opt::ocp::{OcpQp, OcpStage, QpSettings, QpStatus, solve_ocp};

mod common;
use common::team;

fn main() {
    divan::main();
}

/// The hover QP of `team` over `knots` intervals of a 1 s horizon.
fn hover_qp(team: &Team, knots: usize, offset: f64) -> OcpQp {
    let eq = find_equilibrium(team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let lay = team.layout();
    let lin = slung::linearize::linearize(team, &eq.state, &eq.input);
    let (a, b) = zoh(lin.a.as_ref(), lin.b.as_ref(), 1.0 / knots as f64);
    let w = LqrWeights::paper(lay);
    let (nx, nu) = (lay.error_len(), lay.input_len());
    let u_max = team.rotor_limits();
    let mut stages = Vec::new();
    for k in 0..=knots {
        let last = k == knots;
        let mut st = OcpStage::new(nx, if last { 0 } else { nu });
        st.q = w.q.clone();
        if !last {
            st.r = w.r.clone();
            st.dynamics = Some((a.clone(), b.clone(), vec![0.0; nx]));
            st.cu = Mat::<f64>::identity(nu, nu);
            st.cx = Mat::zeros(nu, nx);
            st.lower = eq.input.iter().map(|u| -u).collect();
            st.upper = u_max.iter().zip(&eq.input).map(|(m, u)| m - u).collect();
        }
        stages.push(st);
    }
    let mut x0 = vec![0.0; nx];
    x0[lay.load_error().start] = offset;
    OcpQp { x0, stages }
}

fn bench(bencher: Bencher, team: &Team, knots: usize, offset: f64) {
    let qp = hover_qp(team, knots, offset);
    let s = QpSettings::default();
    let sol = solve_ocp(&qp, &s);
    assert_eq!(sol.status, QpStatus::Solved);
    let binding = sol
        .lambda
        .iter()
        .flat_map(|(l, u)| l.iter().chain(u))
        .any(|m| *m > 1e-6);
    assert_eq!(binding, offset > 1.0, "bounds bind only from the far start");
    println!(
        "{} N = {knots}, load {offset} m off: {} iterations",
        team.name(),
        sol.iterations
    );
    bencher.bench_local(|| black_box(solve_ocp(&qp, &s)));
}

/// paper3, N = 10, 20, 40.
#[divan::bench(args = [10, 20, 40], sample_count = 20)]
fn horizon(bencher: Bencher, knots: usize) {
    bench(bencher, &team("paper3"), knots, 0.3);
}

/// N = 20, teams of 2, 3, 4, 6 and the rigid box4.
#[divan::bench(args = ["n2", "n3", "n4", "n6", "box4"], sample_count = 10)]
fn team_size(bencher: Bencher, name: &str) {
    bench(bencher, &team(name), 20, 0.3);
}

/// paper3, N = 10, 20, 40, rotor bounds binding.
#[divan::bench(args = [10, 20, 40], sample_count = 20)]
fn horizon_binding(bencher: Bencher, knots: usize) {
    bench(bencher, &team("paper3"), knots, 3.0);
}

/// N = 20, teams of 2, 3, 4, 6 and the rigid box4, rotor bounds binding.
#[divan::bench(args = ["n2", "n3", "n4", "n6", "box4"], sample_count = 10)]
fn team_size_binding(bencher: Bencher, name: &str) {
    bench(bencher, &team(name), 20, 3.0);
}
