//! How often the equilibrium program solves from one random start, and how fast.
//!
//! `cargo run --release -p slung --example equilibrium_starts [STARTS]`
//!
//! For n = 2..8 (MODEL.md defaults), solves the paper's program from the closed-form
//! formation and from STARTS (default 100) seeded random starts, each on its own, and
//! prints the verified success rate, the best cost and the median solve time.

use slung::Scenario;
use slung::equilibrium::{EquilibriumSettings, Start, solve_from};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let starts: usize = std::env::args().nth(1).map_or(Ok(100), |s| s.parse())?;
    let settings = EquilibriumSettings::default();
    println!(" n  formation cost  ms   | random starts solved  best cost   median ms");
    for n in 2..=8 {
        let team = Scenario::parse(&format!("[team]\ncount = {n}\n"))?.team()?;
        let formation = solve_from(&team, &settings, Start::Formation)?;
        let mut times = Vec::new();
        let mut best = f64::INFINITY;
        for k in 0..starts {
            if let Ok(sol) = solve_from(&team, &settings, Start::Random(k)) {
                best = best.min(sol.cost);
                times.push(sol.wall_time);
            }
        }
        times.sort_by(f64::total_cmp);
        let median = times.get(times.len() / 2).map_or(f64::NAN, |t| t * 1e3);
        println!(
            "{n:2}  {:13.6} {:5.1}  | {:4} / {starts:<4}        {best:11.6} {median:8.1}",
            formation.cost,
            formation.wall_time * 1e3,
            times.len()
        );
    }
    Ok(())
}
