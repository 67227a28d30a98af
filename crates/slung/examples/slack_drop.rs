//! Drop the load onto slack cables and watch them catch it.
//!
//! `cargo run --release -p slung --example slack_drop`
//!
//! Builds the closed-form symmetric formation of the built-in `paper3` team, raises the
//! load 0.3 m so every cable is slack, holds the hover thrusts open loop, and prints
//! every cable switch and the energy along the way.

use slung::ode::Integrator;
use slung::sim::{CableState, SimSettings, simulate};
use slung::{Team, symmetric_formation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let team = Team::open("paper3")?;
    let lay = team.layout();

    // Equilibrium: cables 30 degrees from vertical, load at the origin, yaw 0.
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0)?;
    println!(
        "formation: tension {:.4} N per cable, {:.4} N per rotor",
        eq.tensions[0], eq.input[0]
    );

    // Raise the load: every cable slack.
    let mut x0 = eq.state.clone();
    x0[lay.load_position().start + 2] += 0.3;
    assert!(team.modes(&x0).iter().all(|taut| !taut));

    let settings = SimSettings {
        t_final: 1.0,
        sample_dt: 0.05,
        integrator: Integrator::adaptive(1e-10, 1e-10),
    };
    let trace = simulate(&team, &eq.hover(), &x0, &settings, None)?;

    for s in &trace.switches {
        let to = if s.to == CableState::Taut { "taut" } else { "slack" };
        println!("t = {:.9} s: cable {} goes {to}", s.t, s.cable);
    }
    for k in (0..trace.len()).step_by(4) {
        let z = trace.state(k)[lay.load_position().start + 2];
        let t = trace.tension(k);
        println!(
            "t = {:.2} s  load z = {z:+.4} m  tensions = {:.3?} N",
            trace.times[k], t
        );
    }
    let st = trace.stats;
    println!(
        "{} steps, {} derivative evaluations, {:.2} ms",
        st.ode.steps,
        st.ode.evals,
        st.wall_time * 1e3
    );
    Ok(())
}
