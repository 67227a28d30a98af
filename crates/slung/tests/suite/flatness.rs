//! Piecewise polynomials, minimum-derivative planning, the flat map and its
//! exactness along plans for n = 2, 3, 4, 6, margins, and TVLQR tracking of a plan.

use slung::Team;
use slung::flatness::{FlatError, FlatSettings, TensionMode, Waypoints, dynamics_residual, plan_flat};
use slung::pipeline::PlanTrack;
use slung::poly::{FixedDerivative, Objective, PlanError, PlanSettings, SampledBound, plan};
use slung::trajectory::Trajectory;

fn waypoints() -> Waypoints {
    Waypoints::new(
        vec![0.0, 2.0, 4.0],
        vec![[0.0, 0.0, 0.0], [1.0, 0.5, 0.25], [2.0, 0.0, 0.0]],
    )
}

/// Minimum snap is a degree-7 spline (its Euler-Lagrange equation is p^(8) = 0, with
/// 6 continuous derivatives at interior knots): planning at degree 13 must find it, with
/// the same path and derivatives as planning at degree 7.
#[test]
fn minimum_snap_is_the_degree_7_spline() {
    let times = [0.0, 1.0, 2.5, 3.0, 4.5];
    let values: Vec<Vec<f64>> = [0.0, 1.0, -0.5, 0.3, 2.0].iter().map(|v| vec![*v]).collect();
    // End derivatives 1..3 fixed (the natural count for snap), not 1..6.
    let fixed = [0, 4]
        .iter()
        .flat_map(|&w| {
            (1..=3).map(move |order| FixedDerivative {
                waypoint: w,
                order,
                value: vec![0.0],
            })
        })
        .collect();
    let base = PlanSettings {
        rest_ends: false,
        fixed,
        ..PlanSettings::default()
    };
    let p13 = plan(&times, &values, &base).unwrap();
    let p7 = plan(
        &times,
        &values,
        &PlanSettings {
            degree: 7,
            ..base.clone()
        },
    )
    .unwrap();
    let mut worst_diff = 0.0f64;
    for j in 0..=450 {
        let t = j as f64 * 0.01;
        for r in 0..=4 {
            worst_diff = worst_diff.max((p13.derivative(t, r)[0] - p7.derivative(t, r)[0]).abs());
        }
    }
    // Values are O(1); the basis change back to monomials costs about 1e7 eps.
    println!("degree 13 vs 7: path and derivatives 0..4 differ by {worst_diff:.2e}");
    assert!(worst_diff < 1e-8, "{worst_diff}");
    assert!(p13.continuity_error(6) < 1e-10, "{}", p13.continuity_error(6));
    for (t, v) in times.iter().zip(&values) {
        assert!((p13.value(*t)[0] - v[0]).abs() < 1e-12);
    }
}

/// Rest to rest through interior waypoints: interpolates, rests at both ends, and has 6
/// continuous derivatives; minimum snap on local time does not depend on where time zero
/// is, the paper's global-coefficient objective does.
#[test]
fn rest_to_rest_and_time_shift() {
    let values: Vec<Vec<f64>> = vec![vec![0.0, 0.0], vec![1.0, -1.0], vec![2.0, 0.5], vec![0.0, 0.0]];
    let times = [0.0, 1.0, 3.0, 4.0];
    let p = plan(&times, &values, &PlanSettings::default()).unwrap();
    for r in 1..=6 {
        // Relative to the derivative's size along the path (the 6th reaches 1e3 or so).
        let scale = (0..=400)
            .map(|j| p.derivative(j as f64 * 0.01, r)[0].abs())
            .fold(1.0, f64::max);
        for t in [0.0, 4.0] {
            let v = p.derivative(t, r);
            assert!(
                v.iter().all(|v| v.abs() < 1e-10 * scale),
                "order {r} at {t}: {v:?} of {scale}"
            );
        }
    }
    assert!(p.continuity_error(6) < 1e-9, "{}", p.continuity_error(6));
    let shifted: Vec<f64> = times.iter().map(|t| t + 100.0).collect();
    let q = plan(&shifted, &values, &PlanSettings::default()).unwrap();
    let mut snap_shift = 0.0f64;
    for k in 0..3 {
        for (a, b) in p.coefficients(k, 1).iter().zip(q.coefficients(k, 1)) {
            snap_shift = snap_shift.max((a - b).abs());
        }
    }
    assert!(
        snap_shift < 1e-9,
        "minimum snap moved with the time origin: {snap_shift}"
    );
    // The paper's objective (global-time coefficients) at a modest degree: its rows hold
    // t^p, so at degree 13 out to t = 5 the KKT system loses about 8 digits.
    let paper = PlanSettings {
        objective: Objective::GlobalCoefficients,
        degree: 9,
        continuity: 4,
        ..PlanSettings::default()
    };
    let a = plan(&times, &values, &paper).unwrap();
    let b = plan(&[1.0, 2.0, 4.0, 5.0], &values, &paper).unwrap();
    for (k, t) in times.iter().enumerate() {
        assert!(
            (a.value(*t)[0] - values[k][0]).abs() < 1e-9 && (b.value(t + 1.0)[0] - values[k][0]).abs() < 1e-9
        );
    }
    let moved = (0..=40)
        .map(|j| (a.value(j as f64 * 0.1)[0] - b.value(j as f64 * 0.1 + 1.0)[0]).abs())
        .fold(0.0, f64::max);
    println!("paper objective: the path moves by {moved:.3e} m when time zero moves by 1 s");
    assert!(moved > 1e-6);
}

#[test]
fn bad_requests_are_refused() {
    let s = PlanSettings::default();
    assert!(matches!(plan(&[0.0], &[vec![0.0]], &s), Err(PlanError::Input(_))));
    assert!(matches!(
        plan(&[0.0, 0.0], &[vec![0.0], vec![1.0]], &s),
        Err(PlanError::Input(_))
    ));
    assert!(matches!(
        plan(&[0.0, 1.0, 0.5], &[vec![0.0], vec![1.0], vec![2.0]], &s),
        Err(PlanError::Input(_))
    ));
    assert!(matches!(
        plan(&[0.0, 1.0], &[vec![0.0], vec![f64::NAN]], &s),
        Err(PlanError::Input(_))
    ));
    let twice = PlanSettings {
        fixed: vec![
            FixedDerivative {
                waypoint: 1,
                order: 1,
                value: vec![1.0],
            },
            FixedDerivative {
                waypoint: 1,
                order: 1,
                value: vec![2.0],
            },
        ],
        ..PlanSettings::default()
    };
    let err = plan(&[0.0, 1.0, 2.0], &[vec![0.0], vec![1.0], vec![2.0]], &twice).unwrap_err();
    assert!(matches!(err, PlanError::IllPosed(_)), "{err}");
    assert!(err.to_string().contains("fixed twice"));
    let low = PlanSettings {
        degree: 7,
        ..PlanSettings::default()
    };
    let err = plan(&[0.0, 1.0], &[vec![0.0], vec![1.0]], &low).unwrap_err();
    assert!(err.to_string().contains("use degree 13"), "{err}");
    // The objective's order must lie within the degree (13 at most for degree 13).
    let beyond = PlanSettings {
        objective: slung::poly::Objective::Derivative(14),
        ..PlanSettings::default()
    };
    let err = plan(&[0.0, 1.0], &[vec![0.0], vec![1.0]], &beyond).unwrap_err();
    assert!(err.to_string().contains("derivative order 14"), "{err}");
    // A fixed derivative must have one finite value per dimension.
    for value in [vec![1.0, 2.0], vec![f64::NAN]] {
        let bad = PlanSettings {
            fixed: vec![FixedDerivative {
                waypoint: 1,
                order: 1,
                value: value.clone(),
            }],
            ..PlanSettings::default()
        };
        let err = plan(&[0.0, 1.0, 2.0], &[vec![0.0], vec![1.0], vec![2.0]], &bad).unwrap_err();
        assert!(
            err.to_string().contains("expected 1 finite values"),
            "{value:?}: {err}"
        );
    }
}

/// A velocity bound sampled along the path makes a QP (Clarabel): it holds at the
/// samples; a bound below the average speed is infeasible.
#[test]
fn sampled_velocity_bounds() {
    let times = [0.0, 1.0, 2.0];
    let values = vec![vec![0.0], vec![1.0], vec![2.0]];
    let free = plan(&times, &values, &PlanSettings::default()).unwrap();
    let peak = |p: &slung::poly::PiecewisePolynomial| {
        (0..=2000)
            .map(|j| p.derivative(j as f64 * 1e-3, 1)[0].abs())
            .fold(0.0, f64::max)
    };
    let v_free = peak(&free);
    let limit = 1.6;
    assert!(v_free > limit, "{v_free}");
    let bounded = PlanSettings {
        bounds: vec![SampledBound {
            order: 1,
            lower: vec![-limit],
            upper: vec![limit],
            samples: 41,
        }],
        ..PlanSettings::default()
    };
    let p = plan(&times, &values, &bounded).unwrap();
    for k in 0..2 {
        for j in 0..41 {
            let t = k as f64 + j as f64 / 40.0;
            assert!(
                p.derivative(t, 1)[0] <= limit + 1e-6,
                "t = {t}: {}",
                p.derivative(t, 1)[0]
            );
        }
    }
    let v = peak(&p);
    println!("peak speed {v_free:.4} free, {v:.4} with the bound {limit} at 41 samples per segment");
    assert!(v < limit + 0.02);
    let slow = PlanSettings {
        bounds: vec![SampledBound {
            order: 1,
            lower: vec![-0.5],
            upper: vec![0.5],
            samples: 11,
        }],
        ..PlanSettings::default()
    };
    assert!(matches!(
        plan(&times, &values, &slow),
        Err(PlanError::Infeasible(_))
    ));
    // An acceleration bound (order 2, whose rows carry 2! / h^2) holds at its samples too.
    let accel = |p: &slung::poly::PiecewisePolynomial| {
        (0..=2000)
            .map(|j| p.derivative(j as f64 * 1e-3, 2)[0].abs())
            .fold(0.0, f64::max)
    };
    let a_free = accel(&free);
    let a_limit = 0.95 * a_free;
    let bounded = PlanSettings {
        bounds: vec![SampledBound {
            order: 2,
            lower: vec![-a_limit],
            upper: vec![a_limit],
            samples: 41,
        }],
        ..PlanSettings::default()
    };
    let p = plan(&times, &values, &bounded).unwrap();
    let mut at_samples = 0.0f64;
    for k in 0..2 {
        for j in 0..41 {
            at_samples = at_samples.max(p.derivative(k as f64 + j as f64 / 40.0, 2)[0].abs());
        }
    }
    println!(
        "peak acceleration {a_free:.4} free, {at_samples:.4} at the samples with the bound {a_limit:.4}"
    );
    assert!(at_samples <= a_limit * (1.0 + 1e-6), "{at_samples} > {a_limit}");
    // The bound is active: the samples reach it (Clarabel's accuracy is about 1e-8).
    assert!(at_samples > a_limit * (1.0 - 1e-4), "{at_samples}");
}

/// Along plans for n = 2, 3, 4, 6 the recovered (x(t), u(t)) satisfy
/// the dynamics, with d/dt x from the polynomials (jets): at most 2e-12 relative at 1000
/// sample times, in each tension mode (the goal was 1e-9).
#[test]
fn flat_map_satisfies_the_dynamics() {
    for name in ["paper2", "paper3", "paper4", "paper6"] {
        let team = Team::open(name).unwrap();
        let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
        let n = team.n();
        let mut w = waypoints();
        let mut modes = vec![(TensionMode::Share, w.clone()), (TensionMode::Hold, w.clone())];
        // Planned tensions (each F_i tilted and growing a little) and planned yaws.
        let f_eq = |i: usize| {
            let lay = team.layout();
            let d: Vec<f64> = (0..3)
                .map(|k| eq.state[lay.quad_position(i)][k] - eq.state[lay.load_position()][k])
                .collect();
            let len = d.iter().map(|v| v * v).sum::<f64>().sqrt();
            [0, 1, 2].map(|k| eq.tensions[i] * d[k] / len)
        };
        w.tensions = Some(
            (0..3)
                .map(|k| {
                    (1..n)
                        .map(|i| {
                            let f = f_eq(i);
                            [f[0] + 0.05 * k as f64, f[1], f[2] * (1.0 + 0.02 * k as f64)]
                        })
                        .collect()
                })
                .collect(),
        );
        w.yaws = Some(
            (0..3)
                .map(|k| (0..n).map(|i| 0.1 * (k * (i + 1)) as f64).collect())
                .collect(),
        );
        modes.push((TensionMode::Waypoints, w));
        for (mode, w) in modes {
            let s = FlatSettings {
                tensions: mode,
                ..FlatSettings::default()
            };
            let plan = plan_flat(&team, &eq, &w, &s).unwrap();
            let mut worst = 0.0f64;
            for j in 0..1000 {
                let t = 4.0 * (j as f64 + 0.5) / 1000.0;
                worst = worst.max(dynamics_residual(&team, &plan.point(t).unwrap()));
            }
            println!(
                "{name} {mode:?}: max residual {worst:.2e} (margin samples: {:.2e})",
                plan.margins().max_residual
            );
            // Two computations of dx/dt in double precision through some thousand
            // operations: 1.6e-13 to 4.9e-13 seen.
            assert!(worst < 2e-12, "{name} {mode:?}: {worst}");
        }
        // The start is the equilibrium formation moved with the load, at rest (the
        // formation off the origin in every coordinate, so that every coordinate of the
        // tension directions counts).
        let offset = [0.3, -0.2, 1.0];
        let eq = slung::symmetric_formation(&team, 0.5, offset, 0.0).unwrap();
        let mut w = waypoints();
        w.load
            .iter_mut()
            .for_each(|p| (0..3).for_each(|k| p[k] += offset[k]));
        let plan = plan_flat(&team, &eq, &w, &FlatSettings::default()).unwrap();
        let mut x = vec![0.0; team.layout().state_len()];
        plan.state(0.0, &mut x);
        let err = x
            .iter()
            .zip(&eq.state)
            .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
        assert!(err < 1e-12, "{name}: start {err}");
        // The margins are what the plan's own samples give: the closest two quadrotors
        // come, checked against the states at every margin sample.
        let times = plan.sample_times(FlatSettings::default().sample_dt).unwrap();
        let lay = team.layout();
        let mut closest = f64::INFINITY;
        for &t in &times {
            let p = plan.point(t).unwrap();
            for i in 0..n {
                for j in i + 1..n {
                    let (a, b) = (&p.state[lay.quad_position(i)], &p.state[lay.quad_position(j)]);
                    closest = closest
                        .min(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt());
                }
            }
        }
        assert_eq!(plan.margins().samples, times.len());
        assert!(
            (plan.margins().min_separation.value - closest).abs() < 1e-15,
            "{name}"
        );
    }
    // A margin interval of zero is refused by name (not taken for an endless one).
    let team = Team::open("paper3").unwrap();
    let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let zero = FlatSettings {
        sample_dt: 0.0,
        ..FlatSettings::default()
    };
    let err = plan_flat(&team, &eq, &waypoints(), &zero).unwrap_err();
    assert!(err.to_string().contains("must be positive"), "{err}");
    let plan = plan_flat(&team, &eq, &waypoints(), &FlatSettings::default()).unwrap();
    for dt in [0.0, -0.01, f64::NAN] {
        let err = plan.sample_times(dt).unwrap_err();
        assert!(err.to_string().contains("must be positive"), "{dt}: {err}");
    }
    assert!(plan.sample_times(1e-9).unwrap_err().to_string().contains("limit"));
}

/// A plan too fast for the cables: the load would fall faster than gravity, so a
/// quadrotor would have to thrust downwards and the map does not exist; the error names
/// the quadrotor and time. Limits broken are reported by the margins.
#[test]
fn infeasible_plans_are_reported() {
    let team = Team::open("paper3").unwrap();
    let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let drop = Waypoints::new(vec![0.0, 0.4], vec![[0.0; 3], [0.0, 0.0, -1.0]]);
    let err = plan_flat(&team, &eq, &drop, &FlatSettings::default()).unwrap_err();
    println!("{err}");
    assert!(
        matches!(err, FlatError::Tension { .. } | FlatError::Attitude { .. }),
        "{err}"
    );
    assert!(err.to_string().contains(" s"), "{err}");
    // A legal map judged by tight limits: every limit broken is named.
    let plan = plan_flat(&team, &eq, &waypoints(), &FlatSettings::default()).unwrap();
    let tight = slung::flatness::Limits {
        min_tension: 2.0,
        max_tilt: 5f64.to_radians(),
        min_separation: 2.0,
        max_load_tilt: 0.0,
    };
    let v = plan.margins().violations(&tight);
    println!("{v:#?}");
    assert_eq!(v.len(), 3, "{v:?}");
    assert!(
        plan.margins()
            .violations(&FlatSettings::default().limits)
            .is_empty()
    );
    let damped = slung::Scenario::parse("[team]\ncount = 3\n[cable]\ndamping = 0.5\n")
        .unwrap()
        .team()
        .unwrap();
    let err = plan_flat(&damped, &eq, &waypoints(), &FlatSettings::default()).unwrap_err();
    assert!(matches!(err, FlatError::Damped { .. }));
    let text = "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\nyaw = [0.0, 0.0, 0.0]\n[[waypoint]]\nt = 1.0\nload = [1.0, 0.0, 0.0]\n";
    let err = Waypoints::parse(text, 3).unwrap_err();
    assert!(err.to_string().contains("at 1 of 2 waypoints"), "{err}");
    let err = Waypoints::parse("[[waypoint]]\nt = 0.0\nlaod = [0.0, 0.0, 0.0]\n", 3).unwrap_err();
    assert!(err.to_string().contains("line 3"), "{err}");
}

/// TVLQR about the plan in the hybrid simulator. From the plan's exact
/// start the load stays on the plan to the integrator's accuracy; from a start 5 cm off
/// the cables go slack in the first second (every interval reported) and it converges.
#[test]
fn tvlqr_tracks_the_plan() {
    let team = Team::open("paper3").unwrap();
    let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let plan = plan_flat(&team, &eq, &waypoints(), &FlatSettings::default()).unwrap();
    let track = PlanTrack::default();
    let exact = track.run(&team, &plan, None).unwrap();
    println!(
        "exact start: RMS {:.2e} m, max {:.2e} m, final {:.2e} m, slack {:?}",
        exact.rms_load_error, exact.max_load_error, exact.final_load_error, exact.slack
    );
    // The plan is an exact solution, so only the integrator's error (tolerance 1e-9)
    // and rounding move the load: 8e-12 m seen.
    assert!(exact.max_load_error < 1e-10, "{}", exact.max_load_error);
    assert!(exact.slack.is_empty());
    let lay = team.layout();
    let mut x0 = vec![0.0; lay.state_len()];
    plan.state(0.0, &mut x0);
    let mut rng = slung::math::SplitMix64(5);
    for i in 0..team.n() {
        for k in lay.quad_position(i) {
            x0[k] += 0.05 * rng.symmetric();
        }
    }
    x0[lay.load_position().start] += 0.05;
    let off = track.run(&team, &plan, Some(&x0)).unwrap();
    println!(
        "perturbed start: RMS {:.2e} m, max {:.2e} m, final {:.2e} m, slack {:?}",
        off.rms_load_error, off.max_load_error, off.final_load_error, off.slack
    );
    // The slack intervals: 9, every one within the first 1.1 s (the load catches up
    // with the plan), none after.
    assert_eq!(off.slack.len(), 9, "{:?}", off.slack);
    assert!(off.slack.iter().all(|s| s.to < 1.1), "{:?}", off.slack);
    // After the transient: the load error over the last 2 s of the 5 s run, and at the end.
    let errors: Vec<(f64, f64)> = (0..off.trace.len())
        .map(|k| {
            let x = &off.trace.state(k)[lay.load_position()];
            let r = &off.reference[3 * k..3 * k + 3];
            let e = ((x[0] - r[0]).powi(2) + (x[1] - r[1]).powi(2) + (x[2] - r[2]).powi(2)).sqrt();
            (off.trace.times[k], e)
        })
        .collect();
    let late = errors
        .iter()
        .filter(|(t, _)| *t >= 3.0)
        .fold(0.0f64, |a, (_, e)| a.max(*e));
    println!("perturbed start: largest load error from t = 3 s on {late:.2e} m");
    // The slowest closed-loop mode decays as exp(-0.67 t) (the LQR design's), so a 5 cm
    // error left to it is 0.05 exp(-0.67 * 3) = 6.7e-3 m at 3 s: the bound. The run does
    // better (1.3e-3 m seen from 3 s on), as that mode is hardly excited; at the end
    // 9.6e-5 m is seen, and three times that is allowed.
    assert!(late < 6.7e-3, "{late:e}");
    assert!(off.final_load_error < 3e-4, "{}", off.final_load_error);
}

/// Attitude paths for a rigid load: the waypoint attitudes are
/// met, six derivatives of the chart's rotation vector are continuous, the path is at
/// rest at both ends, it does not depend on where time zero is, the body rate is the
/// derivative of the attitude (central differences on SO(3) to 1e-7), and a turn the
/// chart cannot take is refused with the waypoint named.
#[test]
fn attitude_paths_are_smooth_on_so3() {
    use slung::flatness::attitude::{plan_attitude, quat_from_rpy};
    use slung::math::{quat_conj, quat_log, quat_mul};
    let times = [0.0, 1.5, 3.0, 5.0];
    let rpy = [
        [0.0, 0.0, 0.0],
        [0.4, -0.3, 1.2],
        [-0.2, 0.5, 2.4],
        [0.0, 0.0, 2.0],
    ];
    let p = plan_attitude(&times, &rpy, &Default::default()).unwrap();
    let angle = |a: [f64; 4], b: [f64; 4]| {
        let v = quat_log(quat_mul(quat_conj(a), b));
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    };
    for (t, a) in times.iter().zip(&rpy) {
        // The planner meets its waypoints to its KKT residual, about 1e-12 of the
        // rotation vectors' size (up to 2.6 rad here).
        let e = angle(p.quaternion(*t), quat_from_rpy(*a));
        assert!(e < 1e-11, "t = {t}: {e:e}");
    }
    for order in 0..=6 {
        let c = p.path.continuity_error(order);
        assert!(c < 1e-8, "order {order}: {c:e}");
    }
    for t in [0.0, 5.0] {
        for order in 1..=6 {
            assert!(
                p.path.derivative(t, order).iter().all(|v| v.abs() < 1e-8),
                "t = {t}, order {order}"
            );
        }
        assert!(p.body_rate(t).iter().all(|v| v.abs() < 1e-9));
    }
    let later: Vec<f64> = times.iter().map(|t| t + 100.0).collect();
    let q = plan_attitude(&later, &rpy, &Default::default()).unwrap();
    for k in 0..=50 {
        let t = 0.1 * k as f64;
        assert!(angle(p.quaternion(t), q.quaternion(t + 100.0)) < 1e-10, "t = {t}");
    }
    let h = 1e-5;
    let mut worst = 0.0f64;
    for k in 1..50 {
        let t = 0.1 * k as f64;
        let fd =
            quat_log(quat_mul(quat_conj(p.quaternion(t - h)), p.quaternion(t + h))).map(|v| v / (2.0 * h));
        let w = p.body_rate(t);
        worst = worst.max((0..3).map(|j| (fd[j] - w[j]).abs()).fold(0.0, f64::max));
    }
    assert!(worst < 1e-7, "{worst:e}");
    let far = plan_attitude(&[0.0, 1.0], &[[0.0; 3], [0.0, 0.0, 3.1]], &Default::default());
    assert!(matches!(far, Err(slung::poly::PlanError::Input(m)) if m.contains("waypoint 1")));
    assert_eq!((p.start(), p.end()), (0.0, 5.0));
    // Angles within the chart on every axis whose quaternion has a negative scalar part:
    // (2.9, -2.9, 2.9) is a 28-degree turn from level, planned as that turn (never
    // the 332-degree one its quaternion's sign points along).
    let short = [2.9, -2.9, 2.9];
    let s = plan_attitude(&[0.0, 1.0], &[[0.0; 3], short], &Default::default()).unwrap();
    let turn = angle(s.quaternion(0.0), s.quaternion(1.0));
    let expected = 2.0 * quat_from_rpy(short)[0].abs().acos();
    assert!(
        (turn - expected).abs() < 1e-11 && turn < 0.5,
        "{turn} vs {expected}"
    );
    let widest = (0..=20)
        .map(|k| angle(s.quaternion(0.0), s.quaternion(0.05 * k as f64)))
        .fold(0.0, f64::max);
    assert!((widest - expected).abs() < 1e-11, "{widest}");
    assert!(angle(s.quaternion(1.0), quat_from_rpy(short)) < 1e-11);
}

/// `load_attitude` in waypoint files: level with yaw 0 where a waypoint gives none,
/// three angles or a clear error, and refused for a point load's plan.
#[test]
fn waypoint_files_carry_load_attitudes() {
    let text = "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n\n[[waypoint]]\nt = 2.0\nload = [1.0, 0.0, 0.0]\nload_attitude = [0.1, 0.0, 1.0]\n";
    let w = Waypoints::parse(text, 3).unwrap();
    assert_eq!(w.load_attitude, Some(vec![[0.0; 3], [0.1, 0.0, 1.0]]));
    let p = slung::flatness::attitude::plan_attitude(
        &w.times,
        w.load_attitude.as_ref().unwrap(),
        &Default::default(),
    )
    .unwrap();
    assert!(p.body_rate(2.0).iter().all(|v| v.abs() < 1e-9));
    let bad = text.replace("[0.1, 0.0, 1.0]", "[0.1, 1.0]");
    assert!(Waypoints::parse(&bad, 3).is_err());
    let team = Team::open("paper3").unwrap();
    let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let refused = plan_flat(&team, &eq, &w, &FlatSettings::default());
    assert!(matches!(refused, Err(slung::flatness::FlatError::Input(m)) if m.contains("load_attitude")));
    assert!(
        Waypoints::parse(&text.replace("\nload_attitude = [0.1, 0.0, 1.0]", ""), 3)
            .unwrap()
            .load_attitude
            .is_none()
    );
}
