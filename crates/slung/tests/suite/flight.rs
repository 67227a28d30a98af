//! Flight conditions (MODEL.md "Flight conditions"): the sampled loop and its hold,
//! latency, rotor lag, seeded noise with one stream per quantity, gusts against their
//! settings, drag that only takes energy out, faults, and the keys' errors.

use slung::control::{LqrController, LqrWeights, lqr};
use slung::flight::{Flight, GUST_STEP, Gusts, Wind, fly};
use slung::model::FlightFile;
use slung::ode::{AdaptiveSettings, Integrator};
use slung::sim::{CableState, SimSettings, simulate};
use slung::{Controller, Equilibrium, ScenarioError, Team, ZeroController, symmetric_formation};
use std::sync::Mutex;

pub(crate) fn settings(t_final: f64, sample_dt: f64) -> SimSettings {
    SimSettings {
        t_final,
        integrator: Integrator::Adaptive(AdaptiveSettings {
            rtol: 1e-10,
            atol: 1e-10,
            ..AdaptiveSettings::default()
        }),
        sample_dt,
    }
}

pub(crate) fn flight(team: &Team, text: &str) -> Flight {
    Flight::new(&FlightFile::parse(&format!("[flight]\n{text}")).unwrap(), team).unwrap()
}

pub(crate) fn paper3() -> (Team, Equilibrium) {
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    (team, eq)
}

/// The formation with the load raised 0.3 m (every cable slack), as the paper's drop.
pub(crate) fn dropped(team: &Team, eq: &Equilibrium) -> Vec<f64> {
    let mut x = eq.state.clone();
    x[team.layout().load_position().start + 2] += 0.3;
    x
}

/// The load's distance from the equilibrium at the end of a run (m).
pub(crate) fn final_load_error(team: &Team, eq: &Equilibrium, trace: &slung::sim::Trace) -> f64 {
    let x = trace.final_state();
    team.layout()
        .load_position()
        .map(|j| (x[j] - eq.state[j]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Records every call (time and the state it was given), then acts as `inner`.
struct Recorder<C> {
    inner: C,
    calls: Mutex<Vec<(f64, Vec<f64>)>>,
}

impl<C: Controller> Recorder<C> {
    fn new(inner: C) -> Self {
        Self {
            inner,
            calls: Mutex::new(Vec::new()),
        }
    }
    fn calls(&self) -> Vec<(f64, Vec<f64>)> {
        self.calls.lock().unwrap().clone()
    }
}

impl<C: Controller> Controller for Recorder<C> {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        self.calls.lock().unwrap().push((t, x.to_vec()));
        self.inner.control(t, x, u);
    }
    fn name(&self) -> String {
        "recorder".into()
    }
}

pub(crate) fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// With no condition but the ideal, `fly` is the same computation as `simulate`: the
/// same stops, the same right-hand side and the same controller calls, so the runs
/// agree bit for bit (a slack drop under LQR, with its switches).
#[test]
fn an_ideal_flight_is_the_ideal_simulation() {
    let (team, eq) = paper3();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let c = LqrController::new(&design, &team);
    let s = settings(2.0, 0.01);
    let x0 = dropped(&team, &eq);
    let ideal = simulate(&team, &c, &x0, &s, None).unwrap();
    let flown = fly(&team, &c, &x0, &s, &Flight::default(), None).unwrap();
    assert_eq!(ideal.states, flown.states);
    assert_eq!(ideal.inputs, flown.inputs);
    assert_eq!(ideal.switches, flown.switches);
    assert!(!ideal.switches.is_empty());
    assert_eq!(flown.commands, flown.inputs);
}

/// A controller whose output is constant is the same held or not: at 100 Hz the
/// slack drop under the hover thrusts agrees with the ideal run to the integrators'
/// tolerance (1e-10; the sampled run stops at 100 more instants), switches included.
#[test]
fn a_constant_command_held_flies_as_the_ideal_run() {
    let (team, eq) = paper3();
    let s = settings(2.0, 0.01);
    let x0 = dropped(&team, &eq);
    let ideal = simulate(&team, &eq.hover(), &x0, &s, None).unwrap();
    let held = fly(
        &team,
        &eq.hover(),
        &x0,
        &s,
        &flight(&team, "control_rate = 100.0"),
        None,
    )
    .unwrap();
    let d = max_diff(&ideal.states, &held.states);
    assert!(d < 1e-7, "{d:e}");
    assert_eq!(ideal.switches.len(), held.switches.len());
    for (a, b) in ideal.switches.iter().zip(&held.switches) {
        assert_eq!((a.cable, a.to), (b.cable, b.to));
        assert!((a.t - b.t).abs() < 1e-8, "{a:?} {b:?}");
    }
}

/// The controller runs exactly at `t = k / rate` and nowhere else, and the command it
/// gives is held: at 50 Hz with samples every 10 ms, samples `2k` and `2k + 1` show
/// the same command.
#[test]
fn the_controller_runs_only_at_its_instants_and_its_command_is_held() {
    let (team, eq) = paper3();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let c = Recorder::new(LqrController::new(&design, &team));
    let trace = fly(
        &team,
        &c,
        &dropped(&team, &eq),
        &settings(1.0, 0.01),
        &flight(&team, "control_rate = 50.0"),
        None,
    )
    .unwrap();
    let times: Vec<f64> = c.calls().iter().map(|c| c.0).collect();
    assert_eq!(times, (0..=50).map(|k| k as f64 * 0.02).collect::<Vec<_>>());
    for k in 0..50 {
        assert_eq!(trace.command(2 * k), trace.command(2 * k + 1), "sample {}", 2 * k);
    }
    assert_ne!(trace.command(0), trace.command(2));
}

/// LQR held at rate `r` differs from the continuous loop by O(1/r) (zero-order hold):
/// doubling the rate halves the difference in the catch's load trajectory.
#[test]
fn a_sampled_lqr_approaches_the_continuous_loop_at_first_order() {
    let (team, eq) = paper3();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let c = LqrController::new(&design, &team);
    let s = settings(2.0, 0.01);
    let x0 = dropped(&team, &eq);
    let ideal = simulate(&team, &c, &x0, &s, None).unwrap();
    let errors: Vec<f64> = [400.0, 800.0, 1600.0]
        .iter()
        .map(|r| {
            let t = fly(
                &team,
                &c,
                &x0,
                &s,
                &flight(&team, &format!("control_rate = {r}")),
                None,
            )
            .unwrap();
            let lay = team.layout();
            (0..t.len())
                .map(|k| {
                    max_diff(
                        &t.state(k)[lay.load_position()],
                        &ideal.state(k)[lay.load_position()],
                    )
                })
                .fold(0.0, f64::max)
        })
        .collect();
    eprintln!("load error against the continuous loop at 400 / 800 / 1600 Hz: {errors:?}");
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!((1.6..2.5).contains(&ratio), "errors {errors:?}");
    }
}

/// A step in the command at t = 0.1 s reaches the rotors as `c1 + (c0 - c1) e^{-(t -
/// 0.1) / tau}`; before it the rotors hold their first command.
#[test]
fn rotors_follow_their_commands_by_a_first_order_lag() {
    struct Step(Vec<f64>);
    impl Controller for Step {
        fn control(&self, t: f64, _x: &[f64], u: &mut [f64]) {
            let s = if t >= 0.1 - 1e-12 { 1.1 } else { 1.0 };
            u.iter_mut().zip(&self.0).for_each(|(u, h)| *u = s * h);
        }
        fn name(&self) -> String {
            "step".into()
        }
    }
    let (team, eq) = paper3();
    let c = Step(eq.input.clone());
    let tau = 0.02;
    let f = flight(
        &team,
        &format!("control_rate = 100.0\nmotor_time_constant = {tau}"),
    );
    let trace = fly(&team, &c, &eq.state, &settings(0.3, 0.005), &f, None).unwrap();
    let mut worst = 0.0f64;
    for k in 0..trace.len() {
        let t = trace.times[k];
        for (j, u) in trace.input(k).iter().enumerate() {
            let (c0, c1) = (eq.input[j], 1.1 * eq.input[j]);
            let expect = if t < 0.1 {
                c0
            } else {
                c1 + (c0 - c1) * (-(t - 0.1) / tau).exp()
            };
            worst = worst.max((u - expect).abs());
        }
        assert_eq!(
            trace.command(k).unwrap()[0],
            if t < 0.1 - 1e-12 {
                eq.input[0]
            } else {
                1.1 * eq.input[0]
            }
        );
    }
    assert!(worst < 1e-8, "{worst:e}");
}

/// The controller at `t_k` sees the state of `t_k - latency` (the true run, since the
/// zero controller does not act on what it sees), and the state at 0 before that.
#[test]
fn the_controller_sees_the_state_of_latency_earlier() {
    let (team, eq) = paper3();
    let x0 = dropped(&team, &eq);
    let truth = simulate(&team, &ZeroController, &x0, &settings(0.5, 0.005), None).unwrap();
    let c = Recorder::new(ZeroController);
    fly(
        &team,
        &c,
        &x0,
        &settings(0.5, 0.01),
        &flight(&team, "control_rate = 100.0\nlatency = 0.015"),
        None,
    )
    .unwrap();
    let calls = c.calls();
    assert_eq!(calls.len(), 51);
    for (k, (t, seen)) in calls.iter().enumerate() {
        let at = (t - 0.015).max(0.0);
        let j = (at / 0.005).round() as usize;
        assert!((truth.times[j] - at).abs() < 1e-12);
        let d = max_diff(seen, truth.state(j));
        assert!(d < 1e-8, "call {k} at {t}: {d:e}");
    }
}

fn seen_noise(team: &Team, eq: &Equilibrium, text: &str) -> (Vec<Vec<f64>>, Vec<f64>) {
    let c = Recorder::new(ZeroController);
    let s = settings(0.5, 0.01);
    let trace = fly(
        team,
        &c,
        &eq.state,
        &s,
        &flight(team, &format!("control_rate = 100.0\n{text}")),
        None,
    )
    .unwrap();
    let noise = c
        .calls()
        .iter()
        .enumerate()
        .map(|(k, (_, seen))| seen.iter().zip(trace.state(k)).map(|(a, b)| a - b).collect())
        .collect();
    (noise, trace.states)
}

/// Noise is the same for the same seed, different for another, and each quantity has
/// its own stream: turning velocity noise on leaves the position noise as it was.
/// Sample standard deviations match the settings (about 600 draws each: a relative
/// standard error of 3 %, checked to 12 %).
#[test]
fn noise_is_seeded_with_one_stream_per_quantity() {
    let (team, eq) = paper3();
    let lay = team.layout();
    let pos = "[flight.noise]\nposition = 0.002\n";
    let (a, truth_a) = seen_noise(&team, &eq, &format!("seed = 3\n{pos}"));
    let (again, _) = seen_noise(&team, &eq, &format!("seed = 3\n{pos}"));
    assert_eq!(a, again);
    let (b, truth_b) = seen_noise(
        &team,
        &eq,
        &format!("seed = 3\n{pos}velocity = 0.01\nattitude = 0.005\n"),
    );
    let (other, _) = seen_noise(&team, &eq, &format!("seed = 4\n{pos}"));
    assert_eq!(
        truth_a, truth_b,
        "the zero controller's truth does not depend on what it sees"
    );
    let positions = |v: &[f64]| -> Vec<f64> {
        (0..3)
            .flat_map(|i| v[lay.quad_position(i)].to_vec())
            .chain(v[lay.load_position()].to_vec())
            .collect()
    };
    let velocities = |v: &[f64]| -> Vec<f64> {
        (0..3)
            .flat_map(|i| v[lay.quad_velocity(i)].to_vec())
            .chain(v[lay.load_velocity()].to_vec())
            .collect()
    };
    let (mut sp, mut sv, mut sa, mut count) = (0.0, 0.0, 0.0, 0.0);
    for k in 0..a.len() {
        assert_eq!(positions(&a[k]), positions(&b[k]), "instant {k}");
        assert!(velocities(&a[k]).iter().all(|v| *v == 0.0));
        assert_ne!(positions(&a[k]), positions(&other[k]));
        sp += positions(&b[k]).iter().map(|v| v * v).sum::<f64>();
        sv += velocities(&b[k]).iter().map(|v| v * v).sum::<f64>();
        // Attitude: the rotation vector from the true to the seen quaternion.
        let x = &truth_b[k * lay.state_len()..(k + 1) * lay.state_len()];
        for i in 0..3 {
            let q = lay.quad_quaternion(i);
            let truth: [f64; 4] = x[q.clone()].try_into().unwrap();
            let seen: [f64; 4] = std::array::from_fn(|j| truth[j] + b[k][q.start + j]);
            let r = slung::math::quat_log(slung::math::quat_mul(slung::math::quat_conj(truth), seen));
            sa += r.iter().map(|v| v * v).sum::<f64>();
        }
        count += 12.0;
    }
    let std = |s: f64, c: f64| (s / c).sqrt();
    eprintln!(
        "noise std: position {:.3e}, velocity {:.3e}, attitude {:.3e}",
        std(sp, count),
        std(sv, count),
        std(sa, count * 0.75)
    );
    assert!((std(sp, count) / 0.002 - 1.0).abs() < 0.12, "{}", std(sp, count));
    assert!((std(sv, count) / 0.01 - 1.0).abs() < 0.12, "{}", std(sv, count));
    assert!(
        (std(sa, count * 0.75) / 0.005 - 1.0).abs() < 0.12,
        "{}",
        std(sa, count * 0.75)
    );
}

/// The gusts' knots: over 4,000 s (2,000 correlation times) each axis's sample
/// standard deviation is the setting (relative standard error about sqrt(tau / T) = 2 %,
/// checked to 10 %), the correlation one knot apart is exactly `exp(-GUST_STEP / tau)`'s
/// estimate, and the correlation time read from the autocorrelation at lag tau is
/// tau to 15 %.
#[test]
fn gusts_have_the_deviation_and_correlation_time_asked() {
    let wind = Wind {
        gust: 1.5,
        gust_time: 2.0,
        ..Wind::default()
    };
    let mut g = Gusts::new(&wind, 11);
    let count = 400_000usize;
    let samples: Vec<[f64; 3]> = (0..count)
        .map(|k| {
            g.advance_to(k as u64);
            g.at(k as f64 * GUST_STEP)
        })
        .collect();
    let lag = (wind.gust_time / GUST_STEP).round() as usize;
    for axis in 0..3 {
        let v: Vec<f64> = samples.iter().map(|s| s[axis]).collect();
        let mean = v.iter().sum::<f64>() / count as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / count as f64;
        let corr = |l: usize| {
            (0..count - l)
                .map(|k| (v[k] - mean) * (v[k + l] - mean))
                .sum::<f64>()
                / ((count - l) as f64 * var)
        };
        assert!(
            (var.sqrt() / wind.gust - 1.0).abs() < 0.1,
            "axis {axis}: std {}",
            var.sqrt()
        );
        let one = corr(1);
        assert!(
            (one - (-GUST_STEP / wind.gust_time).exp()).abs() < 2e-3,
            "axis {axis}: {one}"
        );
        let tau = -(lag as f64 * GUST_STEP) / corr(lag).ln();
        eprintln!(
            "axis {axis}: std {:.4}, one-knot correlation {one:.6}, correlation time {tau:.3} s",
            var.sqrt()
        );
        assert!(
            (tau / wind.gust_time - 1.0).abs() < 0.15,
            "axis {axis}: tau {tau}"
        );
    }
    // Between knots the gust is linear.
    g.advance_to(count as u64);
    let (a, b) = (
        g.at(count as f64 * GUST_STEP),
        g.at((count + 1) as f64 * GUST_STEP),
    );
    let mid = g.at((count as f64 + 0.5) * GUST_STEP);
    for j in 0..3 {
        assert!((mid[j] - 0.5 * (a[j] + b[j])).abs() < 1e-15);
    }
}

/// With the wind off, energy is conserved through `fly` as through `simulate` (zero
/// thrust, undamped cables); drag in still air only takes energy out: the total never
/// rises from sample to sample, and falls by a visible amount.
#[test]
fn drag_in_still_air_only_takes_energy_out() {
    let (team, eq) = paper3();
    let mut x0 = dropped(&team, &eq);
    let lay = team.layout();
    // Set everything moving so the drag has work to do.
    for i in 0..3 {
        x0[lay.quad_velocity(i)].copy_from_slice(&[1.0, -0.5, 2.0]);
    }
    let s = settings(1.0, 0.01);
    let calm = fly(&team, &ZeroController, &x0, &s, &Flight::default(), None).unwrap();
    assert!(
        calm.relative_energy_drift(&team) < 1e-8,
        "{:e}",
        calm.relative_energy_drift(&team)
    );
    let f = flight(&team, "[flight.wind]\nquadrotor_drag = 0.05\nload_drag = 0.1\n");
    let dragged = fly(&team, &ZeroController, &x0, &s, &f, None).unwrap();
    let e: Vec<f64> = (0..dragged.len())
        .map(|k| team.energy(dragged.state(k)))
        .collect();
    for w in e.windows(2) {
        assert!(w[1] <= w[0] + 1e-9 * w[0].abs().max(1.0), "{} -> {}", w[0], w[1]);
    }
    assert!(e[0] - e[e.len() - 1] > 0.1, "lost {}", e[0] - e[e.len() - 1]);
}

/// A mean wind with drag blows a hovering team downwind: the load moves along +x and
/// barely across.
#[test]
fn a_mean_wind_blows_the_team_downwind() {
    let (team, eq) = paper3();
    let f = flight(
        &team,
        "[flight.wind]\nmean = [3.0, 0.0, 0.0]\nquadrotor_drag = 0.05\nload_drag = 0.1\n",
    );
    let trace = fly(&team, &eq.hover(), &eq.state, &settings(1.0, 0.01), &f, None).unwrap();
    let p = &trace.final_state()[team.layout().load_position()];
    assert!(p[0] > 0.05, "{p:?}");
    assert!(p[1].abs() < 1e-6 * p[0], "{p:?}");
}

/// A cable that breaks carries no tension from then on: its switch to slack is logged
/// at the fault's time, the fault is recorded, and the run goes on to its end.
#[test]
fn a_broken_cable_carries_no_tension_from_then_on() {
    let team = Team::open("paper4").unwrap();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let c = LqrController::new(&design, &team);
    let f = flight(
        &team,
        "control_rate = 100.0\n[[flight.fault]]\nt = 1.0\nkind = \"cable\"\nquad = 0\n",
    );
    let trace = fly(&team, &c, &eq.state, &settings(2.0, 0.01), &f, None).unwrap();
    assert_eq!(trace.times.last(), Some(&2.0));
    assert_eq!(trace.faults.len(), 1);
    assert_eq!(
        (trace.faults[0].t, trace.faults[0].what.as_str()),
        (1.0, "cable 0 broke")
    );
    let first = &trace.switches[0];
    assert_eq!((first.t, first.cable, first.to), (1.0, 0, CableState::Slack));
    for k in 0..trace.len() {
        let t0 = trace.tension(k)[0];
        if trace.times[k] < 1.0 {
            assert!(t0 > 1.0, "{t0}");
        } else {
            assert_eq!(t0, 0.0);
        }
    }
    assert!(trace.switches.iter().all(|s| s.cable != 0 || s.t == 1.0));
}

/// A rotor at efficiency 0.3 gives 0.3 of its command; a stopped quadrotor gives none.
#[test]
fn rotor_and_quadrotor_faults_scale_the_thrust_given() {
    let (team, eq) = paper3();
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
    let c = LqrController::new(&design, &team);
    let f = flight(
        &team,
        "control_rate = 100.0\n[[flight.fault]]\nt = 0.2\nkind = \"rotor\"\nquad = 1\nrotor = 2\nefficiency = 0.3\n\
         [[flight.fault]]\nt = 0.3\nkind = \"quadrotor\"\nquad = 2\n",
    );
    let trace = fly(&team, &c, &eq.state, &settings(0.4, 0.01), &f, None).unwrap();
    assert_eq!(trace.faults.len(), 2);
    for k in 0..trace.len() {
        let (t, u, cmd) = (trace.times[k], trace.input(k), trace.command(k).unwrap());
        let e = if t >= 0.2 { 0.3 } else { 1.0 };
        assert_eq!(u[4 + 2], e * cmd[4 + 2]);
        for j in 0..4 {
            assert_eq!(u[8 + j], if t >= 0.3 { 0.0 } else { cmd[8 + j] });
            assert!(cmd[8 + j] > 0.0);
        }
    }
}

fn refused(team: &Team, text: &str) -> (String, String) {
    let spec = FlightFile::parse(&format!("[flight]\n{text}")).unwrap();
    match Flight::new(&spec, team) {
        Err(ScenarioError::Invalid { field, reason }) => (field, reason),
        other => panic!("expected an error for {text}: {other:?}"),
    }
}

#[test]
fn flight_keys_are_checked_by_name() {
    let (team, _) = paper3();
    for (text, field, says) in [
        ("control_rate = 0.0", "flight.control_rate", "200"),
        ("control_rate = -5.0", "flight.control_rate", "Hz"),
        ("latency = 0.01", "flight.latency", "control_rate"),
        ("control_rate = 100.0\nlatency = -1.0", "flight.latency", "[0"),
        (
            "motor_time_constant = 0.0",
            "flight.motor_time_constant",
            "0.0001",
        ),
        ("seed = -1", "flight.seed", "non-negative"),
        ("[flight.noise]\nposition = 0.01", "flight.noise", "control_rate"),
        (
            "control_rate = 1.0\n[flight.noise]\nrate = nan",
            "flight.noise.rate",
            "NaN",
        ),
        (
            "[flight.wind]\ngust = 1.0",
            "flight.wind.gust_time",
            "correlation time",
        ),
        (
            "[flight.wind]\nmean = [1.0, inf, 0.0]",
            "flight.wind.mean[1]",
            "m/s",
        ),
        (
            "[[flight.fault]]\nt = 1.0\nkind = \"wing\"\nquad = 0",
            "flight.fault[0].kind",
            "\"rotor\"",
        ),
        (
            "[[flight.fault]]\nt = 1.0\nkind = \"cable\"\nquad = 3",
            "flight.fault[0].quad",
            "0 to 2",
        ),
        (
            "[[flight.fault]]\nt = 1.0\nkind = \"rotor\"\nquad = 0\nefficiency = 0.5",
            "flight.fault[0].rotor",
            "missing",
        ),
        (
            "[[flight.fault]]\nt = 1.0\nkind = \"rotor\"\nquad = 0\nrotor = 4\nefficiency = 0.5",
            "flight.fault[0].rotor",
            "0 to 3",
        ),
        (
            "[[flight.fault]]\nt = 1.0\nkind = \"rotor\"\nquad = 0\nrotor = 1\nefficiency = 1.5",
            "flight.fault[0].efficiency",
            "[0, 1]",
        ),
        (
            "[[flight.fault]]\nt = 1.0\nkind = \"cable\"\nquad = 0\nefficiency = 0.5",
            "flight.fault[0].efficiency",
            "\"rotor\" fault",
        ),
        (
            "[[flight.fault]]\nt = 2.0\nkind = \"cable\"\nquad = 0\n[[flight.fault]]\nt = 1.0\nkind = \"cable\"\nquad = 1",
            "flight.fault[1].t",
            "time order",
        ),
    ] {
        let (f, reason) = refused(&team, text);
        assert_eq!(f, field, "{text}: {reason}");
        assert!(reason.contains(says), "{text}: {reason}");
    }
    // Unknown keys are syntax errors with their place, as in scenarios.
    assert!(matches!(
        FlightFile::parse("[flight]\ncontrol_rat = 100.0\n"),
        Err(ScenarioError::Syntax { line: 2, .. })
    ));
    // A scenario may carry the same tables.
    let s = slung::Scenario::parse("[team]\ncount = 3\n[flight]\ncontrol_rate = 100.0\n").unwrap();
    assert_eq!(
        Flight::new(s.flight.as_ref().unwrap(), &s.team().unwrap())
            .unwrap()
            .control_rate,
        Some(100.0)
    );
}

/// A rigid load's attitude and body rate are measured with noise too (as a quadrotor's):
/// `box4` hovering, attitude noise 0.01 rad and rate noise 0.02 rad/s, 101 instants
/// (303 draws each: a relative standard error of 4 %, checked to 20 %).
#[test]
fn a_rigid_load_is_measured_with_noise_on_its_attitude_and_rate() {
    let team = Team::open("box4").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let c = Recorder::new(eq.hover());
    let f = flight(
        &team,
        "control_rate = 100.0\n[flight.noise]\nattitude = 0.01\nrate = 0.02\n",
    );
    let trace = fly(&team, &c, &eq.state, &settings(1.0, 0.01), &f, None).unwrap();
    let (q, w) = (lay.load_quaternion().unwrap(), lay.load_rate().unwrap());
    let (mut sa, mut sw, mut count) = (0.0, 0.0, 0.0);
    for (k, (_, seen)) in c.calls().iter().enumerate() {
        let truth = trace.state(k);
        let qt: [f64; 4] = truth[q.clone()].try_into().unwrap();
        let qs: [f64; 4] = seen[q.clone()].try_into().unwrap();
        let r = slung::math::quat_log(slung::math::quat_mul(slung::math::quat_conj(qt), qs));
        sa += r.iter().map(|v| v * v).sum::<f64>();
        sw += w.clone().map(|j| (seen[j] - truth[j]).powi(2)).sum::<f64>();
        count += 3.0;
        // Positions are not noised here: exact.
        assert_eq!(seen[lay.load_position()], truth[lay.load_position()]);
    }
    let (sa, sw) = ((sa / count).sqrt(), (sw / count).sqrt());
    assert!((sa / 0.01 - 1.0).abs() < 0.2, "{sa}");
    assert!((sw / 0.02 - 1.0).abs() < 0.2, "{sw}");
}

/// `Noise::scaled` multiplies every standard deviation; a gusty run too long for its
/// knots is refused naming `t_final` (a calm one of the same length is not refused for
/// knots), and a latency as long as the run is refused; drag on the load alone, with
/// none on the quadrotors, pushes it downwind.
#[test]
fn noise_scaling_gust_knots_and_drag_on_the_load_alone() {
    use slung::flight::Noise;
    let n = Noise::EXAMPLE.scaled(2.5);
    let e = Noise::EXAMPLE;
    assert_eq!(
        [n.position, n.attitude, n.velocity, n.rate],
        [2.5 * e.position, 2.5 * e.attitude, 2.5 * e.velocity, 2.5 * e.rate]
    );
    let (team, eq) = paper3();
    let gusty = flight(
        &team,
        "[flight.wind]\nmean = [1.0, 0.0, 0.0]\ngust = 0.5\ngust_time = 2.0\nquadrotor_drag = 0.02\n",
    );
    let long = SimSettings {
        t_final: 1e12,
        ..settings(1.0, 0.01)
    };
    let err = gusty.check(&team, &long).unwrap_err().to_string();
    assert!(err.contains("t_final") && err.contains("gust knots"), "{err}");
    let calm = flight(
        &team,
        "[flight.wind]\nmean = [1.0, 0.0, 0.0]\nquadrotor_drag = 0.02\n",
    );
    if let Err(e) = calm.check(&team, &long) {
        assert!(!e.to_string().contains("gust knots"), "{e}");
    }
    // A latency as long as the run: no command would arrive.
    let late = flight(&team, "control_rate = 100.0\nlatency = 0.5\n");
    let err = late.check(&team, &settings(0.3, 0.01)).unwrap_err().to_string();
    assert!(err.contains("as long as the run"), "{err}");
    assert!(late.check(&team, &settings(1.0, 0.01)).is_ok());
    // Hover thrusts held, a 3 m/s wind, drag only on the load: it drifts downwind.
    let load_only = flight(&team, "[flight.wind]\nmean = [3.0, 0.0, 0.0]\nload_drag = 0.05\n");
    let t = fly(
        &team,
        &eq.hover(),
        &eq.state,
        &settings(1.0, 0.01),
        &load_only,
        None,
    )
    .unwrap();
    let x = team.layout().load_position().start;
    let moved = t.final_state()[x] - eq.state[x];
    assert!(moved > 1e-3, "the load moved {moved} m");
}
