//! `slung equilibrium`: the paper's equilibrium program, solved and checked, as JSON.

use crate::paths::{OutFile, Spec};
use anyhow::Result;
use clap::ValueEnum;
use serde_json::json;
use slung::equilibrium::{EquilibriumSettings, Start as EqStart, find_equilibrium};

#[derive(clap::Args)]
pub struct EquilibriumArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// Tautness margin: every cable at least L + delta long (m).
    #[arg(long, default_value_t = 0.002)]
    delta: f64,
    /// Minimum distance between any two quadrotors (m).
    #[arg(long, default_value_t = 0.8)]
    d_min: f64,
    /// Leave every quadrotor's yaw free (default: yaw 0).
    #[arg(long)]
    free_yaw: bool,
    /// Seed of the random starts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Random starts after the formation start.
    #[arg(long, default_value_t = 20)]
    restarts: usize,
    /// Run every start and keep the cheapest equilibrium (default: the first verified one).
    #[arg(long)]
    best_of_all: bool,
    /// Interior-point implementation: the dense one with pounce as fallback (auto), or
    /// either alone.
    #[arg(long, value_enum, default_value_t = SolverChoice::Auto)]
    solver: SolverChoice,
    /// Where to write the equilibrium JSON ({"state", "input", "cost", "tensions", ...}).
    #[arg(long)]
    out: Option<OutFile>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

/// `--solver` values.
#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum SolverChoice {
    /// The dense interior-point method, pounce when it does not converge.
    Auto,
    /// The dense method alone.
    Dense,
    /// pounce (sparse, Ipopt's algorithm) alone.
    Pounce,
}

pub fn equilibrium_cmd(a: &EquilibriumArgs) -> Result<()> {
    let team = crate::inputs::team(&a.scenario)?;
    let settings = EquilibriumSettings {
        delta: a.delta,
        d_min: a.d_min,
        yaw: if a.free_yaw { None } else { Some(0.0) },
        seed: a.seed,
        restarts: a.restarts,
        best_of_all: a.best_of_all,
        solver: slung::opt::SolverSettings {
            backend: match a.solver {
                SolverChoice::Auto => slung::opt::Backend::Auto,
                SolverChoice::Dense => slung::opt::Backend::Dense,
                SolverChoice::Pounce => slung::opt::Backend::Pounce,
            },
            ..slung::opt::SolverSettings::default()
        },
        ..EquilibriumSettings::default()
    };
    let sol = {
        let _busy = crate::progress::busy("solving the equilibrium program");
        find_equilibrium(&team, &settings)?
    };
    let start = match sol.start {
        EqStart::Formation => "formation".to_string(),
        EqStart::Random(k) => format!("random {k}"),
        EqStart::Warm => "warm".to_string(),
    };
    let out = json!({
        "state": sol.equilibrium.state,
        "input": sol.equilibrium.input,
        "cost": sol.cost,
        "tensions": sol.equilibrium.tensions,
        "status": format!("{:?}", sol.info.status),
        "kkt_error": sol.info.kkt_error,
        "residual": sol.residual,
        "violation": sol.violation,
        "start": start,
        "starts_tried": sol.starts_tried,
        "iterations": sol.info.iterations,
        "solver": sol.info.solver,
        "solve_time_s": sol.info.wall_time,
        "wall_time_s": sol.wall_time,
        "scenario": team.name(),
        "n": team.n(),
    });
    if let Some(path) = &a.out {
        path.write_str(&serde_json::to_string_pretty(&out)?)?;
    }
    if a.json {
        say!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        say!(
            "{} (n = {}): cost {:.6}, |f(x, u)| = {:.1e}, constraints met to {:.1e}, {:?} (KKT error {:.1e}), from the {start} start \
             ({} tried), {} iterations ({} solver), {:.1} ms",
            team.name(),
            team.n(),
            sol.cost,
            sol.residual,
            sol.violation,
            sol.info.status,
            sol.info.kkt_error,
            sol.starts_tried,
            sol.info.iterations,
            sol.info.solver,
            sol.wall_time * 1e3
        );
        say!("  tensions {:.4?} N", sol.equilibrium.tensions);
        if let Some(path) = &a.out {
            say!("  written to {path}");
        }
    }
    Ok(())
}
