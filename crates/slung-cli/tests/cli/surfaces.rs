//! The newer surfaces under hostile use, one test per class: figures a run reports are
//! the run's, a controller that failed says so in its exit status, inputs that cannot
//! take effect are refused, outputs never replace inputs, reports stay off a stdout that
//! carries data, messages name the input at fault, and odd geometry is refused.

use crate::*;

/// A fresh directory of this test's own.
fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("slung-surfaces-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn json_of(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)))
}

/// A failure (exit status 1, never a panic) whose message holds every needle.
fn refused(c: Cmd, needles: &[&str]) {
    let o = c.run();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    for n in needles {
        assert!(e.contains(n), "missing `{n}` in: {e}");
    }
}

#[test]
fn saturation_counts_what_the_controllers_clamp() {
    let d = dir("saturation");
    let team = slung::Team::open("paper3").unwrap();
    let lay = team.layout();
    let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let mut x = eq.state.clone();
    for (k, dx) in [0.8, -0.6, -1.5].into_iter().enumerate() {
        x[lay.load_position().start + k] += dx;
    }
    let start = d.join("start.json");
    std::fs::write(&start, serde_json::json!({ "state": x }).to_string()).unwrap();
    let csv = d.join("run.csv");
    let o = cmd("simulate --controller lqr --t-final 1 --json")
        .arg("--start", &start)
        .out(&csv)
        .ok();
    let reported = json_of(&o)["saturated_fraction"].as_f64().unwrap();
    let limits = team.rotor_limits();
    let rows = read_table(&csv);
    let mut at = 0usize;
    for row in &rows {
        for (i, m) in limits.iter().enumerate() {
            let v = row[&format!("quad{}.u{}", i / 4, i % 4)];
            at += usize::from(v == 0.0 || v == *m);
        }
    }
    let in_csv = at as f64 / (rows.len() * limits.len()) as f64;
    assert!(in_csv > 0.01, "the start should saturate: {in_csv}");
    // The CSV's thrusts are printed to the last digit: the same count.
    assert_eq!(reported, in_csv);
}

#[test]
fn a_controller_that_failed_ends_the_run_with_its_own_status() {
    let d = dir("failed");
    let flight = d.join("flight.toml");
    std::fs::write(&flight, "[flight]\ncontrol_rate = 100\n").unwrap();
    let csv = d.join("run.csv");
    // No two quadrotors of paper3's formation can be 3 m apart: every QP fails.
    let o = cmd("simulate --controller nmpc --t-final 0.2 --json --nmpc-separation 3")
        .arg("--flight", &flight)
        .out(&csv)
        .run();
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("controller failed"), "{}", stderr(&o));
    let summary = json_of(&o);
    assert!(
        summary["failure"]
            .as_str()
            .is_some_and(|f| f.contains("found no QP solution")),
        "{summary}"
    );
    // The run's outputs are kept for a look at what happened.
    assert!(read_table(&csv).len() > 10);
    // A run whose controller did its job says so with a null failure.
    let o = cmd("simulate --controller nmpc --t-final 0.2 --json")
        .arg("--flight", &flight)
        .out(&csv)
        .ok();
    assert!(json_of(&o)["failure"].is_null());
    // A sweep counts such a run as failed, naming the controller's verdict, however
    // close the load stayed (the held load barely moves in 0.2 s).
    let sweep = d.join("sweep.csv");
    cmd("sweep --controller nmpc --runs 2 --t-final 0.2 --hold 0 --tolerance 1 --nmpc-separation 3")
        .arg("--flight", &flight)
        .out(&sweep)
        .ok();
    let rows = sweep_rows(&sweep);
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert!(
            r.contains(",0,") && r.contains("controller: ") && r.contains("found no QP solution"),
            "{r}"
        );
    }
}

#[test]
fn inputs_that_cannot_take_effect_are_refused() {
    let d = dir("no-effect");
    let flight = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let out = d.join("run.csv");
    let late = flight(
        "late.toml",
        "[flight]\n[[flight.fault]]\nt = 5.0\nkind = \"quadrotor\"\nquad = 1\n",
    );
    refused(
        cmd("simulate --t-final 1").arg("--flight", &late).out(&out),
        &["flight.fault", "after the run ends", "t_final = 1 s"],
    );
    let slow = flight("slow.toml", "[flight]\ncontrol_rate = 100\nlatency = 2.0\n");
    refused(
        cmd("simulate --controller dlqr --t-final 1")
            .arg("--flight", &slow)
            .out(&out),
        &["flight.latency", "as long as the run"],
    );
    let still = flight("still.toml", "[flight]\n[flight.wind]\nmean = [3.0, 0.0, 0.0]\n");
    refused(
        cmd("simulate --t-final 1").arg("--flight", &still).out(&out),
        &["flight.wind", "no drag", "quadrotor_drag or load_drag"],
    );
    refused(
        cmd("plan --band-smoothing 0.1"),
        &["--band-smoothing is for --tensions band"],
    );
    refused(cmd("plan --max-load-tilt 30"), &["--max-load-tilt", "point"]);
    let waypoints = d.join("wp.toml");
    std::fs::write(
        &waypoints,
        "[[waypoint]]\nt = 0.0\nload = [0.0, 0.0, 0.0]\ntensions = [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]\n\
         [[waypoint]]\nt = 2.0\nload = [1.0, 0.0, 0.0]\ntensions = [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]\n",
    )
    .unwrap();
    refused(
        cmd("plan --scenario box4 --equilibrium formation").arg("--waypoints", &waypoints),
        &["`tensions`", "point load", "`cable_forces`"],
    );
    // A cable angle shapes only the closed-form formation: refused beside any other
    // equilibrium, or a run that holds none; thrusts only for the controllers that fly them.
    for sub in ["simulate --t-final 0.1", "plan", "lqr", "sweep --runs 1"] {
        refused(
            cmd(&format!("{sub} --equilibrium solve --cable-angle 20")).out(&d.join("x.csv")),
            &[
                "--cable-angle 20",
                "--equilibrium is `solve`",
                "drop --cable-angle",
            ],
        );
    }
    let start = d.join("start.json");
    let o = cmd("equilibrium").out(&start).ok();
    let _ = o;
    let thrusts = d.join("thrusts.json");
    std::fs::copy(&start, &thrusts).unwrap();
    refused(
        cmd("simulate --t-final 0.1 --controller constant --cable-angle 20")
            .arg("--start", &start)
            .arg("--thrusts", &thrusts)
            .out(&out),
        &["--cable-angle", "holds none", "drop --cable-angle"],
    );
    refused(
        cmd("simulate --t-final 0.1 --controller lqr")
            .arg("--thrusts", &thrusts)
            .out(&out),
        &["--thrusts", "--controller lqr computes its own", "drop --thrusts"],
    );
}

#[test]
fn no_output_replaces_an_input_inside_its_directory() {
    let d = dir("inside");
    let csv = d.join("run.csv");
    cmd("simulate --t-final 0.2").out(&csv).ok();
    // The report writes index.html into its directory: an input of that name is kept.
    let trace = d.join("index.html");
    std::fs::copy(&csv, &trace).unwrap();
    let before = std::fs::read(&trace).unwrap();
    refused(
        cmd("report").arg("--trace", &trace).arg("--out", &d),
        &["--out", "would replace the input --trace", "index.html"],
    );
    assert_eq!(std::fs::read(&trace).unwrap(), before);
    let leftovers: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".slung"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // An input beside the outputs, of another name, is fine.
    cmd("report").arg("--trace", &csv).arg("--out", &d).ok();
    assert!(d.join("index.html").exists());
}

#[test]
fn data_on_stdout_stays_alone_and_a_stream_is_read_once() {
    use std::io::Write;
    let o = cmd("simulate --t-final 0.05 --out /dev/stdout").ok();
    let text = String::from_utf8(o.stdout.clone()).unwrap();
    assert!(text.starts_with("t,quad0.x"), "{}", &text[..text.len().min(200)]);
    assert!(
        stderr(&o).contains("paper3"),
        "the summary goes to stderr: {}",
        stderr(&o)
    );
    // A scenario from stdin: the team and its [flight] come from one read.
    let scenario =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper3.toml"))
            .unwrap()
            + "\n[flight]\ncontrol_rate = 50\n";
    let mut child = Command::new(env!("CARGO_BIN_EXE_slung"))
        .args([
            "simulate",
            "--scenario",
            "/dev/stdin",
            "--t-final",
            "0.1",
            "--controller",
            "dlqr",
            "--json",
        ])
        .arg("--out")
        .arg(tmp("stdin-run.csv"))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(scenario.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json_of(&o)["flight"]["control_rate"].as_f64(), Some(50.0));
}

#[test]
fn messages_name_the_input_at_fault() {
    let d = dir("messages");
    let gains = d.join("gains.toml");
    std::fs::write(&gains, "[geometric]\nmax_tension = nan\n").unwrap();
    refused(
        cmd("simulate --controller geometric --t-final 0.1")
            .arg("--gains", &gains)
            .out(&d.join("run.csv")),
        &["max_tension"],
    );
    let o = cmd("simulate --controller geometric --t-final 0.1")
        .arg("--gains", &gains)
        .out(&d.join("run.csv"))
        .run();
    assert!(!stderr(&o).contains("min_tension"), "{}", stderr(&o));
    refused(
        cmd("equilibrium --delta 0.5"),
        &["delta", "K delta", "give delta below"],
    );
}

#[test]
fn odd_geometry_is_refused_with_the_field_named() {
    let d = dir("geometry");
    let far = d.join("far.toml");
    std::fs::write(
        &far,
        "[load]\nkind = \"rigid\"\nmass = 1.0\nsize = [0.8, 0.5, 0.2]\n\
         attachments = [[10.4, 0.0, 0.1], [0.0, 0.25, 0.1], [-0.4, 0.0, 0.1], [0.0, -0.25, 0.1]]\n[team]\ncount = 4\n",
    )
    .unwrap();
    refused(
        cmd("equilibrium").arg("--scenario", &far),
        &["load.attachments[0][0]", "outside the load's box"],
    );
    let team = slung::Team::open("paper3").unwrap();
    let eq = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0).unwrap();
    let mut x = eq.state.clone();
    x[3] = 1e300;
    let start = d.join("huge.json");
    std::fs::write(&start, serde_json::json!({ "state": x }).to_string()).unwrap();
    refused(
        cmd("simulate --t-final 0.1")
            .arg("--start", &start)
            .out(&d.join("run.csv")),
        &["quad0", "far from a unit quaternion"],
    );
    // A rigid load's trace reported against a point-load scenario.
    let rigid = d.join("rigid.csv");
    cmd("simulate --scenario triangle3 --t-final 0.05")
        .out(&rigid)
        .ok();
    refused(
        cmd("report --scenario paper3")
            .arg("--trace", &rigid)
            .arg("--out", d.join("report")),
        &["rigid load", "point load"],
    );
}

#[test]
fn solvers_that_did_not_do_their_job_say_so_and_runs_are_bounded() {
    let d = dir("solvers");
    // Nine knots solve paper3's 2 m move, but the spline between them misses the
    // dynamics by 0.135 (relative): no trajectory.
    let out = d.join("move.csv");
    let o = cmd("dircol --scenario paper3 --move 2 0 0 --knots 9 --json")
        .out(&out)
        .run();
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("give more --knots"), "{}", stderr(&o));
    assert!(
        json_of(&o)["failure"]
            .as_str()
            .is_some_and(|f| f.contains("--max-mismatch"))
    );
    // The same at 21 knots is a trajectory.
    let o = cmd("dircol --scenario paper3 --move 2 0 0 --json").out(&out).ok();
    assert!(json_of(&o)["failure"].is_null());
    refused(
        cmd("dircol --move 1 0 0 --knots 5"),
        &["knots must be from 6 to 500"],
    );
    // A turn the goal's quaternion cannot tell from a shorter one is refused.
    for yaw in ["180", "360", "-200"] {
        refused(
            cmd("dircol --move 1 0 0").arg("--yaw", yaw),
            &["--yaw", "shortest turn", "less than 180 degrees"],
        );
    }
    // A solve is bounded by --max-time over all its restarts, and says so.
    let clock = std::time::Instant::now();
    refused(
        cmd("dircol --scenario box4 --move 1 0 0 --max-time 0.2"),
        &["time limit, --max-time 0.2 s", "Give a longer --max-time"],
    );
    assert!(clock.elapsed().as_secs_f64() < 30.0);
    // An NMPC horizon that would take a billion RK4 steps per control step.
    let flight = d.join("flight.toml");
    std::fs::write(&flight, "[flight]\ncontrol_rate = 100\n").unwrap();
    refused(
        cmd("simulate --controller nmpc --t-final 0.1 --nmpc-horizon 1e9")
            .arg("--flight", &flight)
            .out(&d.join("run.csv")),
        &["horizon", "steps per control step", "shorter horizon"],
    );
    // A bar on three collinear attachments: no controller holds its roll.
    let bar = d.join("bar.toml");
    std::fs::write(
        &bar,
        "[load]\nkind = \"rigid\"\nmass = 0.6\ninertia = [0.002, 0.05, 0.05]\n\
         attachments = [[-0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]\n[team]\ncount = 3\n",
    )
    .unwrap();
    refused(
        cmd("simulate --controller geometric --equilibrium solve --t-final 0.05")
            .arg("--scenario", &bar)
            .out(&d.join("run.csv")),
        &[
            "on one line",
            "geometric controller cannot hold the load's attitude",
        ],
    );
}
