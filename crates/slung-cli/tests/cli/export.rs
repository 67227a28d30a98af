//! `export mjcf`: the model's names follow the CSV's, the keyframe is the start, an
//! environment's obstacles become geoms with contacts on, and a damped cable is refused
//! with the reason (MuJoCo checks the dynamics in the Python suite).

use crate::*;

#[test]
fn the_mujoco_model_is_written_with_the_csv_names() {
    let out = tmp("paper3.xml");
    let o = cmd("export mjcf --scenario paper3").out(&out).ok();
    assert!(String::from_utf8_lossy(&o.stdout).contains("MuJoCo model written"));
    let xml = std::fs::read_to_string(&out).unwrap();
    for name in [
        "body name=\"quad0\"",
        "body name=\"load\"",
        "spatial name=\"cable2\" stiffness=\"200.0\" springlength=\"0 1.0\"",
        "general name=\"quad2.u3\" site=\"quad2.rotor3\" gear=\"0 0 1 0 0 -0.0245\" ctrlrange=\"0 4.0\"",
        "integrator=\"RK4\"",
        "<flag contact=\"disable\"/>",
        "<key name=\"start\"",
    ] {
        assert!(xml.contains(name), "{name} not in the model");
    }
    assert_eq!(xml.matches("<freejoint").count(), 4);
    // With an environment: its obstacles, contacts on.
    let env = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/env/room.toml");
    let with = tmp("room.xml");
    cmd("export mjcf").arg("--env", &env).out(&with).ok();
    let xml = std::fs::read_to_string(&with).unwrap();
    assert_eq!(xml.matches("name=\"obstacle").count(), 3);
    assert!(!xml.contains("contact=\"disable\""));
    // A damped cable cannot be MuJoCo's tendon: refused, nothing written.
    let damped = tmp("mixed4.xml");
    let o = cmd("export mjcf --scenario mixed4").out(&damped).run();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("damping 0.5 N s/m"), "{}", stderr(&o));
    assert!(!damped.exists());
}

/// The pieces of one `export crazyflie` CSV: duration and 32 coefficients each.
fn pieces(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("duration,x^0,x^1,") && header.ends_with(",yaw^6,yaw^7"),
        "{header}"
    );
    lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<f64>>()
        })
        .inspect(|row| assert_eq!(row.len(), 33))
        .collect()
}

/// The `d`-th derivative of axis `a` of a piece at local time `tau`.
fn eval(row: &[f64], a: usize, d: usize, tau: f64) -> f64 {
    (d..8)
        .map(|k| {
            let falling: f64 = ((k - d + 1)..=k).map(|m| m as f64).product();
            row[1 + 8 * a + k] * falling * tau.powi((k - d) as i32)
        })
        .sum()
}

/// The example plan's three paths: every sample of the plan within 1 mm of the
/// polynomials, position to jerk continuous across pieces, within the memory's 31; a
/// tolerance the memory cannot hold refused by name.
#[test]
fn crazyflie_trajectories_follow_the_plan_within_the_tolerance() {
    let plan = tmp("cf_plan.csv");
    cmd("plan").out(&plan).ok();
    let dir = tmp("cf");
    let o = cmd("export crazyflie").arg("--plan", &plan).out(&dir).ok();
    assert!(String::from_utf8_lossy(&o.stdout).contains("worst distance from the plan"));
    let rows = read_table(&plan);
    for i in 0..3 {
        let p = pieces(&dir.join(format!("quad{i}.csv")));
        assert!(!p.is_empty() && p.len() <= 31, "{} pieces", p.len());
        let total: f64 = p.iter().map(|r| r[0]).sum();
        assert!((total - rows.last().unwrap()["t"]).abs() < 1e-9);
        let mut worst = 0.0f64;
        for r in &rows {
            let t = r["t"];
            let (mut start, mut k) = (0.0, 0);
            while k + 1 < p.len() && t > start + p[k][0] {
                start += p[k][0];
                k += 1;
            }
            let tau = t - start;
            let e: f64 = ["x", "y", "z"]
                .iter()
                .enumerate()
                .map(|(a, s)| (eval(&p[k], a, 0, tau) - r[&format!("quad{i}.{s}")]).powi(2))
                .sum::<f64>()
                .sqrt();
            worst = worst.max(e);
        }
        assert!(worst <= 1e-3, "quadrotor {i}: {worst} m");
        for w in p.windows(2) {
            for a in 0..4 {
                for d in 0..4 {
                    let (end, next) = (eval(&w[0], a, d, w[0][0]), eval(&w[1], a, d, 0.0));
                    assert!(
                        (end - next).abs() <= 1e-8 * (1.0 + end.abs()),
                        "axis {a}, derivative {d}: {end} vs {next}"
                    );
                }
            }
        }
    }
    let o = cmd("export crazyflie --tolerance 1e-9")
        .arg("--plan", &plan)
        .out(&tmp("cf_tight"))
        .run();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("trajectory memory holds 31"),
        "{}",
        stderr(&o)
    );
}
