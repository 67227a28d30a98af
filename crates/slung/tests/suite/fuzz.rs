//! Property-based fuzzing of every parser and of short runs: generated scenario TOML,
//! state JSON, waypoint TOML and simulations from generated starts. Whatever the input,
//! the answer is a clean error or a finite result, never a panic.
//!
//! Seeded (the same cases every run) and bounded for the suite: 256 cases per property.
//! The longer run is `SLUNG_FUZZ_CASES=20000 cargo test --release -p slung --test fuzz`
//! (and the same for `-p slung-report --test fuzz`); TESTING.md has its figures.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use slung::control::{LqrController, LqrWeights, lqr};
use slung::flatness::{FlatSettings, Waypoints, plan_flat};
use slung::io::StateFile;
use slung::ode::Integrator;
use slung::sim::{SimSettings, simulate};
use slung::{Controller, HoverController, Scenario, Team, ZeroController, symmetric_formation};

fn config(seed: u64) -> Config {
    let cases = std::env::var("SLUNG_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256);
    Config {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..Config::default()
    }
}

/// A number as TOML or JSON text: mostly plausible, often hostile.
fn number(typical: f64) -> impl Strategy<Value = String> {
    number_weighted(typical, 60)
}

/// [`number`] with `plain` parts in `plain + 10` plausible (long vectors need more, or
/// hardly one is free of a hostile entry).
fn number_weighted(typical: f64, plain: u32) -> impl Strategy<Value = String> {
    prop_oneof![
        plain => (0.5f64..2.0).prop_map(move |k| format!("{:?}", k * typical)),
        1 => Just("0.0".to_string()),
        1 => Just("-1.0".to_string()),
        1 => Just("1e-300".to_string()),
        1 => Just("1e300".to_string()),
        1 => Just("nan".to_string()),
        1 => Just("inf".to_string()),
        1 => Just("-inf".to_string()),
        1 => Just("3".to_string()),
        1 => Just("\"x\"".to_string()),
        1 => any::<f64>().prop_map(|v| format!("{v:?}")),
    ]
}

/// A list of numbers of a length that is usually right.
fn numbers(typical: f64, len: usize) -> impl Strategy<Value = String> {
    let sizes = prop_oneof![20 => Just(len), 1 => 0..len + 3];
    let plain = 60 * len.max(1) as u32;
    sizes.prop_flat_map(move |n| {
        prop::collection::vec(number_weighted(typical, plain), n).prop_map(|v| format!("[{}]", v.join(", ")))
    })
}

/// `key = value` lines, each present or not.
fn table(keys: Vec<(&'static str, BoxedStrategy<String>)>) -> impl Strategy<Value = String> {
    let lines: Vec<_> = keys
        .into_iter()
        .map(|(k, v)| prop::option::weighted(0.5, v).prop_map(move |v| v.map(|v| format!("{k} = {v}\n"))))
        .collect();
    lines.prop_map(|l| l.into_iter().flatten().collect::<String>())
}

fn quadrotor_keys() -> Vec<(&'static str, BoxedStrategy<String>)> {
    vec![
        ("mass", number(0.775).boxed()),
        ("inertia", numbers(0.0025, 3).boxed()),
        ("arm_length", number(0.15).boxed()),
        ("torque_constant", number(0.0245).boxed()),
        ("max_rotor_thrust", number(4.0).boxed()),
    ]
}

fn cable_keys() -> Vec<(&'static str, BoxedStrategy<String>)> {
    vec![
        ("length", number(1.0).boxed()),
        ("stiffness", number(200.0).boxed()),
        ("damping", number(0.5).boxed()),
    ]
}

/// The `[load]` table of a team of `n`: a point load three times in four, else a rigid
/// load (sometimes an unknown kind), its box and inertia each present or not, and as many
/// attachment points as quadrotors nine times in ten.
fn load_table(n: i64) -> BoxedStrategy<String> {
    let matching = if (2..8).contains(&n) { n as usize } else { 3 };
    let count = prop_oneof![9 => Just(matching), 1 => 2usize..8];
    let attachments = count
        .prop_flat_map(|k| prop::collection::vec(numbers(0.1, 3), k))
        .prop_map(|a| format!("[{}]", a.join(", ")));
    let rigid = (
        number(0.5),
        prop_oneof![9 => Just("rigid"), 1 => Just("liquid")],
        prop::option::weighted(0.8, numbers(0.5, 3)),
        prop::option::weighted(0.5, numbers(0.05, 3)),
        attachments,
    )
        .prop_map(|(mass, kind, size, inertia, attachments)| {
            let mut t = format!("mass = {mass}\nkind = \"{kind}\"\nattachments = {attachments}\n");
            if let Some(s) = size {
                t.push_str(&format!("size = {s}\n"));
            }
            if let Some(i) = inertia {
                t.push_str(&format!("inertia = {i}\n"));
            }
            t
        });
    prop_oneof![
        3 => table(vec![("mass", number(0.5).boxed()), ("collision_radius", number(0.02).boxed())]).boxed(),
        1 => rigid.boxed(),
    ]
    .boxed()
}

fn scenario_text() -> impl Strategy<Value = String> {
    let count = prop_oneof![6 => 2i64..7, 1 => -3i64..2, 1 => 60i64..70, 1 => Just(i64::MAX)];
    let overrides = prop::collection::vec(
        (-1i64..6, table(quadrotor_keys()), table(cable_keys())).prop_map(|(i, q, c)| {
            let inline = |s: &str| s.trim_end().replace('\n', ", ");
            format!(
                "[[team.override]]\nindex = {i}\nquadrotor = {{ {} }}\ncable = {{ {} }}\n",
                inline(&q),
                inline(&c)
            )
        }),
        0..3,
    );
    let count_and_load = count.prop_flat_map(|n| (Just(n), load_table(n)));
    let structured = (
        table(vec![("gravity", number(9.81).boxed())]),
        table(quadrotor_keys()),
        table(cable_keys()),
        count_and_load,
        overrides,
        prop::option::weighted(0.05, Just("unknown_key = 1\n")),
    )
        .prop_map(|(g, q, c, (n, l), o, u)| {
            format!(
                "{g}{}[load]\n{l}[quadrotor]\n{q}[cable]\n{c}[team]\ncount = {n}\n{}",
                u.unwrap_or(""),
                o.join("")
            )
        });
    prop_oneof![9 => structured, 1 => ".{0,200}"]
}

/// A short hover run of `team` from its formation: a clean error or a finite trace.
fn short_run(team: &Team) -> Result<(), String> {
    let eq = symmetric_formation(team, 30f64.to_radians(), [0.0; 3], 0.0).map_err(|e| e.to_string())?;
    let settings = SimSettings {
        t_final: 0.05,
        ..SimSettings::default()
    };
    let trace = simulate(team, &eq.hover(), &eq.state, &settings, None).map_err(|e| e.to_string())?;
    assert!(trace.states.iter().chain(&trace.tensions).all(|v| v.is_finite()));
    Ok(())
}

#[test]
fn scenario_text_gives_a_team_or_a_clean_error() {
    let accepted = std::cell::Cell::new(0);
    let rigid = std::cell::Cell::new(0);
    proptest!(config(1), |(text in scenario_text())| {
        if let Ok(team) = Scenario::parse(&text).and_then(|s| s.team()) {
            accepted.set(accepted.get() + 1);
            rigid.set(rigid.get() + usize::from(team.rigid_body().is_some()));
            let _ = short_run(&team);
            prop_assert!(team.n() >= 2 && team.n() <= slung::limits::MAX_TEAM);
        }
    });
    // The generator makes valid scenarios too, so runs are exercised.
    println!(
        "{} of {} scenarios accepted, {} of them rigid loads",
        accepted.get(),
        config(1).cases,
        rigid.get()
    );
    assert!(accepted.get() > 5, "{} scenarios accepted", accepted.get());
    assert!(rigid.get() > 0, "no rigid load accepted");
}

fn state_text() -> impl Strategy<Value = String> {
    // JSON has no nan or inf literals: those cases are hostile text as they stand.
    prop_oneof![
        6 => (numbers(1.0, 45), prop::option::of(numbers(2.0, 12))).prop_map(|(s, u)| match u {
            Some(u) => format!("{{\"state\": {s}, \"input\": {u}}}"),
            None => format!("{{\"state\": {s}}}"),
        }),
        1 => numbers(1.0, 45).prop_map(|s| format!("{{\"input\": {s}, \"extra\": true}}")),
        1 => ".{0,100}",
    ]
}

#[test]
fn state_files_give_a_run_or_a_clean_error() {
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let ran = std::cell::Cell::new(0);
    proptest!(config(2), |(text in state_text())| {
        let Ok(file) = StateFile::parse(&text) else { return Ok(()) };
        let Ok(x) = file.state_for(lay) else { return Ok(()) };
        let ok = lay.check_state(x).is_ok();
        ran.set(ran.get() + usize::from(ok));
        let settings = SimSettings { t_final: 0.02, ..SimSettings::default() };
        if let Ok(trace) = simulate(&team, &eq.hover(), x, &settings, None) {
            prop_assert!(ok, "a refused state was simulated");
            prop_assert!(trace.states.iter().all(|v| v.is_finite()));
        }
    });
    println!(
        "{} of {} state files were valid starts",
        ran.get(),
        config(2).cases
    );
}

fn waypoint_text() -> impl Strategy<Value = String> {
    // Times as increments, so that most lists increase; now and then a hostile one.
    let step = prop_oneof![
        20 => (0.5f64..3.0).prop_map(Some),
        1 => Just(None),
    ];
    let point = (
        step,
        numbers(0.5, 3),
        prop::option::weighted(0.1, numbers(0.5, 3)),
        prop::option::weighted(0.03, prop::collection::vec(numbers(1.0, 3), 0..4)),
        prop_oneof![Just("nan"), Just("1e6"), Just("-1.0"), Just("0.0")],
    );
    prop::collection::vec(point, 0..6).prop_map(|points| {
        let mut t = 0.0;
        let mut text = String::new();
        for (k, (step, load, yaw, tensions, hostile)) in points.into_iter().enumerate() {
            let time = match step {
                Some(h) if k > 0 => {
                    t += h;
                    format!("{t:?}")
                }
                Some(_) => "0.0".to_string(),
                None => hostile.to_string(),
            };
            let mut s = format!("[[waypoint]]\nt = {time}\nload = {load}\n");
            if let Some(y) = yaw {
                s.push_str(&format!("yaw = {y}\n"));
            }
            if let Some(f) = tensions {
                s.push_str(&format!("tensions = [{}]\n", f.join(", ")));
            }
            text.push_str(&s);
        }
        text
    })
}

#[test]
fn waypoint_files_give_a_plan_or_a_clean_error() {
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    // Margins every 50 ms keep each case short; the limits are the same.
    let settings = FlatSettings {
        sample_dt: 0.05,
        ..FlatSettings::default()
    };
    let planned = std::cell::Cell::new(0);
    proptest!(config(3), |(text in waypoint_text())| {
        let Ok(w) = Waypoints::parse(&text, team.n()) else { return Ok(()) };
        if let Ok(plan) = plan_flat(&team, &eq, &w, &settings) {
            planned.set(planned.get() + 1);
            prop_assert!(plan.margins().max_residual.is_finite());
            prop_assert!(plan.margins().min_tension.value.is_finite());
        }
    });
    println!("{} of {} waypoint files planned", planned.get(), config(3).cases);
    assert!(planned.get() > 5, "{} plans", planned.get());
}

/// A start near the formation, perturbed by up to `scale` in every entry.
fn start() -> impl Strategy<Value = (Vec<f64>, f64, u8, bool, f64, f64)> {
    (
        prop::collection::vec(-1.0f64..1.0, 45),
        prop_oneof![4 => 0.0f64..0.5, 1 => Just(10.0), 1 => Just(1e4)],
        0u8..3,
        any::<bool>(),
        1e-4f64..0.02,
        0.01f64..0.5,
    )
}

#[test]
fn short_runs_from_generated_starts_are_finite_or_refused() {
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(lay)).unwrap();
    let lqr = LqrController::new(&design, &team);
    let hover = HoverController {
        thrusts: eq.input.clone(),
    };
    let finished = std::cell::Cell::new(0);
    proptest!(config(4), |((noise, scale, which, rk4, dt, t_final) in start())| {
        let x0: Vec<f64> = eq.state.iter().zip(&noise).map(|(x, e)| x + scale * e).collect();
        let controller: &dyn Controller = match which {
            0 => &ZeroController,
            1 => &hover,
            _ => &lqr,
        };
        let settings = SimSettings {
            t_final,
            sample_dt: 0.02,
            integrator: if rk4 { Integrator::Rk4 { dt } } else { Integrator::default() },
        };
        if let Ok(trace) = simulate(&team, controller, &x0, &settings, None) {
            finished.set(finished.get() + 1);
            prop_assert!(trace.states.iter().chain(&trace.inputs).chain(&trace.tensions).all(|v| v.is_finite()));
            for k in 0..trace.len() {
                prop_assert!(lay.check_magnitudes(trace.state(k)).is_ok());
            }
        }
    });
    println!(
        "{} of {} runs finished (the rest refused or stopped)",
        finished.get(),
        config(4).cases
    );
    assert!(finished.get() > 5);
}

/// A flight key's value: hostile one time in 20 (a file has a dozen keys).
fn plain(typical: f64) -> impl Strategy<Value = String> {
    number_weighted(typical, 200)
}

fn flight_text() -> impl Strategy<Value = String> {
    let kinds = prop_oneof![
        6 => Just("\"rotor\""),
        3 => Just("\"cable\""),
        3 => Just("\"quadrotor\""),
        1 => Just("\"wing\""),
        1 => Just("3")
    ];
    let index = |n: i64| prop_oneof![12 => 0..n, 1 => -1i64..n + 2];
    let fault = (
        plain(1.0),
        kinds,
        index(3),
        prop::option::of(index(4)),
        prop::option::of(plain(0.5)),
    )
        .prop_map(|(t, kind, quad, rotor, e)| {
            let mut s = format!("[[flight.fault]]\nt = {t}\nkind = {kind}\nquad = {quad}\n");
            if let Some(r) = rotor {
                s.push_str(&format!("rotor = {r}\n"));
            }
            if let Some(e) = e {
                s.push_str(&format!("efficiency = {e}\n"));
            }
            s
        });
    let structured = (
        table(vec![
            ("latency", plain(0.01).boxed()),
            ("motor_time_constant", plain(0.02).boxed()),
            (
                "seed",
                prop_oneof![
                    Just("7".to_string()),
                    Just("-1".to_string()),
                    Just("1.5".to_string())
                ]
                .boxed(),
            ),
        ]),
        table(vec![
            ("position", plain(0.002).boxed()),
            ("attitude", plain(0.005).boxed()),
            ("velocity", plain(0.01).boxed()),
            ("rate", plain(0.01).boxed()),
        ]),
        table(vec![
            ("mean", numbers(3.0, 3).boxed()),
            ("gust", plain(1.0).boxed()),
            ("quadrotor_drag", plain(0.02).boxed()),
            ("load_drag", plain(0.015).boxed()),
        ]),
        prop::collection::vec(fault, 0..3),
        prop::option::weighted(0.05, Just("unknown = 1\n")),
        prop::option::weighted(0.9, plain(100.0)),
        prop::option::weighted(0.9, plain(2.0)),
    )
        .prop_map(|(f, n, w, faults, u, rate, gust_time)| {
            // The rate and the gust's time are there nine times in ten: without them the
            // latency, noise and gusts are refused (tested by name in tests/flight.rs).
            let rate = rate.map_or(String::new(), |r| format!("control_rate = {r}\n"));
            let gust_time = gust_time.map_or(String::new(), |g| format!("gust_time = {g}\n"));
            format!(
                "[flight]\n{rate}{f}{}[flight.noise]\n{n}[flight.wind]\n{gust_time}{w}{}",
                u.unwrap_or(""),
                faults.join("")
            )
        });
    prop_oneof![9 => structured, 1 => ".{0,200}"]
}

/// Flight-condition files: a clean error, or a short flight (LQR from a perturbed
/// formation) that ends finite or stops cleanly.
#[test]
fn flight_files_give_a_flight_or_a_clean_error() {
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(lay)).unwrap();
    let c = LqrController::new(&design, &team);
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start + 2] += 0.1;
    let flown = std::cell::Cell::new(0);
    proptest!(config(5), |(text in flight_text())| {
        let Ok(spec) = slung::model::FlightFile::parse(&text) else { return Ok(()) };
        let Ok(flight) = slung::flight::Flight::new(&spec, &team) else { return Ok(()) };
        let settings = SimSettings { t_final: 0.1, sample_dt: 0.02, ..SimSettings::default() };
        if let Ok(trace) = slung::flight::fly(&team, &c, &x0, &settings, &flight, None) {
            flown.set(flown.get() + 1);
            prop_assert!(trace.states.iter().chain(&trace.inputs).chain(&trace.commands).all(|v| v.is_finite()));
        }
    });
    println!("{} of {} flight files flown", flown.get(), config(5).cases);
    assert!(flown.get() > 5);
}

/// Geometric gains files: a clean error, or a controller whose short run ends finite or
/// stops cleanly (never a panic, and within the run's bounds).
#[test]
fn gains_files_give_a_controller_or_a_clean_error() {
    use slung::control::geometric::{GeometricController, GeometricGains};
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let hold = slung::Reference::hold(&team, &eq).unwrap();
    let mut x0 = eq.state.clone();
    x0[team.layout().load_position().start] += 0.1;
    let keys = [
        ("load_frequency", 2.0),
        ("load_damping", 0.9),
        ("quad_frequency", 5.0),
        ("quad_damping", 0.9),
        ("attitude_frequency", 25.0),
        ("attitude_damping", 0.9),
        ("yaw_frequency", 4.0),
        ("min_tension", 0.2),
        ("max_tension", 5.0),
        ("load_integral", 0.3),
        ("integral_zone", 0.5),
        ("observer", 0.1),
    ];
    let text = table(keys.iter().map(|&(k, v)| (k, number(v).boxed())).collect())
        .prop_map(|body| format!("[geometric]\n{body}"));
    let flown = std::cell::Cell::new(0);
    proptest!(config(6), |(text in text)| {
        let Ok(gains) = GeometricGains::parse(&text) else { return Ok(()) };
        let Ok(c) = GeometricController::new(&team, hold.trajectory_arc(), gains)
            .and_then(|c| c.in_loop(0.01, Some(0.02)))
        else {
            return Ok(());
        };
        let settings = SimSettings { t_final: 0.05, ..SimSettings::default() };
        if let Ok(trace) = simulate(&team, &c, &x0, &settings, None) {
            flown.set(flown.get() + 1);
            prop_assert!(trace.states.iter().chain(&trace.inputs).all(|v| v.is_finite()));
        }
    });
    println!("{} of {} gains files flown", flown.get(), config(6).cases);
    assert!(flown.get() > 5);
}

/// NMPC settings drawn from plausible and hostile values: refused by name, or a
/// controller whose control steps give finite thrusts within the rotor limits.
#[test]
fn nmpc_settings_give_a_controller_or_a_clean_error() {
    use slung::mpc::{Nmpc, NmpcSettings};
    let team = Team::open("paper2").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let hold = slung::Reference::hold(&team, &eq).unwrap();
    let limits = team.rotor_limits();
    let value = |typical: f64| {
        prop_oneof![
            8 => (0.5f64..2.0).prop_map(move |k| k * typical),
            1 => Just(0.0),
            1 => Just(-1.0),
            1 => Just(f64::NAN),
            1 => Just(1e9),
            1 => Just(1e-9),
        ]
    };
    let count = |typical: usize| prop_oneof![8 => 1..=typical, 1 => Just(0usize), 1 => Just(100_000usize)];
    let settings = (
        value(0.5),
        count(10),
        count(2),
        value(0.02),
        prop::option::weighted(0.3, (value(0.1), value(50.0))),
        prop::option::weighted(0.2, value(0.3)),
        any::<bool>(),
    );
    let built = std::cell::Cell::new(0);
    proptest!(config(7), |((horizon, nodes, iterations, max_step, band, separation, constrained) in settings)| {
        let s = NmpcSettings {
            horizon,
            nodes,
            iterations,
            max_step,
            tension_band: band.map(|(a, b)| [a, b]),
            separation,
            tension_constraints: constrained,
            ..NmpcSettings::default()
        };
        let Ok(c) = Nmpc::new(&team, hold.trajectory_arc(), s) else { return Ok(()) };
        built.set(built.get() + 1);
        let mut u = vec![0.0; limits.len()];
        let mut x = eq.state.clone();
        x[team.layout().load_position().start] += 0.05;
        for k in 0..2 {
            c.control(0.01 * k as f64, &x, &mut u);
            prop_assert!(u.iter().zip(&limits).all(|(v, m)| v.is_finite() && *v >= 0.0 && v <= m), "{u:?}");
        }
    });
    println!("{} of {} NMPC settings built", built.get(), config(7).cases);
    assert!(built.get() > 5);
}

/// Waypoint files for a rigid load (attitudes and cable forces, right and wrong): a
/// plan whose margins are finite, or a clean error.
#[test]
fn rigid_waypoint_files_give_a_plan_or_a_clean_error() {
    let team = Team::open("triangle3").unwrap();
    let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let settings = FlatSettings {
        sample_dt: 0.05,
        ..FlatSettings::default()
    };
    let point = (
        0.5f64..3.0,
        numbers(0.5, 3),
        prop::option::weighted(0.7, numbers(0.3, 3)),
        prop::option::weighted(0.1, prop::collection::vec(numbers(2.0, 3), 0..5)),
        prop::option::weighted(0.05, prop::collection::vec(numbers(1.0, 3), 0..4)),
    );
    let text = prop::collection::vec(point, 0..5).prop_map(|points| {
        let mut t = 0.0;
        let mut text = String::new();
        for (k, (step, load, attitude, forces, tensions)) in points.into_iter().enumerate() {
            if k > 0 {
                t += step;
            }
            text.push_str(&format!("[[waypoint]]\nt = {t:?}\nload = {load}\n"));
            if let Some(a) = attitude {
                text.push_str(&format!("load_attitude = {a}\n"));
            }
            if let Some(f) = forces {
                text.push_str(&format!("cable_forces = [{}]\n", f.join(", ")));
            }
            if let Some(f) = tensions {
                text.push_str(&format!("tensions = [{}]\n", f.join(", ")));
            }
        }
        text
    });
    let planned = std::cell::Cell::new(0);
    proptest!(config(8), |(text in text)| {
        let Ok(w) = Waypoints::parse(&text, team.n()) else { return Ok(()) };
        if let Ok(plan) = plan_flat(&team, &eq, &w, &settings) {
            planned.set(planned.get() + 1);
            prop_assert!(plan.margins().max_residual.is_finite());
            prop_assert!(plan.margins().min_tension.value.is_finite());
        }
    });
    println!(
        "{} of {} rigid waypoint files planned",
        planned.get(),
        config(8).cases
    );
    assert!(planned.get() > 5, "{} plans", planned.get());
}
