//! `--env`: plans, collocations, runs and sweeps checked against an environment.

use crate::*;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("slung-world-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn json_of(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)))
}

/// A post through the built-in example plan's path (the load passes (1, 0.5, 0.25)).
const POST: &str =
    "[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.0, 0.5, 0.0]\nradius = 0.05\nheight = 4.0\n";

/// A ball just under the held load: a load dropped onto taut cables overshoots into it.
const BALL: &str = "[[obstacle]]\nkind = \"sphere\"\ncenter = [0.0, 0.0, -0.1]\nradius = 0.1\n";

#[test]
fn a_plan_through_a_post_is_refused_with_the_tightest_pair() {
    let d = dir("plan");
    let env = d.join("post.toml");
    std::fs::write(&env, POST).unwrap();
    let out = d.join("plan.csv");
    let o = cmd("plan").arg("--env", &env).out(&out).run();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("the plan breaks 1 limit(s)"), "{e}");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("LIMIT: clearance:") && text.contains("against obstacle 0 at t = "),
        "{text}"
    );
    assert!(!out.exists(), "a refused plan wrote its CSV");
    // With --warn-only it is written, with the clearance column of every sample.
    let o = cmd("plan")
        .arg("--env", &env)
        .flag("--warn-only --json")
        .out(&out)
        .ok();
    let s = json_of(&o);
    assert!(s["clearance"]["below_margin"].as_bool().unwrap());
    let least = s["clearance"]["least"].as_f64().unwrap();
    assert!(least < 0.0, "{least}");
    let rows = read_table(&out);
    assert!(rows[0].contains_key("clearance"));
    let team = slung::Team::open("paper3").unwrap();
    let env_read = slung::world::Environment::parse(POST).unwrap();
    let names = team.layout().state_names();
    for row in rows.iter().step_by(37) {
        let x: Vec<f64> = names.iter().map(|n| row[n]).collect();
        let want = slung::world::least_clearance(&team, &env_read, &x).unwrap().value;
        assert!(
            (row["clearance"] - want).abs() < 1e-12,
            "{} vs {want}",
            row["clearance"]
        );
    }
    // The column's least is within a sample of the 1 ms check's.
    let column = rows.iter().map(|r| r["clearance"]).fold(f64::INFINITY, f64::min);
    assert!(
        column >= least - 1e-12 && column < least + 0.02,
        "{column} vs {least}"
    );
}

#[test]
fn a_run_records_each_first_contact_and_a_sweep_fails_on_it() {
    let d = dir("simulate");
    let env = d.join("ball.toml");
    std::fs::write(&env, BALL).unwrap();
    let out = d.join("run.csv");
    let o = cmd("simulate --t-final 1 --start slack-drop 0.3 --controller lqr --json")
        .arg("--env", &env)
        .out(&out)
        .ok();
    let s = json_of(&o);
    let contacts = s["contacts"].as_array().unwrap();
    let load = contacts
        .iter()
        .find(|c| c["body"] == "load")
        .expect("the load touches the ball");
    assert_eq!(load["other"], "obstacle 0");
    // It falls 0.3 m onto the cables and overshoots at about a quarter second.
    let t = load["t"].as_f64().unwrap();
    assert!(t > 0.2 && t < 0.3, "{t}");
    // The contact lies between the samples whose clearances bracket zero.
    let rows = read_table(&out);
    let k = rows.iter().position(|r| r["clearance"] < 0.0).unwrap();
    assert!(rows[k - 1]["t"] <= t && t <= rows[k]["t"]);
    assert!(s["clearance"]["least"].as_f64().unwrap() < 0.0);
    // The report of that CSV draws the ball and marks the contact.
    let report = d.join("report");
    cmd("report")
        .arg("--trace", &out)
        .arg("--env", &env)
        .out(&report)
        .ok();
    let index = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(
        index.contains("load touched obstacle 0"),
        "the summary names the contact"
    );
    let section = std::fs::read_dir(&report)
        .unwrap()
        .flatten()
        .find(|e| e.path().is_dir())
        .unwrap()
        .path();
    assert!(section.join("clearance.svg").exists());
    let replay = std::fs::read_to_string(section.join("replay.html")).unwrap();
    assert!(replay.contains("\"kind\":\"sphere\"") && replay.contains("load touched obstacle 0"));
    // Without --env the CSV is MODEL.md's columns alone.
    let plain = d.join("plain.csv");
    cmd("simulate --t-final 0.1").out(&plain).ok();
    let header = std::fs::read_to_string(&plain)
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .to_string();
    assert_eq!(header, model_header(3));
    // A sweep counts the contact as a failure and names it.
    let sweep = d.join("sweep.csv");
    let o = cmd("sweep --runs 3 --exact --slack-rise 0.3 --equilibrium formation --t-final 2 --json")
        .arg("--env", &env)
        .out(&sweep)
        .ok();
    let _ = o;
    let rows = sweep_rows(&sweep);
    assert_eq!(rows.len(), 3);
    for r in &rows {
        assert!(
            r.contains(",0,") && r.contains("contact: load touched obstacle 0"),
            "{r}"
        );
    }
}

#[test]
fn a_collocation_goes_around_a_post_and_refuses_a_start_inside_one() {
    let d = dir("dircol");
    // A short post 10 cm beside the load's straight line of a 2 m move.
    let env = d.join("post.toml");
    std::fs::write(
        &env,
        "[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.0, 0.1, 0.0]\nradius = 0.05\nheight = 0.6\n",
    )
    .unwrap();
    let out = d.join("move.csv");
    let o = cmd("dircol --move 2 0 0 --json")
        .arg("--env", &env)
        .out(&out)
        .ok();
    let s = json_of(&o);
    assert!(s["failure"].is_null(), "{s}");
    assert!(s["clearance"]["least"].as_f64().unwrap() >= 0.0, "{s}");
    let rows = read_table(&out);
    assert!(rows.iter().all(|r| r["clearance"] >= 0.0));
    // Without the environment the same move runs its cables through the post.
    let free = d.join("free.csv");
    cmd("dircol --move 2 0 0").out(&free).ok();
    let team = slung::Team::open("paper3").unwrap();
    let post = slung::world::Environment::open(&env).unwrap();
    let names = team.layout().state_names();
    let least = read_table(&free)
        .iter()
        .map(|r| {
            let x: Vec<f64> = names.iter().map(|n| r[n]).collect();
            slung::world::least_clearance(&team, &post, &x).unwrap().value
        })
        .fold(f64::INFINITY, f64::min);
    assert!(least < 0.0, "{least}");
    // A post through a quadrotor's start position: refused before any solve.
    let through = d.join("through.toml");
    std::fs::write(
        &through,
        "[[obstacle]]\nkind = \"cylinder\"\ncenter = [0.5, 0.0, 0.0]\nradius = 0.05\nheight = 4.0\n",
    )
    .unwrap();
    let o = cmd("dircol --move 1 0 0 --from formation")
        .arg("--env", &through)
        .out(&d.join("x.csv"))
        .run();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("the start (--from) is not clear") && e.contains("obstacle 0"),
        "{e}"
    );
}

#[test]
fn environments_are_checked_where_they_enter() {
    let d = dir("refused");
    let bad = d.join("bad.toml");
    std::fs::write(
        &bad,
        "[[obstacle]]\nkind = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 0.0, 1.0]\n",
    )
    .unwrap();
    for sub in ["plan", "simulate --t-final 0.1", "dircol --move 1 0 0"] {
        let o = cmd(sub).arg("--env", &bad).out(&d.join("x.csv")).run();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{sub}: {e}");
        assert!(
            e.contains("--env") && e.contains("obstacle[0].size[1]"),
            "{sub}: {e}"
        );
    }
    let o = cmd("plan --margin 0.1").out(&d.join("x.csv")).run();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--margin") && stderr(&o).contains("--env"));
    let env = d.join("ok.toml");
    std::fs::write(&env, POST).unwrap();
    let o = cmd("plan --margin -1")
        .arg("--env", &env)
        .out(&d.join("x.csv"))
        .run();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--margin must be"));
}

/// `--task` gives the team, start, goal and environment; `--via` a guess through
/// formations on the way. dynobench's window_3robots start formation is too wide for the
/// window; through a line formation the collocation passes it, clear.
#[test]
fn a_task_and_a_guess_through_a_line_formation_pass_the_window() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let task = root.join("crates/slung/tests/data/dynobench/window_3robots.task.toml");
    let via = root.join("scenarios/via/window3_line.toml");
    let o = cmd("dircol --move 2 0 0 --duration 2.5 --knots 31 --taut --taut-margin 0.0002 --json")
        .arg("--task", &task)
        .arg("--via", &via)
        .ok();
    let s = json_of(&o);
    assert_eq!(s["scenario"], "crazyflie3");
    assert_eq!(s["status"], "Solved");
    assert!(s["failure"].is_null(), "{s}");
    let c = &s["clearance"];
    assert!(
        !c["below_margin"].as_bool().unwrap() && c["least"].as_f64().unwrap() >= 0.0,
        "{c}"
    );
    assert!(s["max_dynamics_mismatch"].as_f64().unwrap() < 0.1);
    // The task replaces the flags it gives; a via file is checked where it enters.
    let o = cmd("dircol --move 2 0 0 --scenario paper3")
        .arg("--task", &task)
        .run();
    assert!(stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
    let d = dir("via");
    let bad = d.join("bad.toml");
    std::fs::write(
        &bad,
        "[[via]]\nload = [0.5, 0.0, 0.0]\nquadrotors = [[0.5, 0.0, 0.5]]\n",
    )
    .unwrap();
    let o = cmd("dircol --move 2 0 0")
        .arg("--task", &task)
        .arg("--via", &bad)
        .run();
    let e = stderr(&o);
    assert!(
        e.contains("--via")
            && e.contains("via[0].quadrotors")
            && e.contains("has 1 positions for a team of 3"),
        "{e}"
    );
    let o = cmd("dircol --move 2 0 0 --guess flatness")
        .arg("--task", &task)
        .arg("--via", &via)
        .run();
    assert!(stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
}

/// `--task` in `simulate` and `plan`: the task's team, environment and margin, its start
/// as the equilibrium; the flags it replaces refused beside it.
#[test]
fn simulate_and_plan_take_a_task() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let task = root.join("crates/slung/tests/data/dynobench/window_3robots.task.toml");
    let d = dir("task");
    let out = d.join("run.csv");
    let o = cmd("simulate --controller lqr --start slack-drop 0.02 --t-final 0.5 --json")
        .arg("--task", &task)
        .out(&out)
        .ok();
    let s = json_of(&o);
    assert_eq!(s["scenario"], "crazyflie3");
    assert!(s["clearance"]["least"].as_f64().unwrap() > 0.0, "{s}");
    // It starts at the task's start, its load at (-0.5, 0, 0) raised 2 cm.
    let rows = read_table(&out);
    assert!((rows[0]["load.x"] + 0.5).abs() < 1e-9 && (rows[0]["load.z"] - 0.02).abs() < 1e-9);
    assert!(rows[0].contains_key("clearance"));
    let o = cmd("simulate --t-final 0.1 --equilibrium solve")
        .arg("--task", &task)
        .out(&out)
        .run();
    assert!(stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
    // A plan for the task starts at its start; the path is the user's.
    let way = d.join("up.toml");
    std::fs::write(
        &way,
        "[[waypoint]]\nt = 0\nload = [-0.5, 0, 0]\n\n[[waypoint]]\nt = 2\nload = [-0.5, 0, 0.3]\n",
    )
    .unwrap();
    let plan = d.join("plan.csv");
    // The Crazyflie formation holds its quadrotors 0.36 m apart (the default limit is 0.5).
    let o = cmd("plan --json --min-separation 0.3")
        .arg("--task", &task)
        .arg("--waypoints", &way)
        .out(&plan)
        .ok();
    let s = json_of(&o);
    assert_eq!(s["scenario"], "crazyflie3");
    assert!(!s["clearance"]["below_margin"].as_bool().unwrap(), "{s}");
    std::fs::write(
        &way,
        "[[waypoint]]\nt = 0\nload = [0, 0, 0]\n\n[[waypoint]]\nt = 2\nload = [0, 0, 0.3]\n",
    )
    .unwrap();
    let o = cmd("plan")
        .arg("--task", &task)
        .arg("--waypoints", &way)
        .out(&plan)
        .run();
    assert!(stderr(&o).contains("is not the task's start"), "{}", stderr(&o));
}
