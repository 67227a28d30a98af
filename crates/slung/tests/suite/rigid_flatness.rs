//! Planning for rigid loads: the pose as a flat output through `G`, the
//! internal-force modes, the margins and TVLQR tracking of a rigid plan.

use slung::Team;
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::flatness::rigid::{Grasp, TensionBand};
use slung::flatness::{FlatPlan, FlatSettings, TensionMode, Waypoints, dynamics_residual, plan_flat};
use slung::trajectory::Trajectory;

/// A lopsided team of five: a plate tied at five irregular points, mixed quadrotors and
/// cables, the centre of mass off the attachments' centroid.
const ASYMMETRIC: &str = r#"
name = "lopsided5"
[load]
kind = "rigid"
mass = 1.5
inertia = [0.05, 0.08, 0.11]
attachments = [[0.45, 0.05, 0.08], [0.1, 0.3, 0.1], [-0.35, 0.2, 0.05], [-0.3, -0.25, 0.1], [0.2, -0.3, 0.06]]
[team]
count = 5
[[team.override]]
index = 1
quadrotor = { mass = 0.9 }
cable = { length = 1.2 }
[[team.override]]
index = 3
cable = { length = 0.8, stiffness = 350.0 }
"#;

fn from_toml(text: &str) -> Result<Team, slung::model::ScenarioError> {
    slung::model::Scenario::parse(text)?.team()
}

fn team(name: &str) -> Team {
    if name == "lopsided5" {
        from_toml(ASYMMETRIC).unwrap()
    } else {
        Team::open(name).unwrap()
    }
}

/// The load moves 2 m in 4 s through a raised midpoint while it yaws 90 degrees, and
/// rolls and pitches on the way.
fn carry() -> Waypoints {
    let mut w = Waypoints::new(
        vec![0.0, 2.0, 4.0],
        vec![[0.0, 0.0, 0.0], [1.0, 0.3, 0.2], [2.0, 0.0, 0.0]],
    );
    w.load_attitude = Some(vec![
        [0.0; 3],
        [0.1, -0.08, 0.8],
        [0.0, 0.0, std::f64::consts::FRAC_PI_2],
    ]);
    w
}

fn plan(team: &Team, w: &Waypoints, mode: TensionMode) -> FlatPlan {
    let eq = find_equilibrium(team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let settings = FlatSettings {
        tensions: mode,
        ..FlatSettings::default()
    };
    plan_flat(team, &eq, w, &settings).unwrap()
}

/// The map agrees with the simulator's dynamics along a plan: the residual
/// `max |x' - f(x, u)| / max(1, |f|)` at every millisecond of the plan (4001 samples) is
/// rounding, for box4, triangle3 and the lopsided five. The floor is the check's, not the
/// map's: `f` recomputes each tension from the stretch, `K (|d| - L)`, so one rounding of
/// a 2 m position costs `K eps 2 m = 9e-14 N`, and the load's angular acceleration
/// divides that torque by `J_L` (0.03-0.09 kg m^2): about 1e-12 (1.2e-12 seen, in box4's
/// `dw_z`). The bound leaves a factor 4; the issue's is 1e-9.
#[test]
fn the_rigid_flat_map_satisfies_the_dynamics() {
    for name in ["box4", "triangle3", "lopsided5"] {
        let team = team(name);
        let p = plan(&team, &carry(), TensionMode::Hold);
        let m = p.margins();
        println!(
            "{name}: {} samples, residual {:.2e}, tensions {:.3} N min, rotors {:.3}..{:.3} N, load tilt {:.2} deg, attitude error {:.1e} rad",
            m.samples,
            m.max_residual,
            m.min_tension.value,
            m.min_rotor.value,
            m.max_rotor.value,
            m.max_load_tilt.value.to_degrees(),
            m.load_attitude_error
        );
        assert!(m.samples >= 1000, "{}", m.samples);
        assert!(m.max_residual < 5e-12, "{name}: {}", m.max_residual);
        assert!(m.load_attitude_error < 1e-12, "{name}: {}", m.load_attitude_error);
        // The load's tilt is a limit like the others.
        let tight = slung::flatness::Limits {
            max_load_tilt: 5f64.to_radians(),
            ..Default::default()
        };
        let v = m.violations(&tight);
        assert!(v.iter().any(|s| s.contains("the load tilts")), "{v:?}");
        // The last sample's yaw is the waypoint's 90 degrees, at rest.
        let end = p.point(4.0).unwrap();
        let lay = team.layout();
        let q = &end.state[lay.load_quaternion().unwrap()];
        let yaw = 2.0 * q[3].atan2(q[0]);
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{yaw}");
        assert!(
            end.state[lay.load_rate().unwrap()]
                .iter()
                .all(|w| w.abs() < 1e-10)
        );
    }
}

/// At rest, holding the equilibrium's internal forces returns the equilibrium itself:
/// the plan's start is box4's solved formation (load at its position and attitude).
#[test]
fn holding_the_internal_forces_at_rest_gives_back_the_equilibrium() {
    for name in ["box4", "triangle3", "lopsided5"] {
        let team = team(name);
        let eq = find_equilibrium(&team, &EquilibriumSettings::default())
            .unwrap()
            .equilibrium;
        let lay = team.layout();
        let xl: [f64; 3] = eq.state[lay.load_position()].try_into().unwrap();
        let q: [f64; 4] = eq.state[lay.load_quaternion().unwrap()].try_into().unwrap();
        let r = slung::math::quat_to_matrix(q);
        // Z-Y-X angles of the equilibrium's attitude.
        let rpy = [r[2][1].atan2(r[2][2]), (-r[2][0]).asin(), r[1][0].atan2(r[0][0])];
        let mut w = Waypoints::new(vec![0.0, 1.0], vec![xl, xl]);
        w.load_attitude = Some(vec![rpy, rpy]);
        let p = plan_flat(&team, &eq, &w, &FlatSettings::default()).unwrap();
        let start = p.point(0.0).unwrap();
        let mut worst = 0.0f64;
        for (a, b) in start.state.iter().zip(&eq.state) {
            worst = worst.max((a - b).abs().min((a + b).abs()));
        }
        let input = start
            .input
            .iter()
            .zip(&eq.input)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        println!("{name}: state within {worst:.1e}, input within {input:.1e} of the equilibrium");
        // The equilibrium program's tolerance is 1e-9 on its rows.
        assert!(worst < 1e-7 && input < 1e-7, "{name}: {worst} {input}");
    }
}

/// Fewer than three cables, or attachments on one line: a clear error saying why.
#[test]
fn a_pose_that_is_not_flat_is_refused() {
    let two = from_toml("[load]\nkind = \"rigid\"\nmass = 0.5\nsize = [0.6, 0.3, 0.1]\n[team]\ncount = 2\n")
        .unwrap();
    let e = Grasp::new(&two).unwrap_err().to_string();
    assert!(e.contains("at least 3 taut cables"), "{e}");
    let line = from_toml(
        "[load]\nkind = \"rigid\"\nmass = 0.5\ninertia = [0.01, 0.02, 0.02]\nattachments = [[0.3, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.3, 0.0, 0.0]]\n[team]\ncount = 3\n",
    )
    .unwrap();
    let e = Grasp::new(&line).unwrap_err().to_string();
    assert!(e.contains("collinear"), "{e}");
    assert!(Grasp::new(&Team::open("paper3").unwrap()).is_err());
}

/// The band keeps every tension strictly inside `[min, max]` at every sample, with the
/// plan still exact; with the band wide open the least internal force is no squeeze at
/// all, so the tensions are `G^+ W`'s.
#[test]
fn a_tension_band_holds_along_the_plan() {
    let team = team("box4");
    let eq = find_equilibrium(&team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let lo = eq.tensions.iter().fold(f64::INFINITY, |a, t| a.min(*t));
    let band = TensionBand::new(0.9 * lo, 2.0 * lo);
    let p = plan(&team, &carry(), TensionMode::Band(band));
    let m = p.margins();
    let mut highest = 0.0f64;
    for t in p.sample_times(1e-3).unwrap() {
        let pt = p.point(t).unwrap();
        highest = highest.max(pt.tensions.iter().fold(0.0f64, |a, v| a.max(*v)));
    }
    println!(
        "box4 band [{:.3}, {:.3}] N: tensions {:.4}..{highest:.4} N, residual {:.2e}, separation {:.3} m",
        band.min, band.max, m.min_tension.value, m.max_residual, m.min_separation.value
    );
    assert!(m.min_tension.value > band.min && highest < band.max);
    // Holding the equilibrium's internal forces instead breaks the band's floor: the
    // band really acts.
    let held = plan(&team, &carry(), TensionMode::Hold)
        .margins()
        .min_tension
        .value;
    println!("held internal forces: tension falls to {held:.4} N");
    assert!(held < band.min, "{held}");
    assert!(m.max_residual < 5e-12, "{}", m.max_residual);
}

/// Internal-force waypoints: the plan passes through the internal parts of the cable
/// forces asked for (the equilibrium's forces scaled up by half at the middle waypoint).
#[test]
fn internal_forces_follow_their_waypoints() {
    let team = team("box4");
    let eq = find_equilibrium(&team, &EquilibriumSettings::default())
        .unwrap()
        .equilibrium;
    let grasp = Grasp::new(&team).unwrap();
    let lay = team.layout();
    let xl = &eq.state[lay.load_position()];
    let forces: Vec<[f64; 3]> = (0..4)
        .map(|i| {
            let r = grasp.attachments()[i];
            let p = [xl[0] + r[0], xl[1] + r[1], xl[2] + r[2]];
            let x = &eq.state[lay.quad_position(i)];
            let d = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            d.map(|v| eq.tensions[i] * v / len)
        })
        .collect();
    let squeezed: Vec<[f64; 3]> = forces.iter().map(|f| f.map(|v| 1.5 * v)).collect();
    let mut w = Waypoints::new(
        vec![0.0, 2.0, 4.0],
        vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
    );
    w.cable_forces = Some(vec![forces.clone(), squeezed, forces]);
    let p = plan(&team, &w, TensionMode::Waypoints);
    assert!(p.margins().max_residual < 5e-12, "{}", p.margins().max_residual);
    // At rest at the ends: the equilibrium's tensions.
    let end = p.point(4.0).unwrap();
    for (a, b) in end.tensions.iter().zip(&eq.tensions) {
        assert!((a - b).abs() < 1e-9, "{a} {b}");
    }
    // Without the waypoint key the mode is refused, and a point load refuses the key.
    let err = plan_flat(
        &team,
        &eq,
        &carry(),
        &FlatSettings {
            tensions: TensionMode::Waypoints,
            ..FlatSettings::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("cable_forces"), "{err}");
}

/// Plans are Trajectories: the sampled start is the flat map's start, and the state has
/// the rigid layout.
#[test]
fn a_rigid_plan_is_a_trajectory() {
    let team = team("box4");
    let p = plan(&team, &carry(), TensionMode::Hold);
    let lay = team.layout();
    let mut x = vec![0.0; lay.state_len()];
    p.state(1.3, &mut x);
    let pt = p.point(1.3).unwrap();
    assert_eq!(x, pt.state);
    assert!(dynamics_residual(&team, &pt) < 5e-12);
    assert_eq!(x.len(), 13 * 4 + 13);
}

/// The demo's carry: box4 moved 2 m in 4 s while it yaws 90 degrees.
fn yaw_carry() -> Waypoints {
    let mut w = Waypoints::new(vec![0.0, 4.0], vec![[0.0; 3], [2.0, 0.0, 0.0]]);
    w.load_attitude = Some(vec![[0.0; 3], [0.0, 0.0, std::f64::consts::FRAC_PI_2]]);
    w
}

/// TVLQR about a rigid plan in the hybrid simulator. From the exact start the plan is a
/// solution, so the run stays on it to the integrator's tolerance (1e-9): load errors
/// below 1e-8 m and 1e-8 rad. From a start with the load 5 cm and 5 degrees off, the
/// loop converges to the plan's end.
#[test]
fn tvlqr_tracks_a_rigid_plan() {
    let team = team("box4");
    let p = plan(&team, &yaw_carry(), TensionMode::Hold);
    let v = p.margins().violations(&slung::flatness::Limits::default());
    println!(
        "box4 yaw carry: violations {v:?}, residual {:.2e}",
        p.margins().max_residual
    );
    assert!(v.is_empty(), "{v:?}");
    let exact = slung::pipeline::PlanTrack::default()
        .run(&team, &p, None)
        .unwrap();
    println!(
        "exact start: load error RMS {:.2e} max {:.2e} m, attitude RMS {:.2e} max {:.2e} rad, {} slack intervals",
        exact.rms_load_error,
        exact.max_load_error,
        exact.attitude_error[0],
        exact.attitude_error[1],
        exact.slack.len()
    );
    assert!(exact.max_load_error < 1e-8 && exact.attitude_error[1] < 1e-8);
    assert!(exact.slack.is_empty());
    let lay = team.layout();
    let mut x0 = vec![0.0; lay.state_len()];
    p.state(0.0, &mut x0);
    x0[lay.load_position().start] += 0.05;
    let tilt = slung::math::quat_exp([0.0, 5f64.to_radians(), 0.0]);
    let q = lay.load_quaternion().unwrap();
    let q0: [f64; 4] = x0[q.clone()].try_into().unwrap();
    x0[q].copy_from_slice(&slung::math::quat_mul(q0, tilt));
    let off = slung::pipeline::PlanTrack::default()
        .run(&team, &p, Some(&x0))
        .unwrap();
    println!(
        "5 cm and 5 degrees off: load error RMS {:.2e} m, final {:.2e} m; attitude RMS {:.2e}, final {:.2e} rad; {} slack intervals",
        off.rms_load_error,
        off.final_load_error,
        off.attitude_error[0],
        off.attitude_error[2],
        off.slack.len()
    );
    assert!(off.final_load_error < 1e-3 && off.attitude_error[2] < 1e-3);
}
