//! `slung lqr`: the matrices as JSON, and simulate closing the loop with them.

use crate::*;

#[test]
fn lqr_writes_matrices_and_simulate_closes_the_loop() {
    let gains = tmp("gains.json");
    let o = cmd("lqr")
        .flag("--scenario paper3 --equilibrium formation")
        .out(&gains)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let g: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&gains).unwrap()).unwrap();
    let shape = |k: &str| (g[k].as_array().unwrap().len(), g[k][0].as_array().unwrap().len());
    assert_eq!(shape("a"), (42, 42));
    assert_eq!(shape("b"), (42, 12));
    assert_eq!(shape("k"), (12, 42));
    assert_eq!(shape("s"), (42, 42));
    assert!(g["residual"].as_f64().unwrap() < 1e-9);
    assert_eq!(g["stable"], true);
    let o = cmd("lqr").flag("--scenario paper2 --horizon 2").run();
    assert!(o.status.success(), "{}", stderr(&o));
    let g: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(g["horizon"], 2.0);

    for controller in ["lqr", "fhlqr"] {
        let out = tmp(&format!("{controller}.csv"));
        let o = cmd("simulate")
            .flag("--t-final 10")
            .arg("--controller", controller)
            .flag("--equilibrium formation --start slack-drop 0.3")
            .out(&out)
            .flag("--json")
            .run();
        assert!(o.status.success(), "{}", stderr(&o));
        let table = slung::io::Table::parse_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let z = table.column("load.z").unwrap();
        let eq = slung::symmetric_formation(
            &slung::Team::open("paper3").unwrap(),
            30f64.to_radians(),
            [0.0; 3],
            0.0,
        )
        .unwrap();
        let z_eq = eq.state[slung::Layout::new(3).load_position().start + 2];
        assert!(
            (z[z.len() - 1] - z_eq).abs() < 1e-4,
            "{controller}: load z {} vs {z_eq}",
            z[z.len() - 1]
        );
    }
}
