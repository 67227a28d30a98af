//! The integrators: RK4's order, the adaptive method's tolerance response, settings
//! validation.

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

/// `dy/dt = cos(3 t)` with `y(0) = 0`: the exact answer `sin(3 t) / 3` depends on the
/// stage times, so it checks that each stage is evaluated at its own time.
struct Forced;
impl slung::ode::HybridOde for Forced {
    fn dim(&self) -> usize {
        1
    }
    fn num_guards(&self) -> usize {
        0
    }
    fn rhs(&mut self, t: f64, _y: &[f64], _m: Option<&[bool]>, dy: &mut [f64]) {
        dy[0] = (3.0 * t).cos();
    }
    fn guard(&self, _i: usize, _y: &[f64]) -> f64 {
        1.0
    }
}

#[test]
fn stages_are_evaluated_at_their_own_times() {
    use slung::ode::Solver;
    let run = |integrator: Integrator| {
        let rk4 = matches!(integrator, Integrator::Rk4 { .. });
        let mut s = Solver::new(integrator, &Forced, 0.0, &[0.0]).unwrap();
        s.advance(&mut Forced, 2.0, &mut Vec::new()).unwrap();
        // The counters add up: RK4 makes 4 evaluations a step; Dormand-Prince 6 a step
        // tried (first same as last), plus the first derivative and the step-size guess.
        let st = s.stats();
        let expected = if rk4 {
            4 * st.steps
        } else {
            2 + 6 * (st.steps + st.rejected)
        };
        assert_eq!(st.evals, expected, "{st:?}");
        (s.y()[0] - (6f64).sin() / 3.0).abs()
    };
    // RK4 on a time-forced equation: error falls 16-fold per halving of the step.
    let (e1, e2) = (
        run(Integrator::Rk4 { dt: 0.1 }),
        run(Integrator::Rk4 { dt: 0.05 }),
    );
    println!("RK4 forced: errors {e1:.2e}, {e2:.2e}, ratio {:.2}", e1 / e2);
    assert!(e1 / e2 > 14.0 && e1 / e2 < 18.0, "ratio {}", e1 / e2);
    // The adaptive method meets its tolerance on it (8.6e-13 seen at 1e-10).
    let e = run(Integrator::adaptive(1e-10, 1e-10));
    println!("adaptive forced: error {e:.2e}");
    assert!(e < 1e-10, "{e:e}");
}

/// `dy/dt = 1` from 0 with one guard `y - 0.5`: a switch at exactly t = 0.5.
struct Ramp;
impl slung::ode::HybridOde for Ramp {
    fn dim(&self) -> usize {
        1
    }
    fn num_guards(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, _y: &[f64], _m: Option<&[bool]>, dy: &mut [f64]) {
        dy[0] = 1.0;
    }
    fn guard(&self, _i: usize, y: &[f64]) -> f64 {
        y[0] - 0.5
    }
}

/// `y' = y` from 1, switching where `y = 2` (at `ln 2`): a guard curved along the step.
struct Growth;
impl slung::ode::HybridOde for Growth {
    fn dim(&self) -> usize {
        1
    }
    fn num_guards(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], _m: Option<&[bool]>, dy: &mut [f64]) {
        dy[0] = y[0];
    }
    fn guard(&self, _i: usize, y: &[f64]) -> f64 {
        y[0] - 2.0
    }
}

/// The Illinois method converges superlinearly: from a bracket of one step to 1e-12 s
/// it takes 14 iterations here, where plain regula falsi (no halving of the retained
/// end) takes 35 and bisection 36; the bound, 20, sits between. The located time is
/// `ln 2` to the tolerance (the dense output's error is far below it at rtol 1e-12).
#[test]
fn a_curved_guard_is_located_in_few_iterations() {
    use slung::ode::Solver;
    let settings = Integrator::Adaptive(AdaptiveSettings {
        rtol: 1e-12,
        atol: 1e-12,
        ..AdaptiveSettings::default()
    });
    let mut switches = Vec::new();
    let mut s = Solver::new(settings, &Growth, 0.0, &[1.0]).unwrap();
    s.advance(&mut Growth, 1.0, &mut switches).unwrap();
    let iterations = s.stats().event_iterations;
    println!(
        "switch at {:.15} s (ln 2 = {:.15}), {iterations} iterations",
        switches[0].t,
        std::f64::consts::LN_2
    );
    assert_eq!(switches.len(), 1);
    assert!((switches[0].t - std::f64::consts::LN_2).abs() <= 2e-12);
    assert!(iterations <= 20, "{iterations} iterations");
}

#[test]
fn a_switch_is_located_to_its_tolerance_or_the_step_fails_saying_so() {
    use slung::ode::Solver;
    let mut switches = Vec::new();
    let mut s = Solver::new(Integrator::default(), &Ramp, 0.0, &[0.0]).unwrap();
    s.advance(&mut Ramp, 1.0, &mut switches).unwrap();
    assert_eq!(switches.len(), 1);
    let sw = switches[0];
    println!("switch at {:.15} s, known to {:.1e} s", sw.t, sw.uncertainty);
    assert!(
        sw.on && sw.uncertainty <= 1e-12 && (sw.t - 0.5).abs() <= 1e-12,
        "{sw:?}"
    );
    // A bracket narrower than the spacing of doubles near 0.5 cannot be reached: the
    // locator gives up after its iterations and says so (it used to stop silently).
    let tight = Integrator::Adaptive(AdaptiveSettings {
        event_time_tol: 1e-30,
        ..AdaptiveSettings::default()
    });
    let mut s = Solver::new(tight, &Ramp, 0.0, &[0.0]).unwrap();
    match s.advance(&mut Ramp, 1.0, &mut Vec::new()) {
        Err(e @ OdeError::EventNotLocated { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("t = 0.5") && msg.contains("200 iterations"), "{msg}");
        }
        other => panic!("{other:?}"),
    }
}

/// `simulate_until` stops where its caller says, with the time of the last sample, and
/// otherwise gives `simulate`'s run bit for bit.
#[test]
fn a_run_stops_when_its_caller_says() {
    let (team, x0, hover) = taut_oscillation();
    let settings = SimSettings {
        t_final: 2.0,
        ..SimSettings::default()
    };
    let mut seen = 0;
    let err = slung::sim::simulate_until(
        &team,
        &hover,
        &x0,
        &settings,
        Some(&mut |t| {
            seen += 1;
            t < 0.5
        }),
    )
    .unwrap_err();
    match err {
        SimError::Interrupted { t } => assert!((t - 0.5).abs() < 1e-12, "{t}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(seen, 51);
    let whole = simulate(&team, &hover, &x0, &settings, None).unwrap();
    let same = slung::sim::simulate_until(&team, &hover, &x0, &settings, Some(&mut |_| true)).unwrap();
    assert_eq!(whole.states, same.states);
}
