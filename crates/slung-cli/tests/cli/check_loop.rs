//! `check-loop`: the outdoor loop called unstable for the LQR held (exit 3, the mode
//! named) and stable for the discrete LQR with its margins; `simulate` warns before
//! flying an unstable loop and not before the geometric cascade's gains designed for it;
//! the NMPC is checked by its first-order law, refused with the reason when it has an
//! integral; the observers' modes are reported.

use crate::*;

fn outdoor() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/flight/outdoor.toml")
}

#[test]
fn the_outdoor_loop_is_checked_per_controller() {
    let o = cmd("check-loop --controller lqr")
        .arg("--flight", outdoor())
        .run();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(3), "{out}{}", stderr(&o));
    assert!(out.contains("UNSTABLE") && out.contains("body rate"), "{out}");
    assert!(stderr(&o).contains("the lqr loop is unstable"), "{}", stderr(&o));

    let o = cmd("check-loop --controller dlqr --json")
        .arg("--flight", outdoor())
        .ok();
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["stable"], true, "{s}");
    assert_eq!(s["control_rate"], 100.0);
    assert!(s["spectral_radius"].as_f64().unwrap() < 1.0);
    // It predicts across its 10 ms; a few more milliseconds break it.
    let extra = s["extra_delay"].as_f64().unwrap();
    assert!(extra > 0.0 && extra < 0.05, "{s}");
    let [lo, hi] = [0, 1].map(|k| s["gain_margin"][k].as_f64().unwrap());
    assert!(lo < 1.0 && hi > 1.0, "{s}");
    assert_eq!(s["observer_radius"], serde_json::Value::Null, "{s}");
    assert_eq!(s["predicted_latency"], 0.01, "{s}");
    // The cascade's disturbance observer: its own modes, printed and in the JSON.
    let gains = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/gains/geometric_observer.toml");
    let o = cmd("check-loop --controller geometric --json")
        .arg("--flight", outdoor())
        .arg("--gains", &gains)
        .ok();
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rho = s["observer_radius"].as_f64().unwrap();
    assert!((rho - 0.1 / 0.11).abs() < 0.01 && s["stable"] == true, "{s}");
    let o = cmd("check-loop --controller geometric")
        .arg("--flight", outdoor())
        .arg("--gains", &gains)
        .ok();
    assert!(String::from_utf8_lossy(&o.stdout).contains("disturbance observer: radius 0.91"));
    assert!(String::from_utf8_lossy(&o.stdout).contains("the law predicts across 10 ms of latency"));
    // The fixed gains on the measurement predict nothing.
    let fixed = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/gains/geometric_fixed.toml");
    let o = cmd("check-loop --controller geometric --json")
        .arg("--flight", outdoor())
        .arg("--gains", &fixed)
        .run();
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (s["stable"].clone(), s["predicted_latency"].clone()),
        (false.into(), 0.0.into()),
        "{s}"
    );

    let o = cmd("simulate --controller lqr --t-final 0.5")
        .arg("--flight", outdoor())
        .out(&tmp("unstable.csv"))
        .ok();
    assert!(
        stderr(&o).contains("warning: simulate: the loop check finds lqr UNSTABLE"),
        "{}",
        stderr(&o)
    );
    // The geometric cascade's gains are designed for the loop: stable, no warning.
    let o = cmd("simulate --controller geometric --t-final 0.5")
        .arg("--flight", outdoor())
        .out(&tmp("stable.csv"))
        .ok();
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
    // The NMPC by its first-order law; with its integral it is refused, with the reason.
    let o = cmd("check-loop --controller nmpc --nmpc-observer 0.1")
        .arg("--flight", outdoor())
        .ok();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("nmpc (100 Hz") && out.contains(": stable"), "{out}");
    assert!(out.contains("disturbance observer: radius 0.91"), "{out}");
    let o = cmd("check-loop --controller nmpc --nmpc-integral 1")
        .arg("--flight", outdoor())
        .run();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("cannot linearise nmpc"), "{}", stderr(&o));
    assert!(stderr(&o).contains("integral"), "{}", stderr(&o));
}

/// `check-loop --plan`: TVLQR held along the example plan, frozen at its knots, stable
/// at 100 Hz and unstable at every knot at 40 Hz (exit 3); `--json` lists the knots;
/// `--knots` is bounded.
#[test]
fn the_loop_is_checked_along_a_plan() {
    let at = |rate: f64| {
        let f = tmp(&format!("check-plan-{rate}.toml"));
        std::fs::write(&f, format!("[flight]\ncontrol_rate = {rate}\n")).unwrap();
        f
    };
    let o = cmd("check-loop --plan --controller lqr --knots 5 --json")
        .arg("--flight", at(100.0))
        .ok();
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["knots"].as_array().unwrap().len(), 5, "{s}");
    assert_eq!(s["unstable_knots"], 0, "{s}");
    let o = cmd("check-loop --plan --controller lqr --knots 5")
        .arg("--flight", at(40.0))
        .run();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(3), "{out}{}", stderr(&o));
    assert!(out.contains("5 unstable"), "{out}");
    let o = cmd("check-loop --plan --knots 1").run();
    assert!(
        !o.status.success() && stderr(&o).contains("--knots"),
        "{}",
        stderr(&o)
    );
}
