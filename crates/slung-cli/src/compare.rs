//! `slung compare`: controllers of the registry (by default the paper's LQR, TVLQR for a
//! plan, and the geometric cascade) on the same seeded cases (perturbations, regions of attraction, a plan, and flight
//! conditions: a lab flight, latency, wind, a wrong load mass), one table and one plot,
//! each case with its success criterion.

use crate::paths::{OutDir, Spec};
use anyhow::{Context, Result, bail};
use slung::flatness::{FlatSettings, plan_flat};
use slung::flight::Flight;
use slung::pipeline::{Perturbation, Sizes, SweepSettings, SweepSummary};
use slung::{ControllerKind, Reference};
use slung_report::{Axes, Curve, write_curves};

#[derive(clap::Args)]
pub struct CompareArgs {
    /// Built-in scenario name or a scenario TOML file (a point load).
    #[arg(long, default_value = "paper3")]
    scenario: Spec,
    /// Runs per case and controller.
    #[arg(long, default_value_t = 100)]
    runs: usize,
    /// Seed (the same cases for every controller).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// The controllers compared, comma-separated names of the registry (each about the
    /// equilibrium, or tracking the plan in the plan case: LQR then means TVLQR).
    #[arg(long, value_delimiter = ',', value_parser = crate::inputs::controller_kind(), default_value = "lqr,geometric")]
    controllers: Vec<ControllerKind>,
    #[command(flatten)]
    design: crate::inputs::DesignArgs,
    /// Only these cases (comma-separated names, as in compare.csv; default: all).
    #[arg(long, value_delimiter = ',')]
    cases: Option<Vec<String>>,
    /// Fly the NMPC too on every case (as `--controllers ...,nmpc`). A controller that
    /// runs at a control rate flies at the case's, or 100 Hz where the case has none; the
    /// NMPC's rows give the median wall time per control step.
    #[arg(long)]
    nmpc: bool,
    /// Runs per case of the NMPC (each costs seconds of one core).
    #[arg(long, default_value_t = 20)]
    nmpc_runs: usize,
    /// Adds the case `flight`: the Fig. 4 catch (load raised 0.3 m) under this flight
    /// file's conditions (e.g. `scenarios/flight/outdoor.toml`), judged on the load
    /// within 2 cm for the last 2 s of 10 s, as the demo's outdoor catch.
    #[arg(long)]
    flight: Option<crate::paths::InFile>,
    #[command(flatten)]
    sensing: crate::inputs::SensorArgs,
    /// Directory for compare.csv and compare.png/svg.
    #[arg(long)]
    out: OutDir,
}

/// One case: its name, what it draws, and the flight it flies (if any). The default is
/// an ideal flight about the equilibrium, judged within 1 cm.
struct Case {
    name: &'static str,
    criterion: &'static str,
    perturbation: Perturbation,
    sizes: Sizes,
    tolerance: f64,
    flight: Option<Flight>,
    plan: bool,
    /// The true load's mass over the designed one (a wrong model), if not 1.
    mass_factor: Option<f64>,
    /// Judge coming to rest where the run ends (a steady push moves the rest point).
    settle_at_end: bool,
    /// How long the run must stay within the tolerance (s).
    hold: f64,
    /// Judge the load alone (a breeze moves the quadrotors of a controller whose
    /// integral acts on the load).
    load_only: bool,
}

impl Default for Case {
    fn default() -> Self {
        Self {
            name: "",
            criterion: "",
            perturbation: Perturbation::default(),
            sizes: Sizes::default(),
            tolerance: 0.01,
            flight: None,
            plan: false,
            mass_factor: None,
            settle_at_end: false,
            hold: SweepSettings::default().hold,
            load_only: false,
        }
    }
}

fn cases() -> Vec<Case> {
    let p = Perturbation::default();
    let lab = Flight {
        control_rate: Some(200.0),
        latency: 0.005,
        motor_time_constant: Some(0.02),
        noise: slung::flight::Noise::EXAMPLE,
        ..Flight::default()
    };
    let within = "load and every quadrotor within 1 cm of the reference for the last 1 s of 10 s";
    vec![
        Case {
            name: "fig4-catch",
            criterion: within,
            perturbation: Perturbation {
                slack_rise: 0.3,
                position: 0.1,
                attitude: 10f64.to_radians(),
                ..p
            },
            sizes: Sizes::Uniform,
            ..Case::default()
        },
        Case {
            name: "perturbed",
            criterion: within,
            perturbation: Perturbation {
                position: 0.2,
                velocity: 0.2,
                attitude: 15f64.to_radians(),
                rate: 0.5,
                load_offset: 0.2,
                ..p
            },
            sizes: Sizes::Uniform,
            ..Case::default()
        },
        Case {
            name: "load-offset-0.3m",
            criterion: within,
            perturbation: Perturbation {
                load_offset: 0.3,
                ..p
            },
            sizes: Sizes::Exact,
            ..Case::default()
        },
        Case {
            name: "attitude-135deg",
            criterion: within,
            perturbation: Perturbation {
                attitude: 135f64.to_radians(),
                ..p
            },
            sizes: Sizes::Exact,
            ..Case::default()
        },
        Case {
            name: "plan-5cm-off",
            criterion: "load and every quadrotor within 1 cm of the plan for the last 1 s (the plan ends at rest at 4 s; 10 s runs)",
            perturbation: Perturbation {
                load_offset: 0.05,
                ..p
            },
            sizes: Sizes::Exact,
            plan: true,
            ..Case::default()
        },
        Case {
            name: "lab-catch",
            criterion: "200 Hz, 5 ms latency, noise, 20 ms motors; load raised 0.3 m; load and every quadrotor within 2 cm for the last 1 s",
            perturbation: Perturbation { slack_rise: 0.3, ..p },
            sizes: Sizes::Uniform,
            tolerance: 0.02,
            flight: Some(lab),
            ..Case::default()
        },
        Case {
            name: "noise-200hz",
            criterion: "200 Hz, MODEL.md's example noise, no latency; load 0.1 m off; load and every quadrotor within 2 cm for the last 1 s",
            perturbation: Perturbation {
                load_offset: 0.1,
                ..p
            },
            sizes: Sizes::Exact,
            tolerance: 0.02,
            flight: Some(Flight {
                control_rate: Some(200.0),
                noise: slung::flight::Noise::EXAMPLE,
                ..Flight::default()
            }),
            ..Case::default()
        },
        Case {
            name: "latency-10ms",
            criterion: "100 Hz, 10 ms latency; load 0.1 m off; load and every quadrotor within 1 cm for the last 1 s",
            perturbation: Perturbation {
                load_offset: 0.1,
                ..p
            },
            sizes: Sizes::Exact,
            flight: Some(Flight {
                control_rate: Some(100.0),
                latency: 0.01,
                ..Flight::default()
            }),
            ..Case::default()
        },
        Case {
            name: "wind-3mps",
            criterion: "3 m/s steady wind, drag 0.02 / 0.015 N s^2/m^2; load 0.1 m off; comes to rest (within 1 cm of where it ends for the last 1 s)",
            perturbation: Perturbation {
                load_offset: 0.1,
                ..p
            },
            sizes: Sizes::Exact,
            flight: Some(Flight {
                wind: slung::flight::Wind {
                    mean: [3.0, 0.0, 0.0],
                    quadrotor_drag: 0.02,
                    load_drag: 0.015,
                    ..slung::flight::Wind::default()
                },
                ..Flight::default()
            }),
            settle_at_end: true,
            ..Case::default()
        },
        Case {
            name: "load-mass+30%",
            criterion: "the true load 30 % heavier than designed; load 0.3 m off; comes to rest (within 1 cm of where it ends for the last 1 s)",
            perturbation: Perturbation {
                load_offset: 0.3,
                ..p
            },
            sizes: Sizes::Exact,
            mass_factor: Some(1.3),
            settle_at_end: true,
            ..Case::default()
        },
    ]
}

pub fn compare_cmd(a: &CompareArgs) -> Result<()> {
    let team = crate::inputs::team(&a.scenario)?;
    if !(1..=slung::pipeline::MAX_RUNS).contains(&a.runs) {
        bail!("--runs: give 1 to {} runs per case", slung::pipeline::MAX_RUNS);
    }
    let eq = crate::inputs::equilibrium(&team, "the equilibrium", "solve", None)?;
    let hold = Reference::hold(&team, &eq)?;
    let (waypoints, _) = crate::inputs::load_waypoints(&team, None)?;
    let plan =
        Reference::track(plan_flat(&team, &eq, &waypoints, &FlatSettings::default()).context("planning")?);
    let mut kinds = a.controllers.clone();
    if a.nmpc && !kinds.contains(&ControllerKind::Nmpc) {
        kinds.push(ControllerKind::Nmpc);
    }
    a.design.check(&kinds)?;
    let dir = a.out.stage()?;
    if kinds.contains(&ControllerKind::Nmpc) && !(1..=slung::pipeline::MAX_RUNS).contains(&a.nmpc_runs) {
        bail!(
            "--nmpc-runs: give 1 to {} runs per case",
            slung::pipeline::MAX_RUNS
        );
    }
    let runs_of = |k: ControllerKind| {
        if k == ControllerKind::Nmpc {
            a.nmpc_runs
        } else {
            a.runs
        }
    };
    let mut csv = "case,controller,runs,successes,success_rate,median_settling_time,median_final_load_error,criterion,median_step_ms\n".to_string();
    let mut curves: Vec<Curve> = kinds
        .iter()
        .map(|&k| Curve {
            label: match k {
                ControllerKind::Lqr => "LQR (TVLQR for the plan)".to_string(),
                k if runs_of(k) != a.runs => format!("{k} ({} runs per case)", runs_of(k)),
                k => k.to_string(),
            },
            points: Vec::new(),
        })
        .collect();
    say!(
        "{} (n = {}): {} on the same seeded cases, {} runs each",
        team.name(),
        team.n(),
        kinds.iter().map(|k| k.name()).collect::<Vec<_>>().join(", "),
        a.runs
    );
    let mut all = cases();
    if let Some(f) = crate::inputs::sensed(
        crate::inputs::flight(&a.scenario, a.flight.as_ref(), &team)?,
        &a.sensing,
        &team,
    )? {
        all.push(Case {
            name: "flight",
            criterion: "the --flight file's conditions; load raised 0.3 m; the load within 2 cm for the last 2 s",
            perturbation: Perturbation {
                slack_rise: 0.3,
                ..Perturbation::default()
            },
            sizes: Sizes::Exact,
            tolerance: 0.02,
            hold: 2.0,
            load_only: true,
            flight: Some(f),
            ..Case::default()
        });
    }
    if let Some(names) = &a.cases
        && let Some(bad) = names.iter().find(|n| !all.iter().any(|c| c.name == n.as_str()))
    {
        let known: Vec<&str> = all.iter().map(|c| c.name).collect();
        bail!("--cases: no case {bad}; the cases are {}", known.join(", "));
    }
    for (k, case) in all.iter().enumerate() {
        if a.cases
            .as_ref()
            .is_some_and(|names| !names.iter().any(|n| n == case.name))
        {
            continue;
        }
        let settings = SweepSettings {
            runs: a.runs,
            seed: a.seed,
            perturbation: case.perturbation,
            sizes: case.sizes,
            tolerance: case.tolerance,
            flight: case.flight.clone(),
            settle_at_end: case.settle_at_end,
            hold: case.hold,
            load_only: case.load_only,
            ..SweepSettings::default()
        };
        let truth = match case.mass_factor {
            None => None,
            Some(k) => {
                let mut s = crate::inputs::scenario("--scenario", &a.scenario)?;
                s.load.mass *= k;
                Some(s.team()?)
            }
        };
        let mut line = format!("  {:18}", case.name);
        for (c, curve) in curves.iter_mut().enumerate() {
            let f = |v: f64| {
                if v.is_finite() {
                    slung::numfmt::Num(v).to_string()
                } else {
                    String::new()
                }
            };
            let kind = kinds[c];
            let mut flight = case.flight.clone();
            if kind.needs_control_rate() {
                flight
                    .get_or_insert_with(Flight::default)
                    .control_rate
                    .get_or_insert(100.0);
            }
            let settings = SweepSettings {
                runs: runs_of(kind),
                flight,
                ..settings.clone()
            };
            let reference = if case.plan { &plan } else { &hold };
            let design_settings = a.design.settings_of(kind, &team, settings.flight.as_ref())?;
            let design = crate::inputs::design(kind, &team, reference, &design_settings)?;
            if settings.flight.is_some() {
                crate::inputs::warn_if_unstable(
                    &format!("compare, case {}", case.name),
                    kind,
                    &team,
                    reference,
                    &design_settings,
                );
            }
            let label = kind.name();
            let runs: Vec<usize> = (0..settings.runs).collect();
            let (out, mut times) = crate::runs::run_sweep(
                truth.as_ref(),
                reference,
                &design,
                &settings,
                &runs,
                a.threads,
                &format!("{} {label}", case.name),
            )?;
            times.sort_by(f64::total_cmp);
            let step = (!times.is_empty()).then(|| 1e3 * times[times.len() / 2]);
            let s = SweepSummary::of(&out);
            csv.push_str(&format!(
                "{},{label},{},{},{},{},{},{},{}\n",
                case.name,
                s.runs,
                s.successes,
                s.rate(),
                f(s.settling[0]),
                f(s.final_error[0]),
                case.criterion.replace(',', ";"),
                step.map_or(String::new(), f)
            ));
            // Each controller a little to the side of the case, so that equal rates
            // stay apart.
            let dodge = 0.08 * (c as f64 - 0.5 * (kinds.len() as f64 - 1.0));
            curve.points.push((k as f64 + dodge, 100.0 * s.rate()));
            line.push_str(&format!("  {label} {:>5.1} %", 100.0 * s.rate()));
            if let Some(step) = step {
                line.push_str(&format!(" ({step:.1} ms/step)"));
            }
        }
        say!("{line}");
    }
    let path = dir.join("compare.csv");
    crate::paths::write_in_stage(&path, csv.as_bytes())?;
    let plot = write_curves(
        &dir,
        "compare",
        &Axes {
            title: format!("{}: success rate per case", team.name()),
            x: "case: 0 catch, 1 perturbed, 2 offset, 3 attitude, 4 plan, 5 lab, 6 noise, 7 latency, 8 wind, 9 mass, 10 --flight"
                .into(),
            y: "success rate (%)".into(),
            scale: slung_report::Scale::Linear,
            // Half a case either side of the cases run.
            x_range: {
                let xs = curves.iter().flat_map(|c| c.points.iter().map(|p| p.0.round()));
                let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
                Some((lo - 0.5, hi + 0.5))
            },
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
