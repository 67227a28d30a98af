//! `slung report`: plots, replay and index from a trajectory CSV.

use crate::*;

/// `slung report` turns a trace (and a reference plan) into plots, a
/// replay and an index page; bad input gets a clear error.
#[test]
fn report_turns_csv_into_plots_and_replay() {
    let plan = tmp("report_plan.csv");
    let track = tmp("report_track.csv");
    let o = cmd("plan")
        .flag("--track --offset 0.05 0 0")
        .out(&plan)
        .arg("--trace-out", &track)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = tmp("report_out");
    let o = cmd("report")
        .arg("--trace", &track)
        .arg("--reference", &plan)
        .out(&dir)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let index = std::fs::read_to_string(dir.join("index.html")).unwrap();
    assert!(index.contains("load error"), "the summary has the tracking error");
    assert!(index.contains("cable switches"), "the summary counts switches");
    let section = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .find(|e| e.path().is_dir())
        .unwrap()
        .path();
    for f in [
        "replay.html",
        "tracking_error.svg",
        "tracking_error.png",
        "tensions.png",
        "paths_top.svg",
    ] {
        assert!(section.join(f).exists(), "{f}");
    }
    // A trace of another team size is refused with the fix named.
    let o = cmd("report")
        .arg("--trace", &track)
        .flag("--scenario paper4")
        .out(&dir)
        .run();
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("pass the scenario it was made with"),
        "{}",
        stderr(&o)
    );
    let o = cmd("report").flag("--trace /nonexistent.csv").out(&dir).run();
    assert!(stderr(&o).contains("cannot read"), "{}", stderr(&o));
}
