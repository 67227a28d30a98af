//! Every subcommand's smallest invocation: only the flags it requires, on the defaults
//! (a run builds what it uses and only that), succeeds and writes what it says.

use crate::*;

#[test]
fn every_subcommand_runs_with_only_its_required_flags() {
    let dir = tmp("minimal");
    std::fs::create_dir_all(&dir).unwrap();
    cmd("scenarios").ok();
    cmd("simulate")
        .arg("--t-final", "0.1")
        .out(&dir.join("sim.csv"))
        .ok();
    cmd("equilibrium").out(&dir.join("eq.json")).ok();
    cmd("lqr").out(&dir.join("lqr.json")).ok();
    cmd("plan").ok();
    cmd("dircol").flag("--move 0.2 0 0").ok();
    cmd("sweep").arg("--runs", "2").ok();
    cmd("check-loop").ok();
    cmd("report")
        .arg("--trace", dir.join("sim.csv"))
        .out(&dir.join("report"))
        .ok();
    cmd("roa")
        .arg("--kind", "load-offset")
        .arg("--levels", "0.1")
        .arg("--runs", "1")
        .out(&dir.join("roa"))
        .ok();
    cmd("compare")
        .arg("--runs", "1")
        .arg("--cases", "fig4-catch")
        .out(&dir.join("compare"))
        .ok();
    for f in [
        "sim.csv",
        "eq.json",
        "lqr.json",
        "report/index.html",
        "roa/roa_load-offset.csv",
        "compare/compare.csv",
    ] {
        assert!(dir.join(f).exists(), "{f} was not written");
    }
}
