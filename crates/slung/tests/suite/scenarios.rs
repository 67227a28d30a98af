//! Scenario parsing and validation: every rule gives an error naming its field; and the
//! state tools (retraction, layouts).

use crate::common;

use slung::{Layout, Scenario, ScenarioError, Team};

fn invalid_field(text: &str) -> (String, String) {
    match Scenario::parse(text).and_then(|s| s.team()) {
        Err(ScenarioError::Invalid { field, reason }) => (field, reason),
        other => panic!("expected an invalid field for\n{text}\ngot {other:?}"),
    }
}

#[test]
fn defaults_and_overrides_apply() {
    let text = "[team]\ncount = 3\n[[team.override]]\nindex = 1\nquadrotor = { mass = 0.9 }\ncable = { length = 1.2 }\n";
    let team = Scenario::parse(text).unwrap().team().unwrap();
    assert_eq!(team.gravity(), 9.81);
    assert_eq!(team.load().mass, 0.5);
    assert_eq!(team.quads()[0].mass, 0.775);
    assert_eq!(team.quads()[1].mass, 0.9);
    assert_eq!(team.quads()[1].inertia, [0.0015, 0.0025, 0.0035]);
    assert_eq!(team.cables()[1].length, 1.2);
    assert_eq!(team.cables()[2].length, 1.0);
    assert_eq!(team.cables()[0].stiffness, 200.0);
    assert_eq!(team.cables()[0].damping, 0.0);
    assert_eq!(team.quads()[2].torque_constant, 0.0245);
    assert_eq!(team.quads()[2].max_rotor_thrust, 4.0);
    assert_eq!(team.quads()[2].arm_length, 0.15);
}

#[test]
fn builtin_scenarios_load_by_name() {
    for (name, n) in [
        ("paper3", 3),
        ("paper2", 2),
        ("paper4", 4),
        ("paper6", 6),
        ("mixed4", 4),
    ] {
        let team = Team::open(name).unwrap();
        assert_eq!(team.n(), n, "{name}");
        assert_eq!(team.name(), name);
    }
    let paper3 = Team::open("paper3").unwrap();
    let defaults = Scenario::parse("name = \"paper3\"\n[team]\ncount = 3\n")
        .unwrap()
        .team()
        .unwrap();
    assert_eq!(paper3, defaults, "paper3 is MODEL.md's defaults");
    match Team::open("no-such-scenario") {
        Err(e @ ScenarioError::Unknown { .. }) => assert!(e.to_string().contains("paper3")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn every_rule_names_its_field() {
    let cases = [
        ("[team]\ncount = 1\n", "team.count", "at least 2"),
        ("[load]\nmass = 0.0\n[team]\ncount = 3\n", "load.mass", "positive"),
        (
            "[quadrotor]\nmass = -1.0\n[team]\ncount = 3\n",
            "quadrotor.mass",
            "positive",
        ),
        (
            "[quadrotor]\ninertia = [0.1, 0.0, 0.1]\n[team]\ncount = 3\n",
            "quadrotor.inertia[1]",
            "positive",
        ),
        (
            "[quadrotor]\narm_length = 0.0\n[team]\ncount = 3\n",
            "quadrotor.arm_length",
            "positive",
        ),
        (
            "[cable]\nlength = -2.0\n[team]\ncount = 3\n",
            "cable.length",
            "positive",
        ),
        (
            "[cable]\nstiffness = 0.0\n[team]\ncount = 3\n",
            "cable.stiffness",
            "positive",
        ),
        (
            "[cable]\ndamping = -0.1\n[team]\ncount = 3\n",
            "cable.damping",
            "non-negative",
        ),
        (
            "[quadrotor]\nmax_rotor_thrust = 1.0\n[team]\ncount = 3\n",
            "quadrotor.max_rotor_thrust",
            "weight",
        ),
        (
            "[team]\ncount = 3\n[[team.override]]\nindex = 3\n",
            "team.override[0].index",
            "0 to 2",
        ),
        (
            "[team]\ncount = 3\n[[team.override]]\nindex = -1\n",
            "team.override[0].index",
            "0 to 2",
        ),
        (
            "[team]\ncount = 3\n[[team.override]]\nindex = 0\n[[team.override]]\nindex = 2\ncable = { stiffness = -5.0 }\n",
            "team.override[1].cable.stiffness",
            "positive",
        ),
        (
            "[quadrotor]\nmass = nan\n[team]\ncount = 3\n",
            "quadrotor.mass",
            "finite",
        ),
    ];
    for (text, field, rule) in cases {
        let (f, reason) = invalid_field(text);
        assert_eq!(f, field, "for\n{text}");
        assert!(
            reason.contains(rule),
            "{field}: reason `{reason}` should mention `{rule}`"
        );
    }
}

#[test]
fn syntax_errors_and_unknown_keys_give_line_and_column() {
    let cases = [
        ("[team]\ncount = 3\n\n[cable]\nlenght = 1.0\n", 5, "lenght"),
        ("[team]\ncount = = 3\n", 2, ""),
        ("[teem]\ncount = 3\n", 1, "teem"),
        ("[load]\nmass = \"heavy\"\n[team]\ncount = 3\n", 2, ""),
        ("[cable]\nlength = 1.0\n", 1, "team"),
    ];
    for (text, line, mention) in cases {
        match Scenario::parse(text) {
            Err(e @ ScenarioError::Syntax { .. }) => {
                let ScenarioError::Syntax { line: l, column, .. } = &e else {
                    unreachable!()
                };
                assert_eq!(*l, line, "{e}");
                assert!(*column >= 1);
                assert!(e.to_string().contains(mention), "{e}");
            }
            other => panic!("{text}: {other:?}"),
        }
    }
}

#[test]
fn retraction_and_difference_invert_each_other() {
    let team = Team::open("paper4").unwrap();
    let lay = Layout::new(team.n());
    let (x, _) = common::perturbed_formation(&team, 5, 0.1);
    let mut rng = common::Rng(9);
    let delta: Vec<f64> = (0..lay.error_len()).map(|_| 0.3 * rng.symmetric()).collect();
    let mut y = vec![0.0; lay.state_len()];
    lay.retract(&x, &delta, &mut y);
    let mut back = vec![0.0; lay.error_len()];
    lay.difference(&y, &x, &mut back);
    for (a, b) in delta.iter().zip(&back) {
        assert!((a - b).abs() < 1e-13, "{a} vs {b}");
    }
    // x ⊖ x = 0 and the quaternion blocks stay unit.
    lay.difference(&x, &x, &mut back);
    assert!(back.iter().all(|v| v.abs() < 1e-15));
    for i in 0..team.n() {
        let q = &y[lay.quad_quaternion(i)];
        assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-14);
    }
    // Named blocks tile the state and the error state.
    let mut seen = vec![0; lay.state_len()];
    for i in 0..team.n() {
        for r in [
            lay.quad_position(i),
            lay.quad_quaternion(i),
            lay.quad_velocity(i),
            lay.quad_rate(i),
        ] {
            r.for_each(|j| seen[j] += 1);
        }
    }
    lay.load_position()
        .chain(lay.load_velocity())
        .for_each(|j| seen[j] += 1);
    assert!(seen.iter().all(|c| *c == 1));
    assert_eq!(
        lay.block_name(lay.quad_quaternion(2).start + 1),
        "quad2.quaternion"
    );
    assert_eq!(lay.block_name(lay.load_velocity().start), "load.velocity");
    // Every entry is named after the block that holds it, at the block boundaries too.
    let names: Vec<String> = (0..lay.state_len()).map(|j| lay.block_name(j)).collect();
    assert_eq!(names[lay.quad_rate(3).end - 1], "quad3.angular_velocity");
    assert_eq!(names[lay.load_position().start], "load.position");
    assert_eq!(names[lay.state_len() - 1], "load.velocity");
    assert!(lay.block_name(lay.state_len()).contains("beyond the state"));
}

#[test]
fn state_magnitudes_are_vector_norms() {
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let mut x = eq.state.clone();
    assert!(lay.check_state(&x).is_ok());
    // 3e3 and 4e3 m/s: a speed of 5e3 m/s, beyond the 1e3 allowed, reported as such.
    let v = lay.quad_velocity(1).start;
    x[v] = 3e3;
    x[v + 1] = 4e3;
    match lay.check_state(&x) {
        Err(slung::dynamics::StateError::TooLarge { block, value, .. }) => {
            assert_eq!(block, "quad1.velocity");
            assert!((value - 5e3).abs() < 1e-9, "{value}");
        }
        other => panic!("{other:?}"),
    }
    // 600 and 800 m/s: 1000 m/s exactly, the limit, allowed.
    x[v] = 600.0;
    x[v + 1] = 800.0;
    assert!(lay.check_magnitudes(&x).is_ok());
}

#[test]
fn mixer_round_trips() {
    let team = Team::open("mixed4").unwrap();
    for i in 0..team.n() {
        let u = [1.1, 2.3, 0.4, 3.9];
        let (f, m) = team.mix(i, u);
        let back = team.unmix(i, f, m);
        for k in 0..4 {
            assert!((back[k] - u[k]).abs() < 1e-14);
        }
    }
}
