//! Digital control: the zero-order hold against closed forms, the DARE by doubling,
//! discrete LQR and TVLQR against the continuous designs, where the held continuous
//! gain loses stability, the outdoor catch.

use slung::control::discrete::{DiscreteLqrController, discrete_tvlqr, dlqr, solve_dare, zoh};
use slung::control::{LqrController, LqrWeights, lqr};
use slung::flatness::{FlatSettings, Waypoints, plan_flat};
use slung::flight::{Flight, fly};
use slung::model::FlightFile;
use slung::pipeline::{LqrCatch, PlanTrack};
use slung::trajectory::SampledTrajectory;
use slung::{Controller, Equilibrium, Team};

use crate::flight::{dropped, final_load_error, flight, paper3, settings};

/// The zero-order hold of a double integrator is `Φ = [[1, h], [0, 1]]`,
/// `Γ = [h^2 / 2, h]`; of `x' = -a x + u`, `Φ = e^{-a h}`, `Γ = (1 - e^{-a h}) / a`.
#[test]
fn the_zero_order_hold_matches_closed_forms() {
    use faer::Mat;
    let h = 0.01;
    let a = Mat::<f64>::from_fn(2, 2, |i, j| if i == 0 && j == 1 { 1.0 } else { 0.0 });
    let b = Mat::<f64>::from_fn(2, 1, |i, _| if i == 1 { 1.0 } else { 0.0 });
    let (phi, gamma) = zoh(a.as_ref(), b.as_ref(), h);
    let expect_phi = [[1.0, h], [0.0, 1.0]];
    for i in 0..2 {
        for j in 0..2 {
            assert!((phi[(i, j)] - expect_phi[i][j]).abs() < 1e-16);
        }
    }
    assert!((gamma[(0, 0)] - h * h / 2.0).abs() < 1e-18 && (gamma[(1, 0)] - h).abs() < 1e-16);
    let (phi, gamma) = zoh(
        Mat::from_fn(1, 1, |_, _| -3.0).as_ref(),
        Mat::from_fn(1, 1, |_, _| 1.0).as_ref(),
        h,
    );
    assert!((phi[(0, 0)] - (-3.0 * h).exp()).abs() < 1e-16);
    assert!((gamma[(0, 0)] - (1.0 - (-3.0 * h).exp()) / 3.0).abs() < 1e-17);
}

/// A scalar DARE has a closed form: `x = a^2 x - a^2 b^2 x^2 / (r + b^2 x) + q` is the
/// quadratic `b^2 x^2 + (r (1 - a^2) - q b^2) x - q r = 0`; its positive root.
#[test]
fn the_dare_of_a_scalar_system_is_its_closed_form() {
    use faer::Mat;
    let m = |v: f64| Mat::<f64>::from_fn(1, 1, |_, _| v);
    for (a, b, q, r) in [
        (1.2, 0.5, 2.0, 0.3),
        (0.9, 1.0, 1.0, 1.0),
        (1.0, 0.01, 1e-3, 1e-4),
    ] {
        let d = solve_dare(m(a).as_ref(), m(b).as_ref(), m(q).as_ref(), m(r).as_ref()).unwrap();
        let (qa, qb, qc) = (b * b, r * (1.0 - a * a) - q * b * b, -q * r);
        let x = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
        assert!(
            (d.x[(0, 0)] - x).abs() < 1e-12 * x,
            "{a} {b}: {} vs {x}",
            d.x[(0, 0)]
        );
        assert!(d.spectral_radius < 1.0 && d.residual < 1e-14);
    }
}

/// The discrete design of the paper's LQR: the DARE solved to a residual of at most
/// 1e-9 at 10 Hz to 1 kHz, a stable closed loop, and the gain tending to the
/// continuous one at first order in the period (each doubling of the rate halves the
/// difference, to 10 %).
#[test]
fn discrete_lqr_solves_its_dare_and_tends_to_the_continuous_design() {
    let (team, eq) = paper3();
    let w = LqrWeights::paper(team.layout());
    let cont = lqr(&team, &eq.state, &eq.input, &w).unwrap();
    let kc = &cont.care.k;
    let mut diffs = Vec::new();
    for rate in [10.0, 50.0, 100.0, 200.0, 400.0, 800.0, 1000.0] {
        let d = dlqr(&team, &eq.state, &eq.input, &w, rate).unwrap();
        assert!(
            d.dare.residual <= 1e-9,
            "{rate} Hz: residual {:e}",
            d.dare.residual
        );
        assert!(d.dare.spectral_radius < 1.0);
        if [200.0, 400.0, 800.0].contains(&rate) {
            diffs.push((&d.dare.k - kc).norm_l2() / kc.norm_l2());
        }
        eprintln!(
            "{rate} Hz: DARE residual {:.1e}, {} doubling steps, spectral radius {:.6}, |K_d - K_c| / |K_c| {:.3e}",
            d.dare.residual,
            d.dare.iterations,
            d.dare.spectral_radius,
            (&d.dare.k - kc).norm_l2() / kc.norm_l2()
        );
    }
    for pair in diffs.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!((1.8..2.2).contains(&ratio), "{diffs:?}");
    }
}

fn catch_error(team: &Team, eq: &Equilibrium, c: &dyn Controller, f: &Flight) -> f64 {
    let trace = fly(team, c, &dropped(team, eq), &settings(10.0, 0.01), f, None).unwrap();
    final_load_error(team, eq, &trace)
}

/// Where the continuous design stops stabilising the Fig. 4 catch, the discrete one
/// does not: the continuous gain held at 60 Hz, or at 100 Hz with 10 ms latency, leaves
/// the load centimetres off (a limit cycle of the attitude loops); the discrete LQR at
/// the same rate, predicting across the latency, brings it within 0.1 mm.
#[test]
fn the_discrete_design_stabilises_where_the_held_continuous_gain_does_not() {
    let (team, eq) = paper3();
    let w = LqrWeights::paper(team.layout());
    let cont = LqrController::new(&lqr(&team, &eq.state, &eq.input, &w).unwrap(), &team);
    for (rate, latency) in [(60.0, 0.0), (100.0, 0.01)] {
        let f = flight(&team, &format!("control_rate = {rate}\nlatency = {latency}"));
        let held = catch_error(&team, &eq, &cont, &f);
        let d = DiscreteLqrController::new(
            &dlqr(&team, &eq.state, &eq.input, &w, rate).unwrap(),
            &team,
            latency,
        );
        let digital = catch_error(&team, &eq, &d, &f);
        eprintln!("{rate} Hz, latency {latency} s: continuous gain {held:.3e} m, discrete {digital:.3e} m");
        assert!(held > 0.02, "{held}");
        assert!(digital < 1e-4, "{digital}");
    }
}

/// About a nominal that holds an equilibrium, the time-varying discrete design is the
/// time-invariant one: the Riccati difference equation starts from the DARE's solution
/// and stays there, so every gain is the DLQR gain to rounding.
#[test]
fn discrete_tvlqr_about_an_equilibrium_is_discrete_lqr() {
    let (team, eq) = paper3();
    let w = LqrWeights::paper(team.layout());
    let hold = SampledTrajectory::constant(team.layout(), &eq.state, &eq.input, 0.0, 2.0).unwrap();
    let tv = discrete_tvlqr(&team, &hold, &w, 100.0).unwrap();
    let ti = dlqr(&team, &eq.state, &eq.input, &w, 100.0).unwrap();
    assert_eq!(tv.k.len(), 201);
    let worst =
        tv.k.iter()
            .map(|k| (k - &ti.dare.k).norm_l2() / ti.dare.k.norm_l2())
            .fold(0.0, f64::max);
    assert!(worst < 1e-9, "{worst:e}");
}

/// paper3's flatness plan from the solved equilibrium: two metres in four seconds through
/// a raised waypoint.
pub(crate) fn example_plan() -> (Team, slung::flatness::FlatPlan) {
    let team = Team::open("paper3").unwrap();
    let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let waypoints = Waypoints::new(
        vec![0.0, 2.0, 4.0],
        vec![[0.0; 3], [1.0, 0.5, 0.25], [2.0, 0.0, 0.0]],
    );
    let plan = plan_flat(&team, &eq, &waypoints, &FlatSettings::default()).unwrap();
    (team, plan)
}

/// Tracking the flatness plan at 40 Hz: the continuous TVLQR gains held leave the load
/// far off the plan; the discrete design on the same grid tracks it as the continuous
/// loop does (RMS load error within 1 cm).
#[test]
fn discrete_tvlqr_tracks_a_plan_where_the_held_continuous_gains_do_not() {
    let (team, plan) = example_plan();
    let ideal = PlanTrack::default().run(&team, &plan, None).unwrap();
    let f = flight(&team, "control_rate = 40.0");
    let held = PlanTrack {
        flight: Some(f.clone()),
        ..PlanTrack::default()
    }
    .run(&team, &plan, None);
    let digital = PlanTrack {
        flight: Some(f),
        discrete: true,
        ..PlanTrack::default()
    }
    .run(&team, &plan, None)
    .unwrap();
    let held_rms = held.as_ref().map_or(f64::INFINITY, |r| r.rms_load_error);
    eprintln!(
        "RMS load error: continuous loop {:.3e} m, continuous gains held at 40 Hz {held_rms:.3e} m, discrete TVLQR {:.3e} m",
        ideal.rms_load_error, digital.rms_load_error
    );
    assert!(digital.rms_load_error < 0.01, "{}", digital.rms_load_error);
    assert!(held_rms > 3.0 * digital.rms_load_error, "{held_rms}");
}

/// The Fig. 4 catch of `paper3` outdoors (`scenarios/flight/outdoor.toml`: 100 Hz, 10 ms
/// latency, MODEL.md's noise, 20 ms motors, a 3 m/s breeze with 1 m/s gusts): the
/// discrete LQR with the paper's weights, integral action on the load and prediction
/// across the latency settles (the load within 2 cm of its equilibrium for at least
/// the last 2 s of 10) in every seeded run (20 here, 100 in the demo); the paper's
/// continuous gain held at the same rate in none.
#[test]
fn the_catch_settles_outdoors_under_the_digital_controller() {
    let (team, eq) = paper3();
    let spec = FlightFile::parse(include_str!("../../../../scenarios/flight/outdoor.toml")).unwrap();
    let f = Flight::new(&spec, &team).unwrap();
    let x0 = dropped(&team, &eq);
    let digital = LqrCatch {
        flight: Some(f.clone()),
        discrete: true,
        integral: Some(1e4),
        ..LqrCatch::default()
    };
    let runs = digital.seeded(&team, &eq, &x0, 20, 0.02, 2.0).unwrap();
    let paper = LqrCatch {
        flight: Some(f),
        ..LqrCatch::default()
    }
    .seeded(&team, &eq, &x0, 20, 0.02, 2.0)
    .unwrap();
    let worst = runs.iter().map(|r| r.max_load_error_held).fold(0.0, f64::max);
    eprintln!("worst load error over the last 2 s: digital {worst:.3e} m");
    assert!(runs.iter().all(|r| r.settled(10.0, 2.0)), "{runs:?}");
    assert!(paper.iter().all(|r| !r.settled(10.0, 2.0)), "{paper:?}");
}

/// Where the continuous gain stops stabilising when held: the sampled closed loop
/// `Φ(h) - Γ(h) K_c` of the paper's design about the solved equilibrium has spectral
/// radius 1 at 74.4 Hz (bisection to 0.01 Hz), and the hybrid simulation agrees: the
/// Fig. 4 catch held at 76 Hz settles, at 73 Hz it ends in a limit cycle centimetres
/// off.
#[test]
fn the_held_continuous_gain_loses_stability_where_the_sampled_loop_says() {
    let team = Team::open("paper3").unwrap();
    let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let w = LqrWeights::paper(team.layout());
    let design = lqr(&team, &eq.state, &eq.input, &w).unwrap();
    let kc = &design.care.k;
    let radius = |rate: f64| {
        let (phi, gamma) = zoh(
            design.linearization.a.as_ref(),
            design.linearization.b.as_ref(),
            1.0 / rate,
        );
        let closed = &phi - &gamma * kc;
        closed
            .eigenvalues()
            .unwrap()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max)
    };
    let (mut lo, mut hi) = (50.0, 150.0);
    assert!(radius(lo) > 1.0 && radius(hi) < 1.0);
    while hi - lo > 0.01 {
        let mid = 0.5 * (lo + hi);
        if radius(mid) > 1.0 { lo = mid } else { hi = mid }
    }
    eprintln!("the held continuous gain's sampled loop loses stability below {hi:.2} Hz");
    assert!((73.0..76.0).contains(&hi), "{hi}");
    let c = LqrController::new(&design, &team);
    let error = |rate: f64| {
        let t = fly(
            &team,
            &c,
            &dropped(&team, &eq),
            &settings(20.0, 0.01),
            &flight(&team, &format!("control_rate = {rate}")),
            None,
        )
        .unwrap();
        final_load_error(&team, &eq, &t)
    };
    assert!(error(76.0) < 1e-6, "{}", error(76.0));
    assert!(error(73.0) > 1e-3, "{}", error(73.0));
}
