//! Energy conservation, the first thing to check of any cable model.
//!
//! `cargo run --release -p slung --example energy_check`
//!
//! With undamped cables and every rotor off, the team's mechanical energy (kinetic,
//! gravitational, elastic) is conserved while the cables snap taut and slack. The
//! adaptive integrator locates each switch, so the drift is at the tolerance's level.

use slung::ode::Integrator;
use slung::sim::{SimSettings, simulate};
use slung::{Team, ZeroController, symmetric_formation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let team = Team::open("paper3")?;
    let lay = team.layout();
    let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0)?;

    // Stretch every cable by 5 % and set the load swinging sideways.
    let mut x0 = eq.state.clone();
    for i in 0..team.n() {
        for j in lay.quad_position(i) {
            x0[j] *= 1.05;
        }
    }
    x0[lay.load_velocity()].copy_from_slice(&[0.6, -0.4, 0.3]);

    for tol in [1e-6, 1e-8, 1e-10, 1e-12] {
        let settings = SimSettings {
            t_final: 5.0,
            sample_dt: 0.01,
            integrator: Integrator::adaptive(tol, tol),
        };
        let trace = simulate(&team, &ZeroController, &x0, &settings, None)?;
        println!(
            "tol {tol:.0e}: {:3} cable switches, relative energy drift {:.2e}, {} derivative evaluations",
            trace.switches.len(),
            trace.relative_energy_drift(&team),
            trace.stats.ode.evals
        );
    }
    Ok(())
}
