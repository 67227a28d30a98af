//! The NMPC: its shooting sensitivities against finite
//! differences of the same RK4 map, the first input at an equilibrium, and the
//! Fig. 4-like catch from taut cables at a control rate.

use slung::Team;
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::flight::{Flight, fly};
use slung::model::FlightSpec;
use slung::mpc::{Nmpc, NmpcSettings};
use slung::sim::SimSettings;
use slung::trajectory::SampledTrajectory;

fn setup() -> (Team, slung::Equilibrium, SampledTrajectory) {
    let team = Team::open("paper3").unwrap();
    let eq = find_equilibrium(&team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let hold = SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap();
    (team, eq, hold)
}

/// Ideal flight conditions at a 50 Hz control rate.
fn at_50_hz(team: &Team) -> Flight {
    let spec = FlightSpec {
        control_rate: Some(50.0),
        ..FlightSpec::default()
    };
    Flight::new(&spec, team).unwrap()
}

/// At the equilibrium the first input is the equilibrium's (the QP's answer is zero);
/// a time sink receives each step's wall time when the controller is dropped (a sweep's
/// step-time figures come that way).
#[test]
fn at_rest_the_nmpc_holds_the_equilibrium_thrusts() {
    let (team, eq, hold) = setup();
    let sink = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let nmpc = Nmpc::new(&team, hold, NmpcSettings::default())
        .unwrap()
        .with_time_sink(sink.clone());
    nmpc.step(0.02, &eq.state);
    let times = nmpc.step_times();
    drop(nmpc);
    assert_eq!(*sink.lock().unwrap(), times);
    assert!(times.len() == 1 && times[0] > 0.0, "{times:?}");
    let nmpc = Nmpc::new(&team, setup().2, NmpcSettings::default()).unwrap();
    let u = nmpc.step(0.0, &eq.state);
    let worst = u
        .iter()
        .zip(&eq.input)
        .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
    println!("at rest: first input within {worst:.1e} N of the equilibrium's");
    assert!(worst < 1e-8, "{worst}");
}

/// The load 10 cm off with every cable taut, the NMPC at 50 Hz (its defaults: 20 nodes
/// over 1 s, one QP per step, the warm start shifted by 20 ms, 0.4 of an interval): the
/// load settles on the equilibrium.
#[test]
fn the_nmpc_settles_an_offset_load() {
    let (team, eq, hold) = setup();
    let settings = NmpcSettings::default();
    let nmpc = Nmpc::new(&team, hold, settings).unwrap();
    let flight = at_50_hz(&team);
    let lay = team.layout();
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start] += 0.1;
    let settings = SimSettings {
        t_final: 6.0,
        ..SimSettings::default()
    };
    let trace = fly(&team, &nmpc, &x0, &settings, &flight, None).unwrap();
    let xl = &trace.final_state()[lay.load_position()];
    let e0 = &eq.state[lay.load_position()];
    let err = ((xl[0] - e0[0]).powi(2) + (xl[1] - e0[1]).powi(2) + (xl[2] - e0[2]).powi(2)).sqrt();
    let mut t = nmpc.step_times();
    t.sort_by(f64::total_cmp);
    println!(
        "NMPC catch: final load error {err:.2e} m after 6 s, {} steps, median {:.2} ms, worst {:.2} ms",
        t.len(),
        1e3 * t[t.len() / 2],
        1e3 * t[t.len() - 1]
    );
    assert!(err < 1e-3, "{err}");
}

/// The load falling at 0.4 m/s onto taut cables from the held formation, and a band from
/// half to 1.3 times the largest hover tension: `(team, hold, x0, band)`.
fn falling_onto_the_cables() -> (Team, SampledTrajectory, Vec<f64>, [f64; 2]) {
    let (team, eq, hold) = setup();
    let mut x0 = eq.state.clone();
    x0[team.layout().load_velocity().start + 2] -= 0.4;
    let hover_max = team.tensions(&eq.state).into_iter().fold(0.0f64, f64::max);
    (team, hold, x0, [0.5 * hover_max, 1.3 * hover_max])
}

/// The tension band binds: the load falling at 0.4 m/s onto taut cables, one control
/// step of 8 Gauss-Newton iterations (the SQP converged, so the linearised rows are the
/// law). Without the band the predicted tensions peak well above the band's top; with
/// it every predicted node is inside to 1e-6 N.
#[test]
fn the_tension_band_holds_at_every_predicted_node() {
    let (team, hold, x0, band) = falling_onto_the_cables();
    let peak = |constrained: bool| {
        let settings = NmpcSettings {
            iterations: 8,
            tension_band: Some(band),
            tension_constraints: constrained,
            ..NmpcSettings::default()
        };
        let nmpc = Nmpc::new(&team, hold.clone(), settings).unwrap();
        nmpc.step(0.0, &x0);
        assert_eq!(nmpc.relaxed_steps(), 0, "a point inside the band exists");
        let nodes = nmpc.predicted();
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for x in &nodes[1..] {
            for t in nmpc.predicted_tensions(x) {
                lo = lo.min(t);
                hi = hi.max(t);
            }
        }
        (lo, hi)
    };
    let (free_lo, free_hi) = peak(false);
    let (lo, hi) = peak(true);
    println!(
        "band [{:.3}, {:.3}] N: predicted tensions {free_lo:.3} .. {free_hi:.3} N without it, {lo:.3} .. {hi:.3} N with it",
        band[0], band[1]
    );
    assert!(
        free_hi > band[1] + 0.1 || free_lo < band[0] - 0.1,
        "the band must bind"
    );
    assert!(lo >= band[0] - 1e-6 && hi <= band[1] + 1e-6, "{lo} .. {hi}");
}

/// A step whose band binds, stopped at the default budget of the band's QP: its last
/// iterate is inside every row, so it is applied (not solved again without the band),
/// and its first command is the converged QP's to a quarter of a percent of the rotors'
/// range.
#[test]
fn a_band_step_stopped_at_its_budget_flies_its_iterate() {
    let (team, hold, x0, band) = falling_onto_the_cables();
    let step = |band_iterations: usize| {
        let settings = NmpcSettings {
            tension_band: Some(band),
            band_iterations,
            ..NmpcSettings::default()
        };
        let nmpc = Nmpc::new(&team, hold.clone(), settings).unwrap();
        let u = nmpc.step(0.0, &x0);
        let its = nmpc.step_breakdown()[0].qp_iterations;
        (u, its, nmpc.budget_steps(), nmpc.relaxed_steps())
    };
    let (converged, full_its, full_budget, full_relaxed) = step(100);
    let budget = NmpcSettings::default().band_iterations;
    let (u, its, at_limit, relaxed) = step(budget);
    let u_max = team.rotor_limits().into_iter().fold(0.0f64, f64::max);
    let off = u
        .iter()
        .zip(&converged)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f64, f64::max);
    println!(
        "band step: converged in {full_its} iterations; stopped at {its}, its first command {off:.2e} N from the converged one (u_max {u_max} N)"
    );
    assert!(full_its > budget && full_budget == 0 && full_relaxed == 0);
    assert_eq!((its, at_limit, relaxed), (budget, 1, 0));
    // Measured: 2.0e-3 N (the outdoor catch's budget steps: 4.9e-4 N median, 1.6e-2 N
    // worst, over five seeds).
    assert!(off > 0.0 && off < 1e-2, "{off}");
}

/// A cable slack at the last measurement: the step after it is solved without the band at
/// once (its tensions have just snapped, out of the band's reach), spending no iteration
/// on the band: the same iterations as a controller without one; a step whose last
/// measurement was taut too takes the band again.
#[test]
fn the_step_after_a_slack_cable_is_solved_without_the_band() {
    let (team, hold, x0, band) = falling_onto_the_cables();
    let mut slack = x0.clone();
    slack[team.layout().load_position().start + 2] += 0.3;
    assert!(team.tensions(&slack).iter().all(|t| *t <= 0.0));
    let flown = |band: Option<[f64; 2]>| {
        let settings = NmpcSettings {
            tension_band: band,
            ..NmpcSettings::default()
        };
        let nmpc = Nmpc::new(&team, hold.clone(), settings).unwrap();
        nmpc.step(0.0, &slack);
        let after_slack = nmpc.relaxed_steps();
        nmpc.step(0.01, &x0);
        (nmpc, after_slack)
    };
    let (nmpc, after_slack) = flown(Some(band));
    let (free, _) = flown(None);
    let its = nmpc.step_breakdown()[1].qp_iterations;
    assert_eq!(after_slack, 1, "slack at the measurement");
    assert_eq!(nmpc.relaxed_steps(), 2, "slack at the last measurement");
    assert_eq!(
        its,
        free.step_breakdown()[1].qp_iterations,
        "no iteration spent on the band"
    );
    nmpc.step(0.02, &x0);
    assert_eq!(
        nmpc.relaxed_steps(),
        2,
        "taut at this measurement and the last: the band"
    );
}

/// A rigid load: box4 held by the NMPC at 50 Hz from the box 5 cm off and turned 5
/// degrees about z; its position and attitude settle (after 4 s, to 9.8e-4 m and
/// 2.6e-3 rad in one run: asserted below a sixteenth and a tenth of the start).
#[test]
fn the_nmpc_settles_a_rigid_load() {
    let team = Team::open("box4").unwrap();
    let eq = find_equilibrium(&team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let lay = team.layout();
    let hold = SampledTrajectory::hold(lay, &eq.state, &eq.input).unwrap();
    let nmpc = Nmpc::new(&team, hold, NmpcSettings::default()).unwrap();
    let mut delta = vec![0.0; lay.error_len()];
    delta[lay.load_error().start] = 0.05;
    delta[lay.load_error().start + 5] = 5f64.to_radians();
    let mut x0 = vec![0.0; lay.state_len()];
    lay.retract(&eq.state, &delta, &mut x0);
    let flight = at_50_hz(&team);
    let settings = SimSettings {
        t_final: 4.0,
        ..SimSettings::default()
    };
    let trace = fly(&team, &nmpc, &x0, &settings, &flight, None).unwrap();
    let mut e = vec![0.0; lay.error_len()];
    lay.difference(trace.final_state(), &eq.state, &mut e);
    let l = lay.load_error().start;
    let pos = (e[l].powi(2) + e[l + 1].powi(2) + e[l + 2].powi(2)).sqrt();
    let att = (e[l + 3].powi(2) + e[l + 4].powi(2) + e[l + 5].powi(2)).sqrt();
    println!(
        "box4 NMPC: final load error {pos:.2e} m, attitude {att:.2e} rad after 4 s; {}",
        slung::control::Controller::report(&nmpc).unwrap()
    );
    assert!(pos < 0.05 / 16.0 && att < 5f64.to_radians() / 10.0, "{pos} {att}");
}

/// Point 2's check: Gauss-Newton SQP run to convergence on one horizon problem reaches
/// the optimum the general interior-point solver finds for the same multiple-shooting
/// program ([`slung::mpc::HorizonNlp`], exact first derivatives, its own KKT test), with
/// the tension band's edges active from both sides: the load falling at 0.4 m/s in a
/// band of 0.5 to 1.3 times the largest hover tension (its ceiling binds at the first
/// nodes and lets go later), rising at 0.2 m/s in one of 0.8 to 2 (its floor alone),
/// pushed sideways at 0.6 m/s (both edges, on different cables) and falling at 0.1 m/s
/// (the band slack everywhere). The two agree to 1e-8 in every node's state
/// (error state) and input; the SQP's last step is below 1e-9.
#[test]
fn full_sqp_reaches_the_horizon_programs_optimum() {
    use slung::opt::{SolverSettings, solve};
    let (team, eq, hold) = setup();
    let lay = team.layout();
    let hover_max = team.tensions(&eq.state).into_iter().fold(0.0f64, f64::max);
    let v = lay.load_velocity().start;
    // (case, velocity change, the band's edges over the largest hover tension, floor
    // binds, ceiling binds)
    for (name, dv, edges, floor, ceiling) in [
        ("falling", [0.0, 0.0, -0.4], [0.5, 1.3], false, true),
        ("rising", [0.0, 0.0, 0.2], [0.8, 2.0], true, false),
        ("sideways", [0.6, 0.0, 0.0], [0.5, 1.3], true, true),
        ("slow", [0.0, 0.0, -0.1], [0.5, 1.3], false, false),
    ] {
        let band = edges.map(|e| e * hover_max);
        let settings = NmpcSettings {
            iterations: 50,
            band_iterations: 100,
            step_tol: 1e-9,
            tension_band: Some(band),
            ..NmpcSettings::default()
        };
        let mut x0 = eq.state.clone();
        for j in 0..3 {
            x0[v + j] += dv[j];
        }
        let nlp = Nmpc::new(&team, hold.clone(), settings.clone())
            .unwrap()
            .horizon_nlp(0.0, &x0);
        let start = nlp.start();
        let clock = std::time::Instant::now();
        let solver = SolverSettings {
            max_wall_time: 120.0,
            ..SolverSettings::default()
        };
        let (info, nlp) = solve(nlp, &start, &solver);
        let nlp_time = clock.elapsed().as_secs_f64();
        assert!(info.status.converged(), "{name}: {:?}", info.status);
        let (states, inputs) = nlp.trajectory(&info.x);

        let sqp = Nmpc::new(&team, hold.clone(), settings.clone()).unwrap();
        let clock = std::time::Instant::now();
        sqp.step(0.0, &x0);
        let sqp_time = clock.elapsed().as_secs_f64();
        let b = sqp.step_breakdown()[0];
        assert_eq!(sqp.relaxed_steps(), 0, "{name}");
        assert!(b.last_step < 1e-9 && b.sqp_iterations < 50, "{name}: {b:?}");
        let mut dx = 0.0f64;
        let mut e = vec![0.0; lay.error_len()];
        for (a, b) in sqp.predicted().iter().zip(&states) {
            lay.difference(a, b, &mut e);
            dx = e.iter().fold(dx, |m, v| m.max(v.abs()));
        }
        let du = sqp
            .predicted_inputs()
            .iter()
            .flatten()
            .zip(inputs.iter().flatten())
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        // Per node from 1: how many tensions sit on the floor and on the ceiling.
        let edges: Vec<(usize, usize)> = states[1..]
            .iter()
            .map(|x| {
                let t = sqp.predicted_tensions(x);
                let on = |edge: f64| t.iter().filter(|t| (*t - edge).abs() < 1e-6).count();
                (on(band[0]), on(band[1]))
            })
            .collect();
        let floors: usize = edges.iter().map(|e| e.0).sum();
        let ceilings: usize = edges.iter().map(|e| e.1).sum();
        println!(
            "{name}: SQP {} iterations ({:.1} ms, last step {:.1e}); interior point ({}) {} iterations ({:.2} s, KKT error {:.1e}); states within {dx:.2e}, inputs within {du:.2e} N; tensions on the floor {floors}, on the ceiling {ceilings}, per node {edges:?}",
            b.sqp_iterations,
            1e3 * sqp_time,
            b.last_step,
            info.solver,
            info.iterations,
            nlp_time,
            info.kkt_error
        );
        assert_eq!((floors > 0, ceilings > 0), (floor, ceiling), "{name}");
        // Both stop at residuals near 1e-10 (the QPs' 1e-8 relative to O(1e-2)
        // gradients, the interior point's 1e-10): 1e-8 leaves a decade.
        assert!(dx < 1e-8 && du < 1e-8, "{name}: {dx} {du}");
        if name == "falling" {
            // The band binds early and lets go before the horizon's end.
            let last = edges.iter().rposition(|e| e.1 > 0).unwrap();
            assert!(edges[0].1 > 0 && last + 1 < edges.len(), "{edges:?}");
        }
    }
}

/// The separation binds: quadrotors 0 and 1 flying at each other (0.3 m/s each), the
/// least distance kept at 0.9 of their hover spacing, one control step run to
/// convergence (the tension band off, so the rows tested are these). Without the rows the predicted spacing dips below that; with them every
/// predicted node from 1 on keeps it (to 1e-6 m), and the horizon program's interior
/// point agrees with the SQP to 1e-8. (At 0.6 m/s each the full-step Gauss-Newton
/// iterations cycle: the distance rows' curvature, which Gauss-Newton leaves out, times
/// their large multipliers; the SQP has no line search.)
#[test]
fn the_separation_holds_at_every_predicted_node() {
    use slung::opt::{SolverSettings, solve};
    let (team, eq, hold) = setup();
    let lay = team.layout();
    let (p0, p1) = (lay.quad_position(0), lay.quad_position(1));
    let gap = |x: &[f64]| {
        let d: Vec<f64> = x[p0.clone()]
            .iter()
            .zip(&x[p1.clone()])
            .map(|(a, b)| a - b)
            .collect();
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    };
    let spacing = gap(&eq.state);
    let mut x0 = eq.state.clone();
    let v0 = lay.quad_velocity(0).start;
    let v1 = lay.quad_velocity(1).start;
    for a in 0..3 {
        let u = (eq.state[p1.start + a] - eq.state[p0.start + a]) / spacing;
        x0[v0 + a] += 0.3 * u;
        x0[v1 + a] -= 0.3 * u;
    }
    let d_min = 0.9 * spacing;
    let least = |separation: Option<f64>| {
        let settings = NmpcSettings {
            iterations: 50,
            band_iterations: 100,
            step_tol: 1e-9,
            separation,
            tension_constraints: false,
            ..NmpcSettings::default()
        };
        let nmpc = Nmpc::new(&team, hold.clone(), settings).unwrap();
        let nlp = nmpc.horizon_nlp(0.0, &x0);
        nmpc.step(0.0, &x0);
        assert_eq!(nmpc.relaxed_steps(), 0);
        let nodes = nmpc.predicted();
        let least = nodes[1..].iter().map(|x| gap(x)).fold(f64::INFINITY, f64::min);
        let b = nmpc.step_breakdown()[0];
        assert!(b.sqp_iterations > 0 && b.last_step < 1e-9, "{b:?}");
        (least, nmpc, nlp)
    };
    let (free, _, _) = least(None);
    let (kept, nmpc, nlp) = least(Some(d_min));
    let start = nlp.start();
    // A wall bound for a loaded machine, not the user default.
    let solver = SolverSettings {
        adaptive_mu: true,
        max_wall_time: 300.0,
        ..SolverSettings::default()
    };
    let (info, nlp) = solve(nlp, &start, &solver);
    assert!(info.status.converged(), "{:?}", info.status);
    let (states, _) = nlp.trajectory(&info.x);
    let mut dx = 0.0f64;
    let mut e = vec![0.0; lay.error_len()];
    for (a, b) in nmpc.predicted().iter().zip(&states) {
        lay.difference(a, b, &mut e);
        dx = e.iter().fold(dx, |m, v| m.max(v.abs()));
    }
    println!(
        "separation {d_min:.4} m (hover spacing {spacing:.4} m): least predicted {free:.4} m without the rows, {kept:.4} m with them; interior point within {dx:.2e}"
    );
    assert!(free < d_min - 0.01, "the separation must bind: {free}");
    assert!(kept >= d_min - 1e-6, "{kept}");
    assert!(dx < 1e-8, "{dx}");
}

/// Clearance rows: the team holds the load 15 cm from a short post and the load is
/// pushed towards it. The NMPC without the rows lets it touch; with them (margin 2 cm at
/// every predicted node) the flown run keeps clear at every sample.
#[test]
fn clearance_rows_keep_the_load_off_a_post() {
    use slung::world::{Environment, Other};
    let team = Team::open("paper3").unwrap();
    let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let hold = SampledTrajectory::hold(team.layout(), &eq.state, &eq.input).unwrap();
    // The post's surface 0.15 m from the load, on the side away from every quadrotor
    // (azimuth 180 degrees, between quadrotors 1 and 2), below the cables' fan.
    let env = std::sync::Arc::new(
        Environment::parse(
            "[[obstacle]]\nkind = \"cylinder\"\ncenter = [-0.2, 0.0, 0.0]\nradius = 0.05\nheight = 0.3\n",
        )
        .unwrap(),
    );
    let lay = team.layout();
    let mut x0 = eq.state.clone();
    x0[lay.load_velocity().start] = -SPEED;
    let flight = at_50_hz(&team);
    let sim = SimSettings {
        t_final: 3.0,
        ..SimSettings::default()
    };
    let run = |rows: bool| {
        let settings = NmpcSettings {
            clearance: rows.then(|| slung::mpc::ClearanceRows::new(env.clone(), 0.02)),
            ..NmpcSettings::default()
        };
        let nmpc = Nmpc::new(&team, hold.clone(), settings).unwrap();
        let mut trace = fly(&team, &nmpc, &x0, &sim, &flight, None).unwrap();
        trace.check_world(&team, &env);
        let least = trace.clearance.iter().copied().fold(f64::INFINITY, f64::min);
        let post = trace.contacts.iter().any(|c| c.other == Other::Obstacle(0));
        (least, post, nmpc.relaxed_steps())
    };
    let (free, touched, _) = run(false);
    let (kept, touched_with_rows, relaxed) = run(true);
    println!(
        "load pushed at {SPEED} m/s towards a post 0.15 m away: least clearance {free:.4} m without rows, {kept:.4} m with them ({relaxed} steps without the band)"
    );
    assert!(touched && free < 0.0, "{free}");
    assert!(!touched_with_rows && kept > 0.0, "{kept}");
}

/// How fast the load is pushed towards the post (m/s).
const SPEED: f64 = 1.1;

/// paper3 hovering with the load 5 cm off, the NMPC at 100 Hz, 20 ms motors, no noise,
/// for 4 s, at `latency`; the NMPC predicting across `predicted` of it (and the motor
/// lag when it predicts at all). The load's position every 10 ms.
fn offset_flight(latency: f64, predicted: Option<f64>) -> Vec<[f64; 3]> {
    let (team, eq, hold) = setup();
    let settings = NmpcSettings {
        latency: predicted.unwrap_or(0.0),
        motor_time_constant: predicted.map(|_| 0.02),
        ..NmpcSettings::default()
    };
    let nmpc = Nmpc::new(&team, hold, settings).unwrap();
    let text = format!("[flight]\ncontrol_rate = 100.0\nlatency = {latency}\nmotor_time_constant = 0.02\n");
    let flight = Flight::new(&slung::model::FlightFile::parse(&text).unwrap(), &team).unwrap();
    let lay = team.layout();
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start] += 0.05;
    let sim = crate::flight::settings(4.0, 0.01);
    let trace = match fly(&team, &nmpc, &x0, &sim, &flight, None) {
        Ok(t) => t,
        Err(_) => return vec![[f64::INFINITY; 3]],
    };
    (0..trace.len())
        .map(|k| {
            let x = trace.state(k);
            let p = &x[lay.load_position()];
            let e = &eq.state[lay.load_position()];
            [p[0] - e[0], p[1] - e[1], p[2] - e[2]]
        })
        .collect()
}

fn largest_gap(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b)
        .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
        .fold(0.0, f64::max)
}

fn final_error(a: &[[f64; 3]]) -> f64 {
    let p = a[a.len() - 1];
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
}

/// Predicted across the latency with the loop's own model (the commands sent, the
/// motors' lag), the NMPC decides at every instant as it would on the state of that
/// instant: without disturbances the flight does not depend on the latency. With 10 ms
/// and 60 ms the load's path stays within 1e-5 m of the flight without latency (the
/// predictor's RK4 against the simulator's adaptive steps, amplified by the loop), while
/// the NMPC that ignores the latency departs from it by millimetres at 10 ms and loses
/// the load at 60 ms.
#[test]
fn predicted_across_the_latency_the_nmpc_flies_as_without_it() {
    let none = offset_flight(0.0, Some(0.0));
    let at_10 = offset_flight(0.01, Some(0.01));
    let at_60 = offset_flight(0.06, Some(0.06));
    let blind_10 = offset_flight(0.01, None);
    let blind_60 = offset_flight(0.06, None);
    let (g10, g60, gb10) = (
        largest_gap(&none, &at_10),
        largest_gap(&none, &at_60),
        largest_gap(&none, &blind_10),
    );
    let eb60 = final_error(&blind_60);
    println!(
        "load path off the latency-free flight: {g10:.1e} m at 10 ms, {g60:.1e} m at 60 ms \
         predicted, {gb10:.1e} m at 10 ms not predicted; final load error {eb60:.2e} m at 60 ms \
         not predicted"
    );
    assert!(g10 < 1e-5 && g60 < 1e-5, "{g10} {g60}");
    assert!(gb10 > 100.0 * g10.max(1e-7), "{gb10} vs {g10}");
    assert!(eb60 > 0.05, "{eb60}");
}

/// A steady 3 m/s wind with drag on every body, no noise: the disturbance observer's
/// estimate converges on the drag's acceleration of each body at rest
/// (`c |w| w / m`). The NMPC without it is left downwind; with it, closer by the part of
/// the offset its model missed (the cost still trades the rest against the rotors'
/// effort away from the reference's thrusts), and with the integral too, on the
/// equilibrium.
#[test]
fn the_disturbance_observer_finds_the_wind_and_takes_it_up() {
    let (team, eq, hold) = setup();
    let text = "[flight]\ncontrol_rate = 100.0\n[flight.wind]\nmean = [3.0, 0.0, 0.0]\nquadrotor_drag = 0.02\nload_drag = 0.015\n";
    let flight = Flight::new(&slung::model::FlightFile::parse(text).unwrap(), &team).unwrap();
    let lay = team.layout();
    let sim = SimSettings {
        t_final: 8.0,
        ..SimSettings::default()
    };
    let run = |observer: Option<f64>, integral: Option<f64>| {
        let settings = NmpcSettings {
            observer,
            integral,
            weights: Some(slung::control::LqrWeights::diagonal(lay, 300.0, 1.0, 1.0)),
            ..NmpcSettings::default()
        };
        let nmpc = Nmpc::new(&team, hold.clone(), settings).unwrap();
        let trace = fly(&team, &nmpc, &eq.state, &sim, &flight, None).unwrap();
        let p = &trace.final_state()[lay.load_position()];
        let e = &eq.state[lay.load_position()];
        let err = ((p[0] - e[0]).powi(2) + (p[1] - e[1]).powi(2) + (p[2] - e[2]).powi(2)).sqrt();
        (err, nmpc.disturbance())
    };
    let (without, _) = run(None, None);
    let (with, d) = run(Some(0.1), None);
    let (both, _) = run(Some(0.1), Some(1.0));
    let n = team.n();
    let expect = |b: usize| {
        let m = if b < n {
            team.quads()[b].mass
        } else {
            team.load().mass
        };
        let c = if b < n { 0.02 } else { 0.015 };
        c * 9.0 / m
    };
    let worst = (0..=n)
        .map(|b| {
            ((d[3 * b] - expect(b)) / expect(b))
                .abs()
                .max(d[3 * b + 1].abs())
                .max(d[3 * b + 2].abs())
        })
        .fold(0.0, f64::max);
    println!(
        "steady wind: load {without:.2e} m off without the observer, {with:.2e} m with it, \
         {both:.2e} m with the integral too; the estimate within {worst:.1e} (relative) of the drag"
    );
    assert!(worst < 1e-3, "{worst}: {d:?}");
    assert!(without > 5.0 * with, "{with} {without}");
    assert!(both < 0.1 * with, "{both} {with}");
}

/// A body pushed by a constant acceleration the model does not know: the observer's
/// estimate converges on it (here the whole team, rigidly, under 0.3 m/s^2 along x;
/// measurements of the motion `x0 + a t^2 / 2` with the hover thrusts).
#[test]
fn the_observer_converges_on_a_steady_push() {
    let team = Team::open("paper3").unwrap();
    let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let lay = team.layout();
    let mut m = slung::control::loopmodel::LoopModel::new(&team, 0.0, None, Some(0.05)).unwrap();
    let a = 0.3;
    for k in 0..200 {
        let t = k as f64 * 0.01;
        let mut z = eq.state.clone();
        for p in (0..team.n())
            .map(|i| lay.quad_position(i))
            .chain([lay.load_position()])
        {
            z[p.start] += 0.5 * a * t * t;
        }
        for v in (0..team.n())
            .map(|i| lay.quad_velocity(i))
            .chain([lay.load_velocity()])
        {
            z[v.start] += a * t;
        }
        m.measured(t, &z);
        m.sent(t, &eq.input);
    }
    let d = m.disturbance();
    for b in 0..=team.n() {
        assert!((d[3 * b] - a).abs() < 1e-6, "{d:?}");
        assert!(d[3 * b + 1].abs() < 1e-6 && d[3 * b + 2].abs() < 1e-6, "{d:?}");
    }
}
