//! What the structured-QP and NMPC benchmarks share: their teams by name.

use slung::Team;

/// A built-in scenario, or `nK`: the default team of K quadrotors.
pub fn team(name: &str) -> Team {
    match name.strip_prefix('n') {
        Some(n) => slung::Scenario::parse(&format!("[team]\ncount = {n}\n"))
            .unwrap()
            .team()
            .unwrap(),
        None => Team::open(name).unwrap(),
    }
}
