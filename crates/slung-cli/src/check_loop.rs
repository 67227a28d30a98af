//! `slung check-loop`: whether a controller holds its equilibrium in the loop it flies
//! in (the control rate, latency and motor lag of the flight conditions), from the
//! linearisation, with the margins that matter.

use crate::inputs::{DesignArgs, controller_kind, equilibrium};
use crate::paths::{InFile, Spec};
use anyhow::{Context, Result};
use serde_json::json;
use slung::ControllerKind;
use slung::loopcheck::{LoopCheck, check_loop};

#[derive(clap::Args)]
pub struct CheckLoopArgs {
    /// Built-in scenario name (see `slung scenarios`) or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// The equilibrium: `solve` (the paper's program), `formation` (closed form, see
    /// --cable-angle) or a JSON file with `state` and `input`.
    #[arg(long, default_value = "solve")]
    equilibrium: Spec,
    /// Cable angle from vertical of the closed-form formation (degrees; default 30,
    /// with `--equilibrium formation` only).
    #[arg(long)]
    cable_angle: Option<f64>,
    /// The controller (any of the registry's that holds an equilibrium; the NMPC by its
    /// first-order law, without --nmpc-integral, and not along a plan).
    #[arg(long, default_value = "lqr", value_parser = controller_kind())]
    controller: ControllerKind,
    /// Flight conditions (MODEL.md "Flight conditions"); their control rate, latency and
    /// motor time constant make the loop (noise, wind and faults do not enter it).
    /// Default: the scenario's `[flight]`, else the ideal continuous loop.
    #[arg(long)]
    flight: Option<InFile>,
    #[command(flatten)]
    design: DesignArgs,
    /// Check the loop along a plan instead of at the equilibrium: the flatness plan
    /// through --waypoints from the equilibrium, tracked by the controller (`lqr` means
    /// TVLQR), its loop frozen at --knots times.
    #[arg(long)]
    plan: bool,
    /// With --plan: the waypoint file (MODEL.md format; default the built-in example).
    #[arg(long, requires = "plan")]
    waypoints: Option<InFile>,
    /// With --plan: the knots checked, evenly spread over the plan.
    #[arg(long, default_value_t = 21)]
    knots: usize,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

/// The check as JSON.
pub fn check_json(c: &LoopCheck) -> serde_json::Value {
    json!({
        "controller": c.kind.name(),
        "control_rate": c.rate,
        "latency": c.latency,
        "motor_time_constant": c.motor_time_constant,
        "spectral_radius": c.spectral_radius,
        "stable": c.stable,
        "mode": {
            "radius": c.mode.radius,
            "frequency": c.mode.frequency,
            "blocks": c.mode.blocks.iter().map(|(b, s)| json!({"block": b, "share": s})).collect::<Vec<_>>(),
        },
        "extra_delay": c.extra_delay,
        "min_rate": c.min_rate,
        "gain_margin": c.gain_margin,
        "observer_radius": c.observer_radius,
        "predicted_latency": c.predicted_latency,
    })
}

pub fn check_loop_cmd(a: &CheckLoopArgs) -> Result<()> {
    let team = crate::inputs::team(&a.scenario)?;
    let flight = crate::inputs::flight(&a.scenario, a.flight.as_ref(), &team)?;
    let eq = equilibrium(&team, "--equilibrium", &a.equilibrium, a.cable_angle)?;
    let settings = a.design.settings(a.controller, &team, flight.as_ref())?;
    if a.plan {
        return along_plan(a, &team, &eq, &settings);
    }
    let c = {
        let _busy = crate::progress::busy("linearising the loop and searching its margins");
        check_loop(a.controller, &team, &eq, &settings, true)
            .with_context(|| format!("--controller {}", a.controller))?
    };
    if a.json {
        say!("{}", serde_json::to_string_pretty(&check_json(&c))?);
    } else {
        say!("{}: {c}", team.name());
    }
    if c.stable {
        Ok(())
    } else {
        Err(crate::RunFailed(format!(
            "the {} loop is unstable: spectral radius {:.6}",
            c.kind, c.spectral_radius
        ))
        .into())
    }
}

/// `--waypoints`: the loop frozen at the plan's knots; fails when any is unstable.
fn along_plan(
    a: &CheckLoopArgs,
    team: &slung::Team,
    eq: &slung::Equilibrium,
    settings: &slung::DesignSettings,
) -> Result<()> {
    if !(2..=10_000).contains(&a.knots) {
        anyhow::bail!("--knots: give 2 to 10000 knots, got {}", a.knots);
    }
    let (w, _) = crate::inputs::load_waypoints(team, a.waypoints.as_ref())?;
    let plan = slung::flatness::plan_flat(team, eq, &w, &slung::flatness::FlatSettings::default())
        .context("--waypoints: planning")?;
    let reference = slung::Reference::track(plan);
    let knots = {
        let _busy = crate::progress::busy("linearising the loop at the plan's knots");
        slung::loopcheck::check_plan(a.controller, team, &reference, settings, a.knots)
            .with_context(|| format!("--controller {}", a.controller))?
    };
    let worst = knots
        .iter()
        .max_by(|p, q| p.spectral_radius.total_cmp(&q.spectral_radius))
        .expect("at least two knots");
    let unstable = knots.iter().filter(|k| !k.stable).count();
    if a.json {
        let rows: Vec<_> = knots
            .iter()
            .map(|k| json!({"t": k.t, "spectral_radius": k.spectral_radius, "stable": k.stable, "frequency": k.mode.frequency}))
            .collect();
        say!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "controller": a.controller.name(),
                "knots": rows,
                "unstable_knots": unstable,
                "worst": {"t": worst.t, "spectral_radius": worst.spectral_radius},
            }))?
        );
    } else {
        say!(
            "{}: {} along the plan ({} s), frozen at {} knots: {} unstable; the worst at t = {:.3} s, spectral radius {:.6} ({})",
            team.name(),
            a.controller,
            slung::numfmt::Num(reference.trajectory().end() - reference.trajectory().start()),
            knots.len(),
            unstable,
            worst.t,
            worst.spectral_radius,
            if worst.stable { "stable" } else { "UNSTABLE" }
        );
    }
    if unstable == 0 {
        Ok(())
    } else {
        Err(crate::RunFailed(format!(
            "the {} loop is unstable at {unstable} of {} knots of the plan",
            a.controller,
            knots.len()
        ))
        .into())
    }
}
