//! Rigid-body loads (MODEL.md "Rigid-body loads"): the scenario keys and their errors,
//! physics that decides (energy, angular momentum, the reduction to a point load with
//! every attachment at the centre of mass, the free rigid body, Jacobians against finite
//! differences, unit quaternions), the closed-form formations, and LQR catching a
//! dropped, tilted box.

use slung::control::{LqrController, LqrWeights, lqr};
use slung::dynamics::StateError;
use slung::equilibrium::{EquilibriumSettings, EquilibriumSolution, Start, find_equilibrium, solve_from};
use slung::linearize::{error_rhs, linearize};
use slung::math::finite_difference_error;
use slung::model::{LoadKind, RigidBody};
use slung::ode::{AdaptiveSettings, Integrator};
use slung::sim::{SimSettings, simulate};
use slung::{Scenario, ScenarioError, Team, ZeroController, symmetric_formation};

fn adaptive(tol: f64) -> Integrator {
    Integrator::Adaptive(AdaptiveSettings {
        rtol: tol,
        atol: tol,
        ..AdaptiveSettings::default()
    })
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn invalid(text: &str) -> (String, String) {
    match Scenario::parse(text).and_then(|s| s.team()) {
        Err(ScenarioError::Invalid { field, reason }) => (field, reason),
        other => panic!("expected an invalid field for\n{text}\ngot {other:?}"),
    }
}

#[test]
fn the_scenario_keys_follow_model_md() {
    let team = Team::open("box4").unwrap();
    assert_eq!(team.load_kind(), LoadKind::Rigid);
    let body = team.rigid_body().unwrap();
    // The uniform box: m/12 (b^2 + c^2, a^2 + c^2, a^2 + b^2) for 1.2 kg, 0.8 x 0.5 x 0.2 m.
    let j = RigidBody::box_inertia(1.2, [0.8, 0.5, 0.2]);
    assert_eq!(body.inertia, j);
    assert!((j[0] - 0.029).abs() < 1e-12 && (j[1] - 0.068).abs() < 1e-12 && (j[2] - 0.089).abs() < 1e-12);
    assert_eq!(body.attachments[1], [0.0, 0.25, 0.1]);
    let lay = team.layout();
    assert_eq!(
        (lay.state_len(), lay.error_len(), lay.input_len()),
        (13 * 4 + 13, 12 * 4 + 12, 16)
    );
    // Default attachments: on the top face, rho = min(a, b) / 2, 120 degrees apart.
    let tri = Team::open("triangle3").unwrap();
    let r = &tri.rigid_body().unwrap().attachments;
    for (i, p) in r.iter().enumerate() {
        let a = std::f64::consts::TAU * i as f64 / 3.0;
        assert!((p[0] - 0.3 * a.cos()).abs() < 1e-15 && (p[1] - 0.3 * a.sin()).abs() < 1e-15);
        assert_eq!(p[2], 0.025);
    }
    // A point load is unchanged: the old layout.
    assert_eq!(Team::open("paper3").unwrap().layout().state_len(), 45);
    let cases = [
        (
            "[load]\nkind = \"blob\"\n[team]\ncount = 3\n",
            "load.kind",
            "\"rigid\"",
        ),
        (
            "[load]\nkind = \"rigid\"\nattachments = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]]\n[team]\ncount = 3\n",
            "load.inertia",
            "size",
        ),
        (
            "[load]\nkind = \"rigid\"\ninertia = [0.01, 0.01, 0.01]\n[team]\ncount = 3\n",
            "load.attachments",
            "size",
        ),
        (
            "[load]\nkind = \"rigid\"\nsize = [0.4, 0.4, 0.1]\nattachments = [[0.1, 0.0, 0.0]]\n[team]\ncount = 3\n",
            "load.attachments",
            "3 cables",
        ),
        (
            "[load]\nkind = \"rigid\"\nsize = [0.4, -0.4, 0.1]\n[team]\ncount = 3\n",
            "load.size[1]",
            "positive",
        ),
        (
            "[load]\nkind = \"rigid\"\ninertia = [0.01, 0.0, 0.01]\nsize = [0.4, 0.4, 0.1]\n[team]\ncount = 3\n",
            "load.inertia[1]",
            "positive",
        ),
        (
            "[load]\nkind = \"rigid\"\nsize = [0.4, 0.4, 0.1]\nattachments = [[0.1, 0.0, nan], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]]\n[team]\ncount = 3\n",
            "load.attachments[0][2]",
            "finite",
        ),
        (
            "[load]\nsize = [0.4, 0.4, 0.1]\n[team]\ncount = 3\n",
            "load.size",
            "rigid",
        ),
        (
            "[load]\ninertia = [0.01, 0.01, 0.01]\n[team]\ncount = 3\n",
            "load.inertia",
            "rigid",
        ),
        (
            "[load]\nattachments = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]\n[team]\ncount = 2\n",
            "load.attachments",
            "rigid",
        ),
    ];
    for (text, field, word) in cases {
        let (f, reason) = invalid(text);
        assert_eq!(f, field, "{text}: {reason}");
        assert!(
            reason.contains(word),
            "{text}: `{reason}` should mention `{word}`"
        );
    }
    // Exactly three numbers per vector.
    let err =
        Scenario::parse("[load]\nkind = \"rigid\"\nsize = [0.4, 0.4]\n[team]\ncount = 3\n").unwrap_err();
    assert!(err.to_string().contains("exactly 3 numbers"), "{err}");
}

/// box4 stretched, moving and spinning, no thrust, undamped: the load's rotation trades
/// energy with the cables, and the total is conserved to the integrator's accuracy.
fn swinging_box(team: &Team) -> Vec<f64> {
    let eq = symmetric_formation(team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let lay = team.layout();
    let mut x = eq.state.clone();
    let mut rng = slung::math::SplitMix64(11);
    for i in 0..team.n() {
        let p = lay.quad_position(i).start;
        for k in 0..3 {
            x[p + k] += 0.06 * rng.symmetric();
            x[lay.quad_velocity(i).start + k] = 0.5 * rng.symmetric();
            x[lay.quad_rate(i).start + k] = 2.0 * rng.symmetric();
        }
        x[p + 2] += 0.08; // stretched
    }
    let w = lay.load_rate().unwrap().start;
    x[w..w + 3].copy_from_slice(&[0.8, -0.5, 1.2]);
    let v = lay.load_velocity().start;
    x[v..v + 3].copy_from_slice(&[0.3, -0.2, 0.1]);
    x
}

#[test]
fn energy_and_angular_momentum_are_conserved_without_thrust() {
    let team = Team::open("box4").unwrap();
    let x0 = swinging_box(&team);
    let settings = SimSettings {
        t_final: 3.0,
        sample_dt: 0.01,
        integrator: adaptive(1e-11),
    };
    let trace = simulate(&team, &ZeroController, &x0, &settings, None).unwrap();
    let drift = trace.relative_energy_drift(&team);
    // Rotation is part of the exchange: the load's spin energy changes along the run.
    let lay = team.layout();
    let spin = |k: usize| {
        let w = &trace.state(k)[lay.load_rate().unwrap()];
        let j = team.rigid_body().unwrap().inertia;
        0.5 * (j[0] * w[0] * w[0] + j[1] * w[1] * w[1] + j[2] * w[2] * w[2])
    };
    let (lo, hi) = (0..trace.len())
        .map(spin)
        .fold((f64::INFINITY, 0.0f64), |(a, b), e| (a.min(e), b.max(e)));
    println!(
        "box4, no thrust, 3 s: {} switches, relative energy drift {drift:.2e}, load spin energy {lo:.4} .. {hi:.4} J",
        trace.switches.len()
    );
    assert!(
        hi - lo > 0.01,
        "the load's rotation exchanges energy: {lo} .. {hi}"
    );
    assert!(drift < 1e-8, "relative energy drift {drift:e}");
    // Angular momentum about the centre of mass (uniform gravity has no torque there).
    let mut worst = 0.0f64;
    let h0 = team.angular_momentum(&x0, team.center_of_mass(&x0));
    for k in 0..trace.len() {
        let x = trace.state(k);
        let h = team.angular_momentum(x, team.center_of_mass(x));
        worst = worst.max(norm([h[0] - h0[0], h[1] - h0[1], h[2] - h0[2]]));
    }
    println!(
        "angular momentum about the centre of mass: drift {worst:.2e} of {:.3} kg m^2/s",
        norm(h0)
    );
    assert!(worst < 1e-8 * norm(h0).max(1.0), "{worst:e}");
    // Its value, not only its constancy: the box spinning alone at rest among still
    // quadrotors has `R_L J_L w_L` about any point; quadrotor 0 moving alone at `v` adds
    // `m (x_0 - about) x v`.
    let mut x = swinging_box(&team);
    for i in 0..team.n() {
        for r in [lay.quad_velocity(i), lay.quad_rate(i)] {
            x[r].fill(0.0);
        }
    }
    x[lay.load_velocity()].fill(0.0);
    let q: [f64; 4] = x[lay.load_quaternion().unwrap()].try_into().unwrap();
    let w = &x[lay.load_rate().unwrap()];
    let j = team.rigid_body().unwrap().inertia;
    let rl = slung::math::quat_to_matrix(q);
    let jw = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
    let spin: [f64; 3] = std::array::from_fn(|a| (0..3).map(|b| rl[a][b] * jw[b]).sum());
    let about = [0.3, -0.2, 0.1];
    let h = team.angular_momentum(&x, about);
    assert!(
        norm([h[0] - spin[0], h[1] - spin[1], h[2] - spin[2]]) < 1e-14,
        "{h:?} {spin:?}"
    );
    x[lay.load_rate().unwrap()].fill(0.0);
    let v = [0.4, -0.1, 0.7];
    x[lay.quad_velocity(0)].copy_from_slice(&v);
    let p = &x[lay.quad_position(0)];
    let r = [p[0] - about[0], p[1] - about[1], p[2] - about[2]];
    let m = team.quads()[0].mass;
    let want = slung::math::cross(r, v).map(|c| m * c);
    let h = team.angular_momentum(&x, about);
    assert!(
        norm([h[0] - want[0], h[1] - want[1], h[2] - want[2]]) < 1e-14,
        "{h:?} {want:?}"
    );
    // The load's quaternion stays unit.
    for k in 0..trace.len() {
        let q = &trace.state(k)[lay.load_quaternion().unwrap()];
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() < 1e-12, "|q_L| = {n}");
    }
}

/// Damped cables on a spinning box dissipate exactly their damping's power: along
/// `f` (no thrust), the energy's rate equals `-sum (T_i - K_i s_i) ds_i/dt`, with the
/// tensions from [`Team::tensions`] and the stretch rates by central differences along
/// `f` (step 1e-6: truncation near 1e-12, rounding near 1e-10 of the energy; asserted
/// to 1e-6 of the dissipated power). The cables' attachment points move with the box's
/// spin, `v_L + R (w x r_i)`, in both.
#[test]
fn damped_cables_on_a_spinning_box_dissipate_their_damping_power() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/box4.toml"))
        .unwrap()
        + "\n[cable]\ndamping = 2.0\n";
    let team = Scenario::parse(&text).unwrap().team().unwrap();
    let x = swinging_box(&team);
    let lay = team.layout();
    let u = vec![0.0; lay.input_len()];
    let mut dx = vec![0.0; lay.state_len()];
    team.f(&x, &u, &mut dx);
    let h = 1e-6;
    let along = |s: f64| -> Vec<f64> { x.iter().zip(&dx).map(|(a, b)| a + s * b).collect() };
    let rate = (team.energy(&along(h)) - team.energy(&along(-h))) / (2.0 * h);
    let (sp, sm) = (team.stretches(&along(h)), team.stretches(&along(-h)));
    let tensions = team.tensions(&x);
    let stretch = team.stretches(&x);
    let mut power = 0.0;
    for i in 0..team.n() {
        if tensions[i] > 0.0 {
            let ds = (sp[i] - sm[i]) / (2.0 * h);
            power += (tensions[i] - team.cables()[i].stiffness * stretch[i]) * ds;
        }
    }
    println!("damped box: energy rate {rate:.9} W, damping power {power:.9} W");
    assert!(power > 0.1, "the cables must be stretching or relaxing: {power}");
    assert!((rate + power).abs() < 1e-6 * power, "{rate} {power}");
}

#[test]
fn attachments_at_the_centre_give_the_point_load_and_a_free_body() {
    // The same team twice: a point load, and a rigid one with every r_i = 0.
    let point = Team::open("paper3").unwrap();
    let q = point.quads().to_vec();
    let c = point.cables().to_vec();
    let body = RigidBody {
        inertia: [0.02, 0.03, 0.04],
        size: None,
        attachments: vec![[0.0; 3]; 3],
    };
    let rigid = Team::new_rigid("centred", point.gravity(), point.load().clone(), body, q, c).unwrap();
    let (lp, lr) = (point.layout(), rigid.layout());
    let eq = symmetric_formation(&point, 0.5, [0.0; 3], 0.0).unwrap();
    let mut xp = eq.state.clone();
    xp[lp.load_position().start + 2] += 0.1; // slack, then taut
    xp[lp.quad_velocity(1).start] = 0.3;
    // The rigid state: the point state with the load's attitude and a spin inserted.
    let mut xr = vec![0.0; lr.state_len()];
    xr[..lp.load_position().end].copy_from_slice(&xp[..lp.load_position().end]);
    let spin = [0.7, -1.1, 0.4];
    xr[lr.load_quaternion().unwrap()].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
    xr[lr.load_velocity()].copy_from_slice(&xp[lp.load_velocity()]);
    xr[lr.load_rate().unwrap()].copy_from_slice(&spin);
    let settings = SimSettings {
        t_final: 2.0,
        sample_dt: 0.01,
        integrator: adaptive(1e-12),
    };
    let tp = simulate(&point, &eq.hover(), &xp, &settings, None).unwrap();
    let tr = simulate(&rigid, &eq.hover(), &xr, &settings, None).unwrap();
    assert_eq!(tp.len(), tr.len());
    let (mut worst, mut h_drift) = (0.0f64, 0.0f64);
    let body = rigid.rigid_body().unwrap();
    let h = |x: &[f64]| {
        let q: [f64; 4] = x[lr.load_quaternion().unwrap()].try_into().unwrap();
        let w = &x[lr.load_rate().unwrap()];
        let r = slung::math::quat_to_matrix(q);
        let jw = [
            body.inertia[0] * w[0],
            body.inertia[1] * w[1],
            body.inertia[2] * w[2],
        ];
        [0, 1, 2].map(|i| r[i][0] * jw[0] + r[i][1] * jw[1] + r[i][2] * jw[2])
    };
    let h0 = h(&xr);
    for k in 0..tp.len() {
        let (a, b) = (tp.state(k), tr.state(k));
        for j in 0..lp.load_position().end {
            worst = worst.max((a[j] - b[j]).abs());
        }
        for (m, n) in lp.load_velocity().zip(lr.load_velocity()) {
            worst = worst.max((a[m] - b[n]).abs());
        }
        let hk = h(b);
        h_drift = h_drift.max(norm([hk[0] - h0[0], hk[1] - h0[1], hk[2] - h0[2]]));
    }
    println!(
        "r_i = 0: {} switches; quadrotors and load position against the point load {worst:.2e}; load's angular momentum drift {h_drift:.2e}",
        tr.switches.len()
    );
    assert_eq!(tp.switches.len(), tr.switches.len());
    assert!(worst < 1e-9, "{worst:e}");
    assert!(h_drift < 1e-10, "{h_drift:e}");
}

#[test]
fn jacobians_match_finite_differences_at_taut_and_slack_states() {
    let team = Team::open("box4").unwrap();
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.4, [0.0; 3], 0.0).unwrap();
    let mut slack = eq.state.clone();
    slack[lay.load_position().start + 2] += 0.4;
    let moving = swinging_box(&team);
    for (name, x) in [
        ("formation", eq.state.clone()),
        ("slack", slack),
        ("moving", moving),
    ] {
        let lin = linearize(&team, &x, &eq.input);
        let (ne, nu) = (lay.error_len(), lay.input_len());
        let mut f_nom = vec![0.0; lay.state_len()];
        team.f(&x, &eq.input, &mut f_nom);
        let g = |z: &[f64], out: &mut [f64]| error_rhs(&team, &x, &eq.input, &f_nom, &z[..ne], &z[ne..], out);
        let mut jac = vec![0.0; ne * (ne + nu)];
        for i in 0..ne {
            for j in 0..ne + nu {
                jac[i * (ne + nu) + j] = if j < ne { lin.a[(i, j)] } else { lin.b[(i, j - ne)] };
            }
        }
        let err = finite_difference_error(g, &vec![0.0; ne + nu], ne, &jac, 1e-6);
        println!("{name}: relative Jacobian error {err:.1e}");
        assert!(err < 1e-6, "{name}: {err:e}");
    }
}

#[test]
fn formations_balance_symmetric_attachments_and_refuse_others() {
    for name in ["box4", "triangle3"] {
        let team = Team::open(name).unwrap();
        for deg in [0.0, 20.0, 35.0] {
            let eq = symmetric_formation(&team, f64::to_radians(deg), [0.3, -0.2, 1.0], 0.0).unwrap();
            let mut dx = vec![0.0; team.layout().state_len()];
            team.f(&eq.state, &eq.input, &mut dx);
            let r = dx.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            assert!(r < 1e-12, "{name} at {deg} degrees: |f| = {r:e}");
        }
    }
    let text = "[load]\nkind = \"rigid\"\ninertia = [0.02, 0.02, 0.03]\nattachments = [[0.3, 0.0, 0.0], [0.0, 0.2, 0.0], [-0.1, -0.1, 0.0]]\n[team]\ncount = 3\n";
    let lopsided = Scenario::parse(text).unwrap().team().unwrap();
    let err = symmetric_formation(&lopsided, 0.3, [0.0; 3], 0.0).unwrap_err();
    assert!(err.to_string().contains("equilibrium program"), "{err}");
    // A zero quaternion for the load is named as such.
    let team = Team::open("box4").unwrap();
    let lay = team.layout();
    let mut x = symmetric_formation(&team, 0.3, [0.0; 3], 0.0).unwrap().state;
    x[lay.load_quaternion().unwrap()].fill(0.0);
    assert!(matches!(
        lay.check_state(&x),
        Err(StateError::ZeroQuaternion { block, .. }) if block == "load.quaternion"
    ));
}

/// The rigid-load analogue of the paper's Fig. 4: box4 raised so every cable is slack
/// and tilted by 10 degrees, caught and settled by LQR about the solved equilibrium.
#[test]
fn lqr_catches_a_dropped_tilted_box() {
    let team = Team::open("box4").unwrap();
    let lay = team.layout();
    let eq = find_equilibrium(&team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(lay)).unwrap();
    println!(
        "box4 LQR: CARE residual {:.1e}, slowest closed-loop mode {:.3} /s",
        design.care.residual, design.care.max_closed_loop_real
    );
    assert!(design.care.residual < 3e-12 && design.care.stable());
    let mut delta = vec![0.0; lay.error_len()];
    let l = lay.load_error().start;
    delta[l + 2] = 0.25; // raised: every cable slack
    delta[l + 3] = 10f64.to_radians(); // tilted about body x
    let mut x0 = vec![0.0; lay.state_len()];
    lay.retract(&eq.state, &delta, &mut x0);
    assert!(team.modes(&x0).iter().all(|m| !m), "every cable starts slack");
    let settings = SimSettings {
        t_final: 10.0,
        ..SimSettings::default()
    };
    let trace = simulate(&team, &LqrController::new(&design, &team), &x0, &settings, None).unwrap();
    let mut err = vec![0.0; lay.error_len()];
    lay.difference(trace.final_state(), &eq.state, &mut err);
    let pos = norm([err[l], err[l + 1], err[l + 2]]);
    let att = norm([err[l + 3], err[l + 4], err[l + 5]]);
    println!(
        "box4 caught: {} switches, final load position error {pos:.2e} m, attitude error {att:.2e} rad",
        trace.switches.len()
    );
    assert!(!trace.switches.is_empty());
    assert!(pos < 1e-4, "{pos:e} m");
    assert!(att < 1e-3, "{att:e} rad");
}

/// Checks a rigid-load equilibrium against its rules, independently of the solver: the
/// whole state at rest (forces and torques on every body), thrusts within limits, every
/// cable stretched by the margin, the quadrotors apart, and both the load's and every
/// quadrotor's quaternion of unit length.
fn check_rigid_equilibrium(team: &Team, s: &EquilibriumSettings, sol: &EquilibriumSolution) {
    let lay = team.layout();
    let (x, u) = (&sol.equilibrium.state, &sol.equilibrium.input);
    let mut dx = vec![0.0; lay.state_len()];
    team.f(x, u, &mut dx);
    let res = dx.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(res <= 1e-9, "|f| = {res:e}");
    let unit = |q: &[f64]| (q.iter().map(|v| v * v).sum::<f64>().sqrt() - 1.0).abs();
    let ql = &x[lay.load_quaternion().unwrap()];
    assert!(unit(ql) <= 1e-12);
    let up = ql[0] * ql[0] - ql[1] * ql[1] - ql[2] * ql[2] + ql[3] * ql[3];
    assert!(up >= -1e-9, "the load's z-axis points down: R_L[2][2] = {up}");
    for (i, quad) in team.quads().iter().enumerate() {
        assert!(unit(&x[lay.quad_quaternion(i)]) <= 1e-12);
        for v in &u[lay.quad_input(i)] {
            assert!(*v >= -1e-9 && *v <= quad.max_rotor_thrust + 1e-9, "thrust {v}");
        }
    }
    for (i, stretch) in team.stretches(x).iter().enumerate() {
        assert!(*stretch >= s.delta - 1e-9, "cable {i} stretch {stretch}");
    }
    for i in 0..team.n() {
        for j in i + 1..team.n() {
            let (a, b) = (&x[lay.quad_position(i)], &x[lay.quad_position(j)]);
            let d = norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]]);
            assert!(d >= s.d_min - 1e-9, "quads {i} and {j} {d} m apart");
        }
    }
}

/// The equilibrium program with the load's pose among its variables and torque balance
/// among its rows: box4 (symmetric attachments) solves from the formation start and
/// stays level; a lopsided three-point load, which no closed-form formation balances,
/// solves too. Every one of a hundred random starts solves for both, none of them
/// with the load upside down.
#[test]
fn the_equilibrium_program_balances_rigid_loads() {
    let s = EquilibriumSettings::default();
    let box4 = Team::open("box4").unwrap();
    let sol = find_equilibrium(&box4, &s).unwrap();
    assert_eq!(sol.start, Start::Formation);
    check_rigid_equilibrium(&box4, &s, &sol);
    let q = &sol.equilibrium.state[box4.layout().load_quaternion().unwrap()];
    assert!((q[0].abs() - 1.0).abs() <= 1e-9, "box4 hangs level: q_L = {q:?}");
    let text = "[load]\nkind = \"rigid\"\nmass = 0.6\ninertia = [0.02, 0.02, 0.03]\nattachments = [[0.3, 0.0, 0.0], [0.0, 0.2, 0.0], [-0.1, -0.1, 0.0]]\n[team]\ncount = 3\n";
    let lopsided = Scenario::parse(text).unwrap().team().unwrap();
    let sol = find_equilibrium(&lopsided, &s).unwrap();
    check_rigid_equilibrium(&lopsided, &s, &sol);
    for (name, team) in [("box4", &box4), ("lopsided", &lopsided)] {
        let mut best = f64::INFINITY;
        for k in 0..100 {
            let sol = solve_from(team, &s, Start::Random(k))
                .unwrap_or_else(|e| panic!("{name}, random start {k}: {e}"));
            check_rigid_equilibrium(team, &s, &sol);
            best = best.min(sol.cost);
        }
        println!("{name}: 100 / 100 random starts, best cost {best:.6}");
    }
}
