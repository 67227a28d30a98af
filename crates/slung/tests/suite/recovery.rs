//! Recovery from a lost vehicle: the supervisor re-solves the remaining team's
//! equilibrium and redesigns, and a team that cannot hold the load descends slowly.

use slung::Team;
use slung::control::{LqrController, LqrWeights, lqr};
use slung::flight::{Flight, fly};

use crate::flight::settings;

/// Recovery from a lost vehicle: `paper4` hovering under LQR at 100 Hz loses quadrotor 0
/// at t = 3 s. Without the supervisor the load ends far off (it falls away when the
/// cable broke, 8 cm off when the quadrotor stopped); with it
/// the remaining three re-solve their equilibrium warm from where they are, redesign
/// their LQR and settle the load: to 1e-5 m of the new equilibrium by 15 s when the
/// cable broke, to 3 cm when the quadrotor stopped (it hangs and swings from the load
/// on its cable, which the three's equilibrium carries as extra load mass).
#[test]
fn a_supervisor_recovers_the_load_after_a_lost_quadrotor() {
    use slung::flight::{Fault, FaultKind};
    let team = Team::open("paper4").unwrap();
    let lay = team.layout();
    let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(lay)).unwrap();
    let s = settings(15.0, 0.01);
    for (kind, bound) in [
        (FaultKind::Cable { cable: 0 }, 1e-5),
        (FaultKind::Quadrotor { quad: 0 }, 0.03),
    ] {
        let fault = Fault { t: 3.0, kind };
        let f = Flight {
            control_rate: Some(100.0),
            faults: vec![fault],
            ..Flight::default()
        };
        let plain = fly(
            &team,
            &LqrController::new(&design, &team),
            &eq.state,
            &s,
            &f,
            None,
        )
        .unwrap();
        let off = |x: &[f64], target: &[f64]| (0..3).map(|j| (x[j] - target[j]).powi(2)).sum::<f64>().sqrt();
        let plain_off = off(
            &plain.final_state()[lay.load_position()],
            &eq.state[lay.load_position()],
        );
        eprintln!("{kind:?}: without the supervisor the load ends {plain_off:.2} m off");
        let sup = lqr_supervisor(&team, &eq, fault);
        let trace = fly(&team, &sup, &eq.state, &s, &f, None).unwrap();
        let r = sup.report();
        assert_eq!(r.switched_at, Some(3.0));
        let (rest, eq3) = (r.team.unwrap(), r.equilibrium.unwrap());
        assert_eq!(rest.n(), 3);
        let err = off(
            &trace.final_state()[lay.load_position()],
            &eq3.state[rest.layout().load_position()],
        );
        eprintln!(
            "{kind:?}: load {err:.2e} m from the three's equilibrium at 15 s; equilibrium {:.2} ms (warm: {}), LQR {:.2} ms",
            r.equilibrium_wall * 1e3,
            r.warm,
            r.lqr_wall * 1e3
        );
        assert!(err < bound, "{kind:?}: {err}");
        assert!(plain_off > 10.0 * err, "{kind:?}: {plain_off}");
        // The three's equilibrium solved warm from where they were (each rotor its share
        // of the team's and the load's weight as the guess).
        assert!(r.warm, "{kind:?}: the warm start failed");
        // The lost one: a stopped quadrotor gets nothing; a freed one (its cable broke)
        // its own hover thrusts, each rotor a quarter of its weight.
        let q = &team.quads()[0];
        let expected = match kind {
            FaultKind::Cable { .. } => q.mass * team.gravity() / 4.0,
            _ => 0.0,
        };
        let u = trace.input(trace.len() - 1);
        for v in &u[lay.quad_input(0)] {
            assert!((v - expected).abs() < 1e-12, "{kind:?}: quad0's rotor at {v} N");
        }
    }
    let sup = lqr_supervisor(
        &team,
        &eq,
        Fault {
            t: 3.0,
            kind: FaultKind::Cable { cable: 0 },
        },
    );
    assert_eq!(
        slung::Controller::name(&sup),
        "LQR with a supervisor for a lost quadrotor"
    );
    assert!(format!("{sup:?}").contains("Cable"), "{sup:?}");
}

/// The lost-vehicle experiment names a quadrotor the team does not have.
#[test]
fn the_lost_vehicle_experiment_refuses_a_quadrotor_not_in_the_team() {
    let team = Team::open("paper4").unwrap();
    let e = slung::pipeline::LostVehicle {
        lost: 4,
        ..Default::default()
    }
    .run(&team)
    .unwrap_err()
    .to_string();
    assert!(e.contains("0..4, got 4"), "{e}");
}

/// A loss the rest cannot carry: a 2 kg load on three quadrotors, quadrotor 0 stops at
/// t = 2 s. The two left cannot hold the load and the stopped one hanging from it (no
/// equilibrium within the rotor limits); the supervisor says so and sinks as slowly as
/// the limits allow, every remaining rotor near full thrust and each quadrotor level:
/// the team's centre of mass then falls at close to `(W - 8 u_max) / M` (2.4 m/s^2).
#[test]
fn a_team_that_cannot_hold_the_load_descends_as_slowly_as_it_can() {
    use slung::flight::{Fault, FaultKind};
    let (team, eq) = heavy3();
    let fault = Fault {
        t: 2.0,
        kind: FaultKind::Quadrotor { quad: 0 },
    };
    let f = Flight {
        control_rate: Some(100.0),
        faults: vec![fault],
        ..Flight::default()
    };
    let sup = lqr_supervisor(&team, &eq, fault);
    let trace = fly(&team, &sup, &eq.state, &settings(5.0, 0.01), &f, None).unwrap();
    let r = sup.report();
    assert!(
        r.failure.as_deref().is_some_and(|w| w.contains("descending")),
        "{r:?}"
    );
    assert_eq!(r.switched_at, Some(2.0));
    let g = team.gravity();
    let m = team.total_mass();
    let lift = 2.0 * 4.0 * team.quads()[1].max_rotor_thrust;
    let expected = (m * g - lift) / m;
    // Mean acceleration of the centre of mass from 2.5 s to 5 s (z = z0 + v0 t - a t^2 / 2).
    let z = |k: usize| team.center_of_mass(trace.state(k))[2];
    let (k0, k1, k2) = (250, 375, 500);
    let h = 1.25;
    let a = -(z(k2) - 2.0 * z(k1) + z(k0)) / (h * h);
    eprintln!("centre of mass sinks at {a:.3} m/s^2; the limit {expected:.3} m/s^2");
    assert!((a - expected).abs() < 0.1 * expected, "{a} vs {expected}");
}

/// The descent's attitude law, `M = -J (w_a^2 e_R + 2 zeta w_a w)` with `w_a = 25` rad/s
/// and `zeta = 0.9`: a quadrotor set rolling at 1 rad/s when the descent starts rolls as
/// the damped oscillator `theta = e^(-zeta w_a t) sin(w_d t) / w_d` from level (small
/// angles, a principal axis, cables pulling through its centre; 2 kHz control).
#[test]
fn the_descent_levels_a_rolling_quadrotor_as_its_attitude_law_says() {
    use slung::flight::{Fault, FaultKind};
    let (team, eq) = heavy3();
    let lay = team.layout();
    let fault = Fault {
        t: 0.0,
        kind: FaultKind::Quadrotor { quad: 0 },
    };
    let f = Flight {
        control_rate: Some(2000.0),
        faults: vec![fault],
        ..Flight::default()
    };
    // Quadrotor 1 level (the equilibrium tilts it against its cable's pull) and rolling.
    let mut x0 = eq.state.clone();
    x0[lay.quad_quaternion(1)].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
    x0[lay.quad_rate(1)].copy_from_slice(&[1.0, 0.0, 0.0]);
    let sup = lqr_supervisor(&team, &eq, fault);
    let trace = fly(&team, &sup, &x0, &settings(0.1, 0.001), &f, None).unwrap();
    assert!(sup.report().failure.is_some_and(|w| w.contains("descending")));
    let (wa, zeta) = (25.0f64, 0.9f64);
    let wd = wa * (1.0 - zeta * zeta).sqrt();
    for k in [25, 50, 100] {
        let t = trace.times[k];
        let q = &trace.state(k)[lay.quad_quaternion(1)];
        let roll = (2.0 * (q[0] * q[1] + q[2] * q[3])).atan2(1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]));
        let expected = (-zeta * wa * t).exp() * (wd * t).sin() / wd;
        eprintln!("t = {t}: roll {roll:.6} rad, the law's {expected:.6}");
        assert!(
            (roll - expected).abs() < 0.03 * expected.abs(),
            "t = {t}: {roll} vs {expected}"
        );
    }
}

/// The supervisor of `team`'s LQR about `eq` against `fault`, detected at once.
fn lqr_supervisor(
    team: &slung::Team,
    eq: &slung::Equilibrium,
    fault: slung::flight::Fault,
) -> slung::pipeline::Supervisor {
    let lqr = slung::registry::design(
        slung::ControllerKind::Lqr,
        team,
        &slung::Reference::hold(team, eq).unwrap(),
        &Default::default(),
    )
    .unwrap();
    slung::pipeline::Supervisor::new(&lqr, Default::default(), fault, 0.0)
}

/// Three quadrotors under a 2 kg load, too heavy for any two of them, at their
/// equilibrium.
fn heavy3() -> (slung::Team, slung::Equilibrium) {
    let team = slung::Scenario::parse("name = \"heavy3\"\n[load]\nmass = 2.0\n[team]\ncount = 3\n")
        .unwrap()
        .team()
        .unwrap();
    let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    (team, eq)
}
