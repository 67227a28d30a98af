//! `slung plan`: margins, refused limits, rigid loads.

use crate::*;

/// `slung plan` prints margins, writes the plan CSV, tracks it, and
/// fails with a clear message and nothing written when a hard limit is broken, unless
/// told to warn only.
#[test]
fn plan_reports_margins_and_refuses_broken_limits() {
    let out = tmp("plan.csv");
    let o = cmd("plan").flag("--track --json").out(&out).run();
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // The flat map is exact to rounding (3e-13 seen) and TVLQR from the plan's own start
    // holds the load on it to the integrator's accuracy (8e-12 m seen).
    assert!(s["max_dynamics_residual"].as_f64().unwrap() < 2e-12);
    assert!(s["violations"].as_array().unwrap().is_empty());
    assert!(s["tracking"]["max_load_error"].as_f64().unwrap() < 1e-10);
    let text = std::fs::read_to_string(&out).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with(&model_header(3)), "{header}");
    assert_eq!(text.lines().count(), 402); // header + 0.00 .. 4.00 every 0.01 s

    // Holding F_1, F_2 brings quadrotors 0 and 1 within 0.5 m: refused, nothing written.
    let held = tmp("held.csv");
    let o = cmd("plan").flag("--tensions hold").out(&held).run();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("nothing written"), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("LIMIT: quadrotors 0 and 1"));
    assert!(!held.exists());
    let o = cmd("plan").flag("--tensions hold --warn-only").out(&held).run();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(held.exists());

    // Bad waypoints name the problem.
    let wp = tmp("bad_waypoints.toml");
    std::fs::write(
        &wp,
        "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n[[waypoint]]\nt = 0.0\nload = [1.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let o = cmd("plan").arg("--waypoints", &wp).run();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("strictly increasing"), "{}", stderr(&o));
    std::fs::write(&wp, "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n").unwrap();
    let o = cmd("plan").arg("--waypoints", &wp).run();
    assert!(stderr(&o).contains("at least two waypoints"), "{}", stderr(&o));
    // Too fast: the map does not exist.
    std::fs::write(
        &wp,
        "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n[[waypoint]]\nt = 0.4\nload = [0.0, 0.0, -1.0]\n",
    )
    .unwrap();
    let o = cmd("plan").arg("--waypoints", &wp).run();
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("horizon") || stderr(&o).contains("tension"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("panicked"));
}

/// `slung plan` with a rigid load: the box carried and yawed, tracked with its attitude
/// error reported; the tension band keeps the tensions but brings the quadrotors too
/// close (refused, nothing written); flags that do not fit are refused.
#[test]
fn plan_takes_rigid_loads() {
    let wp = tmp("carry.toml");
    std::fs::write(
        &wp,
        "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n[[waypoint]]\nt = 4.0\nload = [2.0, 0.0, 0.0]\nload_attitude = [0.0, 0.0, 1.5707963267948966]\n",
    )
    .unwrap();
    let w = wp.to_str().unwrap();
    let out = tmp("rigid_plan.csv");
    let o = cmd("plan")
        .flag("--scenario box4")
        .arg("--waypoints", w)
        .flag("--track --json")
        .out(&out)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["load"], "rigid");
    assert!(s["max_dynamics_residual"].as_f64().unwrap() < 5e-12);
    assert!(s["load_attitude_error_rad"].as_f64().unwrap() < 1e-10);
    assert!(s["tracking"]["max_attitude_error_rad"].as_f64().unwrap() < 1e-8);
    let header = std::fs::read_to_string(&out).unwrap();
    assert!(header.lines().next().unwrap().contains("load.qw"), "{header}");
    // A band the motion keeps, with quadrotors that come within 0.5 m.
    let banded = tmp("banded.csv");
    let o = cmd("plan")
        .flag("--scenario box4")
        .arg("--waypoints", w)
        .flag("--tensions band --band 2.7 6")
        .out(&banded)
        .run();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("LIMIT: quadrotors"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(!banded.exists());
    for (args, msg) in [
        (vec!["--tensions", "band"], "--band MIN MAX"),
        (vec!["--band", "1", "2"], "--tensions band"),
        (vec!["--tensions", "band", "--band", "3", "2"], "min < max"),
        (
            vec!["--tensions", "band", "--band", "3.5", "6"],
            "outside the band",
        ),
    ] {
        let mut a = vec!["plan", "--scenario", "box4", "--waypoints", w];
        a.extend(args);
        let o = slung(&a);
        assert!(!o.status.success());
        assert!(stderr(&o).contains(msg), "{a:?}: {}", stderr(&o));
    }
    // A point load refuses the rigid flags and keys.
    let o = cmd("plan").flag("--track --attitude-offset 0 5 0").run();
    assert!(stderr(&o).contains("rigid load"), "{}", stderr(&o));
    let o = cmd("plan").arg("--waypoints", w).run();
    assert!(stderr(&o).contains("load_attitude"), "{}", stderr(&o));
    let o = cmd("plan").flag("--tensions band --band 1 5").run();
    assert!(stderr(&o).contains("rigid load"), "{}", stderr(&o));
}
