//! Clear errors for bad input across the subcommands, never a panic.

use crate::*;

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
