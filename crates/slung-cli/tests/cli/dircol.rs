//! `slung dircol`: solved, tracked, written.

use crate::*;

/// `slung dircol` solves a move, reports its quality, tracks it, writes
/// MODEL.md's CSV; without a goal it says how to give one.
#[test]
fn dircol_solves_tracks_and_writes() {
    let out = tmp("dircol.csv");
    let o = cmd("dircol")
        .flag("--scenario paper2 --from formation --move 1 0 0 --duration 2 --knots 11 --taut --track --json")
        .out(&out)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["status"], "Solved", "{s}");
    assert_eq!(s["slack"], false);
    // Hermite-Simpson at 11 knots over 2 s: 7.9e-2 seen between collocation points.
    let mismatch = s["max_dynamics_mismatch"].as_f64().unwrap();
    assert!(mismatch > 1e-3 && mismatch < 0.15, "{mismatch}");
    assert!(s["tracking"]["final_load_error"].as_f64().unwrap() < 1e-3, "{s}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.lines().next().unwrap().starts_with(&model_header(2)));
    assert_eq!(text.lines().count(), 202);
    let o = cmd("dircol").flag("--scenario paper2 --from formation").run();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--move"), "{}", stderr(&o));
}
