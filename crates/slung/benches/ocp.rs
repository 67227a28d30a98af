//! The structured QP solver (issue 19): one QP of the NMPC's kind, the team's
//! linearisation about hover discretised by zero-order hold over a 1 s horizon, the
//! paper's LQR weights at every stage, every rotor within `[0, u_max]` about the hover
//! thrusts, from the load 0.3 m off. Growth in N (10, 20, 40 for paper3) and in n (2, 3,
//! 4, 6 and box4 at N = 20). Run with `cargo bench -p slung --bench ocp`.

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
fn hover_qp(team: &Team, knots: usize) -> OcpQp {
    let eq = find_equilibrium(team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let lay = team.layout();
    let lin = slung::linearize::linearize(team, &eq.state, &eq.input);
    let (a, b) = zoh(lin.a.as_ref(), lin.b.as_ref(), 1.0 / knots as f64);
    let w = LqrWeights::paper(lay);
    let (nx, nu) = (lay.error_len(), lay.input_len());
    let u_max: Vec<f64> = team
        .quads()
        .iter()
        .flat_map(|q| [q.max_rotor_thrust; 4])
        .collect();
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
    x0[lay.load_error().start] = 0.3;
    OcpQp { x0, stages }
}

fn bench(bencher: Bencher, team: &Team, knots: usize) {
    let qp = hover_qp(team, knots);
    let s = QpSettings::default();
    let sol = solve_ocp(&qp, &s);
    assert_eq!(sol.status, QpStatus::Solved);
    bencher.bench_local(|| black_box(solve_ocp(&qp, &s)));
}

/// paper3, N = 10, 20, 40.
#[divan::bench(args = [10, 20, 40], sample_count = 20)]
fn horizon(bencher: Bencher, knots: usize) {
    bench(bencher, &team("paper3"), knots);
}

/// N = 20, teams of 2, 3, 4, 6 and the rigid box4.
#[divan::bench(args = ["n2", "n3", "n4", "n6", "box4"], sample_count = 10)]
fn team_size(bencher: Bencher, name: &str) {
    bench(bencher, &team(name), 20);
}
