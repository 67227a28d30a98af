//! Estimation in the loop (MODEL.md "Sensors and estimation"): the filters' consistency
//! (NEES and NIS over seeded runs inside their chi-square bounds), biases found, a start
//! far off and a dropout survived, and the controller flying on the estimate.

use crate::flight::{paper3, settings};
use slung::Team;
use slung::control::{LqrController, LqrWeights, lqr};
use slung::estimate::LoadFilter;
use slung::flight::{Flight, fly};
use slung::model::FlightFile;
use slung::sim::Trace;

/// Seeded runs per Monte Carlo test.
const RUNS: u64 = 50;

fn sensed(team: &Team, flight: &str, sensors: &str, seed: u64) -> Flight {
    let text = format!("[flight]\nseed = {seed}\n{flight}\n[sensors]\n{sensors}");
    Flight::new(&FlightFile::parse(&text).unwrap(), team).unwrap()
}

fn hover_run(seed: u64, sensors: &str, t_final: f64) -> (Team, Trace) {
    let (team, eq) = paper3();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let c = LqrController::new(&design, &team);
    let f = sensed(&team, "control_rate = 100.0", sensors, seed);
    let trace = fly(&team, &c, &eq.state, &settings(t_final, 0.01), &f, None).unwrap();
    (team, trace)
}

/// The two-sided 95 % bounds of a chi-square variable with `k` degrees of freedom
/// divided by `runs` (the mean of `runs` independent NEES or NIS values of `k / runs`
/// degrees each), by the Wilson-Hilferty approximation (relative error below 1e-3 for
/// `k >= 50`).
fn chi2_bounds(k: f64, runs: f64) -> (f64, f64) {
    let q = |z: f64| k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3) / runs;
    (q(-1.959964), q(1.959964))
}

/// The run-averaged NEES per sample and filter (`n + 1` per sample) of `traces`.
fn mean_nees(traces: &[Trace]) -> Vec<f64> {
    let mut sum = vec![0.0; traces[0].estimation.as_ref().unwrap().nees.len()];
    for t in traces {
        for (s, v) in sum.iter_mut().zip(&t.estimation.as_ref().unwrap().nees) {
            *s += v / traces.len() as f64;
        }
    }
    sum
}

/// The fraction of samples from `t_from` on whose run-averaged NEES of filter `f` lies
/// inside its 95 % bounds, and the mean of those averages.
fn inside(traces: &[Trace], f: usize, dof: f64, t_from: f64) -> (f64, f64) {
    let k = traces[0].layout.n() + 1;
    let avg = mean_nees(traces);
    let (lo, hi) = chi2_bounds(dof * traces.len() as f64, traces.len() as f64);
    let picked: Vec<f64> = (0..traces[0].len())
        .filter(|&s| traces[0].times[s] >= t_from)
        .map(|s| avg[s * k + f])
        .collect();
    let within = picked.iter().filter(|v| **v >= lo && **v <= hi).count();
    (
        within as f64 / picked.len() as f64,
        picked.iter().sum::<f64>() / picked.len() as f64,
    )
}

/// The mean NIS of the cable updates from `t_from` on over `traces` (3 degrees of
/// freedom each).
fn cable_nis(traces: &[Trace], t_from: f64) -> f64 {
    let v: Vec<f64> = traces
        .iter()
        .flat_map(|t| t.estimation.as_ref().unwrap().nis.iter())
        .filter(|r| r.kind == "cable" && r.t >= t_from)
        .map(|r| r.nis)
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

/// The load's estimation error (m) at every sample of a run.
fn load_errors(trace: &Trace) -> Vec<f64> {
    let lay = trace.layout;
    let d = lay.state_len();
    let e = trace.estimation.as_ref().unwrap();
    (0..trace.len())
        .map(|s| {
            let x = trace.state(s);
            let z = &e.estimates[s * d..(s + 1) * d];
            lay.load_position()
                .map(|j| (x[j] - z[j]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .collect()
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn the_filters_are_consistent_in_hover() {
    let traces: Vec<Trace> = (0..RUNS).map(|seed| hover_run(seed, "", 5.0).1).collect();
    // Each quadrotor's 15-state filter: its run-averaged NEES inside the 95 % bounds at
    // most samples (95 % expected; measured 96-100 %), its mean near 15 (14.8-14.9).
    for i in 0..3 {
        let (frac, mean) = inside(&traces, i, 15.0, 0.0);
        assert!(
            frac >= 0.9 && (mean - 15.0).abs() < 0.75,
            "quad{i}: {frac} inside, mean {mean}"
        );
    }
    // The load's filter (6 states, no sensor of its own, the quadrotors' errors carried
    // as consider states), after its first second: measured 87 % inside, mean 6.18.
    let (frac, mean) = inside(&traces, 3, 6.0, 1.0);
    eprintln!("hover: the load's NEES {mean:.2}, {frac:.3} inside");
    assert!(
        frac >= 0.8 && (mean - 6.0).abs() < 0.5,
        "load: {frac} inside, mean {mean}"
    );
    // The cable updates' NIS, 3 degrees of freedom (measured 2.88).
    let nis = cable_nis(&traces, 1.0);
    eprintln!("cable NIS {nis:.2}");
    assert!((nis - 3.0).abs() < 0.4, "cable NIS {nis}");
    // Over the first second, while the quadrotors' filters find their accelerometers'
    // biases, the load's run-averaged NEES rises above its band (6.97 for 50 runs):
    // measured to a peak of 7.7. With the biases' share of the felt directions'
    // shortening counted as white noise it peaked at 10.5, without that share at 21.5;
    // with that share persisting a tenth as long (0.02 s), at 8.7.
    let avg = mean_nees(&traces);
    let peak = (0..traces[0].len())
        .filter(|&s| traces[0].times[s] < 1.0)
        .map(|s| avg[s * 4 + 3])
        .fold(0.0, f64::max);
    eprintln!("hover: the load's NEES peaks at {peak:.1} in the first second");
    assert!(peak < 8.2, "the load's NEES peaks at {peak} in the first second");
    // NIS of the mocap fixes (6 degrees each): each run's time average inside its bounds.
    let mut runs_inside = 0;
    for t in &traces {
        let nis: Vec<f64> = t
            .estimation
            .as_ref()
            .unwrap()
            .nis
            .iter()
            .filter(|r| r.kind == "fix")
            .map(|r| r.nis)
            .collect();
        let (lo, hi) = chi2_bounds(6.0 * nis.len() as f64, nis.len() as f64);
        let mean = nis.iter().sum::<f64>() / nis.len() as f64;
        runs_inside += usize::from(mean >= lo && mean <= hi);
    }
    assert!(
        runs_inside >= 45,
        "{runs_inside} of {RUNS} runs' fix NIS inside the bounds"
    );
    // The 3-sigma bounds the trace gives hold the errors on every axis (99.7 % expected
    // of a consistent filter, less for the slightly overconfident load's).
    let lay = traces[0].layout;
    let names = slung::sim::error_names(lay);
    for (column, index) in [
        ("quad1.y", lay.quad_position(1).start + 1),
        ("quad2.vz", lay.quad_velocity(2).start + 2),
        ("load.y", lay.load_position().start + 1),
        ("load.vx", lay.load_velocity().start),
    ] {
        let j = names.iter().position(|c| c == column).unwrap();
        let (mut within, mut count) = (0, 0);
        for t in &traces {
            let e = t.estimation.as_ref().unwrap();
            let (d, m) = (lay.state_len(), lay.error_len());
            for s in 100..t.len() {
                within += usize::from(
                    (t.state(s)[index] - e.estimates[s * d + index]).abs() <= e.sigma3[s * m + j],
                );
                count += 1;
            }
        }
        let frac = within as f64 / count as f64;
        assert!(frac > 0.95, "{column}: {frac} of the errors inside sigma3");
    }
    // Millimetres: the load's estimate from the cables alone.
    let worst = traces
        .iter()
        .map(|t| rms(&load_errors(t)[100..]))
        .fold(0.0, f64::max);
    assert!(worst < 3e-3, "load estimate RMS {worst} m");
}

#[test]
fn the_filters_stay_consistent_through_the_catch_once_the_cables_are_taut() {
    let (team, eq) = paper3();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let c = LqrController::new(&design, &team);
    let x0 = crate::flight::dropped(&team, &eq);
    let traces: Vec<Trace> = (0..RUNS)
        .map(|seed| {
            let f = sensed(&team, "control_rate = 100.0", "", seed);
            fly(&team, &c, &x0, &settings(8.0, 0.01), &f, None).unwrap()
        })
        .collect();
    // The cables are taut for good from about 3.4 s (Fig. 4).
    for i in 0..3 {
        let (frac, mean) = inside(&traces, i, 15.0, 4.0);
        assert!(
            frac >= 0.9 && (mean - 15.0).abs() < 0.75,
            "quad{i}: {frac} inside, mean {mean}"
        );
    }
    // Measured: 94 % inside, mean 6.42; the cable updates' NIS 2.87.
    let (frac, mean) = inside(&traces, 3, 6.0, 4.0);
    eprintln!("catch: the load's NEES {mean:.2}, {frac:.3} inside");
    assert!(
        frac >= 0.9 && (mean - 6.0).abs() < 0.5,
        "load: {frac} inside, mean {mean}"
    );
    let nis = cable_nis(&traces, 4.0);
    eprintln!("cable NIS {nis:.2}");
    assert!((nis - 3.0).abs() < 0.4, "cable NIS {nis}");
    // Before the cables catch it (the first 0.2 s) the load falls freely: only its
    // modelled dynamics carry its estimate, which stays within the start's error
    // (about 1 cm) where a load held still would be 0.2 m off.
    for t in &traces {
        let early = load_errors(t)
            .into_iter()
            .zip(&t.times)
            .filter(|(_, s)| **s <= 0.2)
            .map(|(e, _)| e)
            .fold(0.0, f64::max);
        assert!(early < 0.05, "the load's estimate in free fall off by {early} m");
    }
    for t in &traces {
        let after: Vec<f64> = load_errors(t)
            .into_iter()
            .zip(&t.times)
            .filter(|(_, s)| **s >= 4.0)
            .map(|(e, _)| e)
            .collect();
        assert!(rms(&after) < 3e-3, "load estimate RMS {} m", rms(&after));
        assert!(crate::flight::final_load_error(&team, &eq, t) < 5e-3);
    }
}

/// Column `name`'s values in a trace's CSV columns of the estimator (`sigma3.` ones).
fn sigma3(trace: &Trace, column: &str) -> Vec<f64> {
    let names = slung::sim::error_names(trace.layout);
    let j = names.iter().position(|c| c == column).unwrap();
    let m = trace.layout.error_len();
    let e = trace.estimation.as_ref().unwrap();
    (0..trace.len()).map(|s| e.sigma3[s * m + j]).collect()
}

#[test]
fn biases_are_found() {
    // Four times MODEL.md's default initial biases; 20 s of hover with mocap at 100 Hz.
    let sensors = "accel_bias = 0.2\ngyro_bias = 0.02\n";
    let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    for seed in 0..5 {
        let (_, trace) = hover_run(seed, sensors, 20.0);
        for b in &trace.estimation.as_ref().unwrap().final_biases {
            let ea = norm([0, 1, 2].map(|k| b[0][k] - b[2][k]));
            let eg = norm([0, 1, 2].map(|k| b[1][k] - b[3][k]));
            // Measured: at most 6.4e-3 m/s^2 of biases 0.09-0.65, 5.4e-4 rad/s of 0.015-0.077.
            assert!(
                ea < 0.01 && ea < 0.2 * norm(b[0]),
                "accel bias off by {ea} of {}",
                norm(b[0])
            );
            assert!(
                eg < 1e-3 && eg < 0.1 * norm(b[1]),
                "gyro bias off by {eg} of {}",
                norm(b[1])
            );
        }
    }
}

#[test]
fn a_start_far_off_and_a_dropout_are_survived() {
    // The estimate starts 0.2 m (per axis, drawn) from the truth; quad0 loses its fixes
    // for a second from t = 6 s.
    let sensors = "initial_position_std = 0.2\n[[sensors.dropout]]\nt = 6.0\nduration = 1.0\nquad = 0\n";
    let mut farthest: f64 = 0.0;
    for seed in 0..5 {
        let (team, trace) = hover_run(seed, sensors, 10.0);
        let lay = team.layout();
        let d = lay.state_len();
        let e = trace.estimation.as_ref().unwrap();
        let err = |s: usize, r: std::ops::Range<usize>| {
            let x = trace.state(s);
            r.map(|j| (x[j] - e.estimates[s * d + j]).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let at = |t: f64| trace.times.iter().position(|s| *s >= t - 1e-9).unwrap();
        for i in 0..team.n() {
            farthest = farthest.max(err(0, lay.quad_position(i)));
            assert!(err(at(1.0), lay.quad_position(i)) < 5e-3, "quad{i} after 1 s");
        }
        assert!(err(at(1.0), lay.load_position()) < 5e-3, "the load after 1 s");
        // The dropout: quad0's position bound grows (measured 1.35 -> 9.1 mm), holds its
        // error, and shrinks at the first fix after (1.4 mm at 7.5 s).
        let sx = sigma3(&trace, "quad0.x");
        let (before, end, after) = (sx[at(5.99)], sx[at(6.99)], sx[at(7.5)]);
        assert!(
            end > 5.0 * before && after < 1.5 * before,
            "{before} {end} {after}"
        );
        let x = lay.quad_position(0).start;
        let s = at(6.99);
        assert!((trace.state(s)[x] - e.estimates[s * d + x]).abs() < end);
        assert!(crate::flight::final_load_error(&team, &paper3().1, &trace) < 5e-3);
    }
    assert!(farthest > 0.3, "the starts were drawn far off: {farthest} m");
}

/// The flatness plan (two metres in four seconds) tracked by the discrete TVLQR on the
/// estimate at 100 Hz, with 20 ms motors: the quadrotors' and the load's filters stay
/// consistent while the team moves, and the plan is tracked within centimetres.
#[test]
fn the_filters_stay_consistent_along_a_plan() {
    use slung::pipeline::PlanTrack;
    let (team, plan) = crate::discrete::example_plan();
    let runs: Vec<_> = (0..RUNS)
        .map(|seed| {
            PlanTrack {
                flight: Some(sensed(
                    &team,
                    "control_rate = 100.0\nmotor_time_constant = 0.02",
                    "",
                    seed,
                )),
                discrete: true,
                ..PlanTrack::default()
            }
            .run(&team, &plan, None)
            .unwrap()
        })
        .collect();
    let traces: Vec<Trace> = runs.iter().map(|r| r.trace.clone()).collect();
    for i in 0..3 {
        let (frac, mean) = inside(&traces, i, 15.0, 0.0);
        // Measured: 79-99 % inside, means 15.3-15.6 (a little overconfident while the
        // team accelerates: the IMU's samples held over each interval).
        assert!(
            frac >= 0.75 && (mean - 15.0).abs() < 1.0,
            "quad{i}: {frac} inside, mean {mean}"
        );
    }
    // From the first second on, as in hover. Measured: 83 % inside, mean 6.35 (a little
    // overconfident while the team accelerates, as the quadrotors' filters are); the
    // cable updates' NIS 2.9.
    let (frac, mean) = inside(&traces, 3, 6.0, 1.0);
    eprintln!("plan: the load's NEES {mean:.2}, {frac:.3} inside");
    assert!(
        frac >= 0.75 && (mean - 6.0).abs() < 1.0,
        "load: {frac} inside, mean {mean}"
    );
    let nis = cable_nis(&traces, 1.0);
    assert!((nis - 3.0).abs() < 0.4, "cable NIS {nis}");
    // From the first second on, as in hover: before it the load's filter is still
    // finding the drawn start while the quadrotors' filters find their biases.
    let worst_est = traces
        .iter()
        .map(|t| {
            let from = t.times.iter().position(|s| *s >= 1.0).unwrap();
            rms(&load_errors(t)[from..])
        })
        .fold(0.0, f64::max);
    let worst_track = runs.iter().map(|r| r.rms_load_error).fold(0.0, f64::max);
    eprintln!("plan: load estimate RMS worst {worst_est:.2e} m, tracking RMS worst {worst_track:.2e} m");
    assert!(
        worst_est < 3e-3 && worst_track < 0.02,
        "{worst_est} {worst_track}"
    );
}

/// GNSS fixes (position and velocity) instead of motion capture, and a position fix on
/// the load at 50 Hz: both filters' NEES and the new fixes' NIS stay near their degrees
/// of freedom.
#[test]
fn gnss_and_a_load_fix_keep_the_filters_consistent() {
    let sensors = "fix = \"gnss\"\nfix_rate = 10.0\nfix_position_noise = 0.02\n[sensors.load]\nfix_rate = 50.0\nfix_position_noise = 0.005\n";
    let traces: Vec<Trace> = (0..RUNS).map(|seed| hover_run(seed, sensors, 5.0).1).collect();
    for i in 0..3 {
        let (frac, mean) = inside(&traces, i, 15.0, 0.0);
        eprintln!("gnss quad{i}: {frac} inside, mean {mean}");
        assert!(
            frac >= 0.75 && (mean - 15.0).abs() < 1.5,
            "quad{i}: {frac} inside, mean {mean}"
        );
    }
    let (frac, mean) = inside(&traces, 3, 6.0, 1.0);
    eprintln!("gnss load: {frac} inside, mean {mean}");
    let nis = |filter: usize, dof: usize| -> f64 {
        let v: Vec<f64> = traces
            .iter()
            .flat_map(|t| {
                t.estimation
                    .as_ref()
                    .unwrap()
                    .nis
                    .iter()
                    .filter(|r| r.kind == "fix" && r.filter == filter && r.dof == dof)
                    .map(|r| r.nis)
                    .collect::<Vec<_>>()
            })
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (quad_nis, load_nis) = (nis(0, 6), nis(3, 3));
    eprintln!("gnss fix NIS {quad_nis} (6), load fix NIS {load_nis} (3)");
    assert!((quad_nis - 6.0).abs() < 0.6, "{quad_nis}");
    assert!((load_nis - 3.0).abs() < 0.5, "{load_nis}");
    // Measured: 97 % inside, mean 5.82.
    assert!(
        frac >= 0.5 && (mean - 6.0).abs() < 1.0,
        "load: {frac} inside, mean {mean}"
    );
}

/// One stream per sensor: putting sensors on the load leaves every quadrotor's IMU
/// samples and fixes the same, bit for bit.
#[test]
fn a_load_sensor_leaves_the_quadrotors_draws_unchanged() {
    let (team, eq) = paper3();
    let logged = |sensors: &str| {
        let mut f = sensed(&team, "control_rate = 100.0", sensors, 9);
        f.sensors.as_mut().unwrap().log = true;
        let trace = fly(&team, &eq.hover(), &eq.state, &settings(0.5, 0.01), &f, None).unwrap();
        trace.estimation.unwrap().measurements
    };
    let plain = logged("");
    let with_load =
        logged("[sensors.load]\nfix_rate = 50.0\ncable_direction_noise = 0.02\ntension_noise = 0.05\n");
    let quads = |m: &[slung::sim::Measurement]| -> Vec<slung::sim::Measurement> {
        m.iter()
            .filter(|r| r.sensor == "imu" || r.sensor == "mocap")
            .cloned()
            .collect()
    };
    assert_eq!(quads(&plain), quads(&with_load));
    assert!(with_load.len() > plain.len());
    assert!(
        with_load.iter().any(|r| r.sensor == "tension") && with_load.iter().any(|r| r.sensor == "load_fix")
    );
}

/// A steady 3 m/s wind with drag on every body: the load's filter finds the wind from
/// the cables' geometry (its estimate within 0.3 m/s of the truth after 8 s of hover;
/// measured 0.04-0.21, the vertical axis the worst)
/// and the load's estimate stays within millimetres, where ignoring the drag felt by
/// the quadrotors would put it centimetres off.
#[test]
fn the_wind_is_found_and_the_load_held() {
    let (team, eq) = paper3();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let c = LqrController::new(&design, &team);
    let wind = "control_rate = 100.0\n[flight.wind]\nmean = [3.0, 0.0, 0.0]\nquadrotor_drag = 0.02\nload_drag = 0.015";
    for seed in 0..5 {
        let f = sensed(&team, wind, "", seed);
        let trace = fly(&team, &c, &eq.state, &settings(8.0, 0.01), &f, None).unwrap();
        let e = trace.estimation.as_ref().unwrap();
        let w = e.wind.last().copied().unwrap();
        let off = ((w[0] - 3.0).powi(2) + w[1].powi(2) + w[2].powi(2)).sqrt();
        let late: Vec<f64> = load_errors(&trace)
            .into_iter()
            .zip(&trace.times)
            .filter(|(_, t)| **t >= 3.0)
            .map(|(e, _)| e)
            .collect();
        let k = team.n() + 1;
        let nees: Vec<f64> = (0..trace.len())
            .filter(|&s| trace.times[s] >= 3.0)
            .map(|s| e.nees[s * k + 3])
            .collect();
        let mean_nees = nees.iter().sum::<f64>() / nees.len() as f64;
        eprintln!(
            "seed {seed}: wind {w:?} off {off:.3}, load RMS {:.2e}, load NEES {mean_nees:.2}",
            rms(&late)
        );
        assert!(off < 0.3, "wind estimate {w:?}");
        // Measured 3.5-8.5 for 6 degrees of freedom.
        assert!(mean_nees > 2.5 && mean_nees < 12.0, "the load's NEES {mean_nees}");
        assert!(rms(&late) < 3e-3, "load estimate RMS {}", rms(&late));
    }
}

/// A cable's length as a measurement of the load's distance from its quadrotor: the
/// scalar Kalman update along the line to the anchor, exactly (prior deviation `s` on
/// each axis, the load straight below the anchor 0.1 m inside the cable's reach).
#[test]
fn a_cable_length_moves_the_load_along_its_line() {
    let s = 0.05;
    let mut f = LoadFilter::new(0.0, [0.0, 0.0, -0.9], [0.0; 3], [s, 0.1, 1.0, 1.0], 0.1);
    let var = 1e-4;
    let nis = f.range([0.0, 0.0, 0.0], 1.0, var, f64::INFINITY, None).unwrap();
    let gain = s * s / (s * s + var);
    assert!((nis - 0.01 / (s * s + var)).abs() < 1e-12, "NIS {nis}");
    let x = f.state();
    assert!((x[2] - (-0.9 - 0.1 * gain)).abs() < 1e-14 && x[0] == 0.0 && x[1] == 0.0);
    let p = f.covariance();
    assert!((p[2 * 9 + 2] - s * s * (1.0 - gain)).abs() < 1e-16 && p[0] == s * s);
    // Refused beyond the gate, the estimate untouched.
    let before = f.state();
    assert!(f.range([0.0, 0.0, 0.0], 2.0, var, 16.0, None).is_none());
    assert_eq!(f.state(), before);
}

/// In still air the load's filter carries the quadrotors' errors as consider states;
/// with air (a wind to estimate) it counts them, `sqrt(imu_rate / fix_rate)` times in
/// steady air and the full ratio in gusts.
#[test]
fn the_shared_errors_are_carried_in_still_air_and_counted_in_wind() {
    use slung::estimate::{AirModel, SharedErrors};
    let (team, _) = paper3();
    let sensors = sensed(&team, "control_rate = 100.0", "", 0).sensors.unwrap();
    assert_eq!(
        SharedErrors::for_flight(&sensors, &AirModel::default()),
        SharedErrors::Consider
    );
    let steady = AirModel {
        quadrotor_drag: 0.02,
        load_drag: 0.015,
        wind_walk: 0.64,
        wind_prior: 5.0,
        vertical_wind_prior: 0.5,
        gusts: false,
    };
    assert_eq!(
        SharedErrors::for_flight(&sensors, &steady),
        SharedErrors::Counted(5f64.sqrt())
    );
    let gusty = AirModel {
        gusts: true,
        ..steady
    };
    assert_eq!(
        SharedErrors::for_flight(&sensors, &gusty),
        SharedErrors::Counted(5.0)
    );
}

#[test]
fn the_first_sample_is_no_jump_of_the_felt_force() {
    use slung::estimate::{AirModel, LOAD_ACCEL_DENSITY, SensorModel, Sensors, TeamEstimator};
    use slung::model::SensorsSpec;
    // At the first IMU sample the quadrotors held none before it: a jump of the felt
    // force from nothing to the whole pull (about 60 N^2 per quadrotor here), counted
    // as white noise, added 2.8e-3 (m/s)^2 to the load's velocity variance in the next
    // 2 ms step, more than its prior. Held at rest, that step adds the samples' noise
    // over 2 ms only (h^2 * 3 (m sigma_a)^2 / M^2, about 3e-8), and the cables' updates
    // take the variance down: it stays below the prior (with air, the counted filter's
    // acceleration density over the step and the drag's share added, under 1e-5).
    let (team, eq) = paper3();
    let sensors = Sensors::new(&SensorsSpec::default(), team.n()).unwrap();
    for (air, density) in [
        (AirModel::default(), 0.0),
        (
            AirModel {
                quadrotor_drag: 0.02,
                load_drag: 0.015,
                wind_walk: 64.0,
                wind_prior: 5.0,
                vertical_wind_prior: 1.0,
                gusts: false,
            },
            LOAD_ACCEL_DENSITY * 0.002,
        ),
    ] {
        let mut est = TeamEstimator::new(&team, &sensors, &eq.state, &eq.input, None, air);
        est.command(0.0, &eq.input);
        let mut dx = vec![0.0; team.layout().state_len()];
        team.f(&eq.state, &eq.input, &mut dx);
        let mut model = SensorModel::new(&sensors, team.layout(), 0);
        let none = vec![(None, None); team.n()];
        let prior = est.load().covariance()[3 * 9 + 3];
        for t in [0.0, 0.002] {
            let samples = model.imu(t, team.gravity(), &eq.state, &dx);
            est.imu(t, &samples, &none);
        }
        for k in 3..6 {
            let var = est.load().covariance()[k * 9 + k];
            assert!(
                var < prior + density + 1e-5,
                "velocity variance {var} after the first step (prior {prior})"
            );
        }
    }
}
