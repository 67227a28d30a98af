//! `slung equilibrium`: files that must be equilibria, round trips through simulate, rigid loads.

use crate::*;

#[test]
fn an_equilibrium_file_must_be_an_equilibrium() {
    let not_eq = tmp("not_eq.json");
    let eq = slung::symmetric_formation(&slung::Team::open("paper3").unwrap(), 0.5, [0.0; 3], 0.0).unwrap();
    let mut x = eq.state.clone();
    x[slung::Layout::new(3).load_position().start + 2] += 0.3;
    std::fs::write(
        &not_eq,
        serde_json::json!({"state": x, "input": eq.input}).to_string(),
    )
    .unwrap();
    let good = tmp("eq.json");
    std::fs::write(
        &good,
        serde_json::json!({"state": eq.state, "input": eq.input, "cost": 1.0}).to_string(),
    )
    .unwrap();
    let o = cmd("lqr").arg("--equilibrium", &not_eq).run();
    assert!(
        !o.status.success() && stderr(&o).contains("not an equilibrium"),
        "{}",
        stderr(&o)
    );
    let no_input = tmp("no_input.json");
    std::fs::write(&no_input, serde_json::json!({"state": eq.state}).to_string()).unwrap();
    let o = cmd("lqr").arg("--equilibrium", &no_input).run();
    assert!(
        !o.status.success() && stderr(&o).contains("`input` is missing"),
        "{}",
        stderr(&o)
    );
    // A good file holds still under hover feedforward.
    let out = tmp("hold.csv");
    let o = cmd("simulate")
        .flag("--t-final 10")
        .arg("--start", &good)
        .flag("--controller hover")
        .arg("--thrusts", &good)
        .out(&out)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let table = slung::io::Table::parse_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let z = table.column("load.z").unwrap();
    assert!((z[z.len() - 1] - eq.state[slung::Layout::new(3).load_position().start + 2]).abs() < 1e-8);
}

#[test]
fn equilibrium_json_round_trips_through_simulate() {
    let eq = tmp("solved.json");
    let o = cmd("equilibrium")
        .flag("--scenario paper3")
        .out(&eq)
        .flag("--json")
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!((summary["cost"].as_f64().unwrap() - 65.777106).abs() < 1e-5);
    assert!(summary["residual"].as_f64().unwrap() <= 1e-9);
    let out = tmp("still.csv");
    let o = cmd("simulate")
        .flag("--t-final 10")
        .arg("--start", &eq)
        .flag("--controller hover")
        .arg("--thrusts", &eq)
        .flag("--rtol 1e-10 --atol 1e-10")
        .out(&out)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let table = slung::io::Table::parse_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let mut drift = 0.0f64;
    for name in table
        .names
        .iter()
        .filter(|n| n.ends_with(".x") || n.ends_with(".y") || n.ends_with(".z"))
    {
        let c = table.column(name).unwrap();
        drift = c.iter().fold(drift, |m, v| m.max((v - c[0]).abs()));
    }
    assert!(drift < 1e-8, "drift {drift:e} m");
    // LQR about the solved equilibrium, and an infeasible request.
    let o = cmd("lqr")
        .arg("--equilibrium", &eq)
        .arg("--out", tmp("g.json").to_str().unwrap())
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let o = cmd("equilibrium").flag("--d-min 2.1 --restarts 1").run();
    assert!(
        !o.status.success() && stderr(&o).contains("no equilibrium found"),
        "{}",
        stderr(&o)
    );
    // Either interior-point implementation alone finds the same optimum.
    for solver in ["dense", "pounce"] {
        let o = cmd("equilibrium").arg("--solver", solver).flag("--json").run();
        assert!(o.status.success(), "{}", stderr(&o));
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(s["solver"], solver);
        assert!(
            (s["cost"].as_f64().unwrap() - 65.777106).abs() < 1e-5,
            "{solver}: {}",
            s["cost"]
        );
    }
}

/// `slung equilibrium --scenario box4` solves the rigid-load program from its default
/// starts; the box then hangs still in simulation and LQR designs about it.
#[test]
fn a_rigid_load_equilibrium_is_solved_and_holds_still() {
    let eq = tmp("box4-eq.json");
    let o = cmd("equilibrium")
        .flag("--scenario box4")
        .out(&eq)
        .flag("--json")
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(summary["residual"].as_f64().unwrap() <= 1e-9);
    assert_eq!(summary["start"], "formation");
    let out = tmp("box4-still.csv");
    let o = cmd("simulate")
        .flag("--scenario box4 --t-final 5")
        .arg("--start", &eq)
        .flag("--controller hover")
        .arg("--thrusts", &eq)
        .flag("--rtol 1e-10 --atol 1e-10")
        .out(&out)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let table = slung::io::Table::parse_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let mut drift = 0.0f64;
    for name in table.names.iter().filter(|n| n.starts_with("load.")) {
        let c = table.column(name).unwrap();
        drift = c.iter().fold(drift, |m, v| m.max((v - c[0]).abs()));
    }
    // |f| <= 1e-9 at the start: the load's pose moves by about |f| t^2 / 2 in 5 s.
    assert!(drift < 1e-7, "the box drifts by {drift:e}");
    let o = cmd("lqr")
        .flag("--scenario box4")
        .arg("--equilibrium", &eq)
        .arg("--out", tmp("box4-g.json").to_str().unwrap())
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
}
