//! `slung roa`: the success rate of seeded closed-loop runs against the size of a
//! perturbation or a plan's speed, as a table and a plot.

use crate::paths::{InFile, OutDir, Spec};
use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use slung::flatness::{FlatSettings, plan_flat};
use slung::flight::{Flight, Noise};
use slung::pipeline::{Sizes, SweepSettings, SweepSummary};
use slung::{ControllerKind, Design, Reference};
use slung_report::{Axes, Curve, write_curves};

/// Most levels of one table.
const MAX_LEVELS: usize = 1000;

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum RoaKind {
    /// LQR about the equilibrium; the load moved by LEVEL m in a random direction.
    LoadOffset,
    /// LQR about the equilibrium; every quadrotor turned LEVEL degrees about a random axis.
    Attitude,
    /// TVLQR tracking the flatness plan run LEVEL times faster, from a 5 cm load offset.
    PlanSpeed,
    /// The control rate (Hz) of the flight, from a --offset load offset.
    ControlRate,
    /// The latency (ms) of the flight (at its control rate, 100 Hz if it has none).
    Latency,
    /// The measurement noise, LEVEL times the flight's (or MODEL.md's example's).
    NoiseScale,
    /// A mean wind along x (m/s) with the flight's drag (or MODEL.md's example's).
    WindSpeed,
    /// The true load's mass off the designed one by LEVEL percent (--truth).
    LoadMassError,
}

impl RoaKind {
    fn is_condition(self) -> bool {
        !matches!(self, RoaKind::LoadOffset | RoaKind::Attitude | RoaKind::PlanSpeed)
    }
}

#[derive(clap::Args)]
pub struct RoaArgs {
    /// Built-in scenario name or a scenario TOML file.
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// What is varied.
    #[arg(long, value_enum)]
    kind: RoaKind,
    /// The levels (m, degrees or speed factors), comma-separated; defaults per kind.
    #[arg(long, value_delimiter = ',')]
    levels: Option<Vec<f64>>,
    /// Runs per level.
    #[arg(long, default_value_t = 40)]
    runs: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Flight conditions of every run (the base a condition kind varies).
    #[arg(long)]
    flight: Option<InFile>,
    #[command(flatten)]
    sensing: crate::inputs::SensorArgs,
    /// Fly the controllers designed on --scenario against this team (same n and load
    /// kind); `load-mass-error` makes its own.
    #[arg(long)]
    truth: Option<Spec>,
    /// The controller (any of the registry's; with plan-speed one that tracks: lqr, the
    /// default, tracks the plan by TVLQR).
    #[arg(long, value_parser = crate::inputs::controller_kind(), default_value = "lqr")]
    controller: ControllerKind,
    #[command(flatten)]
    design: crate::inputs::DesignArgs,
    /// Load offsets (m) the runs of a condition kind start from, comma-separated: one
    /// curve (and a block of rows) per offset.
    #[arg(long, value_delimiter = ',', default_value = "0.3")]
    offset: Vec<f64>,
    /// With --kind plan-speed and TVLQR: fly a plan that breaks the rotor or tilt limits
    /// too (the rotors clip at their limits) instead of counting it a failure unflown.
    #[arg(long)]
    fly_any_plan: bool,
    /// Directory for roa_<kind>.csv and its plot.
    #[arg(long)]
    out: OutDir,
}

pub fn roa_cmd(a: &RoaArgs) -> Result<()> {
    let team = crate::inputs::team(&a.scenario)?;
    let levels = a.levels.clone().unwrap_or_else(|| match a.kind {
        RoaKind::LoadOffset => (0..=12).map(|k| k as f64 / 10.0).collect(),
        RoaKind::Attitude => (0..=12).map(|k| 15.0 * k as f64).collect(),
        RoaKind::PlanSpeed => (0..=8).map(|k| 1.0 + k as f64 / 10.0).collect(),
        RoaKind::ControlRate => [
            40.0, 50.0, 60.0, 65.0, 70.0, 72.0, 74.0, 76.0, 80.0, 100.0, 150.0, 200.0,
        ]
        .to_vec(),
        RoaKind::Latency => (0..=10).map(|k| 2.0 * k as f64).collect(),
        RoaKind::NoiseScale => [0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0].to_vec(),
        RoaKind::WindSpeed => (0..=10).map(|k| k as f64).collect(),
        RoaKind::LoadMassError => (-5..=10).map(|k| 10.0 * k as f64).collect(),
    });
    if levels.is_empty() || levels.len() > MAX_LEVELS {
        bail!("--levels: give 1 to {MAX_LEVELS} levels, got {}", levels.len());
    }
    let (lo, hi, unit) = match a.kind {
        RoaKind::LoadOffset => (0.0, slung::limits::MAX_POSITION, "m"),
        RoaKind::Attitude => (0.0, 180.0, "degrees"),
        // A factor f runs the 4 s example in 4 / f s; the margins are sampled every 1 ms.
        RoaKind::PlanSpeed => (1e-3, 1e3, "x the example's speed"),
        RoaKind::ControlRate => (1.0, slung::flight::MAX_CONTROL_RATE, "Hz"),
        RoaKind::Latency => (0.0, 1e3 * slung::flight::MAX_LATENCY, "ms"),
        RoaKind::NoiseScale => (0.0, 1e4, "x the base noise"),
        RoaKind::WindSpeed => (0.0, 100.0, "m/s"),
        RoaKind::LoadMassError => (-99.0, 1e4, "%"),
    };
    if let Some(v) = levels.iter().find(|v| !(**v >= lo && **v <= hi)) {
        bail!(
            "--levels: {} is outside {} .. {} {unit} for --kind {:?}",
            slung::numfmt::Num(*v),
            slung::numfmt::Num(lo),
            slung::numfmt::Num(hi),
            a.kind
        );
    }
    if !(1..=slung::pipeline::MAX_RUNS).contains(&a.runs) {
        bail!("--runs: give 1 to {} runs per level", slung::pipeline::MAX_RUNS);
    }
    let eq = crate::inputs::equilibrium(&team, "the equilibrium", "solve", None)?;
    let dir = a.out.stage()?;
    let name = a
        .kind
        .to_possible_value()
        .map_or("roa".to_string(), |v| v.get_name().to_string());
    let mut csv = if a.kind.is_condition() {
        "level,offset,runs,successes,success_rate,median_settling_time,median_final_load_error,note\n"
    } else {
        "level,runs,successes,success_rate,median_settling_time,median_final_load_error,note\n"
    }
    .to_string();
    let mut curves = Vec::new();
    say!(
        "{} (n = {}): region of attraction, {name}, {} runs per level",
        team.name(),
        team.n(),
        a.runs
    );
    let base = crate::inputs::sensed(
        crate::inputs::flight(&a.scenario, a.flight.as_ref(), &team)?,
        &a.sensing,
        &team,
    )?;
    if !a.kind.is_condition()
        && a.controller.needs_control_rate()
        && base.as_ref().and_then(|f| f.control_rate).is_none()
    {
        bail!(
            "--controller {} needs a control rate: give --flight FILE with `control_rate` (scenarios/flight/lab.toml has 200 Hz)",
            a.controller
        );
    }
    if a.kind == RoaKind::PlanSpeed && !a.controller.tracks() {
        bail!(
            "--kind plan-speed tracks the plan: give a controller that tracks ({}; lqr, the default, by TVLQR)",
            ControllerKind::tracking_names()
        );
    }
    a.design.check(&[a.controller])?;
    let base_truth = crate::inputs::truth(a.truth.as_ref(), &team)?;
    if base_truth.is_some() && a.kind == RoaKind::LoadMassError {
        bail!("--truth: --kind load-mass-error makes its own true team from --scenario");
    }
    if let Some(bad) = a
        .offset
        .iter()
        .find(|o| !(o.is_finite() && **o >= 0.0 && **o <= slung::limits::MAX_POSITION))
    {
        bail!(
            "--offset must be load offsets from 0 to {} m, got {}",
            slung::numfmt::Num(slung::limits::MAX_POSITION),
            slung::numfmt::Num(*bad)
        );
    }
    if a.offset.is_empty() || a.offset.len() > 16 {
        bail!("--offset: give 1 to 16 offsets");
    }
    let passes: Vec<Option<f64>> = if a.kind.is_condition() {
        a.offset.iter().copied().map(Some).collect()
    } else {
        vec![None]
    };
    let held = Reference::hold(&team, &eq)?;
    // The chosen controller about `reference` under the level's flight.
    let design_for = |reference: &Reference, settings: &SweepSettings| -> Result<Design> {
        crate::inputs::design(
            a.controller,
            &team,
            reference,
            &a.design.settings(a.controller, &team, settings.flight.as_ref())?,
        )
    };
    for offset in passes {
        let mut curve = Vec::new();
        for &level in &levels {
            let mut settings = SweepSettings {
                runs: a.runs,
                seed: a.seed,
                sizes: Sizes::Exact,
                ..SweepSettings::default()
            };
            settings.flight = base.clone();
            let mut truth = base_truth.clone();
            let (reference, design, note) = match a.kind {
                RoaKind::LoadOffset | RoaKind::Attitude => {
                    if a.kind == RoaKind::LoadOffset {
                        settings.perturbation.load_offset = level;
                    } else {
                        settings.perturbation.attitude = level.to_radians();
                    }
                    let design = design_for(&held, &settings)?;
                    (held.clone(), design, String::new())
                }
                kind @ (RoaKind::ControlRate
                | RoaKind::Latency
                | RoaKind::NoiseScale
                | RoaKind::WindSpeed
                | RoaKind::LoadMassError) => {
                    settings.perturbation.load_offset = offset.unwrap_or(0.3);
                    let mut f = base.clone().unwrap_or_default();
                    if f.control_rate.is_none() && matches!(kind, RoaKind::Latency | RoaKind::NoiseScale) {
                        f.control_rate = Some(100.0);
                    }
                    match kind {
                        RoaKind::ControlRate => f.control_rate = Some(level),
                        RoaKind::Latency => f.latency = level / 1e3,
                        RoaKind::NoiseScale => {
                            let n = if f.noise == Noise::default() {
                                Noise::EXAMPLE
                            } else {
                                f.noise
                            };
                            f.noise = n.scaled(level);
                        }
                        RoaKind::WindSpeed => {
                            if f.wind.quadrotor_drag == 0.0 && f.wind.load_drag == 0.0 {
                                (f.wind.quadrotor_drag, f.wind.load_drag) = EXAMPLE_DRAG;
                            }
                            f.wind.mean = [level, 0.0, 0.0];
                        }
                        RoaKind::LoadMassError => {
                            let mut s = crate::inputs::scenario("--scenario", &a.scenario)?;
                            s.load.mass *= 1.0 + level / 100.0;
                            truth = Some(
                                s.team()
                                    .with_context(|| format!("the load mass at {level} % error"))?,
                            );
                        }
                        _ => {}
                    }
                    settings.flight = (f != Flight::default()).then_some(f);
                    // A steady wind or a wrong mass moves the rest point of a controller
                    // without integral action: judge coming to rest, report the offset.
                    settings.settle_at_end = matches!(kind, RoaKind::WindSpeed | RoaKind::LoadMassError);
                    let note = if kind == RoaKind::LoadMassError {
                        format!(
                            "true load mass {} kg",
                            slung::numfmt::Num(
                                truth.as_ref().map_or(f64::NAN, |t: &slung::Team| t.load().mass)
                            )
                        )
                    } else {
                        String::new()
                    };
                    let design = design_for(&held, &settings)?;
                    (held.clone(), design, note)
                }
                RoaKind::PlanSpeed => {
                    if level <= 0.0 {
                        bail!("plan-speed levels are speed factors above 0");
                    }
                    let (mut waypoints, _) = crate::inputs::load_waypoints(&team, None)?;
                    waypoints.times.iter_mut().for_each(|t| *t /= level);
                    settings.perturbation.load_offset = 0.05;
                    settings.sim.t_final = waypoints.times[waypoints.times.len() - 1] + 5.0;
                    let plan = match plan_flat(&team, &eq, &waypoints, &FlatSettings::default()) {
                        Ok(p) => p,
                        Err(e) => {
                            let why = format!("no plan: {e}");
                            record(&mut csv, &mut curve, level, offset, a.runs, 0, None, None, &why);
                            continue;
                        }
                    };
                    let broken = plan.margins().violations(&FlatSettings::default().limits);
                    let why = if broken.is_empty() {
                        String::new()
                    } else {
                        format!("plan breaks limits: {}", broken.join("; "))
                    };
                    // The NMPC tracks the plan whatever its margins (its QP keeps every
                    // rotor within [0, u_max] and the cables in their band); the others fly
                    // a plan that breaks a limit only with --fly-any-plan.
                    let nmpc = a.controller == ControllerKind::Nmpc;
                    if !why.is_empty() && !nmpc && !a.fly_any_plan {
                        record(&mut csv, &mut curve, level, offset, a.runs, 0, None, None, &why);
                        continue;
                    }
                    let reference = Reference::track(plan);
                    let design = design_for(&reference, &settings)?;
                    (reference, design, why)
                }
            };
            let runs: Vec<usize> = (0..a.runs).collect();
            let (out, _) = crate::runs::run_sweep(
                truth.as_ref(),
                &reference,
                &design,
                &settings,
                &runs,
                a.threads,
                &format!("level {level}"),
            )?;
            let s = SweepSummary::of(&out);
            record(
                &mut csv,
                &mut curve,
                level,
                offset,
                s.runs,
                s.successes,
                Some(s.settling[0]),
                Some(s.final_error[0]),
                &note,
            );
        }
        curves.push(Curve {
            label: match offset {
                Some(o) => format!("load offset {o} m, {} runs per level", a.runs),
                None => format!("{} runs per level", a.runs),
            },
            points: curve,
        });
    }
    let path = dir.join(format!("roa_{name}.csv"));
    crate::paths::write_in_stage(&path, csv.as_bytes())?;
    let x = match a.kind {
        RoaKind::LoadOffset => "load offset (m)",
        RoaKind::Attitude => "attitude error of every quadrotor (degrees)",
        RoaKind::PlanSpeed => "plan speed (x the 4 s example)",
        RoaKind::ControlRate => "control rate (Hz)",
        RoaKind::Latency => "latency (ms)",
        RoaKind::NoiseScale => "measurement noise (x the base)",
        RoaKind::WindSpeed => "mean wind (m/s)",
        RoaKind::LoadMassError => "true load mass off the design (%)",
    };
    let plot = write_curves(
        &dir,
        &format!("roa_{name}"),
        &Axes {
            title: format!(
                "{}: success rate against {name}{}",
                team.name(),
                match (a.controller, a.kind) {
                    (ControllerKind::Lqr, RoaKind::PlanSpeed) => " (TVLQR)".to_string(),
                    (ControllerKind::Lqr, _) => " (the paper's LQR)".to_string(),
                    (k, _) => format!(" ({k})"),
                }
            ),
            x: x.into(),
            y: "success rate (%)".into(),
            scale: slung_report::Scale::Linear,
            x_range: None,
        },
        &curves,
    )?;
    say!(
        "  table: {}\n  plot: {}",
        a.out.shown(&path).display(),
        a.out.shown(&plot.png).display()
    );
    Ok(())
}

/// MODEL.md's example drag: the base of `wind-speed` when the flight gives none.
const EXAMPLE_DRAG: (f64, f64) = (0.05, 0.1);

/// One level's row: into the CSV, the plot, and the terminal.
fn record(
    csv: &mut String,
    curve: &mut Vec<(f64, f64)>,
    level: f64,
    offset: Option<f64>,
    runs: usize,
    successes: usize,
    settle: Option<f64>,
    error: Option<f64>,
    note: &str,
) {
    let rate = successes as f64 / runs.max(1) as f64;
    // An empty cell where there is nothing to report (no run succeeded: no median).
    let f = |v: Option<f64>| {
        v.filter(|v| v.is_finite())
            .map_or(String::new(), |v| slung::numfmt::Num(v).to_string())
    };
    let at = offset.map_or(String::new(), |o| format!("{o},"));
    csv.push_str(&format!(
        "{level},{at}{runs},{successes},{rate},{},{},{}\n",
        f(settle),
        f(error),
        note.replace(',', ";")
    ));
    curve.push((level, 100.0 * rate));
    say!(
        "  level {level:>6}{}: {successes:>4} / {runs} ({:5.1} %){}",
        offset.map_or(String::new(), |o| format!(" (offset {o} m)")),
        100.0 * rate,
        if note.is_empty() {
            String::new()
        } else {
            format!("  {note}")
        }
    );
}
