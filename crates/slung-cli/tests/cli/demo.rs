//! `slung demo`: its sections, report and figures.

use crate::*;

#[test]
fn demo_writes_its_results() {
    let dir = tmp("demo");
    let o = cmd("demo").out(&dir).run();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("slack_drop.csv").exists());
    assert!(dir.join("flat_plan.csv").exists() && dir.join("flat_track.csv").exists());
    // One report, a section per experiment, each with a replay and plots.
    let index = std::fs::read_to_string(dir.join("index.html")).unwrap();
    assert_eq!(index.matches("<section").count(), 10);
    assert_eq!(index.matches("replay.html\" title=").count(), 10);
    assert!(index.contains("tracking_error.png"));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&format!("Report: {}", dir.join("index.html").display())),
        "{stdout}"
    );
    // The key figure of each experiment, as demo.json holds it.
    let f: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("demo.json")).unwrap()).unwrap();
    let num = |path: &[&str]| {
        path.iter()
            .fold(&f, |v, k| &v[*k])
            .as_f64()
            .unwrap_or_else(|| panic!("{path:?} in {f}"))
    };
    // 1: 5 s of slack drop; the switch count is the run's own (deterministic).
    assert_eq!(num(&["slack_drop", "switches"]), 57.0);
    assert!(num(&["slack_drop", "widest_switch_bracket_s"]) <= 1e-12);
    // 2: the paper's equilibrium program for paper3, held still by its thrusts.
    assert!((num(&["equilibrium", "cost"]) - 65.777106).abs() < 1e-6);
    assert!(num(&["equilibrium", "residual"]) <= 1e-9);
    assert!(num(&["equilibrium", "hold_drift_m"]) < 1e-12);
    // 3: Fig. 4, settled within 1e-4 m in 10 s (README), every seeded start too.
    assert!(num(&["lqr_catch", "care_residual"]) < 3e-12);
    assert!(num(&["lqr_catch", "final_load_error_m"]) < 1e-4);
    let seeded = f["lqr_catch"]["seeded_final_load_errors_m"].as_array().unwrap();
    assert_eq!(seeded.len(), 5);
    assert!(seeded.iter().all(|e| e.as_f64().unwrap() < 1e-3), "{seeded:?}");
    // 4: Fig. 6, exact to rounding; from the exact start the load stays on the plan.
    assert!(num(&["flatness", "dynamics_residual"]) < 2e-12);
    assert!(num(&["flatness", "exact_start", "max_load_error_m"]) < 1e-10);
    assert!(num(&["flatness", "load_5cm_off", "final_load_error_m"]) < 1e-3);
    // 5: the costed, taut collocation move the paper could not solve.
    assert_eq!(f["collocation"]["status"], "Solved");
    assert!((num(&["collocation", "cost"]) - 194.5064).abs() < 1e-3);
    assert_eq!(f["collocation"]["slack"], false);
    assert!(num(&["collocation", "tracking", "rms_load_error_m"]) < 1e-3);
    // 6: the rigid-load catch, settled in position and attitude.
    assert!(num(&["rigid_catch", "final_load_position_error_m"]) < 1e-4);
    assert!(num(&["rigid_catch", "final_load_attitude_error_rad"]) < 1e-3);
    assert!(num(&["rigid_catch", "switches"]) > 0.0);
    assert!(dir.join("06-rigid-box").join("load_attitude.png").exists());
    // 7: Fig. 4 outdoors, 100 seeds: every run settles under the digital controller,
    // none under the paper's continuous gain held.
    assert_eq!(num(&["outdoor_catch", "settled"]), 100.0);
    assert_eq!(num(&["outdoor_catch", "paper_lqr_settled"]), 0.0);
    assert!(num(&["outdoor_catch", "worst_load_error_last_2s_m"]) <= 0.02);
    // 8: a broken cable: alone the LQR loses the load, the supervisor settles it on the
    // remaining three; the fault is in the CSV and the report.
    assert_eq!(num(&["cable_break", "fault_t"]), 3.0);
    assert!(num(&["cable_break", "alone_lost_after_s"]) < 5.0);
    assert!(num(&["cable_break", "supervised_final_m"]) < 1e-5);
    assert!(num(&["cable_break", "stopped_final_m"]) < 0.03);
    // 9: the box carried and yawed by a flat plan: exact, within every limit, and
    // tracked from 5 cm and 5 degrees off.
    assert!(num(&["rigid_carry", "dynamics_residual"]) < 5e-12);
    assert_eq!(f["rigid_carry"]["violations"].as_array().map(Vec::len), Some(0));
    assert!(num(&["rigid_carry", "final_load_error_m"]) < 1e-3);
    assert!(num(&["rigid_carry", "final_attitude_error_rad"]) < 1e-3);
    assert!(dir.join("rigid_plan.csv").exists() && dir.join("rigid_track.csv").exists());
    assert!(
        std::fs::read_to_string(dir.join("cable_break.csv"))
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .ends_with("fault_count")
    );
    assert!(index.contains("cable 0 broke"));
    // The window for three: the formation narrowed to pass the 0.4 m gap (each
    // quadrotor's 0.1 m sphere within it), flown without contact to the goal, the
    // replay drawing both walls.
    assert!(num(&["window", "width_in_gap_m"]) < 0.2);
    assert!(num(&["window", "least_clearance_m"]) >= 0.0);
    assert_eq!(num(&["window", "contacts"]), 0.0);
    assert!(num(&["window", "goal_error_m"]) < 0.05);
    let replay = std::fs::read_to_string(dir.join("10-window/replay.html")).unwrap();
    assert!(replay.contains("\"obstacles\":[{"));
    assert_eq!(replay.matches("\"kind\":\"box\"").count(), 2);
}
