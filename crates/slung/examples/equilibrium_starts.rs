//! How often the equilibrium program solves from one random start, and how fast.
//!
//! `cargo run --release -p slung --example equilibrium_starts [STARTS]`
//!
//! For n = 2..8 (MODEL.md defaults), solves the paper's program from the closed-form
//! formation and from STARTS (default 100) seeded random starts, each on its own, and
//! prints the verified success rate, the best cost, the median solve time and the mean
//! iterations, with the random starts seeded by the convex allocation (the default) and
//! without it.

use slung::Scenario;
use slung::equilibrium::{EquilibriumSettings, Start, solve_from};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let starts: usize = std::env::args().nth(1).map_or(Ok(100), |s| s.parse())?;
    let settings = EquilibriumSettings::default();
    let plain = EquilibriumSettings {
        allocate_starts: false,
        ..EquilibriumSettings::default()
    };
    println!(
        " n  formation cost  ms   | random starts solved  best cost   median ms  iterations | without allocation: solved  iterations"
    );
    for n in 2..=8 {
        let team = Scenario::parse(&format!("[team]\ncount = {n}\n"))?.team()?;
        let formation = solve_from(&team, &settings, Start::Formation)?;
        let mut times = Vec::new();
        let mut best = f64::INFINITY;
        let (mut iters, mut plain_ok, mut plain_iters) = (0, 0, 0);
        for k in 0..starts {
            if let Ok(sol) = solve_from(&team, &settings, Start::Random(k)) {
                best = best.min(sol.cost);
                times.push(sol.wall_time);
                iters += sol.info.iterations;
            }
            if let Ok(sol) = solve_from(&team, &plain, Start::Random(k)) {
                plain_ok += 1;
                plain_iters += sol.info.iterations;
            }
        }
        times.sort_by(f64::total_cmp);
        let median = times.get(times.len() / 2).map_or(f64::NAN, |t| t * 1e3);
        println!(
            "{n:2}  {:13.6} {:5.1}  | {:4} / {starts:<4}        {best:11.6} {median:8.1}  {:9.1}  | {plain_ok:4} / {starts:<4}          {:9.1}",
            formation.cost,
            formation.wall_time * 1e3,
            times.len(),
            iters as f64 / times.len().max(1) as f64,
            plain_iters as f64 / plain_ok.max(1) as f64
        );
    }
    Ok(())
}
