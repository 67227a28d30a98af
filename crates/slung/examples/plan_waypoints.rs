//! Plan a load move through waypoints by differential flatness, check the plan against
//! the dynamics and its limits, and track it with time-varying LQR.
//!
//! `cargo run --release -p slung --example plan_waypoints`

use slung::Team;
use slung::equilibrium::{EquilibriumSettings, find_equilibrium};
use slung::flatness::{FlatSettings, Waypoints, dynamics_residual, plan_flat};
use slung::pipeline::PlanTrack;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let team = Team::open("paper3")?;
    // The formation the plan starts from: the paper's equilibrium program.
    let eq = find_equilibrium(&team, &EquilibriumSettings::default())?.equilibrium;
    // Load waypoints (m) at times (s); rest at both ends, minimum snap in between.
    let waypoints = Waypoints::new(
        vec![0.0, 2.0, 4.0],
        vec![[0.0, 0.0, 0.0], [1.0, 0.5, 0.25], [2.0, 0.0, 0.0]],
    );
    let plan = plan_flat(&team, &eq, &waypoints, &FlatSettings::default())?;

    let m = plan.margins();
    println!("margins over {} samples:", m.samples);
    println!(
        "  min tension {:.3} N (cable {}, t = {:.2} s)",
        m.min_tension.value, m.min_tension.index, m.min_tension.t
    );
    println!(
        "  rotor thrusts {:.3} .. {:.3} N",
        m.min_rotor.value, m.max_rotor.value
    );
    println!(
        "  max tilt {:.1} degrees, min separation {:.3} m",
        m.max_tilt.value.to_degrees(),
        m.min_separation.value
    );
    let broken = m.violations(&FlatSettings::default().limits);
    println!("  limits broken: {}", broken.len());

    // The recovered states and inputs satisfy the dynamics to rounding.
    let worst = (0..=400)
        .map(|k| dynamics_residual(&team, &plan.point(k as f64 * 0.01).unwrap()))
        .fold(0.0, f64::max);
    println!("dynamics residual along the plan: {worst:.1e}");

    // TVLQR about the plan, in the hybrid simulator, from a start 5 cm off.
    let lay = team.layout();
    let mut x0 = plan.point(0.0)?.state;
    x0[lay.load_position().start] += 0.05;
    let run = PlanTrack::default().run(&team, &plan, Some(&x0))?;
    println!(
        "tracking from 5 cm off: load error RMS {:.2e} m, max {:.2e} m, final {:.2e} m, {} slack interval(s)",
        run.rms_load_error,
        run.max_load_error,
        run.final_load_error,
        run.slack.len()
    );
    assert!(worst < 1e-9 && broken.is_empty());
    Ok(())
}
