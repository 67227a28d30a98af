//! `slung compare`: every controller on the same cases, the NMPC's step times.

use crate::*;

/// `slung compare` writes one row per case and controller, each with its criterion,
/// and a plot; the same seeded cases for both controllers.
#[test]
fn compare_runs_both_controllers_on_the_same_cases() {
    let dir = tmp("compare");
    let o = cmd("compare").flag("--runs 4").out(&dir).run();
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
    let o = cmd("compare")
        .flag("--runs 2 --cases latency-10ms --nmpc --nmpc-runs 1")
        .out(&dir)
        .run();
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
    let o = cmd("compare").flag("--cases nope").out(&dir).run();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("fig4-catch"), "{}", stderr(&o));
}

/// `slung compare --flight FILE` adds the case `flight`: the catch under the file's
/// conditions, judged on the load within 2 cm for the last 2 s; each controller takes
/// only its own design flags (`--integral` is dlqr's, and the geometric design beside
/// it is not refused for it); a gains file's `load_integral` without a control rate is
/// refused by name.
#[test]
fn compare_flies_every_controller_under_a_flight_file() {
    let dir = tmp("compare-flight");
    let flight = tmp("compare-flight.toml");
    std::fs::write(
        &flight,
        "[flight]\ncontrol_rate = 100.0\nlatency = 0.01\nmotor_time_constant = 0.02\n",
    )
    .unwrap();
    let f = flight.to_str().unwrap();
    let o = cmd("compare")
        .flag(&format!(
            "--runs 2 --cases flight --controllers dlqr,geometric --integral 1e4 --flight {f}"
        ))
        .out(&dir)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.join("compare.csv")).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert_eq!(
        (rows[0][0], rows[0][1], rows[0][4]),
        ("flight", "dlqr", "1"),
        "{text}"
    );
    assert_eq!(
        (rows[1][0], rows[1][1], rows[1][4]),
        ("flight", "geometric", "1"),
        "{text}"
    );
    assert!(rows[0][7].contains("2 cm for the last 2 s"), "{text}");
    let gains = tmp("compare-integral.toml");
    std::fs::write(&gains, "[geometric]\nload_integral = 0.3\n").unwrap();
    let o = cmd("simulate")
        .flag(&format!(
            "--controller geometric --t-final 0.1 --gains {}",
            gains.to_str().unwrap()
        ))
        .out(&tmp("compare-integral.csv"))
        .run();
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("load_integral needs the flight's control_rate"),
        "{}",
        stderr(&o)
    );
    let o = cmd("simulate")
        .flag("--controller lqr --t-final 0.1 --nmpc-observer 0.1")
        .out(&tmp("compare-observer.csv"))
        .run();
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--nmpc-* flags is for --controller nmpc"),
        "{}",
        stderr(&o)
    );
}
