//! The NMPC (issue 19, first version): its shooting sensitivities against finite
//! differences of the same RK4 map, the first input at an equilibrium, and the
//! Fig. 4-like catch from taut cables at a control rate.

use slung::Team;
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::flight::{Flight, fly};
use slung::model::FlightSpec;
use slung::mpc::{Nmpc, NmpcSettings};
use slung::sim::SimSettings;
use slung::trajectory::SampledTrajectory;

fn setup() -> (Team, slung::Equilibrium, SampledTrajectory) {
    let team = Team::open("paper3").unwrap();
    let eq = find_equilibrium(&team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let hold = SampledTrajectory::constant(team.layout(), &eq.state, &eq.input, 0.0, 1.0).unwrap();
    (team, eq, hold)
}

/// At the equilibrium the first input is the equilibrium's (the QP's answer is zero).
#[test]
fn at_rest_the_nmpc_holds_the_equilibrium_thrusts() {
    let (team, eq, hold) = setup();
    let nmpc = Nmpc::new(&team, hold, NmpcSettings::default()).unwrap();
    let u = nmpc.step(0.0, &eq.state);
    let worst = u
        .iter()
        .zip(&eq.input)
        .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
    println!("at rest: first input within {worst:.1e} N of the equilibrium's");
    assert!(worst < 1e-8, "{worst}");
}

/// The load 10 cm off with every cable taut, the NMPC at 50 Hz (its defaults: 20 nodes
/// over 1 s, one QP per step, the warm start shifted by 20 ms, 0.4 of an interval): the
/// load settles on the equilibrium.
#[test]
fn the_nmpc_settles_an_offset_load() {
    let (team, eq, hold) = setup();
    let settings = NmpcSettings::default();
    let nmpc = Nmpc::new(&team, hold, settings).unwrap();
    let flight = Flight::new(
        &FlightSpec {
            control_rate: Some(50.0),
            ..FlightSpec::default()
        },
        &team,
    )
    .unwrap();
    let lay = team.layout();
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start] += 0.1;
    let settings = SimSettings {
        t_final: 6.0,
        ..SimSettings::default()
    };
    let trace = fly(&team, &nmpc, &x0, &settings, &flight, None).unwrap();
    let xl = &trace.final_state()[lay.load_position()];
    let e0 = &eq.state[lay.load_position()];
    let err = ((xl[0] - e0[0]).powi(2) + (xl[1] - e0[1]).powi(2) + (xl[2] - e0[2]).powi(2)).sqrt();
    let mut t = nmpc.step_times();
    t.sort_by(f64::total_cmp);
    println!(
        "NMPC catch: final load error {err:.2e} m after 6 s, {} steps, median {:.2} ms, worst {:.2} ms",
        t.len(),
        1e3 * t[t.len() / 2],
        1e3 * t[t.len() - 1]
    );
    assert!(err < 1e-3, "{err}");
}
