//! Sensors and an estimator in the loop through the CLI: `--sensors`, `--estimator`,
//! `--log-sensors`, the estimate's columns, the same bytes twice, and the errors.

use crate::*;
use std::path::Path;

fn repo(path: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(path)
        .to_str()
        .unwrap()
        .to_string()
}

#[test]
fn simulate_flies_on_the_estimate_and_logs_the_sensors() {
    let flight = tmp("sensed-flight.toml");
    std::fs::write(
        &flight,
        "[flight]\ncontrol_rate = 100.0\nmotor_time_constant = 0.02\nseed = 3\n",
    )
    .unwrap();
    let run = |name: &str| {
        let out = tmp(&format!("{name}.csv"));
        let log = tmp(&format!("{name}-log.csv"));
        let o = cmd("simulate")
            .flag("--controller dlqr --start slack-drop 0.3 --t-final 2 --json")
            .arg("--flight", &flight)
            .arg("--sensors", Path::new(&repo("scenarios/sensors/pixhawk.toml")))
            .arg("--log-sensors", &log)
            .out(&out)
            .run();
        assert!(o.status.success(), "{}", stderr(&o));
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(s["flight"]["sensors"]["estimator"], "eskf", "{s}");
        (
            std::fs::read(&out).unwrap(),
            std::fs::read_to_string(&log).unwrap(),
        )
    };
    let (csv, log) = run("sensed");
    let text = String::from_utf8(csv.clone()).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    for c in ["est.load.x", "est.quad2.qw", "sigma3.quad0.ex", "sigma3.load.vz"] {
        assert!(header.contains(&c), "{c} in the header");
    }
    // The load's estimate within a few centimetres once the cables are taut (from 2 s
    // at 100 Hz: the last row), its 3-sigma bound positive.
    let last: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let col = |c: &str| last[header.iter().position(|h| *h == c).unwrap()];
    let err = ["x", "y", "z"]
        .iter()
        .map(|a| (col(&format!("load.{a}")) - col(&format!("est.load.{a}"))).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        err < 0.02 && col("sigma3.load.x") > 0.0,
        "load estimate off by {err} m"
    );
    // The log: its header, 500 Hz IMU samples of three quadrotors and 100 Hz fixes.
    let mut lines = log.lines();
    assert_eq!(lines.next().unwrap(), slung::sim::SENSOR_LOG_HEADER);
    let imu = log.lines().filter(|l| l.split(',').nth(1) == Some("imu")).count();
    let mocap = log
        .lines()
        .filter(|l| l.split(',').nth(1) == Some("mocap"))
        .count();
    assert_eq!((imu, mocap), (3 * 1001, 3 * 201));
    // Seeded: the same bytes again.
    let (again, log_again) = run("sensed-again");
    assert!(again == csv && log_again == log, "a second run differs");
}

#[test]
fn sensors_are_refused_clearly_where_they_cannot_fly() {
    let sensors = tmp("bad-sensors.toml");
    // No control rate to read the estimate at.
    std::fs::write(&sensors, "[sensors]\n").unwrap();
    let o = cmd("simulate")
        .flag("--controller lqr --t-final 0.2")
        .arg("--sensors", &sensors)
        .arg("--out", tmp("nosensed.csv").to_str().unwrap())
        .run();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--flight FILE"), "{}", stderr(&o));
    let flight = tmp("rate-flight.toml");
    std::fs::write(&flight, "[flight]\ncontrol_rate = 100.0\n").unwrap();
    let refused = |sensors_text: &str, extra: &str, needle: &str| {
        std::fs::write(&sensors, sensors_text).unwrap();
        let out = tmp("refused.csv");
        let o = cmd("simulate")
            .flag(&format!("--controller lqr --t-final 0.2 {extra}"))
            .arg("--flight", &flight)
            .arg("--sensors", &sensors)
            .out(&out)
            .run();
        assert!(!o.status.success(), "{sensors_text} {extra}");
        assert!(stderr(&o).contains(needle), "{needle}: {}", stderr(&o));
        assert!(!out.exists(), "no partial file");
    };
    refused("[sensors]\nfix = \"laser\"\n", "", "sensors.fix");
    refused(
        "[sensors]\nfix_position_noise = 0.0\n",
        "",
        "sensors.fix_position_noise",
    );
    refused("[sensors]\nimu_rate = -5.0\n", "", "sensors.imu_rate");
    refused(
        "[sensors]\n[[sensors.dropout]]\nt = 1.0\nduration = 1.0\nquad = 7\n",
        "",
        "sensors.dropout[0].quad",
    );
    refused("[flight]\ncontrol_rate = 100.0\n", "", "no [sensors] table");
    refused("[sensors]\n", "--estimator ukf", "--estimator");
    // A rigid load has no estimator: said so.
    std::fs::write(&sensors, "[sensors]\n").unwrap();
    let o = cmd("simulate")
        .flag("--scenario box4 --controller lqr --t-final 0.2")
        .arg("--flight", &flight)
        .arg("--sensors", &sensors)
        .arg("--out", tmp("rigid-sensed.csv").to_str().unwrap())
        .run();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("point load"), "{}", stderr(&o));
    // --log-sensors without sensors.
    let o = cmd("simulate")
        .flag("--controller lqr --t-final 0.2")
        .arg("--flight", &flight)
        .arg("--log-sensors", tmp("log.csv"))
        .arg("--out", tmp("nolog.csv").to_str().unwrap())
        .run();
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--log-sensors needs sensors"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_sweep_flies_on_the_estimate() {
    let out = tmp("sensed-sweep.csv");
    let o = cmd("sweep")
        .flag("--runs 4 --controller dlqr --load-only --slack-rise 0.3 --t-final 6 --tolerance 0.02")
        .arg("--flight", Path::new(&repo("scenarios/flight/lab.toml")))
        .arg("--sensors", Path::new(&repo("scenarios/sensors/pixhawk.toml")))
        .out(&out)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains("\"estimator\":\"eskf\""),
        "the sensors in the header"
    );
    assert!(
        stderr(&o).contains("4 of 4") || String::from_utf8_lossy(&o.stdout).contains("4 of 4"),
        "{}",
        stderr(&o)
    );
}

/// `sweep --replay I` flies row I of the same sweep alone: the seed, verdict and final
/// error of its row, and the whole run's trace with the estimate's columns.
#[test]
fn a_replayed_row_is_the_sweeps_run() {
    let args = |c: Cmd| {
        c.flag("--runs 3 --controller dlqr --load-only --slack-rise 0.3 --t-final 3 --tolerance 0.02")
            .arg("--flight", Path::new(&repo("scenarios/flight/lab.toml")))
            .arg("--sensors", Path::new(&repo("scenarios/sensors/pixhawk.toml")))
    };
    let table = tmp("replayed-sweep.csv");
    let o = args(cmd("sweep")).out(&table).run();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&table).unwrap();
    let mut rows = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let row: Vec<&str> = rows.nth(2).unwrap().split(',').collect();
    let col = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
    let trace = tmp("replayed-run.csv");
    let o = args(cmd("sweep")).flag("--replay 2 --json").out(&trace).run();
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["run"], 2);
    assert_eq!(s["seed"].as_u64().unwrap().to_string(), col("seed"));
    assert_eq!(s["success"].as_bool().unwrap(), col("success") == "1");
    let err = s["final_load_error_m"].as_f64().unwrap();
    assert_eq!(err, col("final_load_error").parse::<f64>().unwrap());
    let rows = read_table(&trace);
    let last = rows.last().unwrap();
    assert_eq!(last["t"], 3.0, "the whole run");
    assert!(last.contains_key("est.load.x"), "the estimate's columns");
    let o = args(cmd("sweep"))
        .flag("--replay 3")
        .out(&tmp("replayed-none.csv"))
        .run();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("run 3 is outside 0..3"), "{}", stderr(&o));
}

/// The outdoor catch of BENCHMARKS.md on the estimate with the default sensors (no
/// sensor on the load): every load held. Of these 40 runs, a load's filter that left a
/// low pull out and counted the shared errors by the square root in gusts lost two
/// loads and settled two late.
#[test]
fn the_outdoor_catch_on_the_estimate_keeps_every_load() {
    let out = tmp("sensed-outdoor.csv");
    let o = cmd("sweep")
        .flag("--runs 40 --controller dlqr --integral 1e4 --load-only --slack-rise 0.3")
        .flag("--tolerance 0.02 --hold 2")
        .arg("--flight", Path::new(&repo("scenarios/flight/outdoor.toml")))
        .arg("--sensors", Path::new(&repo("scenarios/sensors/pixhawk.toml")))
        .out(&out)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut rows = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (ok, err) = (col("success"), col("final_load_error"));
    let mut caught = 0;
    for row in rows {
        let v: Vec<&str> = row.split(',').collect();
        caught += usize::from(v[ok] == "1");
        let e: f64 = v[err].parse().unwrap();
        assert!(e < 0.02, "a load left {e} m off: {row}");
    }
    assert_eq!(caught, 40, "{}", stderr(&o));
}

#[test]
fn roa_and_compare_take_the_sensors() {
    let sensors = Path::new(&repo("scenarios/sensors/pixhawk.toml")).to_path_buf();
    let lab = Path::new(&repo("scenarios/flight/lab.toml")).to_path_buf();
    let o = cmd("roa")
        .flag("--kind load-offset --offset 0.1 --runs 2 --controller dlqr")
        .arg("--flight", &lab)
        .arg("--sensors", &sensors)
        .arg("--out", tmp("sensed-roa").to_str().unwrap())
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let o = cmd("roa")
        .flag("--kind load-offset --offset 0.1 --runs 2 --controller dlqr --estimator ukf")
        .arg("--flight", &lab)
        .arg("--sensors", &sensors)
        .arg("--out", tmp("sensed-roa-bad").to_str().unwrap())
        .run();
    assert!(
        !o.status.success() && stderr(&o).contains("unknown estimator"),
        "{}",
        stderr(&o)
    );
    let o = cmd("compare")
        .flag("--runs 2 --estimator ukf")
        .arg("--flight", &lab)
        .arg("--sensors", &sensors)
        .arg("--out", tmp("sensed-compare").to_str().unwrap())
        .run();
    assert!(
        !o.status.success() && stderr(&o).contains("unknown estimator"),
        "{}",
        stderr(&o)
    );
}
