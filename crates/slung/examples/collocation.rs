//! Move the load 1 m by direct collocation (Hermite-Simpson, input-effort cost, cables
//! kept taut), check the solution on its spline, and track it with TVLQR.
//!
//! `cargo run --release -p slung --example collocation`

use slung::Team;
use slung::pipeline::PlanTrack;
use slung::trajopt::{DircolSettings, Duration, Guess, dircol, translated};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let team = Team::open("paper2")?;
    let start = slung::symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0)?;
    let goal = translated(&team, &start, [1.0, 0.0, 0.0]);
    let settings = DircolSettings {
        knots: 11,
        duration: Duration::Fixed(2.0),
        ..DircolSettings::default()
    };
    let sol = dircol(
        &team,
        &start,
        &goal,
        &settings,
        &Guess::Paper { seed: None },
        None,
    )?;
    let q = sol.quality;
    println!(
        "{:?} in {} iterations ({:.2} s), effort {:.3}",
        sol.info.status, sol.info.iterations, sol.info.wall_time, sol.cost
    );
    println!(
        "on the spline: dynamics mismatch max {:.2e}, RMS {:.2e}; min tension {:.3} N; slack: {}",
        q.max_defect, q.rms_defect, q.min_tension, q.slack
    );
    assert!(sol.info.status.converged() && !q.slack);
    let run = PlanTrack::default().run(&team, &sol.trajectory, None)?;
    println!(
        "TVLQR tracking: load error RMS {:.2e} m, max {:.2e} m, final {:.2e} m",
        run.rms_load_error, run.max_load_error, run.final_load_error
    );
    Ok(())
}
