//! Property-based fuzzing of the trajectory CSV reader and the report's run: generated
//! CSV text (right and wrong headers, hostile cells, byte-order marks, ragged rows) gives
//! a run whose every value is drawable, or a clean error; never a panic.
//!
//! Seeded and bounded (256 cases); `SLUNG_FUZZ_CASES=20000` runs longer (TESTING.md).

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use slung::Team;
use slung::io::{Table, trajectory_header};

fn config() -> Config {
    let cases = std::env::var("SLUNG_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256);
    Config {
        cases,
        rng_seed: RngSeed::Fixed(5),
        failure_persistence: None,
        ..Config::default()
    }
}

fn cell() -> impl Strategy<Value = String> {
    prop_oneof![
        3000 => (-2.0f64..2.0).prop_map(|v| format!("{v:?}")),
        1 => Just("NaN".to_string()),
        1 => Just("inf".to_string()),
        1 => Just("1e300".to_string()),
        1 => Just(String::new()),
        1 => Just("x".to_string()),
    ]
}

fn csv_text() -> impl Strategy<Value = String> {
    let header = trajectory_header(Team::open("paper3").unwrap().layout());
    let width = header.len();
    let length = prop_oneof![20 => Just(width), 1 => width - 2..width + 2];
    let rows = prop::collection::vec(length.prop_flat_map(|n| prop::collection::vec(cell(), n)), 0..6);
    let cut = prop::bool::weighted(0.1);
    (rows, any::<bool>(), 0usize..width, cut).prop_map(move |(rows, bom, drop, cut)| {
        let mut h = header.clone();
        if cut {
            h.remove(drop);
        }
        let mut s = if bom {
            "\u{feff}".to_string()
        } else {
            String::new()
        };
        s.push_str(&h.join(","));
        s.push('\n');
        for (k, r) in rows.iter().enumerate() {
            let mut r = r.clone();
            if !r.is_empty() {
                r[0] = format!("{}", 0.01 * k as f64); // times that increase
            }
            s.push_str(&r.join(","));
            s.push('\n');
        }
        s
    })
}

#[test]
fn trajectory_csv_gives_a_drawable_run_or_a_clean_error() {
    let team = Team::open("paper3").unwrap();
    let read = std::cell::Cell::new(0);
    proptest!(config(), |(text in csv_text())| {
        let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
        let Ok(table) = Table::parse_csv(text) else { return Ok(()) };
        if let Ok(run) = slung_report::Run::from_table(&team, &table, "fuzz") {
            read.set(read.get() + 1);
            prop_assert!(run.states.iter().all(|v| v.is_finite()));
            prop_assert!(run.inputs.iter().chain(&run.tensions).all(|v| v.abs() <= slung_report::MAX_FORCE));
        }
    });
    println!("{} of {} CSV texts read as runs", read.get(), config().cases);
}
