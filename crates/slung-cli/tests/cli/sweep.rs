//! `slung sweep`: shards merged byte for byte, the headline sweep, an outdoor sweep.

use crate::*;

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

/// The headline sweep of BENCHMARKS.md on its first 100 runs (run i depends only on the
/// seed and i, so these are the 1,000-run sweep's first rows): all succeed, with the
/// settling quantiles those rows give.
#[test]
fn the_headline_sweep_succeeds_with_its_settling_times() {
    let o = cmd("sweep")
        .flag("--runs 100 --position 0.2 --velocity 0.2 --attitude 15 --rate 0.5 --load-offset 0.2 --json")
        .run();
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
