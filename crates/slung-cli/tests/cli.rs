//! The `slung` binary: `simulate` output formats, `lqr`, `demo`, and clear errors for bad
//! input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn slung(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slung"))
        .args(args)
        .output()
        .expect("run slung")
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slung-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn model_header(n: usize) -> String {
    let mut h = vec!["t".to_string()];
    for i in 0..n {
        for s in [
            "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
        ] {
            h.push(format!("quad{i}.{s}"));
        }
    }
    for s in ["x", "y", "z", "vx", "vy", "vz"] {
        h.push(format!("load.{s}"));
    }
    for i in 0..n {
        for j in 0..4 {
            h.push(format!("quad{i}.u{j}"));
        }
    }
    for i in 0..n {
        h.push(format!("cable{i}.tension"));
    }
    h.join(",")
}

#[test]
fn simulate_writes_model_csv_and_a_json_summary() {
    let out = tmp("drop.csv");
    let o = slung(&[
        "simulate",
        "--scenario",
        "paper3",
        "--t-final",
        "1",
        "--start",
        "slack-drop",
        "0.3",
        "--controller",
        "hover",
        "--sample",
        "0.01",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    for key in [
        "steps",
        "derivative_evaluations",
        "cable_switches",
        "wall_time_s",
        "sim_seconds_per_wall_second",
        "saturated_fraction",
    ] {
        assert!(summary[key].is_number(), "{key} in {summary}");
    }
    assert!(summary["cable_switches"].as_u64().unwrap() >= 3);
    assert!(
        summary["energy_drift"].is_null(),
        "thrust does work: no drift reported"
    );
    let csv = std::fs::read_to_string(&out).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next().unwrap(), model_header(3));
    assert_eq!(lines.count(), 101);
}

#[test]
fn zero_thrust_reports_energy_drift_and_rk4_runs() {
    let out = tmp("zero.csv");
    let o = slung(&[
        "simulate",
        "--scenario",
        "paper2",
        "--t-final",
        "0.5",
        "--controller",
        "zero",
        "--rtol",
        "1e-10",
        "--atol",
        "1e-10",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // At tolerance 1e-10 the drift is 2.4e-12 of the energy exchanged.
    assert!(summary["energy_drift"].as_f64().unwrap() < 1e-10, "{summary}");
    let o = slung(&[
        "simulate",
        "--t-final",
        "0.2",
        "--integrator",
        "rk4",
        "--dt",
        "0.001",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["integrator"], "rk4");
    // 0.2 s in steps of 1 ms landing on every 10 ms sample: 200 steps, 800 evaluations.
    assert_eq!(summary["steps"], 200);
    assert_eq!(summary["derivative_evaluations"], 800);
    assert_eq!(summary["settings"]["step"], 0.001);
    assert_eq!(summary["samples"], 21);
}

#[test]
fn start_and_thrust_files_are_read() {
    let start = tmp("start.json");
    let thrusts = tmp("thrusts.json");
    let out = tmp("file.csv");
    let oracle = Path::new(env!("CARGO_MANIFEST_DIR")).join("../slung/tests/data/oracle_drop_n3");
    std::fs::copy(oracle.join("start.json"), &start).unwrap();
    std::fs::copy(oracle.join("thrusts.json"), &thrusts).unwrap();
    let o = slung(&[
        "simulate",
        "--t-final",
        "0.5",
        "--start",
        start.to_str().unwrap(),
        "--controller",
        "constant",
        "--thrusts",
        thrusts.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The files were read as given: the run follows the independent reference.
    let ours = read_table(&out);
    let theirs = read_table(&oracle.join("reference.csv"));
    assert_eq!(ours.len(), 51);
    let mut worst = 0.0f64;
    for (a, b) in ours.iter().zip(&theirs) {
        for (name, v) in a {
            if name.starts_with("quad") && !name.contains(".u") || name.starts_with("load") {
                worst = worst.max((v - b[name]).abs());
            }
        }
    }
    // The default tolerance is 1e-8 per step; 1.6e-7 seen after 0.5 s of slack and taut.
    assert!(worst < 1e-6, "worst state difference {worst:e}");
}

/// Rows of a CSV as maps from column name to value.
fn read_table(path: &Path) -> Vec<std::collections::HashMap<String, f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            names
                .iter()
                .cloned()
                .zip(l.split(',').map(|v| v.parse::<f64>().unwrap()))
                .collect()
        })
        .collect()
}

#[test]
fn demo_writes_its_results() {
    let dir = tmp("demo");
    let o = slung(&["demo", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("slack_drop.csv").exists());
    assert!(dir.join("flat_plan.csv").exists() && dir.join("flat_track.csv").exists());
    // One report, a section per experiment, each with a replay and plots.
    let index = std::fs::read_to_string(dir.join("index.html")).unwrap();
    assert_eq!(index.matches("<section").count(), 9);
    assert_eq!(index.matches("replay.html\" title=").count(), 9);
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
}

/// `slung report` turns a trace (and a reference plan) into plots, a
/// replay and an index page; bad input gets a clear error.
#[test]
fn report_turns_csv_into_plots_and_replay() {
    let plan = tmp("report_plan.csv");
    let track = tmp("report_track.csv");
    let o = slung(&[
        "plan",
        "--track",
        "--offset",
        "0.05",
        "0",
        "0",
        "--out",
        plan.to_str().unwrap(),
        "--trace-out",
        track.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = tmp("report_out");
    let o = slung(&[
        "report",
        "--trace",
        track.to_str().unwrap(),
        "--reference",
        plan.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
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
    let o = slung(&[
        "report",
        "--trace",
        track.to_str().unwrap(),
        "--scenario",
        "paper4",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("pass the scenario it was made with"),
        "{}",
        stderr(&o)
    );
    let o = slung(&[
        "report",
        "--trace",
        "/nonexistent.csv",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(stderr(&o).contains("cannot read"), "{}", stderr(&o));
}

#[test]
fn bad_input_gets_a_clear_error_not_a_panic() {
    let bad_toml = tmp("bad.toml");
    std::fs::write(&bad_toml, "[team]\ncount = 3\n[cable]\nlenght = 2.0\n").unwrap();
    let short = tmp("short.json");
    std::fs::write(&short, "{\"state\": [1.0, 2.0]}").unwrap();
    let broken = tmp("broken.json");
    std::fs::write(&broken, "{\"state\": [1.0, ").unwrap();
    let out = tmp("never.csv");
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["simulate", "--scenario", "nope", "--t-final", "1", "--out", o],
            "unknown scenario",
        ),
        (
            vec![
                "simulate",
                "--scenario",
                bad_toml.to_str().unwrap(),
                "--t-final",
                "1",
                "--out",
                o,
            ],
            "line 4",
        ),
        (vec!["simulate", "--t-final", "-1", "--out", o], "--t-final"),
        (
            vec!["simulate", "--t-final", "1", "--sample", "0", "--out", o],
            "--sample",
        ),
        (
            vec![
                "simulate",
                "--t-final",
                "1",
                "--integrator",
                "rk4",
                "--dt",
                "-0.1",
                "--out",
                o,
            ],
            "--dt",
        ),
        (
            vec!["simulate", "--t-final", "1", "--rtol", "0", "--out", o],
            "rtol",
        ),
        (
            vec!["simulate", "--t-final", "1", "--start", "slack-drop", "--out", o],
            "needs the rise",
        ),
        (
            vec![
                "simulate",
                "--t-final",
                "1",
                "--start",
                "slack-drop",
                "up",
                "--out",
                o,
            ],
            "not a number",
        ),
        (
            vec![
                "simulate",
                "--t-final",
                "1",
                "--start",
                "/no/such/start.json",
                "--out",
                o,
            ],
            "cannot read",
        ),
        (
            vec![
                "simulate",
                "--t-final",
                "1",
                "--start",
                short.to_str().unwrap(),
                "--out",
                o,
            ],
            "needs 45",
        ),
        (
            vec![
                "simulate",
                "--t-final",
                "1",
                "--start",
                broken.to_str().unwrap(),
                "--out",
                o,
            ],
            "line 1",
        ),
        (
            vec![
                "simulate",
                "--t-final",
                "1",
                "--controller",
                "constant",
                "--out",
                o,
            ],
            "--thrusts",
        ),
        (
            vec!["simulate", "--t-final", "1", "--cable-angle", "95", "--out", o],
            "--cable-angle",
        ),
        (
            vec!["simulate", "--t-final", "1", "--out", "/proc/no/such/dir/x.csv"],
            "cannot",
        ),
        (vec!["simulate", "--t-final", "abc", "--out", o], "invalid value"),
        (
            vec!["simulate", "--controller", "pid", "--t-final", "1", "--out", o],
            "invalid value",
        ),
    ];
    for (args, needle) in cases {
        let r = slung(&args);
        let err = stderr(&r);
        assert!(!r.status.success(), "{args:?} should fail");
        assert_ne!(r.status.code(), Some(101), "{args:?} panicked: {err}");
        assert!(
            err.contains(needle),
            "{args:?}: `{err}` should mention `{needle}`"
        );
    }
}

#[test]
fn lqr_writes_matrices_and_simulate_closes_the_loop() {
    let gains = tmp("gains.json");
    let o = slung(&[
        "lqr",
        "--scenario",
        "paper3",
        "--equilibrium",
        "formation",
        "--out",
        gains.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let g: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&gains).unwrap()).unwrap();
    let shape = |k: &str| (g[k].as_array().unwrap().len(), g[k][0].as_array().unwrap().len());
    assert_eq!(shape("a"), (42, 42));
    assert_eq!(shape("b"), (42, 12));
    assert_eq!(shape("k"), (12, 42));
    assert_eq!(shape("s"), (42, 42));
    assert!(g["residual"].as_f64().unwrap() < 1e-9);
    assert_eq!(g["stable"], true);
    let o = slung(&["lqr", "--scenario", "paper2", "--horizon", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let g: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(g["horizon"], 2.0);

    for controller in ["lqr", "fhlqr"] {
        let out = tmp(&format!("{controller}.csv"));
        let o = slung(&[
            "simulate",
            "--t-final",
            "10",
            "--controller",
            controller,
            "--equilibrium",
            "formation",
            "--start",
            "slack-drop",
            "0.3",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let table = slung::io::Table::parse_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let z = table.column("load.z").unwrap();
        let eq = slung::symmetric_formation(
            &slung::Team::open("paper3").unwrap(),
            30f64.to_radians(),
            [0.0; 3],
            0.0,
        )
        .unwrap();
        let z_eq = eq.state[slung::Layout::new(3).load_position().start + 2];
        assert!(
            (z[z.len() - 1] - z_eq).abs() < 1e-4,
            "{controller}: load z {} vs {z_eq}",
            z[z.len() - 1]
        );
    }
}

#[test]
fn an_equilibrium_file_must_be_an_equilibrium() {
    let not_eq = tmp("not_eq.json");
    let eq = slung::symmetric_formation(&slung::Team::open("paper3").unwrap(), 0.5, [0.0; 3], 0.0).unwrap();
    let mut x = eq.state.clone();
    x[slung::Layout::new(3).load_position().start + 2] += 0.3;
    std::fs::write(
        &not_eq,
        serde_json::json!({"state": x, "input": eq.input}).to_string(),
    )
    .unwrap();
    let good = tmp("eq.json");
    std::fs::write(
        &good,
        serde_json::json!({"state": eq.state, "input": eq.input, "cost": 1.0}).to_string(),
    )
    .unwrap();
    let o = slung(&["lqr", "--equilibrium", not_eq.to_str().unwrap()]);
    assert!(
        !o.status.success() && stderr(&o).contains("not an equilibrium"),
        "{}",
        stderr(&o)
    );
    let no_input = tmp("no_input.json");
    std::fs::write(&no_input, serde_json::json!({"state": eq.state}).to_string()).unwrap();
    let o = slung(&["lqr", "--equilibrium", no_input.to_str().unwrap()]);
    assert!(
        !o.status.success() && stderr(&o).contains("`input` is missing"),
        "{}",
        stderr(&o)
    );
    // A good file holds still under hover feedforward.
    let out = tmp("hold.csv");
    let o = slung(&[
        "simulate",
        "--t-final",
        "10",
        "--start",
        good.to_str().unwrap(),
        "--controller",
        "hover",
        "--thrusts",
        good.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = slung::io::Table::parse_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let z = table.column("load.z").unwrap();
    assert!((z[z.len() - 1] - eq.state[slung::Layout::new(3).load_position().start + 2]).abs() < 1e-8);
}

#[test]
fn equilibrium_json_round_trips_through_simulate() {
    let eq = tmp("solved.json");
    let o = slung(&[
        "equilibrium",
        "--scenario",
        "paper3",
        "--out",
        eq.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!((summary["cost"].as_f64().unwrap() - 65.777106).abs() < 1e-5);
    assert!(summary["residual"].as_f64().unwrap() <= 1e-9);
    let out = tmp("still.csv");
    let o = slung(&[
        "simulate",
        "--t-final",
        "10",
        "--start",
        eq.to_str().unwrap(),
        "--controller",
        "hover",
        "--thrusts",
        eq.to_str().unwrap(),
        "--rtol",
        "1e-10",
        "--atol",
        "1e-10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = slung::io::Table::parse_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let mut drift = 0.0f64;
    for name in table
        .names
        .iter()
        .filter(|n| n.ends_with(".x") || n.ends_with(".y") || n.ends_with(".z"))
    {
        let c = table.column(name).unwrap();
        drift = c.iter().fold(drift, |m, v| m.max((v - c[0]).abs()));
    }
    assert!(drift < 1e-8, "drift {drift:e} m");
    // LQR about the solved equilibrium, and an infeasible request.
    let o = slung(&[
        "lqr",
        "--equilibrium",
        eq.to_str().unwrap(),
        "--out",
        tmp("g.json").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = slung(&["equilibrium", "--d-min", "2.1", "--restarts", "1"]);
    assert!(
        !o.status.success() && stderr(&o).contains("no equilibrium found"),
        "{}",
        stderr(&o)
    );
    // Either interior-point implementation alone finds the same optimum.
    for solver in ["dense", "pounce"] {
        let o = slung(&["equilibrium", "--solver", solver, "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(s["solver"], solver);
        assert!(
            (s["cost"].as_f64().unwrap() - 65.777106).abs() < 1e-5,
            "{solver}: {}",
            s["cost"]
        );
    }
}

/// `slung equilibrium --scenario box4` solves the rigid-load program from its default
/// starts; the box then hangs still in simulation and LQR designs about it.
#[test]
fn a_rigid_load_equilibrium_is_solved_and_holds_still() {
    let eq = tmp("box4-eq.json");
    let o = slung(&[
        "equilibrium",
        "--scenario",
        "box4",
        "--out",
        eq.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(summary["residual"].as_f64().unwrap() <= 1e-9);
    assert_eq!(summary["start"], "formation");
    let out = tmp("box4-still.csv");
    let o = slung(&[
        "simulate",
        "--scenario",
        "box4",
        "--t-final",
        "5",
        "--start",
        eq.to_str().unwrap(),
        "--controller",
        "hover",
        "--thrusts",
        eq.to_str().unwrap(),
        "--rtol",
        "1e-10",
        "--atol",
        "1e-10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = slung::io::Table::parse_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let mut drift = 0.0f64;
    for name in table.names.iter().filter(|n| n.starts_with("load.")) {
        let c = table.column(name).unwrap();
        drift = c.iter().fold(drift, |m, v| m.max((v - c[0]).abs()));
    }
    // |f| <= 1e-9 at the start: the load's pose moves by about |f| t^2 / 2 in 5 s.
    assert!(drift < 1e-7, "the box drifts by {drift:e}");
    let o = slung(&[
        "lqr",
        "--scenario",
        "box4",
        "--equilibrium",
        eq.to_str().unwrap(),
        "--out",
        tmp("box4-g.json").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// `slung plan` prints margins, writes the plan CSV, tracks it, and
/// fails with a clear message and nothing written when a hard limit is broken, unless
/// told to warn only.
#[test]
fn plan_reports_margins_and_refuses_broken_limits() {
    let out = tmp("plan.csv");
    let o = slung(&["plan", "--track", "--json", "--out", out.to_str().unwrap()]);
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
    let o = slung(&["plan", "--tensions", "hold", "--out", held.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("nothing written"), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("LIMIT: quadrotors 0 and 1"));
    assert!(!held.exists());
    let o = slung(&[
        "plan",
        "--tensions",
        "hold",
        "--warn-only",
        "--out",
        held.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(held.exists());

    // Bad waypoints name the problem.
    let wp = tmp("bad_waypoints.toml");
    std::fs::write(
        &wp,
        "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n[[waypoint]]\nt = 0.0\nload = [1.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let o = slung(&["plan", "--waypoints", wp.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("strictly increasing"), "{}", stderr(&o));
    std::fs::write(&wp, "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n").unwrap();
    let o = slung(&["plan", "--waypoints", wp.to_str().unwrap()]);
    assert!(stderr(&o).contains("at least two waypoints"), "{}", stderr(&o));
    // Too fast: the map does not exist.
    std::fs::write(
        &wp,
        "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n[[waypoint]]\nt = 0.4\nload = [0.0, 0.0, -1.0]\n",
    )
    .unwrap();
    let o = slung(&["plan", "--waypoints", wp.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("horizon") || stderr(&o).contains("tension"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("panicked"));
}

/// `slung simulate --controller nmpc`: refused without a control rate, and with one the
/// summary gives the NMPC's step times; a separation of zero is refused.
#[test]
fn simulate_takes_the_nmpc_at_a_control_rate() {
    let o = slung(&[
        "simulate",
        "--controller",
        "nmpc",
        "--t-final",
        "0.2",
        "--out",
        tmp("nmpc0.csv").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("control_rate"), "{}", stderr(&o));
    let flight = tmp("f50.toml");
    std::fs::write(&flight, "[flight]\ncontrol_rate = 50.0\n").unwrap();
    let out = tmp("nmpc.csv");
    let o = slung(&[
        "simulate",
        "--controller",
        "nmpc",
        "--equilibrium",
        "solve",
        "--flight",
        flight.to_str().unwrap(),
        "--t-final",
        "0.5",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let report = s["controller_report"].as_str().unwrap();
    assert!(
        report.contains("26 steps") && report.contains("median"),
        "{report}"
    );
    // A separation that is no distance: refused, the setting named.
    let o = slung(&[
        "simulate",
        "--controller",
        "nmpc",
        "--nmpc-separation",
        "0",
        "--flight",
        flight.to_str().unwrap(),
        "--t-final",
        "0.1",
        "--out",
        tmp("nmpc-sep.csv").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("separation"), "{}", stderr(&o));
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
    let o = slung(&[
        "plan",
        "--scenario",
        "box4",
        "--waypoints",
        w,
        "--track",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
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
    let o = slung(&[
        "plan",
        "--scenario",
        "box4",
        "--waypoints",
        w,
        "--tensions",
        "band",
        "--band",
        "2.7",
        "6",
        "--out",
        banded.to_str().unwrap(),
    ]);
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
    let o = slung(&["plan", "--track", "--attitude-offset", "0", "5", "0"]);
    assert!(stderr(&o).contains("rigid load"), "{}", stderr(&o));
    let o = slung(&["plan", "--waypoints", w]);
    assert!(stderr(&o).contains("load_attitude"), "{}", stderr(&o));
    let o = slung(&["plan", "--tensions", "band", "--band", "1", "5"]);
    assert!(stderr(&o).contains("rigid load"), "{}", stderr(&o));
}

/// `slung sweep` writes one row per run, the same file whatever
/// the thread count; shards merge into that file byte for byte; bad flags are refused.
#[test]
fn sweep_shards_merge_into_the_single_run() {
    let common = [
        "sweep",
        "--equilibrium",
        "formation",
        "--runs",
        "7",
        "--seed",
        "3",
        "--position",
        "0.1",
        "--attitude",
        "10",
        "--load-offset",
        "0.1",
        "--t-final",
        "5",
    ];
    let run = |extra: &[&str]| {
        let mut args: Vec<&str> = common.to_vec();
        args.extend_from_slice(extra);
        let o = slung(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        o
    };
    let single = tmp("sweep_single.csv");
    run(&["--threads", "2", "--out", single.to_str().unwrap()]);
    let one = tmp("sweep_one_thread.csv");
    let o = run(&["--threads", "1", "--json", "--out", one.to_str().unwrap()]);
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["runs"], 7);
    assert!(s["success_rate"].as_f64().unwrap() > 0.99, "{s}");
    let text = std::fs::read_to_string(&single).unwrap();
    assert_eq!(
        text,
        std::fs::read_to_string(&one).unwrap(),
        "thread count changed the file"
    );
    assert_eq!(text.lines().filter(|l| !l.starts_with('#')).count(), 8);
    let parts: Vec<PathBuf> = (1..=3).map(|k| tmp(&format!("sweep_shard{k}.csv"))).collect();
    for (k, p) in parts.iter().enumerate() {
        run(&["--shard", &format!("{}/3", k + 1), "--out", p.to_str().unwrap()]);
    }
    let merged = tmp("sweep_merged.csv");
    let o = slung(&[
        "sweep",
        "merge",
        parts[2].to_str().unwrap(),
        parts[0].to_str().unwrap(),
        parts[1].to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&merged).unwrap(), std::fs::read(&single).unwrap());
    let o = slung(&[
        "sweep",
        "merge",
        parts[0].to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("missing"),
        "{}",
        stderr(&o)
    );
    for bad in [
        &["--shard", "4/3"][..],
        &["--shard", "x"],
        &["--tolerance", "-1"],
        &["--threads", "0"],
    ] {
        let mut args: Vec<&str> = common.to_vec();
        args.extend_from_slice(bad);
        let o = slung(&args);
        assert!(!o.status.success(), "{bad:?} accepted");
        assert!(stderr(&o).starts_with("error:"), "{bad:?}: {}", stderr(&o));
    }
}

/// On a small scale: `slung roa` and `slung scaling` write their
/// tables and plots.
#[test]
fn roa_and_scaling_write_tables_and_plots() {
    let dir = tmp("roa");
    let o = slung(&[
        "roa",
        "--kind",
        "load-offset",
        "--levels",
        "0,0.2",
        "--runs",
        "4",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(dir.join("roa_load-offset.csv")).unwrap();
    assert_eq!(table.lines().count(), 3, "{table}");
    assert!(table.lines().nth(1).unwrap().starts_with("0,4,4,1,"), "{table}");
    assert!(dir.join("roa_load-offset.png").exists() && dir.join("roa_load-offset.svg").exists());
    let dir = tmp("scaling");
    let o = slung(&[
        "scaling",
        "--sizes",
        "2,3",
        "--repeats",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(dir.join("scaling.md")).unwrap();
    assert!(md.contains("growth exponent"), "{md}");
    assert!(dir.join("scaling.png").exists());
}

/// `slung roa --kind plan-speed --controller nmpc` flies the NMPC on a plan that breaks
/// the rotor limits (1.7x: a rotor above u_max and one below zero), notes the broken
/// limits and succeeds; it needs a control rate, and says so.
#[test]
fn roa_flies_the_nmpc_on_a_plan_beyond_the_limits() {
    let dir = tmp("roa-nmpc");
    let flight = tmp("roa-nmpc-flight.toml");
    std::fs::write(&flight, "[flight]\ncontrol_rate = 50.0\n").unwrap();
    let o = slung(&[
        "roa",
        "--kind",
        "plan-speed",
        "--controller",
        "nmpc",
        "--flight",
        flight.to_str().unwrap(),
        "--levels",
        "1.7",
        "--runs",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(dir.join("roa_plan-speed.csv")).unwrap();
    let row = table.lines().nth(1).unwrap();
    assert!(row.starts_with("1.7,1,1,1,"), "{table}");
    assert!(row.contains("max_rotor_thrust"), "{row}");
    let o = slung(&[
        "roa",
        "--kind",
        "plan-speed",
        "--controller",
        "nmpc",
        "--runs",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("control_rate"), "{}", stderr(&o));
}

/// `slung dircol` solves a move, reports its quality, tracks it, writes
/// MODEL.md's CSV; without a goal it says how to give one.
#[test]
fn dircol_solves_tracks_and_writes() {
    let out = tmp("dircol.csv");
    let o = slung(&[
        "dircol",
        "--scenario",
        "paper2",
        "--from",
        "formation",
        "--move",
        "1",
        "0",
        "0",
        "--duration",
        "2",
        "--knots",
        "11",
        "--taut",
        "--track",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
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
    let o = slung(&["dircol", "--scenario", "paper2", "--from", "formation"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--move"), "{}", stderr(&o));
}

/// The headline sweep of BENCHMARKS.md on its first 100 runs (run i depends only on the
/// seed and i, so these are the 1,000-run sweep's first rows): all succeed, with the
/// settling quantiles those rows give.
#[test]
fn the_headline_sweep_succeeds_with_its_settling_times() {
    let o = slung(&[
        "sweep",
        "--runs",
        "100",
        "--position",
        "0.2",
        "--velocity",
        "0.2",
        "--attitude",
        "15",
        "--rate",
        "0.5",
        "--load-offset",
        "0.2",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["successes"], 100, "{s}");
    // Settling times fall on the 0.01 s samples: median, 90 % and slowest.
    for (key, want) in [("median", 2.34), ("p90", 3.73), ("max", 5.15)] {
        let got = s["settling_time_s"][key].as_f64().unwrap();
        assert!(
            (got - want).abs() < 1e-9,
            "{key}: {got} s, BENCHMARKS' run gives {want} s"
        );
    }
    assert!(s["final_load_error_m"]["max"].as_f64().unwrap() < 1e-3, "{s}");
}

/// Two levels of each region-of-attraction table in BENCHMARKS.md, rerun with its
/// command: the success counts it quotes.
#[test]
fn region_of_attraction_tables_hold_at_two_levels_each() {
    for (kind, levels, want) in [
        ("load-offset", "0.9,1.0", [81, 54]),
        ("attitude", "165,180", [60, 28]),
        ("plan-speed", "1.5,1.6", [100, 0]),
    ] {
        let dir = tmp(&format!("roa-{kind}"));
        let o = slung(&[
            "roa",
            "--kind",
            kind,
            "--levels",
            levels,
            "--runs",
            "100",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let table = std::fs::read_to_string(dir.join(format!("roa_{kind}.csv"))).unwrap();
        let got: Vec<u64> = table
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
            .collect();
        assert_eq!(got, want, "{kind}: {table}");
    }
}

/// Flight conditions through the CLI: `--flight` adds the command columns, records the
/// fault in the summary and the CSV, and the discrete LQR holds the catch at 100 Hz
/// with 10 ms latency; a sweep under conditions is the same file from shards (every
/// run's noise from its own seed); `--truth` must fly a team of the same size; the
/// discrete LQR needs a control rate.
#[test]
fn flight_conditions_through_the_cli() {
    let flight = tmp("real.toml");
    std::fs::write(
        &flight,
        "[flight]\ncontrol_rate = 100.0\nlatency = 0.01\nmotor_time_constant = 0.02\nseed = 7\n\
         [flight.noise]\nposition = 0.002\nattitude = 0.005\nvelocity = 0.01\nrate = 0.01\n\
         [[flight.fault]]\nt = 4.0\nkind = \"rotor\"\nquad = 1\nrotor = 0\nefficiency = 0.9\n",
    )
    .unwrap();
    let out = tmp("flight.csv");
    let o = slung(&[
        "simulate",
        "--t-final",
        "6",
        "--start",
        "slack-drop",
        "0.3",
        "--controller",
        "dlqr",
        "--flight",
        flight.to_str().unwrap(),
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["flight"]["control_rate"], 100.0);
    assert_eq!(s["faults"][0]["what"], "quad1 rotor 0 at efficiency 0.9");
    let text = std::fs::read_to_string(&out).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with(&model_header(3)));
    assert!(header.ends_with("quad2.cmd3,fault_count"), "{header}");
    let rows = read_table(&out);
    let load = |r: &std::collections::HashMap<String, f64>| {
        (r["load.x"].powi(2) + r["load.y"].powi(2) + r["load.z"].powi(2)).sqrt()
    };
    // Settled within 1 cm by t = 4 s; the rotor fault at 4 s then moves the rest point
    // (the controller has no integral action).
    let at4 = rows.iter().find(|r| r["t"] == 4.0).unwrap();
    assert_eq!(at4["fault_count"], 1.0);
    assert!(load(at4) < 0.01, "load {} m off at 4 s", load(at4));
    let last = rows.last().unwrap();
    assert!(load(last) > 2.0 * load(at4));

    let sweep = |extra: &[&str]| {
        let mut args = vec![
            "sweep",
            "--equilibrium",
            "formation",
            "--runs",
            "4",
            "--load-offset",
            "0.2",
            "--t-final",
            "4",
            "--flight",
            flight.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = slung(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let (whole, a, b) = (tmp("fsweep.csv"), tmp("fsweep1.csv"), tmp("fsweep2.csv"));
    sweep(&["--out", whole.to_str().unwrap()]);
    sweep(&["--shard", "1/2", "--out", a.to_str().unwrap()]);
    sweep(&["--shard", "2/2", "--out", b.to_str().unwrap()]);
    let merged = tmp("fsweep_merged.csv");
    let o = slung(&[
        "sweep",
        "merge",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&merged).unwrap(), std::fs::read(&whole).unwrap());
    assert!(std::fs::read_to_string(&whole).unwrap().contains("# flight"));

    for (args, says) in [
        (&["--truth", "paper4"][..], "same size"),
        (&["--controller", "dlqr"], "control rate"),
    ] {
        let mut all = vec!["simulate", "--t-final", "1", "--out", "/tmp/never.csv"];
        all.extend_from_slice(args);
        let o = slung(&all);
        assert!(
            !o.status.success() && stderr(&o).contains(says),
            "{args:?}: {}",
            stderr(&o)
        );
    }
    // A heavier true load: the run is on the truth team, the summary says so.
    let heavy = tmp("heavy.toml");
    std::fs::write(
        &heavy,
        "name = \"heavy\"\n[load]\nmass = 0.6\n[team]\ncount = 3\n",
    )
    .unwrap();
    let o = slung(&[
        "simulate",
        "--t-final",
        "1",
        "--controller",
        "lqr",
        "--truth",
        heavy.to_str().unwrap(),
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (s["truth"].as_str(), s["designed_on"].as_str()),
        (Some("heavy"), Some("paper3"))
    );
}

/// `slung roa` sweeps a condition: latency under the paper's LQR at 100 Hz stabilises
/// at 4 ms and not at 10 ms (the threshold is near 7 ms, BENCHMARKS.md).
#[test]
fn roa_sweeps_a_flight_condition() {
    let dir = tmp("roa_latency");
    let o = slung(&[
        "roa",
        "--kind",
        "latency",
        "--levels",
        "4,10",
        "--runs",
        "4",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.join("roa_latency.csv")).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!((rows[0][0], rows[0][1], rows[0][4]), ("4", "0.3", "1"), "{text}");
    assert_eq!((rows[1][0], rows[1][1], rows[1][4]), ("10", "0.3", "0"), "{text}");
}

/// `--recover`: paper4 loses a cable at 3 s; the supervisor switches to the remaining
/// three's LQR and the summary says when and how long the redesign took.
#[test]
fn simulate_recovers_from_a_lost_vehicle() {
    let flight = tmp("break.toml");
    std::fs::write(
        &flight,
        "[flight]\ncontrol_rate = 100.0\n[[flight.fault]]\nt = 3.0\nkind = \"cable\"\nquad = 0\n",
    )
    .unwrap();
    let out = tmp("recover.csv");
    let o = slung(&[
        "simulate",
        "--scenario",
        "paper4",
        "--equilibrium",
        "solve",
        "--t-final",
        "10",
        "--controller",
        "lqr",
        "--flight",
        flight.to_str().unwrap(),
        "--recover",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["recovery"]["switched_at"], 3.0);
    assert!(s["recovery"]["equilibrium_ms"].as_f64().unwrap() > 0.0);
    let eq = &s["recovery"]["new_equilibrium"]["state"];
    assert_eq!(eq.as_array().unwrap().len(), 13 * 3 + 6);
    let rows = read_table(&out);
    let last = rows.last().unwrap();
    let target = [
        eq[39].as_f64().unwrap(),
        eq[40].as_f64().unwrap(),
        eq[41].as_f64().unwrap(),
    ];
    let off = ((last["load.x"] - target[0]).powi(2)
        + (last["load.y"] - target[1]).powi(2)
        + (last["load.z"] - target[2]).powi(2))
    .sqrt();
    assert!(off < 1e-3, "load {off} m from the three's equilibrium");
    let o = slung(&[
        "simulate",
        "--t-final",
        "1",
        "--controller",
        "lqr",
        "--recover",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("fault"),
        "{}",
        stderr(&o)
    );
}

/// `sweep --load-only` judges the load alone: outdoors the discrete LQR with integral
/// action holds the load in every run while the wind moves the quadrotors, so judging
/// them too fails most runs.
#[test]
fn an_outdoor_sweep_judged_on_the_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/flight/outdoor.toml");
    let out = tmp("outdoor_sweep.csv");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "sweep",
            "--runs",
            "8",
            "--controller",
            "dlqr",
            "--integral",
            "1e4",
            "--flight",
            root.to_str().unwrap(),
            "--slack-rise",
            "0.3",
            "--tolerance",
            "0.02",
            "--hold",
            "2",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = slung(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        s["successes"].as_u64().unwrap()
    };
    assert_eq!(run(&["--load-only"]), 8);
    assert!(run(&[]) < 8);
    // The file states its criterion: the last run judged every quadrotor too.
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains("load and every quadrotor within tolerance"),
        "{text}"
    );
}

/// `slung compare` writes one row per case and controller, each with its criterion,
/// and a plot; the same seeded cases for both controllers.
#[test]
fn compare_runs_both_controllers_on_the_same_cases() {
    let dir = tmp("compare");
    let o = slung(&["compare", "--runs", "4", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.join("compare.csv")).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 20, "{text}");
    assert!(rows.iter().all(|r| r[2] == "4" && !r[7].is_empty()));
    // The catch: both settle every run; in the lab the paper's gain held settles none.
    assert_eq!((rows[0][1], rows[0][4]), ("lqr", "1"));
    assert_eq!((rows[1][1], rows[1][4]), ("geometric", "1"));
    assert_eq!((rows[10][0], rows[10][1], rows[10][4]), ("lab-catch", "lqr", "0"));
    assert!(dir.join("compare.png").exists());
}

/// `slung compare --nmpc` adds the NMPC's rows with its median time per control step;
/// `--cases` picks cases by name and refuses an unknown one with the list.
#[test]
fn compare_adds_the_nmpc_with_its_step_time() {
    let dir = tmp("compare-nmpc");
    let o = slung(&[
        "compare",
        "--runs",
        "2",
        "--cases",
        "latency-10ms",
        "--nmpc",
        "--nmpc-runs",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.join("compare.csv")).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3, "{text}");
    let nmpc = &rows[2];
    assert_eq!(
        (nmpc[0], nmpc[1], nmpc[2]),
        ("latency-10ms", "nmpc", "1"),
        "{text}"
    );
    let step: f64 = nmpc[8].parse().unwrap();
    assert!(step > 0.0 && step < 1e3, "{text}");
    assert!(rows[0][8].is_empty(), "no step time for LQR: {text}");
    // The NMPC's weights from the command line; a zero input weight is refused.
    let flight = tmp("compare-nmpc-flight.toml");
    std::fs::write(&flight, "[flight]\ncontrol_rate = 50.0\n").unwrap();
    let f = flight.to_str().unwrap();
    let csv = tmp("nmpc-weights.csv");
    let c = csv.to_str().unwrap();
    let args = [
        "simulate",
        "--controller",
        "nmpc",
        "--flight",
        f,
        "--t-final",
        "0.2",
        "--out",
        c,
    ];
    let o = slung(&[&args[..], &["--nmpc-weights", "20", "1", "0.5"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let o = slung(&[&args[..], &["--nmpc-weights", "20", "1", "0"]].concat());
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--nmpc-weights"), "{}", stderr(&o));
    let o = slung(&["compare", "--cases", "nope", "--out", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("fig4-catch"), "{}", stderr(&o));
}

/// `--gains FILE` for the geometric controller: the shipped gentle set flies the catch;
/// an unknown key is refused with its place, and `--gains` without the geometric
/// controller is refused.
#[test]
fn geometric_gains_come_from_a_file() {
    let gentle = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/gains/geometric_gentle.toml");
    let out = tmp("gentle.csv");
    let o = slung(&[
        "simulate",
        "--t-final",
        "10",
        "--start",
        "slack-drop",
        "0.3",
        "--controller",
        "geometric",
        "--gains",
        gentle.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = read_table(&out);
    let (first, last) = (&rows[0], rows.last().unwrap());
    let off = ((last["load.x"] - first["load.x"]).powi(2)
        + (last["load.y"] - first["load.y"]).powi(2)
        + (last["load.z"] - (first["load.z"] - 0.3)).powi(2))
    .sqrt();
    assert!(off < 1e-3, "load {off} m off after 10 s");
    let bad = tmp("bad_gains.toml");
    std::fs::write(&bad, "[geometric]\nload_freq = 1.0\n").unwrap();
    let o = slung(&[
        "simulate",
        "--t-final",
        "1",
        "--controller",
        "geometric",
        "--gains",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("line 2") && stderr(&o).contains("load_freq"),
        "{}",
        stderr(&o)
    );
    let o = slung(&[
        "simulate",
        "--t-final",
        "1",
        "--gains",
        gentle.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("--controller geometric"),
        "{}",
        stderr(&o)
    );
}
