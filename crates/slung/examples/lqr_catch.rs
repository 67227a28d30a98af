//! The paper's Fig. 4: LQR catches a load dropped onto slack cables.
//!
//! `cargo run --release -p slung --example lqr_catch`
//!
//! Linearises `paper3` about its closed-form formation in the error state, solves the
//! Riccati equation, and simulates the closed loop from the slack start (load 0.3 m up).

use slung::control::{LqrController, LqrWeights, lqr};
use slung::pipeline::taut_times;
use slung::sim::{SimSettings, simulate};
use slung::{Team, symmetric_formation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let team = Team::open("paper3")?;
    let lay = team.layout();
    let eq = symmetric_formation(&team, 30f64.to_radians(), [0.0; 3], 0.0)?;

    // R = I, Q = 10 on positions, 1 elsewhere (the paper's weights).
    let design = lqr(&team, &eq.state, &eq.input, &LqrWeights::paper(lay))?;
    println!(
        "CARE residual {:.1e}, slowest closed-loop mode {:.3} /s",
        design.care.residual, design.care.max_closed_loop_real
    );

    let mut x0 = eq.state.clone();
    x0[lay.load_position().start + 2] += 0.3;
    let controller = LqrController::new(&design, &team);
    let settings = SimSettings {
        t_final: 10.0,
        ..SimSettings::default()
    };
    let trace = simulate(&team, &controller, &x0, &settings, None)?;

    let (first, stays) = taut_times(&team, &x0, &trace);
    println!("all cables first taut at {first:?} s, taut for good from {stays:?} s");
    for k in (0..trace.len()).step_by(100) {
        let x = trace.state(k);
        let err: f64 = lay
            .load_position()
            .map(|j| (x[j] - eq.state[j]).powi(2))
            .sum::<f64>()
            .sqrt();
        println!(
            "t = {:4.1} s  load error {err:.2e} m  tensions {:.3?} N",
            trace.times[k],
            trace.tension(k)
        );
    }
    println!("saturated fraction {:.4}", trace.stats.saturated_fraction);
    Ok(())
}
