//! `slung roa` (and `slung scaling`): tables and plots, the NMPC on plans beyond the limits, flight conditions.

use crate::*;

/// On a small scale: `slung roa` and `slung scaling` write their
/// tables and plots.
#[test]
fn roa_and_scaling_write_tables_and_plots() {
    let dir = tmp("roa");
    let o = cmd("roa")
        .flag("--kind load-offset --levels 0,0.2 --runs 4")
        .out(&dir)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(dir.join("roa_load-offset.csv")).unwrap();
    assert_eq!(table.lines().count(), 3, "{table}");
    assert!(table.lines().nth(1).unwrap().starts_with("0,4,4,1,"), "{table}");
    assert!(dir.join("roa_load-offset.png").exists() && dir.join("roa_load-offset.svg").exists());
    let dir = tmp("scaling");
    let o = cmd("scaling").flag("--sizes 2,3 --repeats 1").out(&dir).run();
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(dir.join("scaling.md")).unwrap();
    assert!(md.contains("growth exponent"), "{md}");
    assert!(dir.join("scaling.png").exists());
}

/// `slung roa --kind plan-speed --controller nmpc` flies the NMPC on a plan that breaks
/// the rotor limits (1.7x: a rotor above u_max and one below zero), notes the broken
/// limits and succeeds; it needs a control rate, and says so.
#[test]
fn roa_flies_the_nmpc_on_a_plan_beyond_the_limits() {
    let dir = tmp("roa-nmpc");
    let flight = tmp("roa-nmpc-flight.toml");
    std::fs::write(&flight, "[flight]\ncontrol_rate = 50.0\n").unwrap();
    let o = cmd("roa")
        .flag("--kind plan-speed --controller nmpc")
        .arg("--flight", &flight)
        .flag("--levels 1.7 --runs 1")
        .out(&dir)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(dir.join("roa_plan-speed.csv")).unwrap();
    let row = table.lines().nth(1).unwrap();
    assert!(row.starts_with("1.7,1,1,1,"), "{table}");
    assert!(row.contains("max_rotor_thrust"), "{row}");
    let o = cmd("roa")
        .flag("--kind plan-speed --controller nmpc --runs 1")
        .out(&dir)
        .run();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("control_rate"), "{}", stderr(&o));
}

/// Two levels of each region-of-attraction table in BENCHMARKS.md, rerun with its
/// command: the success counts it quotes.
#[test]
fn region_of_attraction_tables_hold_at_two_levels_each() {
    for (kind, levels, want) in [
        ("load-offset", "0.9,1.0", [81, 54]),
        ("attitude", "165,180", [60, 28]),
        ("plan-speed", "1.5,1.6", [100, 0]),
    ] {
        let dir = tmp(&format!("roa-{kind}"));
        let o = cmd("roa")
            .arg("--kind", kind)
            .arg("--levels", levels)
            .flag("--runs 100")
            .out(&dir)
            .run();
        assert!(o.status.success(), "{}", stderr(&o));
        let table = std::fs::read_to_string(dir.join(format!("roa_{kind}.csv"))).unwrap();
        let got: Vec<u64> = table
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
            .collect();
        assert_eq!(got, want, "{kind}: {table}");
    }
}

/// `slung roa` sweeps a condition: latency under the paper's LQR at 100 Hz stabilises
/// at 4 ms and not at 10 ms (the threshold is near 7 ms, BENCHMARKS.md).
#[test]
fn roa_sweeps_a_flight_condition() {
    let dir = tmp("roa_latency");
    let o = cmd("roa")
        .flag("--kind latency --levels 4,10 --runs 4")
        .out(&dir)
        .run();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.join("roa_latency.csv")).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!((rows[0][0], rows[0][1], rows[0][4]), ("4", "0.3", "1"), "{text}");
    assert_eq!((rows[1][0], rows[1][1], rows[1][4]), ("10", "0.3", "0"), "{text}");
}
