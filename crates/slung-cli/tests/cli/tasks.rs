//! `plan --task` without waypoints (a task planned through its world) and
//! `bench-tasks`: a solved task and its flight, the failure of a task with no way
//! through, the flags of the other mode refused, the table.

use crate::*;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("slung-tasks-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn dynobench(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../slung/tests/data/dynobench")
        .join(name)
}

/// A wall across the workspace, no gap, for two Crazyflies.
fn wall_task(d: &Path) -> PathBuf {
    std::fs::write(
        d.join("wall.env.toml"),
        "[bounds]\nmin = [-1.5, -0.6, -0.5]\nmax = [4.5, 0.6, 1.2]\n\n[[obstacle]]\nkind = \"box\"\ncenter = [0.5, 0, 0]\nsize = [0.2, 1.4, 3]\n",
    )
    .unwrap();
    let task = d.join("wall.task.toml");
    std::fs::write(
        &task,
        "scenario = \"crazyflie2\"\nenvironment = \"wall.env.toml\"\nmargin = 0.0\n\n[start]\nload = [-0.5, 0, 0]\nquadrotors = [[-0.499784871421, 0.270151067278, 0.420735492404], [-0.500645385191, -0.270150382027, 0.420735492404]]\n\n[goal]\nload = [3.5, 0, 0]\n",
    )
    .unwrap();
    task
}

#[test]
fn a_task_is_planned_and_flown_clear_to_its_goal() {
    let d = dir("solved");
    let (plan, trace) = (d.join("plan.csv"), d.join("trace.csv"));
    let o = cmd("plan --json --track")
        .arg("--task", dynobench("empty_2robots.task.toml"))
        .out(&plan)
        .arg("--trace-out", &trace)
        .ok();
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["solved"], true, "{s}");
    assert!(s["failure"].is_null());
    assert!(s["clearance"]["least"].as_f64().unwrap() >= 0.0, "{s}");
    assert!(s["tracking"]["goal_error"].as_f64().unwrap() <= 0.05, "{s}");
    assert_eq!(s["tracking"]["contacts"].as_array().unwrap().len(), 0);
    assert!(s["energy"].as_f64().unwrap() > 0.0);
    let rows = read_table(&plan);
    assert!(rows[0].contains_key("clearance"));
    // The plan ends at rest at the goal, (1.2, 0, 0).
    let last = rows.last().unwrap();
    assert!((last["load.x"] - 1.2).abs() < 1e-6 && last["load.vx"].abs() < 1e-6);
    assert!(read_table(&trace).len() > rows.len() / 2);
    // Another controller of the registry flies the same plan.
    let o = cmd("plan --json --track --controller decoupled")
        .arg("--task", dynobench("empty_2robots.task.toml"))
        .ok();
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["tracking"]["controller"], "decoupled", "{s}");
    assert!(s["tracking"]["goal_error"].as_f64().unwrap() <= 0.05, "{s}");
    // The benchmark's table and plot for that task.
    let (table, plots) = (d.join("table.csv"), d.join("plots"));
    let o = cmd("bench-tasks --only empty_2robots")
        .flag(&dynobench("").to_string_lossy())
        .out(&table)
        .arg("--plot", &plots)
        .ok();
    assert!(String::from_utf8_lossy(&o.stdout).contains("1 of 1 solved"));
    assert!(
        std::fs::read_to_string(&table)
            .unwrap()
            .contains("\nempty_2robots,2,true,")
    );
    for ext in ["svg", "png"] {
        assert!(plots.join(format!("tasks_planning_time.{ext}")).exists());
    }
}

#[test]
fn a_task_with_no_way_through_names_the_blocked_passage() {
    let d = dir("wall");
    let task = wall_task(&d);
    let out = d.join("plan.csv");
    let o = cmd("plan --max-samples 500").arg("--task", &task).out(&out).run();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("no path after 500 samples") && e.contains("against obstacle 0"),
        "{e}"
    );
    assert!(!out.exists());
    // The benchmark runs it as a row, not solved.
    let table = dir("wall-table").join("table.csv");
    let o = cmd("bench-tasks --max-samples 500")
        .flag(&d.to_string_lossy())
        .out(&table)
        .ok();
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 of 1 solved"));
    let text = std::fs::read_to_string(&table).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(slung::pipeline::TASK_TABLE_HEADER));
    let row = lines.next().unwrap();
    assert!(
        row.starts_with("wall,2,false,") && row.contains("no path after 500 samples"),
        "{row}"
    );
}

#[test]
fn flags_of_the_other_plan_mode_are_refused() {
    let d = dir("flags");
    let task = wall_task(&d);
    let o = cmd("plan --tensions hold").arg("--task", &task).run();
    assert!(
        stderr(&o).contains("--tensions is a setting of the flatness plan"),
        "{}",
        stderr(&o)
    );
    let o = cmd("plan --seed 3").run();
    assert!(
        stderr(&o).contains("give --task FILE without --waypoints"),
        "{}",
        stderr(&o)
    );
    let o = cmd("plan --controller geometric").arg("--task", &task).run();
    assert!(stderr(&o).contains("give --track too"), "{}", stderr(&o));
    let o = cmd("plan --speed 0").arg("--task", &task).run();
    assert!(stderr(&o).contains("speed must be from"), "{}", stderr(&o));
    let empty = dir("none");
    let o = cmd("bench-tasks").flag(&empty.to_string_lossy()).run();
    assert!(stderr(&o).contains("holds no task file"), "{}", stderr(&o));
}

/// Same task, same seed: the same plan and the same flight, byte for byte, on one
/// worker thread and on two.
#[test]
fn a_task_plan_is_the_same_on_any_thread_count() {
    let d = dir("threads");
    let path = |what: &str, threads: &str| d.join(format!("{what}{threads}.csv"));
    // Both at once.
    let runs: Vec<_> = ["1", "2"]
        .iter()
        .map(|threads| {
            std::process::Command::new(env!("CARGO_BIN_EXE_slung"))
                .env("RAYON_NUM_THREADS", threads)
                .args(["plan", "--track", "--task"])
                .arg(dynobench("window_2robots.task.toml"))
                .arg("--out")
                .arg(path("plan", threads))
                .arg("--trace-out")
                .arg(path("trace", threads))
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for r in runs {
        let o = r.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let files: Vec<(Vec<u8>, Vec<u8>)> = ["1", "2"]
        .iter()
        .map(|t| {
            (
                std::fs::read(path("plan", t)).unwrap(),
                std::fs::read(path("trace", t)).unwrap(),
            )
        })
        .collect();
    assert!(files[0].0 == files[1].0, "the plans differ");
    assert!(files[0].1 == files[1].1, "the flights differ");
}
