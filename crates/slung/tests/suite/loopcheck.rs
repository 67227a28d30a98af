//! The loop check against simulation: the paper's LQR held loses stability below
//! 74.4 Hz and beyond about 6 ms of latency at 100 Hz, the check predicts both limits
//! and the simulation agrees on either side; the geometric cascade in a 100 Hz loop with
//! 10 ms latency and 20 ms motors is called unstable, and diverges; the continuous
//! check of a static law is the closed loop `A - B K` of its own gain.

use slung::control::geometric::GeometricGains;
use slung::flight::fly;
use slung::loopcheck::{LoopCheck, check_loop};
use slung::registry::{DesignSettings, Reference, design};
use slung::{ControllerKind, Equilibrium, Team};

use crate::flight::{dropped, final_load_error, flight, settings};

fn solved_paper3() -> (Team, Equilibrium) {
    let team = Team::open("paper3").unwrap();
    let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    (team, eq)
}

fn check(kind: ControllerKind, team: &Team, eq: &Equilibrium, conditions: &str) -> LoopCheck {
    let settings = DesignSettings {
        flight: (!conditions.is_empty()).then(|| flight(team, conditions)),
        ..DesignSettings::default()
    };
    check_loop(kind, team, eq, &settings, true).unwrap()
}

/// The load's distance from the equilibrium after a catch of the load dropped 0.3 m
/// (every cable slack) under `conditions`, or infinity when the run diverged; `gains`
/// for the geometric kinds (default: the loop's).
fn catch_error(
    kind: ControllerKind,
    team: &Team,
    eq: &Equilibrium,
    conditions: &str,
    t: f64,
    gains: Option<GeometricGains>,
) -> f64 {
    let f = flight(team, conditions);
    let s = DesignSettings {
        flight: Some(f.clone()),
        gains,
        ..DesignSettings::default()
    };
    let d = design(kind, team, &Reference::hold(team, eq).unwrap(), &s).unwrap();
    let run = fly(
        team,
        d.build().as_ref(),
        &dropped(team, eq),
        &settings(t, 0.01),
        &f,
        None,
    );
    run.map_or(f64::INFINITY, |trace| final_load_error(team, eq, &trace))
}

/// The held continuous LQR: its lowest rate 74.4 Hz within 1 Hz (the sampled radius and
/// the region-of-attraction sweep of BENCHMARKS.md: 74 Hz holds, 72 Hz does not), its
/// extra delay at 100 Hz within 6 .. 7 ms (the sweep: 6 ms holds, 7 ms does not); the
/// check itself flips half a hertz and half a millisecond either side, and the
/// simulation agrees a hertz and a millisecond either side.
#[test]
fn the_lqr_limits_are_predicted_and_simulation_agrees() {
    let (team, eq) = solved_paper3();
    let c = check(ControllerKind::Lqr, &team, &eq, "control_rate = 100.0");
    eprintln!("{c}");
    assert!(c.stable);
    let rate = c.min_rate.unwrap();
    assert!((rate - 74.4).abs() < 1.0, "lowest rate {rate}");
    let delay = c.extra_delay.unwrap();
    assert!((0.006..0.007).contains(&delay), "extra delay {delay}");
    let [lo, hi] = c.gain_margin.unwrap();
    assert!(lo < 1.0 && hi > 1.0, "{lo} .. {hi}");
    // The check at the limits' two sides.
    let at = |text: String| check(ControllerKind::Lqr, &team, &eq, &text);
    assert!(at(format!("control_rate = {}", rate + 0.5)).stable);
    assert!(!at(format!("control_rate = {}", rate - 0.5)).stable);
    assert!(at(format!("control_rate = 100.0\nlatency = {}", delay - 5e-4)).stable);
    let broken = at(format!("control_rate = 100.0\nlatency = {}", delay + 5e-4));
    assert!(!broken.stable && broken.spectral_radius > 1.0);
    // Simulation, 1 Hz and 1 ms either side: the catch settles on the stable sides and
    // does not on the others (closer in, the slow growth of a radius just above 1 takes
    // longer than the 20 s flown).
    let sim = |text: String| catch_error(ControllerKind::Lqr, &team, &eq, &text, 20.0, None);
    assert!(sim(format!("control_rate = {}", rate + 1.0)) < 1e-3);
    assert!(sim(format!("control_rate = {}", rate - 1.0)) > 1e-3);
    assert!(sim(format!("control_rate = 100.0\nlatency = {}", delay - 1e-3)) < 1e-3);
    assert!(sim(format!("control_rate = 100.0\nlatency = {}", delay + 1e-3)) > 1e-3);
}

/// The fixed default gains (25 rad/s attitude) without the prediction across the
/// latency.
fn unpredicted() -> GeometricGains {
    GeometricGains {
        predict: false,
        ..GeometricGains::default()
    }
}

/// The geometric cascade with the fixed default gains (25 rad/s attitude) acting on the
/// measurement as it comes holds the ideal loop but not a 100 Hz loop with 10 ms of
/// latency and 20 ms motors: the check says so, naming the quadrotors' body rates, and
/// the catch diverges in simulation. The gains designed for that loop
/// (`GeometricGains::for_loop`, its default there) hold it.
#[test]
fn the_geometric_divergence_is_predicted() {
    let (team, eq) = solved_paper3();
    let fixed = |conditions: &str| {
        let settings = DesignSettings {
            flight: (!conditions.is_empty()).then(|| flight(&team, conditions)),
            gains: Some(unpredicted()),
            ..DesignSettings::default()
        };
        check_loop(ControllerKind::Geometric, &team, &eq, &settings, true).unwrap()
    };
    let ideal = fixed("");
    assert!(ideal.stable && ideal.rate.is_none(), "{ideal}");
    let outdoor = "control_rate = 100.0\nlatency = 0.01\nmotor_time_constant = 0.02";
    let c = fixed(outdoor);
    eprintln!("{c}");
    assert!(!c.stable && c.spectral_radius > 1.0, "{c}");
    assert!(c.mode.blocks[0].0.ends_with("body rate"), "{c}");
    assert!(c.extra_delay.is_none() && c.gain_margin.is_none());
    let fixed_gains = Some(unpredicted());
    let diverged = catch_error(ControllerKind::Geometric, &team, &eq, outdoor, 10.0, fixed_gains) > 1.0;
    assert!(diverged);
    // The loop's own gains and the discrete LQR predicting across the latency hold it.
    assert!(check(ControllerKind::Geometric, &team, &eq, outdoor).stable);
    assert!(check(ControllerKind::Dlqr, &team, &eq, outdoor).stable);
}

/// Without a control rate the check is the continuous loop `A - B K` of the law's own
/// gain: the LQR's closed loop is the CARE's, whose eigenvalues all have negative real
/// parts; its rightmost is the check's mode (radius `exp(Re λ · 1 ms)`).
#[test]
fn the_continuous_check_is_the_lqr_closed_loop() {
    let (team, eq) = solved_paper3();
    let c = check(ControllerKind::Lqr, &team, &eq, "");
    let d = slung::control::lqr(
        &team,
        &eq.state,
        &eq.input,
        &slung::control::LqrWeights::paper(team.layout()),
    )
    .unwrap();
    let closed = &d.linearization.a - &d.linearization.b * &d.care.k;
    let rightmost = closed
        .eigenvalues()
        .unwrap()
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(rightmost < 0.0);
    // The finite-difference gain differs from K by its rounding (1e-6 steps): the
    // rightmost eigenvalue agrees to far better than its size.
    let predicted = c.spectral_radius.ln() / 1e-3;
    assert!(
        (predicted - rightmost).abs() < 1e-6 * (1.0 + rightmost.abs()),
        "{predicted} vs {rightmost}"
    );
    assert!(c.stable && c.min_rate.is_none() && c.extra_delay.is_none());
}

/// The geometric cascade's default gains are designed for the loop: under the lab's
/// loop (200 Hz, 5 ms, 20 ms motors), the outdoor one (100 Hz, 10 ms, 20 ms) and a
/// 50 Hz one, the check calls each stable and the catch of the dropped load settles
/// within 2 cm in 10 s. The fixed defaults diverge outdoors (above).
#[test]
fn the_geometric_gains_for_the_loop_settle_in_three_loops() {
    let (team, eq) = solved_paper3();
    for conditions in [
        "control_rate = 200.0\nlatency = 0.005\nmotor_time_constant = 0.02",
        "control_rate = 100.0\nlatency = 0.01\nmotor_time_constant = 0.02",
        "control_rate = 50.0",
    ] {
        let c = check(ControllerKind::Geometric, &team, &eq, conditions);
        assert!(c.stable, "{c}");
        let e = catch_error(ControllerKind::Geometric, &team, &eq, conditions, 10.0, None);
        assert!(e < 0.02, "{conditions}: {e} m off");
    }
    // The rule: the attitude loop at most 0.5 rad of the delay's phase, the others with
    // it; the delay is the latency's only when the law does not predict across it.
    let g = GeometricGains::for_loop(Some(100.0), 0.01, Some(0.02), true);
    assert!((g.attitude_frequency - 0.5 / 0.025).abs() < 1e-12);
    let g = GeometricGains::for_loop(Some(100.0), 0.01, Some(0.02), false);
    assert!((g.attitude_frequency - 0.5 / 0.035).abs() < 1e-12);
    assert!((g.load_frequency / g.attitude_frequency - 2.0 / 25.0).abs() < 1e-12);
    assert_eq!(
        GeometricGains::for_loop(Some(50.0), 0.0, None, true),
        GeometricGains::default()
    );
}

/// Along a plan (the flatness plan through the built-in waypoints, 4 s), the loop of
/// TVLQR held at the control rate frozen at 21 knots: stable at every knot at 100 Hz,
/// unstable at every knot at 40 Hz, where the simulation measured the held gains 39.6 cm
/// off the plan (BENCHMARKS.md; `discrete_tvlqr_tracks_a_plan_where_the_held_continuous_gains_do_not`).
/// At the plan's end, where TVLQR ends on the LQR of the plan's last state, the frozen
/// check is the equilibrium check of that state to 1e-9.
#[test]
fn the_check_along_a_plan_agrees_with_the_equilibrium_check_at_its_end() {
    let (team, eq) = solved_paper3();
    let plan = slung::flatness::plan_flat(
        &team,
        &eq,
        &slung::flatness::Waypoints::parse(slung::flatness::EXAMPLE_WAYPOINTS, team.n()).unwrap(),
        &slung::flatness::FlatSettings::default(),
    )
    .unwrap();
    let reference = Reference::track(plan);
    let along = |rate: &str| {
        let settings = DesignSettings {
            flight: Some(flight(&team, rate)),
            ..DesignSettings::default()
        };
        slung::loopcheck::check_plan(ControllerKind::Lqr, &team, &reference, &settings, 21).unwrap()
    };
    let fast = along("control_rate = 100.0");
    let slow = along("control_rate = 40.0");
    let worst = |k: &[slung::loopcheck::KnotCheck]| k.iter().map(|k| k.spectral_radius).fold(0.0, f64::max);
    let least =
        |k: &[slung::loopcheck::KnotCheck]| k.iter().map(|k| k.spectral_radius).fold(f64::INFINITY, f64::min);
    println!(
        "TVLQR held along the plan: worst radius {:.6} at 100 Hz, least {:.6} at 40 Hz",
        worst(&fast),
        least(&slow)
    );
    assert!(fast.iter().all(|k| k.stable), "{fast:?}");
    assert!(slow.iter().all(|k| !k.stable), "{slow:?}");
    // The end: the plan's last state held by the LQR.
    let lay = team.layout();
    let traj = reference.trajectory();
    let (mut x, mut u) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
    traj.state_input(traj.end(), &mut x, &mut u);
    let end = Equilibrium {
        tensions: team.tensions(&x),
        state: x,
        input: u,
    };
    let held = check(ControllerKind::Lqr, &team, &end, "control_rate = 100.0");
    let last = fast.last().unwrap();
    assert!(
        (last.spectral_radius - held.spectral_radius).abs() < 1e-9,
        "{} vs {}",
        last.spectral_radius,
        held.spectral_radius
    );
}

/// The cascade predicting across the latency (its default): the check models the
/// prediction with the plant's own model. With the fixed gains (25 rad/s attitude) in
/// the outdoor loop (100 Hz, 10 ms, 20 ms motors) the law on the measurement is
/// unstable (above) and the predicted one stable, with an extra delay it tolerates
/// beyond the 10 ms it predicts across; in simulation the predicted law holds the
/// catch with that delay less 1 ms and loses it with 1 ms more.
#[test]
fn the_predicted_cascade_is_checked_with_its_prediction() {
    let (team, eq) = solved_paper3();
    let outdoor = "control_rate = 100.0\nlatency = 0.01\nmotor_time_constant = 0.02";
    let designed = DesignSettings {
        flight: Some(flight(&team, outdoor)),
        gains: Some(GeometricGains::default()),
        ..DesignSettings::default()
    };
    let c = check_loop(ControllerKind::Geometric, &team, &eq, &designed, true).unwrap();
    eprintln!("{c}");
    assert!(c.stable && c.spectral_radius < 1.0, "{c}");
    let extra = c.extra_delay.unwrap();
    assert!((0.003..0.005).contains(&extra), "extra delay {extra}");
    // Designed for 10 ms, flown with more: the controller predicts across 10 ms only.
    let flown = |delay: f64| {
        let late = outdoor_with_latency(0.01 + delay);
        flown_error(
            ControllerKind::Geometric,
            &team,
            &eq,
            &designed,
            &dropped(&team, &eq),
            &late,
        )
    };
    let (held, lost) = (flown(extra - 1e-3), flown(extra + 1e-3));
    eprintln!("extra delay {extra}: {held:.2e} m / {lost:.2e} m");
    assert!(held < 1e-3, "{held}");
    assert!(lost > 1e-3, "{lost}");
}

/// The NMPC about an equilibrium: its real-time iteration's first-order law (the
/// finite-horizon LQ answer of its horizon, see `slung::loopcheck`), predicting across
/// the latency. At 100 Hz without latency the check's lowest rate is about 11.4 Hz; the
/// load held from 5 cm off settles 1 Hz above it and not 1 Hz below. In the outdoor loop
/// (10 ms, 20 ms motors) the NMPC designed for 10 ms and flown with the check's extra
/// delay (35.6 ms) less 3 ms holds, with 3 ms more it does not (20 s runs; at 2 ms either
/// side the modes are too close to the unit circle to tell in 20 s: 3.8e-4 against
/// 1.6e-3 m).
#[test]
fn the_nmpc_is_checked_by_its_first_order_law() {
    let (team, eq) = solved_paper3();
    let c = check(ControllerKind::Nmpc, &team, &eq, "control_rate = 100.0");
    eprintln!("{c}");
    assert!(c.stable, "{c}");
    let rate = c.min_rate.unwrap();
    assert!((9.0..14.0).contains(&rate), "lowest rate {rate}");
    let mut x0 = eq.state.clone();
    x0[team.layout().load_position().start] += 0.05;
    let held = |conditions: &str, flown: &str| {
        let s = DesignSettings {
            flight: Some(flight(&team, conditions)),
            ..DesignSettings::default()
        };
        flown_error(ControllerKind::Nmpc, &team, &eq, &s, &x0, flown)
    };
    let at = |r: f64| {
        let text = format!("control_rate = {r}");
        held(&text, &text)
    };
    let (above, below) = (at(rate + 1.0), at(rate - 1.0));
    eprintln!("lowest rate {rate:.2} Hz: {above:.2e} m at +1 Hz, {below:.2e} m at -1 Hz");
    assert!(above < 1e-3, "{above}");
    assert!(below > 1e-3, "{below}");
    let outdoor = "control_rate = 100.0\nlatency = 0.01\nmotor_time_constant = 0.02";
    let c = check(ControllerKind::Nmpc, &team, &eq, outdoor);
    eprintln!("{c}");
    let extra = c.extra_delay.unwrap();
    let late = |more: f64| held(outdoor, &outdoor_with_latency(0.01 + more));
    let (inside, beyond) = (late(extra - 3e-3), late(extra + 3e-3));
    eprintln!("extra delay {extra:.4} s: {inside:.2e} m inside, {beyond:.2e} m beyond");
    assert!(inside < 1e-3, "{inside}");
    assert!(beyond > 1e-3, "{beyond}");
}

/// The outdoor loop (100 Hz, 20 ms motors) with `latency` (s).
fn outdoor_with_latency(latency: f64) -> String {
    format!("control_rate = 100.0\nlatency = {latency}\nmotor_time_constant = 0.02")
}

/// The load's distance from the equilibrium after 20 s flown from `x0` under the
/// conditions `flown` by `kind` designed with `designed` (infinity when the run
/// diverged): a loop flown other than it was designed for.
fn flown_error(
    kind: ControllerKind,
    team: &Team,
    eq: &Equilibrium,
    designed: &DesignSettings,
    x0: &[f64],
    flown: &str,
) -> f64 {
    let d = design(kind, team, &Reference::hold(team, eq).unwrap(), designed).unwrap();
    let run = fly(
        team,
        d.build().as_ref(),
        x0,
        &settings(20.0, 0.01),
        &flight(team, flown),
        None,
    );
    run.map_or(f64::INFINITY, |trace| final_load_error(team, eq, &trace))
}
