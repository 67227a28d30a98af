//! Agreement with an independent implementation of MODEL.md (`tests/data/oracle_drop_n3`,
//! see `tests/data/README.md`): 3 s from an all-slack start.

use slung::io::{StateFile, Table};
use slung::ode::{AdaptiveSettings, Integrator};
use slung::sim::{SimSettings, simulate};
use slung::{ConstantController, Scenario};
use std::path::PathBuf;

fn oracle_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/oracle_drop_n3")
}

fn read(name: &str) -> String {
    let p = oracle_dir().join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn adaptive_run_matches_the_oracle_drop() {
    let team = Scenario::parse(&read("scenario.toml")).unwrap().team().unwrap();
    let lay = team.layout();
    let start = StateFile::parse(&read("start.json")).unwrap();
    let thrusts = StateFile::parse(&read("thrusts.json")).unwrap();
    let x0 = start.state_for(lay).unwrap().to_vec();
    let ctrl = ConstantController {
        thrusts: thrusts.input_for(lay).unwrap().to_vec(),
    };
    let reference = Table::parse_csv(&read("reference.csv")).unwrap();
    let settings = SimSettings {
        t_final: 3.0,
        sample_dt: 0.01,
        integrator: Integrator::Adaptive(AdaptiveSettings {
            rtol: 1e-11,
            atol: 1e-11,
            ..Default::default()
        }),
    };
    let trace = simulate(&team, &ctrl, &x0, &settings, None).unwrap();
    assert_eq!(trace.len(), reference.rows.len());
    let names = trace.csv_header();
    let cols: Vec<usize> = names
        .iter()
        .map(|n| reference.index(n).unwrap_or_else(|| panic!("{n}")))
        .collect();
    let mut worst = (0.0f64, 0usize, String::new());
    for (k, row) in reference.rows.iter().enumerate() {
        assert!((row[cols[0]] - trace.times[k]).abs() < 1e-12);
        for (j, v) in trace.state(k).iter().enumerate() {
            let e = (v - row[cols[1 + j]]).abs();
            if e > worst.0 {
                worst = (e, k, names[1 + j].clone());
            }
        }
    }
    println!(
        "worst state error {:.3e} at sample {} ({}); {} switches",
        worst.0,
        worst.1,
        worst.2,
        trace.switches.len()
    );
    // The reference's README counts 27 integrator stops; near-simultaneous switches of the
    // symmetric cables share a stop there, while here each cable's switch is its own.
    // Slack or taut at every sample as in the reference; and every cable switch the
    // reference implies (a mode change between two samples) is one switch of ours in that
    // interval, with none where the reference's mode holds. The expected count comes from
    // the reference, not from this run.
    let mode =
        |row: &Vec<f64>, cable: usize| row[reference.index(&format!("cable{cable}.tension")).unwrap()] > 0.0;
    let mut expected = 0;
    for (k, row) in reference.rows.iter().enumerate() {
        for cable in 0..3 {
            assert_eq!(
                trace.tension(k)[cable] > 0.0,
                mode(row, cable),
                "sample {k} cable {cable}"
            );
            if k == 0 {
                continue;
            }
            let changed = mode(row, cable) != mode(&reference.rows[k - 1], cable);
            let (t0, t1) = (trace.times[k - 1], trace.times[k]);
            let ours = trace
                .switches
                .iter()
                .filter(|s| s.cable == cable && s.t > t0 && s.t <= t1)
                .count();
            assert_eq!(
                ours,
                usize::from(changed),
                "cable {cable} in ({t0}, {t1}]: the reference switches {} times, this run {ours}",
                usize::from(changed)
            );
            expected += usize::from(changed);
        }
    }
    assert_eq!(trace.switches.len(), expected, "switch count");
    // Each switch alternates the cable's mode (taut, slack, taut, ...) from its start.
    for cable in 0..3 {
        let mut taut = mode(&reference.rows[0], cable);
        for s in trace.switches.iter().filter(|s| s.cable == cable) {
            taut = !taut;
            assert_eq!(
                s.to == slung::sim::CableState::Taut,
                taut,
                "cable {cable} at {} s",
                s.t
            );
        }
    }
    // The reference is accurate to 4e-8 in the state (its README), this run at 1e-11 to
    // about 1e-9: a larger difference than 5e-8 is a disagreement (1.5e-8 seen).
    assert!(
        worst.0 < 5e-8,
        "worst state error {:e} at sample {} ({})",
        worst.0,
        worst.1,
        worst.2
    );
}
