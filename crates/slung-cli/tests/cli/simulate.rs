//! `slung simulate`: the trajectory CSV and its summary, start and thrust files, RK4, the NMPC, flight conditions, recovery, open-loop runs, gains files.

use crate::*;

#[test]
fn simulate_writes_model_csv_and_a_json_summary() {
    let out = tmp("drop.csv");
    let o = cmd("simulate")
        .flag("--scenario paper3 --t-final 1 --start slack-drop 0.3 --controller hover --sample 0.01")
        .out(&out)
        .flag("--json")
        .run();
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
    let o = cmd("simulate")
        .flag("--scenario paper2 --t-final 0.5 --controller zero --rtol 1e-10 --atol 1e-10")
        .out(&out)
        .flag("--json")
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // At tolerance 1e-10 the drift is 2.4e-12 of the energy exchanged.
    assert!(summary["energy_drift"].as_f64().unwrap() < 1e-10, "{summary}");
    let o = cmd("simulate")
        .flag("--t-final 0.2 --integrator rk4 --dt 0.001 --json")
        .out(&out)
        .run();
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
    let o = cmd("simulate")
        .flag("--t-final 0.5")
        .arg("--start", &start)
        .flag("--controller constant")
        .arg("--thrusts", &thrusts)
        .out(&out)
        .run();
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

/// `slung simulate --controller nmpc`: refused without a control rate, and with one the
/// summary gives the NMPC's step times; a separation of zero is refused.
#[test]
fn simulate_takes_the_nmpc_at_a_control_rate() {
    let o = cmd("simulate")
        .flag("--controller nmpc --t-final 0.2")
        .arg("--out", tmp("nmpc0.csv").to_str().unwrap())
        .run();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("control_rate"), "{}", stderr(&o));
    let flight = tmp("f50.toml");
    std::fs::write(&flight, "[flight]\ncontrol_rate = 50.0\n").unwrap();
    let out = tmp("nmpc.csv");
    let o = cmd("simulate")
        .flag("--controller nmpc --equilibrium solve")
        .arg("--flight", &flight)
        .flag("--t-final 0.5 --json")
        .out(&out)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let report = s["controller_report"].as_str().unwrap();
    assert!(
        report.contains("26 steps") && report.contains("median"),
        "{report}"
    );
    // A separation that is no distance, no iterations for the band's QP: refused, the
    // setting named.
    for (flag, named, out) in [
        ("--nmpc-separation 0", "separation", "nmpc-sep.csv"),
        (
            "--nmpc-band-iterations 0",
            "band_iterations must be at least 1",
            "nmpc-band.csv",
        ),
    ] {
        let o = cmd("simulate")
            .flag(&format!("--controller nmpc {flag}"))
            .arg("--flight", &flight)
            .flag("--t-final 0.1")
            .arg("--out", tmp(out).to_str().unwrap())
            .run();
        assert!(!o.status.success(), "{flag}");
        assert!(stderr(&o).contains(named), "{}", stderr(&o));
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
    let o = cmd("simulate")
        .flag("--t-final 6 --start slack-drop 0.3 --controller dlqr")
        .arg("--flight", &flight)
        .flag("--json")
        .out(&out)
        .run();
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
    let o = cmd("simulate")
        .flag("--t-final 1 --controller lqr")
        .arg("--truth", &heavy)
        .flag("--json")
        .out(&out)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (s["truth"].as_str(), s["designed_on"].as_str()),
        (Some("heavy"), Some("paper3"))
    );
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
    let o = cmd("simulate")
        .flag("--scenario paper4 --equilibrium solve --t-final 10 --controller lqr")
        .arg("--flight", &flight)
        .flag("--recover --json")
        .out(&out)
        .run();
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
    let o = cmd("simulate")
        .flag("--t-final 1 --controller lqr --recover")
        .out(&out)
        .run();
    assert!(
        !o.status.success() && stderr(&o).contains("fault"),
        "{}",
        stderr(&o)
    );
}

/// A run builds what it uses and only that: an open-loop run from a start file with its
/// thrusts given needs no equilibrium, so a rigid load whose attachment points hold no
/// symmetric formation flies it (the formation used to be built first and refused).
#[test]
fn an_open_loop_run_needs_no_equilibrium() {
    let dir = tmp("open-loop-no-eq");
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("lopsided3.toml");
    std::fs::write(
        &scenario,
        "name = \"lopsided3\"\n[load]\nkind = \"rigid\"\nmass = 0.6\nsize = [0.6, 0.4, 0.1]\n\
         attachments = [[0.3, 0.05, 0.05], [-0.1, 0.2, 0.05], [-0.25, -0.15, 0.05]]\n[team]\ncount = 3\n",
    )
    .unwrap();
    let eq = dir.join("eq.json");
    let o = cmd("equilibrium").arg("--scenario", &scenario).out(&eq).run();
    assert!(o.status.success(), "{}", stderr(&o));
    for controller in ["constant", "hover", "zero"] {
        let out = dir.join(format!("{controller}.csv"));
        let mut args = vec![
            "simulate",
            "--scenario",
            scenario.to_str().unwrap(),
            "--controller",
            controller,
            "--start",
            eq.to_str().unwrap(),
            "--t-final",
            "0.2",
            "--out",
            out.to_str().unwrap(),
        ];
        if controller == "constant" {
            args.extend(["--thrusts", eq.to_str().unwrap()]);
        }
        let o = slung(&args);
        assert!(o.status.success(), "{controller}: {}", stderr(&o));
        assert!(out.exists());
    }
    // A feedback controller needs the equilibrium, and the formation's refusal says why.
    let o = cmd("simulate")
        .arg("--scenario", &scenario)
        .flag("--controller lqr")
        .arg("--start", &eq)
        .flag("--t-final 0.2")
        .arg("--out", dir.join("lqr.csv").to_str().unwrap())
        .run();
    assert!(
        !o.status.success() && stderr(&o).contains("no symmetric formation"),
        "{}",
        stderr(&o)
    );
}

/// `--gains FILE` for the geometric controller: the shipped gentle set flies the catch;
/// an unknown key is refused with its place, and `--gains` without the geometric
/// controller is refused.
#[test]
fn geometric_gains_come_from_a_file() {
    let gentle = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/gains/geometric_gentle.toml");
    let out = tmp("gentle.csv");
    let o = cmd("simulate")
        .flag("--t-final 10 --start slack-drop 0.3 --controller geometric")
        .arg("--gains", &gentle)
        .out(&out)
        .run();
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
    let o = cmd("simulate")
        .flag("--t-final 1 --controller geometric")
        .arg("--gains", &bad)
        .out(&out)
        .run();
    assert!(
        !o.status.success() && stderr(&o).contains("line 2") && stderr(&o).contains("load_freq"),
        "{}",
        stderr(&o)
    );
    let o = cmd("simulate")
        .flag("--t-final 1")
        .arg("--gains", &gentle)
        .out(&out)
        .run();
    assert!(
        !o.status.success() && stderr(&o).contains("--controller geometric"),
        "{}",
        stderr(&o)
    );
}
