//! `slung lqr`: an LQR design about an equilibrium, as JSON (A, B, K, S, Q, R as arrays
//! of rows in MODEL.md's error-state and input layouts).

use crate::inputs::{equilibrium, positive};
use crate::paths::{OutFile, Spec};
use anyhow::{Context, Result};
use serde_json::json;
use slung::control::{LqrWeights, RiccatiSettings, finite_horizon_lqr_start, lqr};
use std::time::Instant;

#[derive(clap::Args)]
pub struct LqrArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// The equilibrium: `formation` (closed form, see --cable-angle), `solve` or a JSON
    /// file with `state` and `input`.
    #[arg(long, default_value = "formation")]
    equilibrium: Spec,
    /// Cable angle from vertical of the closed-form formation (degrees; default 30,
    /// with `--equilibrium formation` only).
    #[arg(long)]
    cable_angle: Option<f64>,
    /// Finite horizon (s): integrate the Riccati equation backward from S(T) = Q and
    /// give K and S at t = 0 (at most 10,000 s at the 0.01 s knots).
    #[arg(long, conflicts_with = "infinite")]
    horizon: Option<f64>,
    /// Infinite horizon (the default): solve the algebraic Riccati equation.
    #[arg(long)]
    infinite: bool,
    /// Where to write the JSON (A, B, K, S, Q, R, residual); stdout if absent.
    #[arg(long)]
    out: Option<OutFile>,
}

/// A matrix as an array of rows.
pub fn rows(m: faer::MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

pub fn lqr_cmd(a: &LqrArgs) -> Result<()> {
    let team = crate::inputs::team(&a.scenario)?;
    let lay = team.layout();
    if let Some(h) = a.horizon {
        positive("--horizon", h)?;
    }
    let eq = equilibrium(&team, "--equilibrium", &a.equilibrium, a.cable_angle)?;
    let w = LqrWeights::paper(lay);
    let clock = Instant::now();
    let busy = crate::progress::busy("solving the Riccati equation");
    let design = lqr(&team, &eq.state, &eq.input, &w).context("LQR design")?;
    let mut out = json!({
        "scenario": team.name(),
        "n": team.n(),
        "equilibrium": a.equilibrium.0,
        "weights": "paper: R = I; Q = 10 on positions of quadrotors and load, 1 elsewhere",
        "q": rows(w.q.as_ref()),
        "r": rows(w.r.as_ref()),
        "a": rows(design.linearization.a.as_ref()),
        "b": rows(design.linearization.b.as_ref()),
        "residual": design.care.residual,
        "stable": design.care.stable(),
        "max_closed_loop_real": design.care.max_closed_loop_real,
        "sign_iterations": design.care.sign_iterations,
        "newton_steps": design.care.newton_steps,
    });
    let label = match a.horizon {
        None => {
            out["horizon"] = serde_json::Value::Null;
            out["k"] = json!(rows(design.care.k.as_ref()));
            out["s"] = json!(rows(design.care.s.as_ref()));
            "infinite-horizon".to_string()
        }
        Some(h) => {
            let settings = RiccatiSettings::default();
            let fh =
                finite_horizon_lqr_start(&team, &eq.state, &eq.input, &w, Some(w.q.as_ref()), h, &settings)
                    .context("--horizon: finite-horizon LQR design")?;
            out["horizon"] = json!(h);
            out["final_cost"] = json!("Q");
            out["propagated"] = json!(fh.propagated);
            out["k"] = json!(rows(fh.k.as_ref()));
            out["s"] = json!(rows(fh.s.as_ref()));
            out["riccati_steps"] = json!(fh.stats.steps);
            format!("{} s finite-horizon (K and S at t = 0)", slung::numfmt::Num(h))
        }
    };
    drop(busy);
    let wall = clock.elapsed().as_secs_f64();
    out["wall_time_s"] = json!(wall);
    let text = serde_json::to_string_pretty(&out)?;
    match &a.out {
        Some(path) => {
            path.write_str(&text)?;
            say!(
                "{} (n = {}): {label} LQR, CARE residual {:.2e}, closed loop {} (max Re = {:.4} /s), {:.1} ms; written to {path}",
                team.name(),
                team.n(),
                design.care.residual,
                if design.care.stable() {
                    "stable"
                } else {
                    "UNSTABLE"
                },
                design.care.max_closed_loop_real,
                wall * 1e3,
            );
        }
        None => say!("{text}"),
    }
    Ok(())
}
