//! Physics decides: equilibria, energy, momentum, a two-body case with a closed-form
//! answer, quaternion norms and dual-number Jacobians.

use crate::common;

use common::{Rng, perturbed_formation};
use num_dual::Dual64;
use slung::math::finite_difference_error;
use slung::ode::{AdaptiveSettings, Integrator};
use slung::sim::{CableState, SimSettings, simulate};
use slung::{Scenario, Team, ZeroController, symmetric_formation};

fn adaptive(tol: f64) -> Integrator {
    Integrator::Adaptive(AdaptiveSettings {
        rtol: tol,
        atol: tol,
        ..Default::default()
    })
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

#[test]
fn closed_form_formations_are_equilibria() {
    for n in 2..=10 {
        let text = format!("[team]\ncount = {n}\n");
        let team = Scenario::parse(&text).unwrap().team().unwrap();
        for (deg, yaw) in [(0.0, 0.0), (20.0, 0.7), (45.0, -2.0), (60.0, 3.0)] {
            // Every one exists: each rotor needs sqrt((m g + m_L g / n)^2 + (m_L g tan θ / n)^2) / 4,
            // at most 2.7 N of the 4 N here (n = 2 at 60 degrees); the refusal is tested below.
            let eq = symmetric_formation(&team, f64::to_radians(deg), [0.3, -1.0, 2.0], yaw).unwrap();
            let mut dx = vec![0.0; team.layout().state_len()];
            team.f(&eq.state, &eq.input, &mut dx);
            // Floor: positions carry rounding of ε|x| ≈ 7e-16 m, which the cable turns
            // into K ε |x| / m_L ≈ 3e-13 m/s^2 of load acceleration; allow a few ulps.
            assert!(
                inf_norm(&dx) < 1e-12,
                "n={n} angle={deg}: |f| = {:e}",
                inf_norm(&dx)
            );
            let t = team.tensions(&eq.state);
            for ti in &t {
                assert!((ti - eq.tensions[0]).abs() < 1e-12 * ti);
            }
        }
    }
    // A heterogeneous, damped team.
    let team = Team::open("mixed4").unwrap();
    let eq = symmetric_formation(&team, 0.4, [0.0; 3], 0.2).unwrap();
    let mut dx = vec![0.0; team.layout().state_len()];
    team.f(&eq.state, &eq.input, &mut dx);
    assert!(inf_norm(&dx) < 1e-12);
}

#[test]
fn formation_beyond_the_thrust_limit_is_refused() {
    let team = Team::open("paper3").unwrap();
    let err = symmetric_formation(&team, 89f64.to_radians(), [0.0; 3], 0.0).unwrap_err();
    assert!(
        matches!(err, slung::equilibrium::FormationError::ThrustLimit { .. }),
        "{err}"
    );
    assert!(symmetric_formation(&team, 1.6, [0.0; 3], 0.0).is_err());
}

#[test]
fn hover_feedforward_holds_a_formation_for_ten_seconds() {
    let team = Team::open("paper3").unwrap();
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.5, 0.0, 1.0], 0.3).unwrap();
    for integrator in [Integrator::Rk4 { dt: 1e-3 }, adaptive(1e-10)] {
        let settings = SimSettings {
            t_final: 10.0,
            sample_dt: 0.1,
            integrator: integrator.clone(),
        };
        let trace = simulate(&team, &eq.hover(), &eq.state, &settings, None).unwrap();
        let lay = team.layout();
        let mut drift = 0.0f64;
        for k in 0..trace.len() {
            let x = trace.state(k);
            for r in (0..team.n())
                .map(|i| lay.quad_position(i))
                .chain([lay.load_position()])
            {
                for j in r {
                    drift = drift.max((x[j] - eq.state[j]).abs());
                }
            }
        }
        println!("{integrator:?}: drift {drift:e} m");
        // At an exact equilibrium every increment is rounding: RK4 stays at 3e-16 m and
        // the adaptive method, whose error estimate lets rounding-level steps grow, at
        // 4e-14 m over 10 s. The bounds are some thirty times that.
        let bound = match integrator {
            Integrator::Rk4 { .. } => 1e-14,
            Integrator::Adaptive(_) => 1e-12,
        };
        assert!(drift < bound, "{integrator:?}: drift {drift:e} m");
        assert!(trace.switches.is_empty());
    }
}

/// Kinetic energy plus cable energy: the part of the energy that moves around.
fn exchanged_scale(team: &Team, x: &[f64]) -> f64 {
    let p = team.energy_parts(x);
    p.kinetic + p.elastic
}

fn swinging_start(team: &Team) -> Vec<f64> {
    let eq = symmetric_formation(team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let lay = team.layout();
    let mut x = eq.state.clone();
    let mut rng = Rng(7);
    // Stretch every cable by 3-8 cm outwards, set everything moving and spinning.
    for i in 0..team.n() {
        let p = lay.quad_position(i).start;
        for k in 0..3 {
            x[p + k] *= 1.05 + 0.03 * rng.symmetric().abs();
            x[lay.quad_velocity(i).start + k] = 0.8 * rng.symmetric();
            x[lay.quad_rate(i).start + k] = 3.0 * rng.symmetric();
        }
    }
    let vl = lay.load_velocity().start;
    x[vl..vl + 3].copy_from_slice(&[0.6, -0.4, 0.3]);
    x
}

#[test]
fn energy_is_conserved_with_undamped_cables_and_no_thrust() {
    let team = Team::open("paper3").unwrap();
    let x0 = swinging_start(&team);
    assert!(team.modes(&x0).iter().all(|m| *m), "starts taut");
    let settings = SimSettings {
        t_final: 5.0,
        sample_dt: 0.01,
        integrator: adaptive(1e-11),
    };
    let trace = simulate(&team, &ZeroController, &x0, &settings, None).unwrap();
    assert!(
        trace.switches.len() >= 6,
        "the cables go slack and taut: {}",
        trace.switches.len()
    );
    let e0 = team.energy(&x0);
    let scale = (0..trace.len())
        .map(|k| exchanged_scale(&team, trace.state(k)))
        .fold(0.0, f64::max);
    let drift = (0..trace.len())
        .map(|k| (team.energy(trace.state(k)) - e0).abs())
        .fold(0.0, f64::max);
    println!(
        "energy drift {:.3e} J of {:.3e} J exchanged: {:.3e}",
        drift,
        scale,
        drift / scale
    );
    // The run's tolerance is 1e-11 (relative and absolute); the drift seen is 1.2e-12.
    assert!(drift / scale < 1e-11, "relative energy drift {:e}", drift / scale);
    assert_eq!(trace.relative_energy_drift(&team), drift / scale);
}

#[test]
fn damped_cables_never_add_energy() {
    let text = "[cable]\ndamping = 2.0\n[team]\ncount = 3\n";
    let team = Scenario::parse(text).unwrap().team().unwrap();
    let x0 = swinging_start(&team);
    let settings = SimSettings {
        t_final: 5.0,
        sample_dt: 0.01,
        integrator: adaptive(1e-11),
    };
    let trace = simulate(&team, &ZeroController, &x0, &settings, None).unwrap();
    let scale = exchanged_scale(&team, &x0);
    let mut lost = 0.0;
    for k in 1..trace.len() {
        let (a, b) = (team.energy(trace.state(k - 1)), team.energy(trace.state(k)));
        // Integration error at rtol 1e-11 is far below 1e-9 of the energy scale.
        assert!(
            b <= a + 1e-9 * scale,
            "energy rose from {a} to {b} at t = {}",
            trace.times[k]
        );
        lost += a - b;
    }
    assert!(lost > 1e-3 * scale, "damping dissipates: lost {lost} J");
}

#[test]
fn total_force_is_thrust_minus_weight() {
    // Cable forces are internal: d/dt(Σ m v) = Σ f_i R_i e3 - M g e3.
    for name in ["paper3", "mixed4", "paper6"] {
        let team = Team::open(name).unwrap();
        let lay = team.layout();
        for seed in 0..10 {
            let (x, u) = perturbed_formation(&team, seed, 0.05);
            let mut dx = vec![0.0; lay.state_len()];
            team.f(&x, &u, &mut dx);
            let mut lhs = [0.0; 3];
            let mut rhs = [0.0, 0.0, -team.total_mass() * team.gravity()];
            for i in 0..team.n() {
                let q: [f64; 4] = x[lay.quad_quaternion(i)].try_into().unwrap();
                let z = slung::math::quat_z_axis(q);
                let f: f64 = u[lay.quad_input(i)].iter().sum();
                for k in 0..3 {
                    lhs[k] += team.quads()[i].mass * dx[lay.quad_velocity(i).start + k];
                    rhs[k] += f * z[k];
                }
            }
            for k in 0..3 {
                lhs[k] += team.load().mass * dx[lay.load_velocity().start + k];
                assert!(
                    (lhs[k] - rhs[k]).abs() < 1e-12,
                    "{name} seed {seed}: {lhs:?} vs {rhs:?}"
                );
            }
        }
    }
}

/// Load and one quadrotor on a vertical cable in free fall (zero thrust); the second
/// quadrotor's cable is 10 m long and never taut. Taut phases: the stretch oscillates at
/// ω = sqrt(K (1/m_1 + 1/m_L)); slack phases: the bodies drift through each other at
/// constant relative speed and the cable catches on the other side.
#[test]
fn two_body_spring_matches_the_closed_form() {
    let text = "[team]\ncount = 2\n[[team.override]]\nindex = 1\ncable = { length = 10.0 }\n";
    let team = Scenario::parse(text).unwrap().team().unwrap();
    let lay = team.layout();
    let (m1, ml, k, l) = (
        team.quads()[0].mass,
        team.load().mass,
        team.cables()[0].stiffness,
        team.cables()[0].length,
    );
    let s0 = 0.05;
    let w = (k * (1.0 / m1 + 1.0 / ml)).sqrt();
    let mut x0 = vec![0.0; lay.state_len()];
    for i in 0..2 {
        x0[lay.quad_quaternion(i).start] = 1.0;
    }
    x0[lay.quad_position(0).start + 2] = l + s0;
    x0[lay.quad_position(1).start] = 0.5;
    let settings = SimSettings {
        t_final: 3.5,
        sample_dt: 1e-3,
        integrator: adaptive(1e-12),
    };
    let trace = simulate(&team, &ZeroController, &x0, &settings, None).unwrap();

    let (quarter, half, drift) = (
        std::f64::consts::FRAC_PI_2 / w,
        std::f64::consts::PI / w,
        2.0 * l / (s0 * w),
    );
    let t1 = quarter;
    let t2 = t1 + drift;
    let t3 = t2 + half;
    let t4 = t3 + drift;
    let t5 = t4 + half;
    let expected = [
        (t1, CableState::Slack),
        (t2, CableState::Taut),
        (t3, CableState::Slack),
        (t4, CableState::Taut),
        (t5, CableState::Slack),
    ];
    assert_eq!(trace.switches.len(), 5, "{:?}", trace.switches);
    for (s, (t, to)) in trace.switches.iter().zip(expected) {
        assert_eq!((s.cable, s.to), (0, to));
        println!("switch to {to:?} at {t:.12} s: error {:.2e} s", s.t - t);
        // Each switch is located to 1e-12 s on a state accurate to the run's 1e-12
        // tolerance, which shifts later switches by up to 2.6e-11 s (seen).
        assert!(
            (s.t - t).abs() < 1e-10,
            "switch at {} s, closed form {} s: error {:e}",
            s.t,
            t,
            s.t - t
        );
    }
    // Cable length against the closed form at every sample.
    let mut worst = 0.0f64;
    for kk in 0..trace.len() {
        let t = trace.times[kk];
        let len = team.stretches(trace.state(kk))[0] + l;
        let exact = if t <= t1 {
            l + s0 * (w * t).cos()
        } else if t <= t2 {
            (l - s0 * w * (t - t1)).abs()
        } else if t <= t3 {
            l + s0 * (w * (t - t2)).sin()
        } else if t <= t4 {
            (l - s0 * w * (t - t3)).abs()
        } else if t <= t5 {
            l + s0 * (w * (t - t4)).sin()
        } else {
            l - s0 * w * (t - t5)
        };
        worst = worst.max((len - exact).abs());
    }
    println!("worst length error {worst:e} m");
    // 3.5e-11 m seen at tolerance 1e-12 over 4 s with five switches.
    assert!(worst < 1e-9, "length error {worst:e}");
}

#[test]
fn quaternions_stay_unit() {
    let team = Team::open("paper4").unwrap();
    let lay = team.layout();
    let (mut x0, u) = perturbed_formation(&team, 3, 0.05);
    for i in 0..team.n() {
        x0[lay.quad_rate(i)].copy_from_slice(&[4.0, -7.0, 9.0]); // tumbling fast
    }
    for integrator in [Integrator::Rk4 { dt: 1e-3 }, adaptive(1e-9)] {
        let settings = SimSettings {
            t_final: 2.0,
            sample_dt: 0.01,
            integrator,
        };
        let trace = simulate(
            &team,
            &slung::ConstantController { thrusts: u.clone() },
            &x0,
            &settings,
            None,
        )
        .unwrap();
        for k in 0..trace.len() {
            for i in 0..team.n() {
                let q = &trace.state(k)[lay.quad_quaternion(i)];
                let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!((norm - 1.0).abs() < 1e-12, "|q| = {norm}");
            }
        }
    }
}

fn dual_jacobian(team: &Team, x: &[f64], u: &[f64]) -> Vec<f64> {
    let (nx, nu) = (x.len(), u.len());
    let mut jac = vec![0.0; nx * (nx + nu)];
    let mut dx = vec![Dual64::from(0.0); nx];
    let mut f = vec![0.0; nx];
    team.f(x, u, &mut f);
    for j in 0..nx + nu {
        let seed = |i: usize, v: f64| {
            if i == j {
                Dual64::new(v, 1.0)
            } else {
                Dual64::from(v)
            }
        };
        let xd: Vec<Dual64> = x.iter().enumerate().map(|(i, v)| seed(i, *v)).collect();
        let ud: Vec<Dual64> = u.iter().enumerate().map(|(i, v)| seed(nx + i, *v)).collect();
        team.f(&xd, &ud, &mut dx);
        for i in 0..nx {
            jac[i * (nx + nu) + j] = dx[i].eps;
            assert_eq!(dx[i].re, f[i], "the dual path computes the same values");
        }
    }
    jac
}

#[test]
fn dual_jacobian_matches_finite_differences() {
    for name in ["paper3", "mixed4"] {
        let team = Team::open(name).unwrap();
        let lay = team.layout();
        let (taut, u) = perturbed_formation(&team, 11, 0.002);
        assert!(team.modes(&taut).iter().all(|m| *m));
        let mut slack = taut.clone();
        slack[lay.load_position().start + 2] += 0.3;
        assert!(team.modes(&slack).iter().all(|m| !*m));
        for x in [taut, slack] {
            let jac = dual_jacobian(&team, &x, &u);
            let nx = x.len();
            let xu: Vec<f64> = x.iter().chain(&u).copied().collect();
            let err = finite_difference_error(|z, out| team.f(&z[..nx], &z[nx..], out), &xu, nx, &jac, 1e-6);
            assert!(err < 1e-6, "{name}: relative Jacobian error {err:e}");
        }
    }
}
