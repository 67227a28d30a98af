//! The controller registry: every kind by name, designs refused where a kind cannot
//! take its reference or a setting, and built controllers that give what the
//! controllers built by hand give.

use slung::control::{Controller, LqrController, LqrWeights, lqr};
use slung::flight::Flight;
use slung::registry::{RegistryError, design};
use slung::{ControllerKind, DesignSettings, Reference, Team};

fn setup() -> (Team, slung::Equilibrium) {
    let team = Team::open("paper3").unwrap();
    let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    (team, eq)
}

#[test]
fn every_kind_round_trips_its_name() {
    for k in ControllerKind::ALL {
        assert_eq!(k.to_string().parse::<ControllerKind>().unwrap(), k);
        assert!(!k.help().is_empty());
    }
    let e = "pid".parse::<ControllerKind>().unwrap_err().to_string();
    assert!(
        e.contains("no controller `pid`") && e.contains("geometric, nmpc"),
        "{e}"
    );
}

#[test]
fn every_kind_designs_about_a_held_equilibrium_or_says_why_not() {
    let (team, eq) = setup();
    let hold = Reference::hold(&team, &eq).unwrap();
    let rated = Flight {
        control_rate: Some(100.0),
        ..Flight::default()
    };
    let x = eq.state.clone();
    for k in ControllerKind::ALL {
        let settings = DesignSettings {
            flight: k.needs_control_rate().then(|| rated.clone()),
            thrusts: (k == ControllerKind::Constant).then(|| eq.input.clone()),
            ..DesignSettings::default()
        };
        match design(k, &team, &hold, &settings) {
            Ok(d) => {
                assert!(k.holds(), "{k} designed about an equilibrium");
                assert_eq!(d.kind(), k);
                let mut u = vec![f64::NAN; team.layout().input_len()];
                d.build().control(0.0, &x, &mut u);
                assert!(u.iter().all(|v| v.is_finite()), "{k}: {u:?}");
                if k.is_feedback() || k == ControllerKind::Hover {
                    // At the equilibrium every controller that holds it gives its thrusts.
                    let off = u
                        .iter()
                        .zip(&eq.input)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    assert!(off < 1e-6, "{k}: {off}");
                }
            }
            Err(e) => {
                assert!(!k.holds(), "{k}: {e}");
                assert!(e.to_string().contains("tracks a plan"), "{e}");
            }
        }
    }
}

#[test]
fn a_built_lqr_is_the_lqr_built_by_hand() {
    let (team, eq) = setup();
    let d = design(
        ControllerKind::Lqr,
        &team,
        &Reference::hold(&team, &eq).unwrap(),
        &DesignSettings::default(),
    )
    .unwrap();
    let by_hand = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let mut x = eq.state.clone();
    x[team.layout().load_position().start] += 0.1;
    let (mut a, mut b) = (vec![0.0; 12], vec![0.0; 12]);
    d.build().control(0.3, &x, &mut a);
    LqrController::new(&by_hand, &team).control(0.3, &x, &mut b);
    assert_eq!(a, b);
}

#[test]
fn settings_a_kind_cannot_use_are_refused_by_name() {
    let (team, eq) = setup();
    let hold = Reference::hold(&team, &eq).unwrap();
    let refused = |k: ControllerKind, s: DesignSettings, says: &str| {
        let e = design(k, &team, &hold, &s).unwrap_err();
        assert!(matches!(e, RegistryError::Settings { .. }), "{e:?}");
        assert!(e.to_string().contains(says), "{k}: {e}");
    };
    refused(ControllerKind::Dlqr, DesignSettings::default(), "control rate");
    refused(ControllerKind::Nmpc, DesignSettings::default(), "control rate");
    refused(
        ControllerKind::Lqr,
        DesignSettings {
            integral: Some(1e4),
            ..DesignSettings::default()
        },
        "integral action is for the dlqr controller",
    );
    refused(
        ControllerKind::Lqr,
        DesignSettings {
            gains: Some(Default::default()),
            ..DesignSettings::default()
        },
        "geometric gains is for the geometric controller",
    );
    refused(
        ControllerKind::Geometric,
        DesignSettings {
            nmpc: Some(Default::default()),
            ..DesignSettings::default()
        },
        "NMPC settings is for the nmpc controller",
    );
    refused(
        ControllerKind::Constant,
        DesignSettings::default(),
        "needs the thrusts",
    );
    refused(
        ControllerKind::Constant,
        DesignSettings {
            thrusts: Some(vec![1.0; 5]),
            ..DesignSettings::default()
        },
        "5 thrusts given, the team has 12 rotors",
    );
    refused(
        ControllerKind::Fhlqr,
        DesignSettings {
            horizon: Some(-1.0),
            ..DesignSettings::default()
        },
        "horizon must be positive",
    );
    // A reference of another team.
    let other = Team::open("paper4").unwrap();
    let eq4 = slung::symmetric_formation(&other, 0.5, [0.0; 3], 0.0).unwrap();
    let e = design(
        ControllerKind::Lqr,
        &team,
        &Reference::hold(&other, &eq4).unwrap(),
        &DesignSettings::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("another team"), "{e}");
}

#[test]
fn a_trajectory_is_tracked_by_the_kinds_that_track() {
    let (team, eq) = setup();
    let waypoints = slung::flatness::Waypoints::parse(slung::flatness::EXAMPLE_WAYPOINTS, 3).unwrap();
    let plan = slung::flatness::plan_flat(&team, &eq, &waypoints, &Default::default()).unwrap();
    let track = Reference::track(plan);
    for k in ControllerKind::ALL.into_iter().filter(|k| k.is_feedback()) {
        let settings = DesignSettings {
            flight: k.needs_control_rate().then(|| Flight {
                control_rate: Some(100.0),
                ..Flight::default()
            }),
            ..DesignSettings::default()
        };
        let r = design(k, &team, &track, &settings);
        assert_eq!(r.is_ok(), k.tracks(), "{k}: {:?}", r.err());
        if let Err(e) = r {
            assert!(e.to_string().contains("cannot track"), "{e}");
        }
    }
}
