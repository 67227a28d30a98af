//! Linearisation and LQR: Jacobians against finite differences, Riccati
//! residuals, a closed-form case, the Riccati ODE against the sign function, stability,
//! bad input, and the paper's Fig. 4 experiment.

use crate::common;

use faer::Mat;
use slung::control::riccati::max_real_eigenvalue;
use slung::control::{
    LqrError, LqrWeights, RiccatiMethod, RiccatiSettings, TvlqrController, care_residual, finite_horizon_lqr,
    lqr, solve_care, tvlqr,
};
use slung::linearize::{error_rhs, linearize};
use slung::math::finite_difference_error;
use slung::pipeline::{LqrCatch, perturb};
use slung::sim::{SimSettings, simulate};
use slung::trajectory::SampledTrajectory;
use slung::{Scenario, Team, symmetric_formation};

fn team(n: usize) -> Team {
    Scenario::parse(&format!("[team]\ncount = {n}\n"))
        .unwrap()
        .team()
        .unwrap()
}

fn rows(m: &Mat<f64>) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
}

#[test]
fn linearization_matches_finite_differences_through_the_retraction() {
    for name in ["paper3", "mixed4"] {
        let team = Team::open(name).unwrap();
        let lay = team.layout();
        let (taut, u) = common::perturbed_formation(&team, 21, 0.002);
        let mut slack = taut.clone();
        slack[lay.load_position().start + 2] += 0.3;
        // A tumbling state too, so the rotation terms -w_n x dθ are exercised.
        let mut spinning = taut.clone();
        for i in 0..team.n() {
            spinning[lay.quad_rate(i)].copy_from_slice(&[1.5, -2.0, 0.7]);
        }
        for x in [taut, slack, spinning] {
            let lin = linearize(&team, &x, &u);
            let (ne, nu) = (lay.error_len(), lay.input_len());
            let mut f_nom = vec![0.0; lay.state_len()];
            team.f(&x, &u, &mut f_nom);
            let g = |z: &[f64], out: &mut [f64]| error_rhs(&team, &x, &u, &f_nom, &z[..ne], &z[ne..], out);
            let mut jac = vec![0.0; ne * (ne + nu)];
            for i in 0..ne {
                for j in 0..ne {
                    jac[i * (ne + nu) + j] = lin.a[(i, j)];
                }
                for j in 0..nu {
                    jac[i * (ne + nu) + ne + j] = lin.b[(i, j)];
                }
            }
            let err = finite_difference_error(g, &vec![0.0; ne + nu], ne, &jac, 1e-6);
            assert!(err < 1e-6, "{name}: relative error {err:e}");
        }
    }
}

#[test]
fn care_residual_is_tiny_about_every_formation() {
    let (mut worst, mut designs) = (0.0f64, 0);
    for n in 2..=16 {
        let team = team(n);
        for deg in [15.0, 30.0, 45.0] {
            // Every one of these formations exists (none is skipped).
            let eq = symmetric_formation(&team, f64::to_radians(deg), [0.0; 3], 0.4).unwrap();
            let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(team.layout())).unwrap();
            let c = &design.care;
            worst = worst.max(c.residual);
            designs += 1;
            // Newton refinement leaves the relative residual at rounding of the
            // products (2e-13 to 9e-13 seen); 3e-12 is a few times that.
            assert!(c.residual <= 3e-12, "n={n} {deg} deg: residual {:e}", c.residual);
            // Independent check of closed-loop stability.
            let lin = &design.linearization;
            let acl = &lin.a - &lin.b * &c.k;
            let re = max_real_eigenvalue(acl.as_ref());
            assert!(
                re < 0.0 && c.stable(),
                "n={n}: closed-loop eigenvalue with real part {re}"
            );
        }
    }
    println!("CARE: worst relative residual {worst:.2e} over {designs} formations, n = 2..16");
    assert_eq!(designs, 45);
    let mixed = Team::open("mixed4").unwrap();
    let eq = symmetric_formation(&mixed, 0.5, [0.0; 3], 0.0).unwrap();
    let design = lqr(&mixed, &eq.state, &eq.input, &LqrWeights::paper(mixed.layout())).unwrap();
    println!("CARE: mixed4 residual {:.2e}", design.care.residual);
    assert!(design.care.residual <= 3e-12 && design.care.stable());
}

#[test]
fn double_integrator_has_the_textbook_solution() {
    // x'' = u, Q = I, R = 1: S = [[sqrt 3, 1], [1, sqrt 3]], K = [1, sqrt 3].
    let a = Mat::from_fn(2, 2, |i, j| if i == 0 && j == 1 { 1.0 } else { 0.0 });
    let b = Mat::from_fn(2, 1, |i, _| if i == 1 { 1.0 } else { 0.0 });
    let q = Mat::<f64>::identity(2, 2);
    let r = Mat::<f64>::identity(1, 1);
    let sol = solve_care(a.as_ref(), b.as_ref(), q.as_ref(), r.as_ref()).unwrap();
    let s3 = 3f64.sqrt();
    let exact = [s3, 1.0, 1.0, s3];
    for (v, e) in rows(&sol.s).iter().zip(exact) {
        assert!((v - e).abs() < 1e-13, "{v} vs {e}");
    }
    assert!((sol.k[(0, 0)] - 1.0).abs() < 1e-13 && (sol.k[(0, 1)] - s3).abs() < 1e-13);
    // Closed-loop eigenvalues -(sqrt 3 ± i)/2: real part -sqrt(3)/2.
    assert!((sol.max_closed_loop_real + s3 / 2.0).abs() < 1e-12);
}

#[test]
fn bad_problems_get_clear_errors() {
    let a = Mat::<f64>::identity(2, 2);
    let b = Mat::<f64>::zeros(2, 1);
    let q = Mat::<f64>::identity(2, 2);
    let r = Mat::<f64>::identity(1, 1);
    // Unstable and uncontrollable.
    assert!(matches!(
        solve_care(a.as_ref(), b.as_ref(), q.as_ref(), r.as_ref()),
        Err(LqrError::NotStabilizable { .. })
    ));
    let b = Mat::from_fn(2, 1, |_, _| 1.0);
    let bad_r = Mat::from_fn(1, 1, |_, _| -1.0);
    assert!(matches!(
        solve_care(a.as_ref(), b.as_ref(), q.as_ref(), bad_r.as_ref()),
        Err(LqrError::RNotPositiveDefinite { .. })
    ));
    // R = 0 is not positive definite either (its smallest eigenvalue equals the bound).
    let zero_r = Mat::<f64>::zeros(1, 1);
    assert!(matches!(
        solve_care(a.as_ref(), b.as_ref(), q.as_ref(), zero_r.as_ref()),
        Err(LqrError::RNotPositiveDefinite { .. })
    ));
    let bad_q = Mat::from_fn(2, 2, |i, j| if i == j { -1.0 } else { 0.0 });
    assert!(matches!(
        solve_care(a.as_ref(), b.as_ref(), bad_q.as_ref(), r.as_ref()),
        Err(LqrError::NotPositiveSemidefinite { what: "Q", .. })
    ));
    let asym = Mat::from_fn(2, 2, |i, j| if i == 0 && j == 1 { 1.0 } else { 0.0 });
    assert!(matches!(
        solve_care(a.as_ref(), b.as_ref(), asym.as_ref(), r.as_ref()),
        Err(LqrError::NotSymmetric { .. })
    ));
    let wrong = Mat::<f64>::identity(3, 3);
    let e = solve_care(a.as_ref(), b.as_ref(), wrong.as_ref(), r.as_ref()).unwrap_err();
    assert!(e.to_string().contains("`Q` is 3x3, expected 2x2"), "{e}");
    // `stable` is the sign of the slowest closed-loop mode: a design with a mode on
    // the imaginary axis is not stable.
    let da = Mat::from_fn(2, 2, |i, j| if i == 0 && j == 1 { 1.0 } else { 0.0 });
    let db = Mat::from_fn(2, 1, |i, _| if i == 1 { 1.0 } else { 0.0 });
    let good = solve_care(da.as_ref(), db.as_ref(), q.as_ref(), r.as_ref()).unwrap();
    assert!(good.stable() && good.max_closed_loop_real < 0.0);
    let marginal = slung::control::CareSolution {
        max_closed_loop_real: 0.0,
        ..good
    };
    assert!(!marginal.stable());
}

#[test]
fn riccati_ode_run_long_converges_to_the_sign_function_solution() {
    let team = team(2);
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let w = LqrWeights::paper(lay);
    let inf = lqr(&team, &eq.state, &eq.input, &w).unwrap();
    // From S(T) = Q: the slowest closed-loop mode decays as exp(2 Re(λ) τ); after 25 s it
    // is below 1e-11 of S, far below the integration tolerance.
    let decay = (2.0 * inf.care.max_closed_loop_real * 25.0).exp();
    assert!(decay < 1e-11, "slow mode {decay:e}");
    let (g, _) = (&inf.linearization.b * inf.linearization.b.transpose(), ());
    for method in [RiccatiMethod::Integrate, RiccatiMethod::Exact] {
        let settings = RiccatiSettings {
            rtol: 1e-10,
            atol: 1e-10,
            knot_dt: 0.05,
            method,
        };
        let fh = finite_horizon_lqr(
            &team,
            &eq.state,
            &eq.input,
            &w,
            Some(w.q.as_ref()),
            25.0,
            &settings,
        )
        .unwrap();
        let rel = (&fh.s[0] - &inf.care.s).norm_max() / inf.care.s.norm_max();
        // The end condition holds, and the Riccati residual of S(0) is small.
        assert!((&fh.s[fh.s.len() - 1] - &w.q).norm_max() < 1e-12);
        let res = care_residual(
            inf.linearization.a.as_ref(),
            g.as_ref(),
            w.q.as_ref(),
            fh.s[0].as_ref(),
        );
        println!(
            "{method:?}: |S(0) - S_inf| / |S_inf| = {rel:.2e}, CARE residual of S(0) {res:.2e}, after {} steps",
            fh.stats.steps
        );
        // Exact propagation is exact up to the rounding of 500 products with exp(M h)
        // (7.8e-14 seen, residual 6e-14); the integrated equation meets its tolerance of
        // 1e-10 (4.4e-12 seen; its residual, which weighs the error by |A| and |S G|,
        // 3e-10). The bounds are about ten times what is seen.
        let (rel_bound, res_bound) = match method {
            RiccatiMethod::Exact => (1e-12, 1e-12),
            RiccatiMethod::Integrate => (5e-11, 3e-9),
        };
        assert!(rel < rel_bound, "{method:?}: {rel:e}");
        assert!(res < res_bound, "{method:?}: {res:e}");
    }
    // Default Qf = S_inf: the solution is S_inf throughout.
    let fh = finite_horizon_lqr(
        &team,
        &eq.state,
        &eq.input,
        &w,
        None,
        10.0,
        &RiccatiSettings::default(),
    )
    .unwrap();
    assert!(fh.s.iter().all(|s| (s - &inf.care.s).norm_max() == 0.0));
}

#[test]
fn exact_propagation_agrees_with_the_integrated_riccati_equation() {
    let team = team(3);
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let paper = LqrWeights::paper(team.layout());
    // The paper's R = I, and an R that is not the identity (the integrator then works
    // through R's Cholesky factor).
    let m = team.layout().input_len();
    let uneven = LqrWeights {
        q: paper.q.clone(),
        r: Mat::from_fn(
            m,
            m,
            |i, j| if i == j { 0.5 + 0.25 * (i % 7) as f64 } else { 0.0 },
        ),
    };
    for (label, w) in [("R = I", paper), ("R diagonal, uneven", uneven)] {
        let run = |method| {
            let s = RiccatiSettings {
                rtol: 1e-11,
                atol: 1e-11,
                knot_dt: 0.05,
                method,
            };
            finite_horizon_lqr(&team, &eq.state, &eq.input, &w, Some(w.q.as_ref()), 3.0, &s).unwrap()
        };
        let (exact, integrated) = (run(RiccatiMethod::Exact), run(RiccatiMethod::Integrate));
        assert_eq!(exact.times.len(), integrated.times.len());
        let mut worst = 0.0f64;
        for (k, (a, b)) in exact.s.iter().zip(&integrated.s).enumerate() {
            assert!((exact.times[k] - integrated.times[k]).abs() < 1e-12);
            worst = worst.max((a - b).norm_max() / b.norm_max());
        }
        println!("{label}: exact vs integrated, worst relative difference {worst:e}");
        // The integrator's global error at tolerance 1e-11 over 3 s (4e-10 seen).
        assert!(worst < 4e-9, "{label}: {worst:e}");
    }
}

/// TVLQR linearises on its knot grid and interpolates A(t), B(t) linearly between:
/// halving the knot spacing about a moving nominal cuts the change in S(0) about
/// fourfold (second order), where holding each knot's A, B would only halve it.
#[test]
fn tvlqr_interpolates_its_linearisations_to_second_order() {
    let team = team(3);
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let w = LqrWeights::paper(team.layout());
    let plan = slung::flatness::plan_flat(
        &team,
        &eq,
        &slung::flatness::Waypoints::new(vec![0.0, 3.0], vec![[0.0; 3], [1.0, 0.5, 0.2]]),
        &slung::flatness::FlatSettings::default(),
    )
    .unwrap();
    let settings = |knot_dt: f64| RiccatiSettings {
        rtol: 1e-12,
        atol: 1e-12,
        knot_dt,
        method: RiccatiMethod::Integrate,
    };
    let s0 = |knot_dt: f64| tvlqr(&team, &plan, &w, None, &settings(knot_dt)).unwrap().s[0].clone();
    let (a, b, c) = (s0(0.06), s0(0.03), s0(0.015));
    let (d1, d2) = ((&a - &b).norm_max(), (&b - &c).norm_max());
    println!(
        "TVLQR S(0) changes {d1:.3e} then {d2:.3e} when the knots halve: ratio {:.2}",
        d1 / d2
    );
    assert!(d1 / d2 > 3.0 && d1 / d2 < 5.0, "ratio {}", d1 / d2);
    // The same plan 2 s later: the design is the same, knot for knot.
    let later = slung::flatness::plan_flat(
        &team,
        &eq,
        &slung::flatness::Waypoints::new(vec![2.0, 5.0], vec![[0.0; 3], [1.0, 0.5, 0.2]]),
        &slung::flatness::FlatSettings::default(),
    )
    .unwrap();
    let shifted = tvlqr(&team, &later, &w, None, &settings(0.015)).unwrap();
    assert!((shifted.times[0] - 2.0).abs() < 1e-12);
    let rel = (&shifted.s[0] - &c).norm_max() / c.norm_max();
    println!("TVLQR about the plan 2 s later: S differs by {rel:.1e} (relative)");
    // Only the rounding of the shifted knot times differs (3e-15 seen).
    assert!(rel < 1e-12, "{rel:e}");
}

#[test]
fn tvlqr_about_a_constant_nominal_is_finite_horizon_lqr() {
    let team = team(3);
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let w = LqrWeights::paper(lay);
    let settings = RiccatiSettings {
        knot_dt: 0.05,
        method: RiccatiMethod::Integrate,
        ..Default::default()
    };
    let nominal = SampledTrajectory::constant(lay, &eq.state, &eq.input, 0.0, 2.0).unwrap();
    let tv = tvlqr(&team, &nominal, &w, None, &settings).unwrap();
    let fh = finite_horizon_lqr(
        &team,
        &eq.state,
        &eq.input,
        &w,
        Some(w.q.as_ref()),
        2.0,
        &settings,
    )
    .unwrap();
    assert_eq!(tv.times, fh.times);
    for (a, b) in tv.s.iter().zip(&fh.s) {
        assert!((a - b).norm_max() <= 1e-12 * b.norm_max());
    }
}

#[test]
fn tvlqr_tracks_a_moving_formation() {
    // The formation translating at constant velocity is an exact trajectory.
    let team = team(3);
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let v = [0.8, -0.3, 0.2];
    let (t_end, dt) = (4.0, 0.1);
    let knots = (t_end / dt) as usize + 1;
    let mut states = Vec::new();
    let mut inputs = Vec::new();
    let mut times = Vec::new();
    for k in 0..knots {
        let t = k as f64 * dt;
        let mut x = eq.state.clone();
        for r in (0..team.n())
            .map(|i| (lay.quad_position(i), lay.quad_velocity(i)))
            .chain([(lay.load_position(), lay.load_velocity())])
        {
            for c in 0..3 {
                x[r.0.start + c] += v[c] * t;
                x[r.1.start + c] = v[c];
            }
        }
        times.push(t);
        states.extend(x);
        inputs.extend_from_slice(&eq.input);
    }
    let nominal = SampledTrajectory::new(lay, times, states, inputs).unwrap();
    let design = tvlqr(
        &team,
        &nominal,
        &LqrWeights::paper(lay),
        None,
        &RiccatiSettings::default(),
    )
    .unwrap();
    let controller = TvlqrController::new(&design, &team);
    let x0 = perturb(&team, &eq, 4, 0.05, 5f64.to_radians());
    let trace = simulate(
        &team,
        &controller,
        &x0,
        &SimSettings {
            t_final: t_end,
            ..Default::default()
        },
        None,
    )
    .unwrap();
    let mut x_nom = vec![0.0; lay.state_len()];
    slung::trajectory::Trajectory::state(&nominal, t_end, &mut x_nom);
    let xf = trace.final_state();
    let err: f64 = lay
        .load_position()
        .map(|j| (xf[j] - x_nom[j]).powi(2))
        .sum::<f64>()
        .sqrt();
    let err0: f64 = lay
        .load_position()
        .map(|j| (x0[j] - eq.state[j]).powi(2))
        .sum::<f64>()
        .sqrt();
    println!("load tracking error {err0:e} -> {err:e} m");
    assert!(err < 0.1 * err0, "tracking error {err:e} from {err0:e}");
}

#[test]
fn fig4_lqr_catches_a_dropped_load_and_settles() {
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start + 2] += 0.3;
    let run = LqrCatch::default().run(&team, &eq, &x0).unwrap();
    println!(
        "first all taut {:?} s, taut from {:?} s, final load error {:e} m, saturated {:.4}, {} switches",
        run.first_all_taut,
        run.stays_taut_from,
        run.final_load_error,
        run.trace.stats.saturated_fraction,
        run.trace.switches.len()
    );
    assert!(run.first_all_taut.is_some_and(|t| t > 0.1 && t < 1.0));
    assert!(run.stays_taut_from.is_some_and(|t| t < 8.0));
    assert!(
        run.final_load_error < 1e-4,
        "final load error {:e}",
        run.final_load_error
    );
    // The catch stays within the rotor limits (the simulator reports any clamping).
    assert_eq!(run.trace.stats.saturated_fraction, 0.0);
    // Seeded random starts: positions up to 0.2 m, attitudes up to 15 degrees. The
    // slowest closed-loop mode (real part about -0.67 /s with the paper's weights) bounds
    // how fast a 0.2 m load offset can shrink: by about exp(-6.7) = 1.2e-3 in 10 s. So the
    // criterion is that decay: within 2x of it, and every cable taut at the end.
    let rate = run.lqr.care.max_closed_loop_real;
    for seed in 0..4 {
        let x0 = perturb(&team, &eq, seed, 0.2, 15f64.to_radians());
        let start: f64 = lay
            .load_position()
            .map(|j| (x0[j] - eq.state[j]).powi(2))
            .sum::<f64>()
            .sqrt();
        let run = LqrCatch::default().run(&team, &eq, &x0).unwrap();
        let bound = 2.0 * start.max(0.2) * (rate * 10.0).exp();
        println!(
            "seed {seed}: load error {start:.3} -> {:e} m (bound {bound:.1e}), saturated {:.4}",
            run.final_load_error, run.trace.stats.saturated_fraction
        );
        assert!(
            run.final_load_error < bound,
            "seed {seed}: {:e}",
            run.final_load_error
        );
        assert!(
            run.stays_taut_from.is_some(),
            "seed {seed}: cables not taut at the end"
        );
    }
}

#[test]
fn lqr_controllers_saturate_to_the_rotor_limits() {
    use slung::Controller;
    let team = Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let w = LqrWeights::paper(lay);
    let design = lqr(&team, &eq.state, &eq.input, &w).unwrap();
    let fh = finite_horizon_lqr(
        &team,
        &eq.state,
        &eq.input,
        &w,
        None,
        2.0,
        &RiccatiSettings::default(),
    )
    .unwrap();
    let controllers: [Box<dyn Controller>; 2] = [
        Box::new(slung::control::LqrController::new(&design, &team)),
        Box::new(TvlqrController::new(&fh, &team)),
    ];
    // Far from the nominal the unsaturated law asks for far more than 4 N (and less than 0).
    let x = perturb(&team, &eq, 9, 1.5, 1.0);
    for c in &controllers {
        let mut u = vec![0.0; lay.input_len()];
        c.control(0.5, &x, &mut u);
        assert!(u.iter().all(|v| (0.0..=4.0).contains(v)), "{u:?}");
        assert!(
            u.iter().any(|v| *v == 0.0 || *v == 4.0),
            "some rotor saturates: {u:?}"
        );
        // At the nominal, the nominal thrusts.
        c.control(0.5, &eq.state, &mut u);
        for (a, b) in u.iter().zip(&eq.input) {
            assert!((a - b).abs() < 1e-12);
        }
    }
}
