//! The geometric cascade (`control::geometric`): equilibrium thrusts at an equilibrium,
//! the allocation's exactness and bounds, the attitude error on SO(3) up to 180 degrees,
//! tracking a constant-velocity reference, and the Fig. 4 catch.

use slung::control::Controller;
use slung::control::geometric::{GeometricController, GeometricGains, allocate_forces, attitude_error};
use slung::math::{quat_exp, quat_mul, quat_to_matrix};
use slung::ode::{AdaptiveSettings, Integrator};
use slung::sim::{SimSettings, simulate};
use slung::trajectory::SampledTrajectory;
use slung::{Equilibrium, Team, symmetric_formation};

fn settings(t_final: f64) -> SimSettings {
    SimSettings {
        t_final,
        integrator: Integrator::Adaptive(AdaptiveSettings {
            rtol: 1e-10,
            atol: 1e-10,
            ..AdaptiveSettings::default()
        }),
        sample_dt: 0.01,
    }
}

fn hold(team: &Team, eq: &Equilibrium) -> GeometricController {
    let r = SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap();
    GeometricController::new(team, r, GeometricGains::default()).unwrap()
}

fn load_error(team: &Team, x: &[f64], target: &[f64]) -> f64 {
    team.layout()
        .load_position()
        .map(|j| (x[j] - target[j]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// At an equilibrium every error is zero and the allocation returns the equilibrium's
/// cable forces, so the controller gives the equilibrium thrusts: to 1e-9 for the closed
/// form of n = 2, 3, 4, 6 and the program's solution for paper3 and paper4.
#[test]
fn at_an_equilibrium_it_returns_the_equilibrium_thrusts() {
    let mut cases: Vec<(Team, Equilibrium)> = ["paper2", "paper3", "paper4", "paper6"]
        .iter()
        .map(|n| {
            let t = Team::open(n).unwrap();
            let eq = symmetric_formation(&t, 0.5, [0.2, -0.1, 1.0], 0.3).unwrap();
            (t, eq)
        })
        .collect();
    for n in ["paper3", "paper4"] {
        let t = Team::open(n).unwrap();
        let eq = slung::equilibrium::find_equilibrium(&t, &Default::default())
            .unwrap()
            .equilibrium;
        cases.push((t, eq));
    }
    for (team, eq) in &cases {
        let mut u = vec![0.0; eq.input.len()];
        hold(team, eq).control(0.0, &eq.state, &mut u);
        let worst = u
            .iter()
            .zip(&eq.input)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{}: {worst:e}", team.name());
    }
}

/// The allocation produces the asked force to rounding and keeps every tension along
/// its reference direction in bounds: free (every bound inactive: the closed form
/// `mu_ref + (F - sum mu_ref) / n`), with one cable pushed to its floor, and even for a
/// force pointing down (the components across the reference directions are free, so
/// the program is always feasible; the cables then lean).
#[test]
fn the_allocation_meets_the_force_and_the_bounds() {
    let q = [[0.5, 0.0, 0.866], [-0.25, 0.433, 0.866], [-0.25, -0.433, 0.866]].map(|v: [f64; 3]| {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        v.map(|c| c / n)
    });
    let mu_ref: Vec<[f64; 3]> = q.iter().map(|v| v.map(|c| 1.9 * c)).collect();
    let sum = |mu: &[[f64; 3]]| {
        mu.iter()
            .fold([0.0; 3], |a, m| [a[0] + m[0], a[1] + m[1], a[2] + m[2]])
    };
    let tension = |mu: &[[f64; 3]], i: usize| (0..3).map(|j| mu[i][j] * q[i][j]).sum::<f64>();
    for (force, t_min, t_max, feasible) in [
        ([0.3, -0.2, 5.0], 0.2, 10.0, true),
        ([3.0, 0.0, 4.9], 0.2, 10.0, true),
        ([0.0, 0.0, -1.0], 0.2, 10.0, true),
    ] {
        let (_, mu, ok) = allocate_forces(&mu_ref, &q, force, t_min, t_max);
        assert_eq!(ok, feasible, "{force:?}");
        let s = sum(&mu);
        for j in 0..3 {
            assert!((s[j] - force[j]).abs() < 1e-9, "{force:?}: {s:?}");
        }
        {
            for i in 0..3 {
                let t = tension(&mu, i);
                assert!(
                    t >= t_min - 1e-9 && t <= t_max + 1e-9,
                    "{force:?}: tension {i} {t}"
                );
            }
        }
    }
    // A force far along -x drives cable 0 (along +x) to its floor: exactly t_min.
    let (_, mu, _) = allocate_forces(&mu_ref, &q, [-12.0, 0.0, 4.9], 0.2, 10.0);
    assert!((tension(&mu, 0) - 0.2).abs() < 1e-12, "{}", tension(&mu, 0));
}

/// `e_R` is `sin(theta)` times the axis for a rotation by `theta` (so it is defined up
/// to 180 degrees, where it vanishes); and from a quadrotor turned 170 degrees the
/// controller returns finite thrusts and the hovering team rights it, every quaternion
/// of unit norm.
#[test]
fn attitude_errors_stay_on_so3_up_to_180_degrees() {
    let axis = [0.6, -0.48, 0.64];
    for deg in [10.0, 90.0, 170.0, 179.0, 180.0] {
        let theta: f64 = f64::to_radians(deg);
        let r = quat_to_matrix(quat_exp(axis.map(|a| a * theta)));
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let e = attitude_error(r, id);
        for k in 0..3 {
            assert!((e[k] - theta.sin() * axis[k]).abs() < 1e-12, "{deg}: {e:?}");
        }
    }
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let c = hold(&team, &eq);
    let mut x0 = eq.state.clone();
    let qr = lay.quad_quaternion(0);
    let q0: [f64; 4] = x0[qr.clone()].try_into().unwrap();
    x0[qr.clone()].copy_from_slice(&quat_mul(q0, quat_exp([170f64.to_radians(), 0.0, 0.0])));
    let mut u = vec![0.0; lay.input_len()];
    c.control(0.0, &x0, &mut u);
    assert!(u.iter().all(|v| v.is_finite()));
    let trace = simulate(&team, &c, &x0, &settings(10.0), None).unwrap();
    let qf: [f64; 4] = trace.final_state()[qr].try_into().unwrap();
    let qe: [f64; 4] = eq.state[lay.quad_quaternion(0)].try_into().unwrap();
    let e = attitude_error(quat_to_matrix(qf), quat_to_matrix(qe));
    let norm = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    eprintln!(
        "quadrotor turned 170 degrees: attitude error after 10 s {norm:.2e}, load {:.2e} m off",
        load_error(&team, trace.final_state(), &eq.state)
    );
    assert!(norm < 1e-3, "{norm}");
}

/// With a reference moving at constant velocity (the formation translating at
/// 0.5 m/s: every force the same, dynamically consistent) and a start 5 cm off, the
/// load's tracking error decays: below 1e-5 m after 10 s, and shrinking second by second
/// once the transient is over.
#[test]
fn a_constant_velocity_reference_is_tracked() {
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let v = [0.5, 0.0, 0.0];
    let moved = |t: f64| {
        let mut x = eq.state.clone();
        for r in (0..3).map(|i| lay.quad_position(i)).chain([lay.load_position()]) {
            (0..3).for_each(|j| x[r.start + j] += v[j] * t);
        }
        for r in (0..3).map(|i| lay.quad_velocity(i)).chain([lay.load_velocity()]) {
            x[r.clone()].copy_from_slice(&v);
        }
        x
    };
    let (x0, x1) = (moved(0.0), moved(12.0));
    let reference = SampledTrajectory::new(
        lay,
        vec![0.0, 12.0],
        [x0.clone(), x1].concat(),
        [eq.input.clone(), eq.input.clone()].concat(),
    )
    .unwrap();
    let c = GeometricController::new(&team, reference.clone(), GeometricGains::default()).unwrap();
    let mut start = x0.clone();
    start[lay.load_position().start + 1] += 0.05;
    let trace = simulate(&team, &c, &start, &settings(10.0), None).unwrap();
    let mut x_ref = vec![0.0; lay.state_len()];
    let errors: Vec<f64> = (0..=10)
        .map(|s| {
            let k = (s * 100).min(trace.len() - 1);
            slung::trajectory::Trajectory::state(&reference, trace.times[k], &mut x_ref);
            load_error(&team, trace.state(k), &x_ref)
        })
        .collect();
    eprintln!("load tracking error each second: {errors:?}");
    assert!(errors[10] < 1e-5, "{errors:?}");
    assert!(errors[5..].windows(2).all(|w| w[1] < w[0]), "{errors:?}");
}

/// The Fig. 4 catch: the load dropped 0.3 m onto slack cables above the program's
/// equilibrium is caught and settled to 1e-6 m in 10 s.
#[test]
fn the_geometric_controller_catches_the_dropped_load() {
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start + 2] += 0.3;
    let c = hold(&team, &eq);
    let trace = simulate(&team, &c, &x0, &settings(10.0), None).unwrap();
    let err = load_error(&team, trace.final_state(), &eq.state);
    eprintln!(
        "{} switches, final load error {err:.2e} m, allocation {:?}",
        trace.switches.len(),
        c.allocation_stats()
    );
    assert!(err < 1e-6, "{err}");
    assert!(!trace.switches.is_empty());
}

/// Rigid loads (Lee 2018's payload-attitude loop, here on the same cascade): at the
/// solved equilibria of `box4` and `triangle3` the controller returns the equilibrium
/// thrusts to 1e-9; the allocation with lever arms makes the asked force and torque to
/// 1e-9; `box4` dropped 0.25 m onto slack cables and tilted 10 degrees is caught and
/// settled, position and attitude.
#[test]
fn rigid_loads_are_held_and_caught() {
    for name in ["box4", "triangle3"] {
        let team = Team::open(name).unwrap();
        let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
            .unwrap()
            .equilibrium;
        let mut u = vec![0.0; eq.input.len()];
        hold(&team, &eq).control(0.0, &eq.state, &mut u);
        let worst = u
            .iter()
            .zip(&eq.input)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{name}: {worst:e}");
    }
    // The wrench allocation.
    let q = [
        [0.3, 0.0, 0.95],
        [0.0, 0.3, 0.95],
        [-0.3, 0.0, 0.95],
        [0.0, -0.3, 0.95],
    ];
    let arms = [
        [0.4, 0.0, 0.1],
        [0.0, 0.25, 0.1],
        [-0.4, 0.0, 0.1],
        [0.0, -0.25, 0.1],
    ];
    let mu_ref: Vec<[f64; 3]> = q.iter().map(|v| v.map(|c| 3.0 * c)).collect();
    let (force, torque) = ([0.5, -0.3, 11.0], [0.2, -0.1, 0.05]);
    let (_, mu, ok) =
        slung::control::geometric::allocate_wrench(&mu_ref, &q, Some(&arms), force, torque, 0.2, 20.0);
    assert!(ok);
    let mut f = [0.0; 3];
    let mut m = [0.0; 3];
    for i in 0..4 {
        let c = slung::math::cross(arms[i], mu[i]);
        for j in 0..3 {
            f[j] += mu[i][j];
            m[j] += c[j];
        }
    }
    for j in 0..3 {
        assert!(
            (f[j] - force[j]).abs() < 1e-9 && (m[j] - torque[j]).abs() < 1e-9,
            "{f:?} {m:?}"
        );
    }
    // The box4 catch.
    let team = Team::open("box4").unwrap();
    let lay = team.layout();
    let eq = slung::equilibrium::find_equilibrium(&team, &Default::default())
        .unwrap()
        .equilibrium;
    let l = lay.load_error().start;
    let mut d = vec![0.0; lay.error_len()];
    d[l + 2] = 0.25;
    d[l + 3] = 10f64.to_radians();
    let mut x0 = vec![0.0; lay.state_len()];
    lay.retract(&eq.state, &d, &mut x0);
    let trace = simulate(&team, &hold(&team, &eq), &x0, &settings(10.0), None).unwrap();
    let mut e = vec![0.0; lay.error_len()];
    lay.difference(trace.final_state(), &eq.state, &mut e);
    let pos = (0..3).map(|j| e[l + j].powi(2)).sum::<f64>().sqrt();
    let att = (3..6).map(|j| e[l + j].powi(2)).sum::<f64>().sqrt();
    eprintln!(
        "box4 caught: {} switches, after 10 s {pos:.1e} m and {att:.1e} rad off",
        trace.switches.len()
    );
    assert!(pos < 1e-4 && att < 1e-3, "{pos} {att}");
    assert!(!trace.switches.is_empty());
}

/// The decoupled baseline holds every quadrotor on its place (a displaced quadrotor
/// returns at its position loop's rate) and leaves the load to the cables. With two
/// quadrotors the load hangs from a line, and nothing damps its swing about that line
/// but the cables (whose damping acts only along them): the swing stays, where the
/// cascade, which steers the load, settles it.
#[test]
fn the_decoupled_baseline_holds_the_quadrotors_and_leaves_the_load_to_the_cables() {
    use slung::control::geometric::DecoupledController;
    let decoupled = |team: &Team, eq: &Equilibrium| {
        let reference = SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap();
        DecoupledController::new(team, reference, GeometricGains::default()).unwrap()
    };
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    // At the equilibrium: its thrusts.
    let mut u = vec![0.0; lay.input_len()];
    decoupled(&team, &eq).control(0.0, &eq.state, &mut u);
    let off = u
        .iter()
        .zip(&eq.input)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(off < 1e-9, "{off}");
    // Quadrotor 0 displaced 0.2 m: back within a millimetre in 4 s (its loop's envelope,
    // exp(-0.9 * 5 * 4) = 1.5e-8, leaves the cables' pull on it to decay).
    let mut x0 = eq.state.clone();
    x0[lay.quad_position(0).start] += 0.2;
    let trace = simulate(&team, &decoupled(&team, &eq), &x0, &settings(4.0), None).unwrap();
    let last = trace.states.chunks_exact(lay.state_len()).last().unwrap();
    let quad_error = lay
        .quad_position(0)
        .map(|j| (last[j] - eq.state[j]).powi(2))
        .sum::<f64>()
        .sqrt();
    println!("decoupled: quadrotor 0 from 0.2 m to {quad_error:.2e} m in 4 s");
    assert!(quad_error < 1e-3, "{quad_error}");
    // Two quadrotors, the load pushed 0.1 m across the line between them.
    let team = Team::open("paper2").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let (p0, p1) = (lay.quad_position(0).start, lay.quad_position(1).start);
    let line = [eq.state[p1] - eq.state[p0], eq.state[p1 + 1] - eq.state[p0 + 1]];
    let across = [-line[1], line[0]];
    let k = 0.1 / (across[0].hypot(across[1]));
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start] += k * across[0];
    x0[lay.load_position().start + 1] += k * across[1];
    let swing = |c: &dyn Controller| {
        let trace = simulate(&team, c, &x0, &settings(6.0), None).unwrap();
        // The largest load error over the last second.
        trace
            .states
            .chunks_exact(lay.state_len())
            .zip(&trace.times)
            .filter(|(_, t)| **t >= 5.0)
            .map(|(x, _)| load_error(&team, x, &eq.state))
            .fold(0.0, f64::max)
    };
    let (baseline, cascade) = (swing(&decoupled(&team, &eq)), swing(&hold(&team, &eq)));
    println!(
        "paper2, load 0.1 m across the line, largest error in 5..6 s: decoupled {baseline:.2e} m, cascade {cascade:.2e} m"
    );
    assert!(baseline > 0.03, "the swing should persist: {baseline}");
    assert!(cascade < 0.1 * baseline, "{cascade} against {baseline}");
}

/// Loop gains beyond what any vehicle flies are refused by name, so a gains table cannot
/// make the closed loop so stiff that a short run takes the integrator's whole step cap.
#[test]
fn gains_beyond_any_vehicle_are_refused() {
    use slung::control::geometric::{GeometricError, MAX_DAMPING, MAX_FREQUENCY};
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let hold = slung::Reference::hold(&team, &eq).unwrap();
    let build =
        |gains: GeometricGains| GeometricController::new(&team, hold.trajectory_arc(), gains).map(|_| ());
    let fast = GeometricGains {
        attitude_frequency: 2.0 * MAX_FREQUENCY,
        ..GeometricGains::default()
    };
    assert!(matches!(
        build(fast),
        Err(GeometricError::Gain {
            field: "attitude_frequency",
            ..
        })
    ));
    let damped = GeometricGains {
        load_damping: 2.0 * MAX_DAMPING,
        ..GeometricGains::default()
    };
    assert!(matches!(
        build(damped),
        Err(GeometricError::Gain {
            field: "load_damping",
            ..
        })
    ));
    let at_limit = GeometricGains {
        yaw_frequency: MAX_FREQUENCY,
        quad_damping: MAX_DAMPING,
        ..GeometricGains::default()
    };
    assert_eq!(build(at_limit), Ok(()));
}

/// Gains files: the keys given are read, the absent ones taken from the base (the
/// defaults, or the loop's); the loop's gains scale every frequency of the defaults by
/// one factor, `0.5 / τ / 25` with `τ = 1 / (2 rate) + T_motor` for the law that
/// predicts across the latency (the default) and `τ = latency + 1 / (2 rate) + T_motor`
/// for the one that does not, and keep their damping ratios and tensions.
#[test]
fn gains_files_and_the_loops_gains() {
    let text = "[geometric]\nload_frequency = 1.5\nyaw_frequency = 3.0\nmin_tension = 0.1\n";
    let g = GeometricGains::parse(text).unwrap();
    let d = GeometricGains::default();
    assert_eq!(
        (g.load_frequency, g.yaw_frequency, g.min_tension),
        (1.5, 3.0, 0.1)
    );
    assert_eq!(
        (g.quad_frequency, g.attitude_frequency),
        (d.quad_frequency, d.attitude_frequency)
    );
    let base = GeometricGains::for_loop(Some(100.0), 0.01, Some(0.02), true);
    let over = GeometricGains::parse_over(text, base).unwrap();
    assert_eq!((over.load_frequency, over.yaw_frequency), (1.5, 3.0));
    assert_eq!(over.attitude_frequency, base.attitude_frequency);
    assert!(GeometricGains::parse("[geometric]\nload_freq = 1.0\n").is_err());
    let unpredicted = GeometricGains::for_loop(Some(100.0), 0.01, Some(0.02), false);
    for (gains, tau, predict) in [(base, 0.025, true), (unpredicted, 0.035, false)] {
        let scale = 0.5 / tau / d.attitude_frequency;
        for (got, default) in [
            (gains.load_frequency, d.load_frequency),
            (gains.quad_frequency, d.quad_frequency),
            (gains.attitude_frequency, d.attitude_frequency),
            (gains.yaw_frequency, d.yaw_frequency),
        ] {
            assert!(
                (got - default * scale).abs() < 1e-12,
                "{got} vs {}",
                default * scale
            );
        }
        assert_eq!(
            (
                gains.load_damping,
                gains.quad_damping,
                gains.attitude_damping,
                gains.min_tension,
                gains.predict
            ),
            (
                d.load_damping,
                d.quad_damping,
                d.attitude_damping,
                d.min_tension,
                predict
            )
        );
    }
    // A file without prediction takes the absent keys from the loop's gains without it.
    let file =
        GeometricGains::parse_for_loop("[geometric]\npredict = false\n", Some(100.0), 0.01, Some(0.02));
    assert_eq!(file.unwrap(), unpredicted);
    let file = GeometricGains::parse_for_loop(text, Some(100.0), 0.01, Some(0.02));
    assert_eq!(file.unwrap(), over);
    // A loop fast enough keeps the defaults; no rate and no lag too.
    assert_eq!(GeometricGains::for_loop(Some(200.0), 0.005, None, true), d);
    assert_eq!(
        GeometricGains::for_loop(Some(200.0), 0.005, None, false).attitude_frequency,
        25.0
    );
    assert_eq!(GeometricGains::for_loop(None, 0.0, None, true), d);
}

/// The geometric cascade as the registry designs it for `flight`, flown from `x0`.
fn fly_designed(
    team: &Team,
    eq: &Equilibrium,
    flight: &slung::flight::Flight,
    gains: Option<GeometricGains>,
    x0: &[f64],
    t_final: f64,
) -> slung::sim::Trace {
    let reference = slung::Reference::hold(team, eq).unwrap();
    let design_settings = slung::DesignSettings {
        flight: Some(flight.clone()),
        gains,
        ..slung::DesignSettings::default()
    };
    let design = slung::registry::design(
        slung::ControllerKind::Geometric,
        team,
        &reference,
        &design_settings,
    )
    .unwrap();
    let c = design.build();
    slung::flight::fly(team, &c, x0, &settings(t_final), flight, None).unwrap()
}

/// The largest load error over the last `hold` seconds of a trace (m).
fn held_error(team: &Team, eq: &Equilibrium, trace: &slung::sim::Trace, hold: f64) -> f64 {
    let end = trace.times[trace.len() - 1];
    (0..trace.len())
        .filter(|&k| trace.times[k] >= end - hold - 1e-9)
        .map(|k| load_error(team, trace.state(k), &eq.state))
        .fold(0.0, f64::max)
}

/// The cascade's gains for the loop (`GeometricGains::for_loop`, what the registry
/// gives under flight conditions) settle the Fig. 4 catch from slack cables in three
/// loops: the lab file (200 Hz, 5 ms, noise, 20 ms motors), the outdoor file without
/// its wind (100 Hz, 10 ms, noise, 20 ms motors) and 50 Hz alone: the load within 2 cm
/// of its equilibrium at every sample of the last 2 s of 10 s, in each of 4 seeds.
#[test]
fn the_loops_gains_settle_the_catch_in_three_loops() {
    use slung::flight::Flight;
    use slung::model::FlightFile;
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let lab = Flight::new(
        &FlightFile::parse(include_str!("../../../../scenarios/flight/lab.toml")).unwrap(),
        &team,
    )
    .unwrap();
    let mut still = Flight::new(
        &FlightFile::parse(include_str!("../../../../scenarios/flight/outdoor.toml")).unwrap(),
        &team,
    )
    .unwrap();
    still.wind = slung::flight::Wind::default();
    let at_50 = Flight {
        control_rate: Some(50.0),
        ..Flight::default()
    };
    let mut x0 = eq.state.clone();
    x0[team.layout().load_position().start + 2] += 0.3;
    for (name, f) in [("lab", lab), ("outdoor without wind", still), ("50 Hz", at_50)] {
        let worst = (0..4)
            .map(|seed| {
                let f = Flight { seed, ..f.clone() };
                held_error(&team, &eq, &fly_designed(&team, &eq, &f, None, &x0, 10.0), 2.0)
            })
            .fold(0.0, f64::max);
        println!("{name}: worst load error over the last 2 s {worst:.2e} m");
        assert!(worst < 0.02, "{name}: {worst}");
    }
}

/// The load's distance from the equilibrium after `t_final` of holding it in `flight`
/// with `gains` (m).
fn final_error(
    team: &Team,
    eq: &Equilibrium,
    flight: &slung::flight::Flight,
    gains: GeometricGains,
    t_final: f64,
) -> f64 {
    let trace = fly_designed(team, eq, flight, Some(gains), &eq.state, t_final);
    load_error(team, trace.final_state(), &eq.state)
}

/// The outdoor loop (100 Hz, 10 ms, 20 ms motors) in the outdoor file's mean wind and
/// drag, without its gusts or noise.
fn steady_wind() -> slung::flight::Flight {
    use slung::flight::{Flight, Wind};
    Flight {
        control_rate: Some(100.0),
        latency: 0.01,
        motor_time_constant: Some(0.02),
        wind: Wind {
            mean: [3.0, 0.0, 0.0],
            quadrotor_drag: 0.02,
            load_drag: 0.015,
            ..Wind::default()
        },
        ..Flight::default()
    }
}

/// Integral action on the load (`load_integral`) in a sampled loop takes up a steady
/// wind: 100 Hz, 10 ms, 20 ms motors, the outdoor file's mean wind and drag without
/// gusts or noise. The loop's gains alone leave the load about 10 cm downwind after
/// 20 s (a proportional law against a steady push); with `load_integral = 0.3` it ends
/// within 1 mm (7e-6 m measured). The loop check calls the loop
/// with the integral stable, and without a control rate the registry refuses it.
#[test]
fn integral_action_takes_up_a_steady_wind() {
    use slung::flight::{Flight, Wind};
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let f = steady_wind();
    let base = GeometricGains::for_loop(f.control_rate, f.latency, f.motor_time_constant, true);
    let with = GeometricGains {
        load_integral: 0.3,
        ..base
    };
    let off = |g: GeometricGains| final_error(&team, &eq, &f, g, 20.0);
    let (without, integral) = (off(base), off(with));
    println!(
        "steady wind: load {without:.3e} m off with the loop's gains, {integral:.2e} m with the integral"
    );
    assert!(without > 0.05, "{without}");
    assert!(integral < 1e-3, "{integral}");
    let settings = slung::DesignSettings {
        flight: Some(Flight {
            wind: Wind::default(),
            ..f.clone()
        }),
        gains: Some(with),
        ..slung::DesignSettings::default()
    };
    let check =
        slung::loopcheck::check_loop(slung::ControllerKind::Geometric, &team, &eq, &settings, false).unwrap();
    assert!(check.stable, "{}", check.spectral_radius);
    let reference = slung::Reference::hold(&team, &eq).unwrap();
    let ideal = slung::DesignSettings {
        gains: Some(with),
        ..slung::DesignSettings::default()
    };
    let refused = slung::registry::design(slung::ControllerKind::Geometric, &team, &reference, &ideal);
    assert!(
        refused.is_err_and(|e| e.to_string().contains("control_rate")),
        "the integral without a control rate"
    );
}

/// The disturbance observer takes up a steady wind without any integral: its estimate's
/// fixed point is the acceleration the model misses, which the load's and each
/// quadrotor's force then cancel, so the load ends where the reference is (to the
/// prediction's RK4 error) where the loop's gains alone leave it 0.1 m downwind. The
/// loop check counts the observer's own modes: about `T / (T + h)` per period (exactly
/// that for bodies on no cables; a cable's stretch takes back a part `(w h)^2 / 6` of a
/// push over one period); a slow one's are the loop's least stable, along a plan too. Without
/// a control rate the observer is refused.
#[test]
fn the_observer_cancels_a_steady_wind_and_its_modes_are_checked() {
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let f = steady_wind();
    let base = GeometricGains::for_loop(f.control_rate, f.latency, f.motor_time_constant, true);
    let td = 0.1;
    let with = GeometricGains {
        observer: Some(td),
        ..base
    };
    let off = |g: GeometricGains| final_error(&team, &eq, &f, g, 20.0);
    let (without, observed) = (off(base), off(with));
    println!(
        "steady wind: load {without:.3e} m off with the loop's gains, {observed:.2e} m with the observer"
    );
    assert!(without > 0.05, "{without}");
    assert!(observed < 1e-8, "{observed}");
    let settings = slung::DesignSettings {
        flight: Some(f.clone()),
        gains: Some(with),
        ..slung::DesignSettings::default()
    };
    let check =
        slung::loopcheck::check_loop(slung::ControllerKind::Geometric, &team, &eq, &settings, false).unwrap();
    let rho = check.observer_radius.expect("the observer's modes");
    let h = 0.01;
    println!("observer radius {rho:.6}, uncoupled {:.6}", td / (td + h));
    // Over one period a body's velocity takes `h d (1 - w^2 h^2 / 6)` of a constant push
    // `d`, its cable's stretch (`w`) pulling back: the radius is `1 - a (1 - w^2 h^2 / 6)`,
    // `a = h / (td + h)`, for the fastest such `w`, that of the light load on its stiff
    // cables, between 20 and 50 rad/s for paper3.
    let a = h / (td + h);
    let w = ((rho - (1.0 - a)) / a * 6.0).sqrt() / h;
    println!("the observer's coupling: {w:.1} rad/s");
    assert!((20.0..50.0).contains(&w), "{rho}: {w} rad/s");
    assert!(
        check.stable && check.spectral_radius >= rho,
        "{}",
        check.spectral_radius
    );
    let reference = slung::Reference::hold(&team, &eq).unwrap();
    // A slow observer's modes are the least stable, at an equilibrium and along a plan
    // (here the hold itself) alike.
    let slow = slung::DesignSettings {
        gains: Some(GeometricGains {
            observer: Some(10.0),
            ..base
        }),
        ..settings.clone()
    };
    let check =
        slung::loopcheck::check_loop(slung::ControllerKind::Geometric, &team, &eq, &slow, false).unwrap();
    assert_eq!(Some(check.spectral_radius), check.observer_radius);
    assert!(check.spectral_radius > 0.999, "{}", check.spectral_radius);
    let knots =
        slung::loopcheck::check_plan(slung::ControllerKind::Geometric, &team, &reference, &slow, 2).unwrap();
    for k in &knots {
        assert!(
            (k.spectral_radius - check.spectral_radius).abs() < 1e-12,
            "{}",
            k.spectral_radius
        );
    }
    let ideal = slung::DesignSettings {
        gains: Some(with),
        ..slung::DesignSettings::default()
    };
    let refused = slung::registry::design(slung::ControllerKind::Geometric, &team, &reference, &ideal);
    assert!(
        refused.is_err_and(|e| e.to_string().contains("control_rate")),
        "the observer without a control rate"
    );
    let bad = GeometricGains::parse("[geometric]\nobserver = -0.1\n").unwrap();
    let e = GeometricController::new(
        &team,
        SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap(),
        bad,
    )
    .unwrap_err();
    assert!(e.to_string().contains("observer"), "{e}");
}

/// The observer models the commands as the rotors fly them, within their limits: in calm
/// air, a catch of a load 1 m off that holds rotors at their limits a quarter of the
/// time leaves 3e-2 m/s^2 estimated after 1 s (the hybrid model's RK4 prediction across
/// the cables' switches), where modelling the unsaturated commands reads the limits as a
/// push of 1.8 m/s^2.
#[test]
fn the_observer_models_saturated_rotors() {
    use slung::flight::Flight;
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let f = Flight {
        control_rate: Some(100.0),
        latency: 0.01,
        motor_time_constant: Some(0.02),
        ..Flight::default()
    };
    let gains = GeometricGains {
        observer: Some(0.1),
        ..GeometricGains::for_loop(f.control_rate, f.latency, f.motor_time_constant, true)
    };
    let c = GeometricController::new(
        &team,
        SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap(),
        gains,
    )
    .unwrap()
    .in_loop(f.latency, f.motor_time_constant)
    .unwrap();
    let mut x0 = eq.state.clone();
    x0[team.layout().load_position().start] += 1.0;
    let trace = slung::flight::fly(&team, &c, &x0, &settings(1.0), &f, None).unwrap();
    assert!(trace.stats.saturated_fraction > 0.0, "no rotor reached a limit");
    let d = c.disturbance().unwrap();
    let worst = d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    println!(
        "saturated {:.3}, the estimate after 1 s: {worst:.2e} m/s^2",
        trace.stats.saturated_fraction
    );
    assert!(worst < 0.1, "{d:?}");
}

/// Which bound a cable's tension sits on in an allocation.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Side {
    Free,
    Floor,
    Ceiling,
}

/// The allocation's program solved by enumerating its active sets: for every
/// assignment of each cable to free, floor or ceiling, the equality-constrained
/// least-squares problem's KKT system (`2 (mu_i - ref_i) + A_i^T y + nu_i q_i = 0`, the
/// wrench rows, the active tensions) solved by LU; of the assignments whose free
/// tensions are within bounds, the least cost is the optimum (the program is strictly
/// convex). Returns the forces and the sides.
fn enumerated_allocation(
    reference: &[[f64; 3]],
    q: &[[f64; 3]],
    arms: Option<&[[f64; 3]]>,
    target: &[f64],
    t_min: f64,
    t_max: f64,
) -> (Vec<[f64; 3]>, Vec<Side>) {
    use faer::linalg::solvers::Solve;
    let n = reference.len();
    let dim = target.len();
    let mut best: Option<(f64, Vec<[f64; 3]>, Vec<Side>)> = None;
    for code in 0..3usize.pow(n as u32) {
        let sides: Vec<Side> = (0..n)
            .map(|i| match (code / 3usize.pow(i as u32)) % 3 {
                0 => Side::Free,
                1 => Side::Floor,
                _ => Side::Ceiling,
            })
            .collect();
        let active: Vec<usize> = (0..n).filter(|&i| sides[i] != Side::Free).collect();
        let size = 3 * n + dim + active.len();
        let mut k = faer::Mat::<f64>::zeros(size, size);
        let mut rhs = faer::Mat::<f64>::zeros(size, 1);
        for i in 0..n {
            for j in 0..3 {
                k[(3 * i + j, 3 * i + j)] = 2.0;
                rhs[(3 * i + j, 0)] = 2.0 * reference[i][j];
            }
            // The wrench rows: force (identity), torque (p_i x mu_i).
            for j in 0..3 {
                let mut e = [0.0; 3];
                e[j] = 1.0;
                let mut col = e.to_vec();
                if let Some(p) = arms {
                    col.extend(slung::math::cross(p[i], e));
                }
                for (r, v) in col.iter().enumerate() {
                    k[(3 * n + r, 3 * i + j)] = *v;
                    k[(3 * i + j, 3 * n + r)] = *v;
                }
            }
        }
        for r in 0..dim {
            rhs[(3 * n + r, 0)] = target[r];
        }
        for (a, &i) in active.iter().enumerate() {
            let row = 3 * n + dim + a;
            for j in 0..3 {
                k[(row, 3 * i + j)] = q[i][j];
                k[(3 * i + j, row)] = q[i][j];
            }
            rhs[(row, 0)] = if sides[i] == Side::Floor { t_min } else { t_max };
        }
        let z = k.partial_piv_lu().solve(&rhs);
        let mu: Vec<[f64; 3]> = (0..n)
            .map(|i| std::array::from_fn(|j| z[(3 * i + j, 0)]))
            .collect();
        if !mu.iter().flatten().all(|v| v.is_finite()) {
            continue;
        }
        let feasible = (0..n).all(|i| {
            let t: f64 = (0..3).map(|j| mu[i][j] * q[i][j]).sum();
            sides[i] != Side::Free || (t >= t_min - 1e-12 && t <= t_max + 1e-12)
        });
        let cost: f64 = (0..n)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| (mu[i][j] - reference[i][j]).powi(2))
            .sum();
        if feasible && best.as_ref().is_none_or(|b| cost < b.0 - 1e-12) {
            best = Some((cost, mu, sides));
        }
    }
    let (_, mu, sides) = best.expect("a feasible active set");
    (mu, sides)
}

/// The allocations' active sets from both sides, against the enumeration above: with
/// no bound active, one cable at its floor, one at its ceiling, a floor and a ceiling
/// together, a force swept so that cable 0 leaves its floor and reaches its ceiling, and
/// 400 seeded programs (three cables' forces, four cables' wrenches about lever arms,
/// random directions in the upper half-space, tensions and bounds). Both solve small,
/// well-conditioned linear systems, so the forces agree to 1e-12 N (7e-15 measured) and the enumeration's
/// sides are the active set's.
#[test]
fn the_allocations_active_sets_match_an_enumeration() {
    use slung::control::geometric::allocate_wrench;
    let unit = |v: [f64; 3]| {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        v.map(|c| c / n)
    };
    let q = [[0.5, 0.0, 0.866], [-0.25, 0.433, 0.866], [-0.25, -0.433, 0.866]].map(unit);
    let mu_ref: Vec<[f64; 3]> = q.iter().map(|v| v.map(|c| 1.9 * c)).collect();
    let tension = |mu: &[[f64; 3]], q: &[[f64; 3]], i: usize| (0..3).map(|j| mu[i][j] * q[i][j]).sum::<f64>();
    let worst = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
    };
    use Side::{Ceiling, Floor, Free};
    for (force, t_min, t_max, expect) in [
        ([0.3, -0.2, 5.0], 0.2, 10.0, [Free, Free, Free]),
        ([-12.0, 0.0, 4.9], 0.2, 10.0, [Floor, Free, Free]),
        ([16.0, 0.0, 6.0], 0.2, 4.0, [Ceiling, Free, Free]),
        ([12.0, 12.0, 4.9], 1.0, 3.0, [Ceiling, Free, Floor]),
    ] {
        let (_, mu, ok) = allocate_forces(&mu_ref, &q, force, t_min, t_max);
        let (want, sides) = enumerated_allocation(&mu_ref, &q, None, &force, t_min, t_max);
        let d = worst(&mu, &want);
        println!("force {force:?}, tensions in [{t_min}, {t_max}] N: {sides:?}, forces within {d:.1e} N");
        assert!(ok);
        assert_eq!(sides, expect, "{force:?}");
        assert!(d < 1e-12, "{force:?}: {d:e}");
        for (i, side) in sides.iter().enumerate() {
            let bound = match side {
                Floor => t_min,
                Ceiling => t_max,
                Free => continue,
            };
            assert!((tension(&mu, &q, i) - bound).abs() < 1e-12, "{force:?} cable {i}");
        }
    }
    // A force swept along x: cable 0's floor turns active, then inactive again.
    let mut seen = Vec::new();
    for s in 0..=60 {
        let force = [-15.0 + 0.5 * s as f64, 0.0, 4.9];
        let (_, mu, _) = allocate_forces(&mu_ref, &q, force, 0.2, 4.0);
        let (want, sides) = enumerated_allocation(&mu_ref, &q, None, &force, 0.2, 4.0);
        assert!(worst(&mu, &want) < 1e-12, "{force:?}");
        if seen.last() != Some(&sides[0]) {
            seen.push(sides[0]);
        }
    }
    println!("swept along x, cable 0: {seen:?}");
    assert_eq!(seen, [Floor, Free, Ceiling]);

    // Four cables about lever arms (the 18124th of a larger seeded set), where the
    // active set takes a bound whose multiplier later turns to the wrong sign, and drops
    // it again.
    let q = [
        [0.3929644778407335, -0.1975551934348455, 0.8980817694966757],
        [-0.18209039922801717, 0.49455204750284276, 0.8498596112416024],
        [-0.4861510782095656, 0.2072090687279075, 0.8489531971743731],
        [0.14964731364950273, -0.4901740014626169, 0.8586822053633195],
    ];
    let mu_ref = [
        [0.5679706471460821, -0.3960815083100614, 2.54625629892077],
        [-0.4087221044226878, 0.9586359561959874, 1.5513869279189305],
        [-0.7883866215067584, 0.2848133155361414, 0.9126534037222674],
        [0.3634182406839964, -0.8718150828648481, 1.634126902858272],
    ];
    let arms = [
        [0.4, 0.0, 0.050194922197176986],
        [0.0, 0.3, 0.0676735260988787],
        [-0.4, 0.0, 0.0882684775927093],
        [0.0, -0.3, 0.09726894496071335],
    ];
    let (force, torque) = (
        [6.241312271688212, 8.851378257950028, 2.181044203513364],
        [0.7609460408623314, 0.27638449559435085, 0.44508041252084385],
    );
    let (t_min, t_max) = (0.9327926589556261, 3.958116699911225);
    let (_, mu, ok) = allocate_wrench(&mu_ref, &q, Some(&arms), force, torque, t_min, t_max);
    let target = [force, torque].concat();
    let (want, sides) = enumerated_allocation(&mu_ref, &q, Some(&arms), &target, t_min, t_max);
    println!(
        "a bound dropped again: {sides:?}, forces within {:.1e} N",
        worst(&mu, &want)
    );
    assert!(ok && worst(&mu, &want) < 1e-12);

    let mut rng = slung::math::SplitMix64(33);
    let mut counts = [0usize; 3];
    let mut largest = 0.0f64;
    for case in 0..400 {
        let rigid = case % 2 == 1;
        let n = if rigid { 4 } else { 3 };
        let mut g = || rng.symmetric();
        let q: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * (i as f64 + 0.3 * g()) / n as f64;
                unit([0.6 * a.cos(), 0.6 * a.sin(), 1.0 + 0.3 * g()])
            })
            .collect();
        let mu_ref: Vec<[f64; 3]> = q.iter().map(|v| v.map(|c| (2.0 + g()) * c)).collect();
        let arms: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                [0.4 * a.cos(), 0.3 * a.sin(), 0.1 + 0.05 * g()]
            })
            .collect();
        let force = [4.0 * g(), 4.0 * g(), 6.0 + 3.0 * g()];
        let torque = [0.5 * g(), 0.5 * g(), 0.2 * g()];
        let (t_min, t_max) = (0.2 + 0.5 * (g() + 1.0), 2.5 + 1.5 * (g() + 1.0));
        let (target, arms) = if rigid {
            ([force, torque].concat(), Some(arms.as_slice()))
        } else {
            (force.to_vec(), None)
        };
        let (_, mu, ok) = allocate_wrench(&mu_ref, &q, arms, force, torque, t_min, t_max);
        let (want, sides) = enumerated_allocation(&mu_ref, &q, arms, &target, t_min, t_max);
        assert!(ok, "case {case}");
        let d = worst(&mu, &want);
        largest = largest.max(d);
        assert!(d < 1e-12, "case {case}: {d:e}, {sides:?}");
        for s in sides {
            counts[s as usize] += 1;
        }
    }
    println!(
        "400 seeded allocations: within {largest:.1e} N of the enumeration; tensions free {}, at the floor {}, at the ceiling {}",
        counts[0], counts[1], counts[2]
    );
    assert!(counts.iter().all(|&c| c > 50), "{counts:?}");
}
