//! Hostile input, one test per class of mistake: sizes beyond their limits, unbounded
//! runs, silent wrong answers, partial or clobbered outputs, outputs that are inputs,
//! negative values and unreadable numbers. Every case must end in a clean error (exit
//! status 1, never a panic's 101), a bounded run or a correct result.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn slung(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slung"))
        .args(args)
        .output()
        .expect("run slung")
}

/// A fresh directory of this test's own.
fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("slung-hardening-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(path: &Path, text: &str) -> String {
    std::fs::write(path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// Runs `args`, which must fail cleanly (status 1, or clap's 2 for a value it cannot
/// parse) with a message holding every one of `needles` and no number written out in 20
/// or more digits.
fn refused(args: &[&str], needles: &[&str]) -> String {
    let o = slung(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let clap = err.starts_with("error: invalid value");
    assert_eq!(
        o.status.code(),
        Some(if clap { 2 } else { 1 }),
        "{args:?} should fail cleanly: {err}"
    );
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{err}` should mention `{n}`");
    }
    let digits = err
        .split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0);
    assert!(digits < 20, "{args:?}: a number in {digits} digits: {err}");
    assert_eq!(err.matches("error:").count(), 1, "{err}");
    err
}

/// Files left in `d` (staging files included).
fn files_in(d: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn every_size_is_checked_against_a_stated_limit_before_any_work() {
    let d = dir("sizes");
    let out = d.join("out.csv");
    let o = out.to_str().unwrap();
    refused(
        &["simulate", "--t-final", "1", "--sample", "1e-20", "--out", o],
        &["--sample", "1e20 samples", "limit"],
    );
    refused(
        &["plan", "--sample", "1e-9", "--out", o],
        &["--sample", "samples", "limit"],
    );
    refused(&["lqr", "--horizon", "1e6"], &["--horizon", "knots", "limit"]);
    refused(
        &["dircol", "--duration", "1e6", "--out", o],
        &["--sample", "--duration", "limit"],
    );
    refused(
        &[
            "roa",
            "--kind",
            "plan-speed",
            "--levels",
            "1e-9",
            "--out",
            d.join("roa").to_str().unwrap(),
        ],
        &["--levels", "1e-9"],
    );
    refused(
        &[
            "simulate",
            "--scenario",
            "/dev/zero",
            "--t-final",
            "1",
            "--out",
            o,
        ],
        &["--scenario", "larger than"],
    );
    refused(
        &[
            "report",
            "--trace",
            "/dev/zero",
            "--out",
            d.join("r").to_str().unwrap(),
        ],
        &["--trace", "larger than"],
    );
    let far = write(
        &d.join("far.toml"),
        "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\n[[waypoint]]\nt = 1e6\nload = [1.0, 0.0, 0.0]\n",
    );
    refused(&["plan", "--waypoints", &far], &["samples", "limit"]);
    refused(
        &[
            "sweep",
            "--controller",
            "tvlqr",
            "--waypoints",
            &far,
            "--runs",
            "2",
        ],
        &["samples", "limit"],
    );
    let mut many = String::new();
    for k in 0..10_002 {
        many.push_str(&format!(
            "[[waypoint]]\nt = {}\nload = [0.0, 0.0, 0.0]\n",
            k as f64 * 0.01
        ));
    }
    let many = write(&d.join("many.toml"), &many);
    refused(
        &["plan", "--waypoints", &many],
        &["10002 waypoints", "at most 10000"],
    );
    let big = write(&d.join("big.toml"), "[team]\ncount = 1000\n");
    refused(
        &["equilibrium", "--scenario", &big],
        &["team.count", "at most 64"],
    );
    let n40 = write(&d.join("n40.toml"), "[team]\ncount = 40\n");
    refused(&["equilibrium", "--scenario", &n40], &["at most 32"]);
    refused(&["sweep", "--runs", "2000000"], &["runs", "1000000"]);
    refused(&["dircol", "--knots", "100000"], &["knots", "500"]);
    refused(&["sweep", "--runs", "2", "--threads", "100000"], &["--threads"]);
    refused(&["equilibrium", "--restarts", "100000000"], &["restarts"]);
    // Nothing was written by any of them.
    assert!(
        files_in(&d).iter().all(|f| f.ends_with(".toml")),
        "{:?}",
        files_in(&d)
    );
}

#[test]
fn every_run_is_bounded() {
    let d = dir("bounds");
    let o = d.join("out.csv");
    let o = o.to_str().unwrap();
    refused(
        &[
            "simulate",
            "--integrator",
            "rk4",
            "--dt",
            "1e-12",
            "--t-final",
            "1",
            "--out",
            o,
        ],
        &["--dt", "steps", "limit"],
    );
    refused(
        &["sweep", "--velocity", "1e300", "--runs", "2"],
        &["velocity", "1e300"],
    );
    let damped = write(
        &d.join("damped.toml"),
        "[team]\ncount = 3\n[cable]\ndamping = 1e300\n",
    );
    refused(
        &["sweep", "--scenario", &damped, "--runs", "2"],
        &["cable.damping", "1e300"],
    );
    let light = write(
        &d.join("light.toml"),
        "[team]\ncount = 3\n[load]\nmass = 1e-300\n",
    );
    refused(
        &["simulate", "--scenario", &light, "--t-final", "1", "--out", o],
        &["load.mass"],
    );
    let stiff = write(
        &d.join("stiff.toml"),
        "[team]\ncount = 3\n[cable]\nstiffness = 1e9\n",
    );
    refused(
        &["simulate", "--scenario", &stiff, "--t-final", "1", "--out", o],
        &["rad/s"],
    );
    // A start far from anything physical is refused; one that diverges stops, saying so.
    let fast = d.join("fast.json");
    let mut state: Vec<f64> = (0..45).map(|_| 0.0).collect();
    for i in 0..3 {
        state[13 * i + 3] = 1.0;
        state[13 * i + 2] = 1.0;
    }
    state[13 * 3 + 3] = 1e300; // the load's velocity
    let fast = write(&fast, &serde_json::json!({ "state": state }).to_string());
    refused(
        &["simulate", "--t-final", "1", "--start", &fast, "--out", o],
        &["load.velocity", "1e300", "beyond"],
    );
}

#[test]
fn no_silent_wrong_answers() {
    let d = dir("silent");
    let o = d.join("out.csv");
    let o = o.to_str().unwrap();
    let four = write(
        &d.join("four.toml"),
        "[team]\ncount = 3\n[quadrotor]\ninertia = [0.001, 0.002, 0.003, 0.004]\n",
    );
    refused(
        &["equilibrium", "--scenario", &four],
        &["exactly 3 numbers", "got 4"],
    );
    let wp = write(
        &d.join("wp4.toml"),
        "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0, 1.0]\n[[waypoint]]\nt = 2.0\nload = [1.0, 0.0, 0.0]\n",
    );
    refused(&["plan", "--waypoints", &wp], &["exactly 3 numbers"]);
    let twice = write(
        &d.join("twice.toml"),
        "[team]\ncount = 3\n[[team.override]]\nindex = 1\nquadrotor = { mass = 0.9 }\n[[team.override]]\nindex = 1\ncable = { length = 1.2 }\n",
    );
    refused(
        &["equilibrium", "--scenario", &twice],
        &["team.override[1].index", "already"],
    );
    let long = write(
        &d.join("long.toml"),
        "[team]\ncount = 3\n[cable]\nlength = 1e300\n",
    );
    refused(&["equilibrium", "--scenario", &long], &["cable.length", "1e300"]);
    let flat = write(&d.join("flat.toml"), "gravity = 0.0\n[team]\ncount = 3\n");
    refused(&["equilibrium", "--scenario", &flat], &["gravity"]);
    refused(
        &[
            "simulate",
            "--integrator",
            "rk4",
            "--dt",
            "0.5",
            "--t-final",
            "1",
            "--out",
            o,
        ],
        &["--dt", "longer than the sample interval"],
    );
    refused(
        &["sweep", "--t-final", "1e9", "--runs", "2"],
        &["sample", "limit"],
    );
    refused(
        &[
            "scaling",
            "--sizes",
            "3,3",
            "--out",
            d.join("s").to_str().unwrap(),
        ],
        &["two different"],
    );
    refused(&["dircol", "--study", "0"], &["--study"]);
    // Legal but odd: a warning, and the run goes on.
    let odd = write(
        &d.join("odd.toml"),
        "[team]\ncount = 3\n[quadrotor]\ninertia = [0.001, 0.001, 0.003]\n",
    );
    let r = slung(&["equilibrium", "--scenario", &odd]);
    assert!(r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("warning") && err.contains("Jz"), "{err}");
    // Sweep shards cut short are refused by merge.
    let part = d.join("part1.csv");
    let r = slung(&[
        "sweep",
        "--runs",
        "4",
        "--shard",
        "1/2",
        "--out",
        part.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = slung(&[
        "sweep",
        "--runs",
        "4",
        "--shard",
        "2/2",
        "--out",
        d.join("part2.csv").to_str().unwrap(),
    ]);
    assert!(r.status.success());
    let text = std::fs::read_to_string(&part).unwrap();
    let cut = d.join("cut.csv");
    std::fs::write(&cut, &text[..text.len() - 3]).unwrap();
    refused(
        &[
            "sweep",
            "merge",
            cut.to_str().unwrap(),
            d.join("part2.csv").to_str().unwrap(),
            "--out",
            o,
        ],
        &["cut short"],
    );
    // A report of a CSV with NaN or a 1e300 cell is refused with the row named.
    let r = slung(&["simulate", "--t-final", "0.05", "--out", o]);
    assert!(r.status.success());
    let csv = std::fs::read_to_string(o).unwrap();
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[2].split(',').map(String::from).collect();
    cells[1] = "NaN".into();
    lines[2] = cells.join(",");
    let nan = write(&d.join("nan.csv"), &(lines.join("\n") + "\n"));
    refused(
        &["report", "--trace", &nan, "--out", d.join("r1").to_str().unwrap()],
        &["row 3", "quad0.position"],
    );
    cells[1] = "1e300".into();
    lines[2] = cells.join(",");
    let huge = write(&d.join("huge.csv"), &(lines.join("\n") + "\n"));
    refused(
        &[
            "report",
            "--trace",
            &huge,
            "--out",
            d.join("r2").to_str().unwrap(),
        ],
        &["row 3", "1e300"],
    );
    assert!(!d.join("r1").exists() && !d.join("r2").exists());
}

#[test]
fn outputs_are_whole_or_untouched_and_never_inputs() {
    let d = dir("outputs");
    let old = d.join("old.csv");
    std::fs::write(&old, "the old contents\n").unwrap();
    let o = old.to_str().unwrap();
    // A run that fails leaves the old file as it was, and no staging file.
    let bad = write(&d.join("bad.json"), "{\"state\": [1.0]}");
    refused(
        &["simulate", "--t-final", "1", "--start", &bad, "--out", o],
        &["--start", "45"],
    );
    assert_eq!(std::fs::read_to_string(&old).unwrap(), "the old contents\n");
    // A run interrupted by SIGINT (here while it simulates, some 2 s of work) stops with
    // status 130 and leaves the old file as it was. (Staging during the write itself is
    // tested in the binary's `paths` unit tests.)
    let mut child = Command::new(env!("CARGO_BIN_EXE_slung"))
        .args([
            "simulate",
            "--t-final",
            "10000",
            "--sample",
            "1",
            "--controller",
            "lqr",
            "--start",
            "slack-drop",
            "0.3",
            "--rtol",
            "1e-12",
            "--atol",
            "1e-12",
            "--out",
            o,
        ])
        .stderr(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    let pid = child.id().to_string();
    let _ = Command::new("kill").args(["-INT", &pid]).status();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "interrupted while running");
    assert_eq!(std::fs::read_to_string(&old).unwrap(), "the old contents\n");
    // Only what the test wrote is left: no staging file.
    assert_eq!(files_in(&d), ["bad.json", "old.csv"], "{status:?}");
    // An output that is an input, or two outputs that are one file, are refused.
    let same = write(&d.join("same.toml"), "[team]\ncount = 3\n");
    refused(
        &["simulate", "--scenario", &same, "--t-final", "1", "--out", &same],
        &["--out", "also an input", "--scenario"],
    );
    let p = d.join("p.csv");
    let p = p.to_str().unwrap();
    refused(
        &[
            "plan",
            "--track",
            "--out",
            p,
            "--trace-out",
            &format!("{}/./p.csv", d.display()),
        ],
        &["same file"],
    );
    let eq = d.join("eq.json");
    let r = slung(&["equilibrium", "--out", eq.to_str().unwrap()]);
    assert!(r.status.success());
    refused(
        &[
            "dircol",
            "--from",
            eq.to_str().unwrap(),
            "--move",
            "1",
            "0",
            "0",
            "--out",
            eq.to_str().unwrap(),
        ],
        &["--out", "also an input", "--from"],
    );
    refused(
        &["simulate", "--t-final", "1", "--out", d.to_str().unwrap()],
        &["is a directory"],
    );
    // Unwritable locations fail before any work, and a failed command creates nothing.
    refused(
        &["sweep", "--runs", "300", "--out", "/proc/no/such/x.csv"],
        &["--out", "cannot write"],
    );
    let nested = d.join("new").join("deeper").join("x.csv");
    let r = slung(&["simulate", "--t-final", "0.1", "--out", nested.to_str().unwrap()]);
    assert!(
        r.status.success() && nested.exists(),
        "missing parents are made on success"
    );
    let never = d.join("never").join("x.csv");
    refused(
        &[
            "simulate",
            "--t-final",
            "0.1",
            "--start",
            &bad,
            "--out",
            never.to_str().unwrap(),
        ],
        &["--start"],
    );
    assert!(
        !d.join("never").exists(),
        "a failed run leaves no directory behind"
    );
}

/// A stream or device given as an output (`--out /dev/stdout`, `/dev/null`, a FIFO) is
/// written into, never replaced: renaming a staged file over `/dev/null` (as root) once
/// turned it into a regular file that later readers of `/dev/null` saw text in.
#[test]
fn streams_and_devices_are_written_into_never_replaced() {
    let d = dir("streams");
    let fifo = d.join("out.fifo");
    let made = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(made.success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    let r = slung(&["simulate", "--t-final", "0.1", "--out", fifo.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = reader.join().unwrap();
    assert!(
        text.starts_with("t,"),
        "the CSV went through the FIFO: {text:.40}"
    );
    assert_eq!(text.lines().count(), 12, "header and 11 samples");
    use std::os::unix::fs::FileTypeExt;
    let kind = std::fs::symlink_metadata(&fifo).unwrap().file_type();
    assert!(kind.is_fifo(), "the FIFO is still a FIFO");
    assert_eq!(files_in(&d), ["out.fifo"], "no staging file left beside it");
    // `--out /dev/stdout` prints the file (stdout a pipe here).
    let r = slung(&["simulate", "--t-final", "0.1", "--out", "/dev/stdout"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let out = String::from_utf8_lossy(&r.stdout);
    assert!(out.contains("t,"), "{out:.80}");
}

#[test]
fn messages_a_person_can_act_on() {
    let d = dir("messages");
    let o = d.join("out.csv");
    let o = o.to_str().unwrap();
    // Negative values reach validation instead of being taken for flags.
    refused(
        &["equilibrium", "--delta", "-0.01"],
        &["delta", "-0.01", "non-negative"],
    );
    refused(&["lqr", "--horizon", "-1"], &["--horizon", "positive"]);
    refused(&["sweep", "--shard", "-1/2"], &["--shard", "K/N"]);
    refused(&["sweep", "--seed", "-1"], &["--seed"]);
    refused(&["dircol", "--move", "nan", "0", "0"], &["--move", "finite"]);
    refused(
        &["dircol", "--move", "1", "0", "0", "--min-spacing", "1e300"],
        &["min spacing", "1e300"],
    );
    refused(&["dircol", "--to", "/no/such/eq.json"], &["--to"]);
    // An OS error is said once.
    let err = refused(&["simulate", "--t-final", "1", "--out", d.to_str().unwrap()], &[]);
    assert_eq!(err.matches("directory").count(), 1, "{err}");
    // A zero quaternion is called what it is.
    let mut state = vec![0.0; 45];
    state[13 * 3 + 2] = -1.0;
    let zero = write(
        &d.join("zero.json"),
        &serde_json::json!({ "state": state }).to_string(),
    );
    refused(
        &["simulate", "--t-final", "1", "--start", &zero, "--out", o],
        &["quad0.quaternion is zero"],
    );
    // A trace with a UTF-8 byte-order mark is read.
    let r = slung(&["simulate", "--t-final", "0.05", "--out", o]);
    assert!(r.status.success());
    let bom = d.join("bom.csv");
    std::fs::write(&bom, format!("\u{feff}{}", std::fs::read_to_string(o).unwrap())).unwrap();
    let r = slung(&[
        "report",
        "--trace",
        bom.to_str().unwrap(),
        "--out",
        d.join("rep").to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // Numbers beyond the plain range are written in scientific notation, in CSV cells too.
    let csv = std::fs::read_to_string(o).unwrap();
    assert!(
        csv.lines()
            .skip(1)
            .flat_map(|l| l.split(','))
            .all(|c| c.len() < 26),
        "a long cell"
    );
}

/// A reader that goes away (`slung sweep ... | head -1`) ends the printing, not the run:
/// no panic, the command's own exit status, and its output file committed whole. The
/// pipe's read end is closed before the child prints (its start-up takes longer), so
/// every write meets a broken pipe.
#[test]
fn a_closed_stdout_is_not_a_crash() {
    let d = dir("pipe");
    let out = d.join("sweep.csv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_slung"))
        .args([
            "sweep",
            "--runs",
            "3",
            "--load-offset",
            "0.1",
            "--t-final",
            "2",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.lines().filter(|l| !l.starts_with('#')).count(), 4);
}
