//! The integrators: RK4's order, the adaptive method's tolerance response, settings
//! validation.

mod common;

use slung::dynamics::StateError;
use slung::ode::{AdaptiveSettings, Integrator, OdeError};
use slung::sim::{SimError, SimSettings, simulate};
use slung::{HoverController, Team, symmetric_formation};

/// The team oscillating about a formation with every cable taut throughout (smooth).
fn taut_oscillation() -> (Team, Vec<f64>, HoverController) {
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let lay = team.layout();
    let mut x0 = eq.state.clone();
    let l = lay.load_position().start;
    x0[l] += 0.002;
    x0[l + 2] -= 0.003;
    x0[lay.load_velocity().start + 1] = 0.05;
    x0[lay.quad_rate(0).start] = 0.2;
    (team, x0, eq.hover())
}

fn final_state(team: &Team, x0: &[f64], c: &HoverController, integrator: Integrator) -> Vec<f64> {
    let settings = SimSettings {
        t_final: 1.0,
        sample_dt: 1.0,
        integrator,
    };
    let trace = simulate(team, c, x0, &settings, None).unwrap();
    assert!(
        trace.switches.is_empty(),
        "the cables must stay taut for a smooth problem"
    );
    trace.final_state().to_vec()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn rk4_is_fourth_order() {
    let (team, x0, c) = taut_oscillation();
    let exact = final_state(
        &team,
        &x0,
        &c,
        Integrator::Adaptive(AdaptiveSettings {
            rtol: 1e-13,
            atol: 1e-13,
            ..Default::default()
        }),
    );
    let e1 = max_diff(&final_state(&team, &x0, &c, Integrator::Rk4 { dt: 4e-3 }), &exact);
    let e2 = max_diff(&final_state(&team, &x0, &c, Integrator::Rk4 { dt: 2e-3 }), &exact);
    let ratio = e1 / e2;
    println!("RK4 errors {e1:e}, {e2:e}: ratio {ratio}");
    assert!(
        (ratio - 16.0).abs() < 1.6,
        "halving the step divided the error by {ratio}"
    );
}

#[test]
fn adaptive_error_follows_the_tolerance() {
    let (team, x0, c) = taut_oscillation();
    let run = |tol: f64| {
        final_state(
            &team,
            &x0,
            &c,
            Integrator::Adaptive(AdaptiveSettings {
                rtol: tol,
                atol: tol,
                ..Default::default()
            }),
        )
    };
    let exact = run(1e-13);
    let errors: Vec<f64> = [1e-6, 1e-8, 1e-10]
        .iter()
        .map(|tol| max_diff(&run(*tol), &exact))
        .collect();
    println!("errors at tol 1e-6, 1e-8, 1e-10: {errors:?}");
    // Tolerance proportionality: two decades of tolerance, two decades of error
    // (within a factor of 3 either way).
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (33.0..300.0).contains(&ratio),
            "error fell by {ratio} for 100x the tolerance"
        );
    }
}

#[test]
fn bad_integrator_settings_are_named() {
    let (team, x0, c) = taut_oscillation();
    let cases: Vec<(Integrator, &str)> = vec![
        (Integrator::Rk4 { dt: 0.0 }, "dt"),
        (Integrator::Rk4 { dt: f64::NAN }, "dt"),
        (
            Integrator::Adaptive(AdaptiveSettings {
                rtol: 0.0,
                ..Default::default()
            }),
            "rtol",
        ),
        (
            Integrator::Adaptive(AdaptiveSettings {
                atol: -1.0,
                ..Default::default()
            }),
            "atol",
        ),
        (
            Integrator::Adaptive(AdaptiveSettings {
                h_max: 0.0,
                ..Default::default()
            }),
            "h_max",
        ),
    ];
    for (integrator, field) in cases {
        let settings = SimSettings {
            t_final: 1.0,
            sample_dt: 0.1,
            integrator,
        };
        match simulate(&team, &c, &x0, &settings, None) {
            Err(SimError::Integrator(OdeError::Settings { field: f, .. })) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    let settings = SimSettings {
        sample_dt: -1.0,
        ..SimSettings::default()
    };
    assert!(matches!(
        simulate(&team, &c, &x0, &settings, None),
        Err(SimError::Settings {
            field: "sample_dt",
            ..
        })
    ));
    let settings = SimSettings {
        t_final: f64::INFINITY,
        ..SimSettings::default()
    };
    assert!(matches!(
        simulate(&team, &c, &x0, &settings, None),
        Err(SimError::Settings { field: "t_final", .. })
    ));
    assert!(matches!(
        simulate(&team, &c, &x0[1..], &SimSettings::default(), None),
        Err(SimError::Start {
            reason: StateError::Length { .. }
        })
    ));
}

#[test]
fn non_finite_states_and_thrusts_are_reported_with_time_and_block() {
    let (team, mut x0, c) = taut_oscillation();
    let settings = SimSettings {
        t_final: 0.1,
        ..SimSettings::default()
    };
    struct Nan;
    impl slung::Controller for Nan {
        fn control(&self, t: f64, _x: &[f64], u: &mut [f64]) {
            u.fill(1.0);
            if t > 0.05 {
                u[5] = f64::NAN;
            }
        }
        fn name(&self) -> String {
            "nan".into()
        }
    }
    match simulate(&team, &Nan, &x0, &settings, None) {
        Err(
            e @ SimError::ControllerNonFinite {
                quad: 1, rotor: 1, ..
            },
        ) => {
            let msg = e.to_string();
            assert!(msg.contains("quad1.u1") && msg.contains("t = 0.05"), "{msg}");
        }
        other => panic!("{other:?}"),
    }
    let lay = team.layout();
    x0[lay.quad_rate(2).start + 1] = f64::INFINITY;
    match simulate(&team, &c, &x0, &settings, None) {
        Err(SimError::Start {
            reason: StateError::NonFinite { block, .. },
        }) => {
            assert_eq!(block, "quad2.angular_velocity");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn same_inputs_give_the_same_bits() {
    let (team, x0, c) = taut_oscillation();
    for integrator in [Integrator::Rk4 { dt: 1e-3 }, Integrator::default()] {
        let settings = SimSettings {
            t_final: 2.0,
            sample_dt: 0.01,
            integrator,
        };
        let a = simulate(&team, &c, &x0, &settings, None).unwrap();
        let b = simulate(&team, &c, &x0, &settings, None).unwrap();
        assert_eq!(a.states, b.states);
        assert_eq!(a.tensions, b.tensions);
    }
}
