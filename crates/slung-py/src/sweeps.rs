//! Monte Carlo sweeps from Python: one shard as a pure function of its settings (what a
//! Dask task runs), and the merge of shards, both the library's `SweepRecipe` and
//! `merge_sweep_csv`, so the CSV is `slung sweep`'s byte for byte.

use crate::value_error;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use slung::control::geometric::GeometricGains;
use slung::pipeline::{Perturbation, Sizes, SweepRecipe, SweepSettings};
use slung::{ControllerKind, Team};

/// The team of `scenario`: a built-in name, a TOML file's path, or TOML text (anything
/// with a newline), and the scenario's own `[flight]` table.
fn scenario(spec: &str) -> PyResult<(Team, Option<slung::model::FlightSpec>)> {
    let s = if spec.contains('\n') {
        slung::Scenario::parse(spec)
    } else {
        slung::Scenario::load(spec)
    }
    .map_err(value_error)?;
    let flight = s.flight.clone();
    Ok((s.team().map_err(value_error)?, flight))
}

/// Runs one shard `(k, n)` of a sweep (all runs when `shard` is None) and returns its
/// CSV: the bytes `slung sweep --out` writes with the same settings (angles in degrees,
/// as the CLI's flags; `flight` a flight file's TOML text, `truth` the scenario flown
/// (a name, path or TOML text), `gains` a `[geometric]` table's text). Runs use `threads`
/// worker threads (default: all cores); the result does not depend on it. A pure function
/// of its arguments: what a Dask task runs. With `replay` = I (and no `shard`) it flies run
/// I alone, exactly as the sweep flies it, and returns that run's `Trace` instead
/// (`slung.sweeps.replay`).
#[pyfunction]
#[pyo3(signature = (
    scenario="paper3", *, runs=100, seed=0, controller="lqr", equilibrium="solve",
    cable_angle=None, waypoints=None, position=0.0, velocity=0.0, attitude=0.0, rate=0.0,
    load_offset=0.0, slack_rise=0.0, load_attitude=0.0, attitude_tolerance=1.0, exact=false,
    t_final=10.0, tolerance=0.01, hold=1.0, flight=None, integral=None, load_only=false,
    settle_at_end=false, truth=None, gains=None, shard=None, threads=None, replay=None
))]
pub(crate) fn sweep_shard(
    py: Python<'_>,
    scenario: &str,
    runs: usize,
    seed: u64,
    controller: &str,
    equilibrium: &str,
    cable_angle: Option<f64>,
    waypoints: Option<&str>,
    position: f64,
    velocity: f64,
    attitude: f64,
    rate: f64,
    load_offset: f64,
    slack_rise: f64,
    load_attitude: f64,
    attitude_tolerance: f64,
    exact: bool,
    t_final: f64,
    tolerance: f64,
    hold: f64,
    flight: Option<&str>,
    integral: Option<f64>,
    load_only: bool,
    settle_at_end: bool,
    truth: Option<&str>,
    gains: Option<&str>,
    shard: Option<(usize, usize)>,
    threads: Option<usize>,
    replay: Option<usize>,
) -> PyResult<Py<PyAny>> {
    if replay.is_some() && shard.is_some() {
        return Err(PyValueError::new_err(
            "replay flies one run of the whole sweep: drop shard",
        ));
    }
    let (team, own_flight) = self::scenario(scenario)?;
    let truth = truth.map(|t| self::scenario(t).map(|(t, _)| t)).transpose()?;
    if let Some(t) = &truth
        && t.layout() != team.layout()
    {
        return Err(PyValueError::new_err(
            "truth must have the same number of quadrotors and the same kind of load as the scenario",
        ));
    }
    if controller != "geometric" && gains.is_some() {
        return Err(PyValueError::new_err("gains are for controller=\"geometric\""));
    }
    let controller: ControllerKind = controller.parse().map_err(value_error)?;
    let flight_spec = match flight {
        Some(text) => Some(slung::model::FlightFile::parse(text).map_err(value_error)?),
        None => own_flight,
    };
    let flight = flight_spec
        .map(|f| slung::flight::Flight::new(&f, &team))
        .transpose()
        .map_err(value_error)?;
    // Absent keys are the gains designed for the loop, as `slung sweep --gains` takes them.
    let gains = gains
        .map(|text| {
            match &flight {
                Some(f) => {
                    GeometricGains::parse_for_loop(text, f.control_rate, f.latency, f.motor_time_constant)
                }
                None => GeometricGains::parse(text),
            }
            .map_err(value_error)
        })
        .transpose()?;
    let waypoints = waypoints
        .map(|w| slung::flatness::Waypoints::parse(w, team.n()))
        .transpose()
        .map_err(value_error)?;
    let settings = SweepSettings {
        runs,
        seed,
        perturbation: Perturbation {
            position,
            velocity,
            attitude: attitude.to_radians(),
            rate,
            load_offset,
            slack_rise,
            load_attitude: load_attitude.to_radians(),
        },
        sizes: if exact { Sizes::Exact } else { Sizes::Uniform },
        sim: slung::SimSettings {
            t_final,
            ..SweepSettings::default().sim
        },
        tolerance,
        hold,
        attitude_tolerance: attitude_tolerance.to_radians(),
        flight,
        settle_at_end,
        load_only,
        environment: None,
    };
    settings.check(&team).map_err(value_error)?;
    let threads = match threads {
        Some(t) if !(1..=1024).contains(&t) => {
            return Err(PyValueError::new_err(format!(
                "threads must be from 1 to 1024, got {t}"
            )));
        }
        t => t,
    };
    let label = equilibrium.to_string();
    let out = crate::interruptible(py, move || -> Result<Shard, String> {
        if label != "formation"
            && let Some(a) = cable_angle
        {
            return Err(format!(
                "cable_angle={a} sets the closed-form formation's angle, but equilibrium is {label:?}: drop cable_angle, or use equilibrium=\"formation\""
            ));
        }
        let cable_angle = cable_angle.unwrap_or(30.0);
        let eq = match label.as_str() {
            "solve" => {
                slung::equilibrium::find_equilibrium(&team, &Default::default())
                    .map_err(|e| format!("equilibrium solve: {e}"))?
                    .equilibrium
            }
            "formation" => {
                if !(cable_angle.is_finite() && cable_angle > 0.0 && cable_angle < 90.0) {
                    return Err(format!(
                        "cable_angle must be between 0 and 90 degrees, got {cable_angle}"
                    ));
                }
                slung::symmetric_formation(&team, cable_angle.to_radians(), [0.0; 3], 0.0)
                    .map_err(|e| format!("equilibrium formation: {e}"))?
            }
            other => {
                return Err(format!(
                    "equilibrium must be \"solve\" or \"formation\", got {other:?}"
                ));
            }
        };
        let recipe = SweepRecipe {
            team: team.clone(),
            truth,
            equilibrium: eq,
            equilibrium_label: label.clone(),
            controller,
            waypoints,
            integral,
            gains,
            nmpc: None,
            settings,
            attitude_deg: attitude,
            load_attitude_deg: load_attitude,
            attitude_tolerance_deg: attitude_tolerance,
        };
        if let Some(run) = replay {
            let (trace, o) = recipe.replay(run).map_err(|e| e.to_string())?;
            let flown = recipe.truth.clone().unwrap_or(team);
            return match trace {
                Some(trace) => Ok(Shard::Run(Box::new((trace, flown)))),
                None => Err(format!(
                    "replay {run}: the simulation failed, so there is no trace: {}",
                    o.failure.as_deref().unwrap_or("no reason given")
                )),
            };
        }
        let pool = rayon_pool(threads)?;
        let (csv, _) = pool
            .install(|| recipe.run_csv(shard, None))
            .map_err(|e| e.to_string())?;
        Ok(Shard::Csv(csv))
    })?
    .map_err(value_error)?;
    Ok(match out {
        Shard::Csv(csv) => csv.into_pyobject(py)?.into_any().unbind(),
        Shard::Run(run) => {
            let (trace, team) = *run;
            Py::new(py, crate::simulate::PyTrace { trace, team })?.into_any()
        }
    })
}

/// What [`sweep_shard`] returns: the shard's CSV, or the trace of the run replayed (and
/// the team it flew).
enum Shard {
    Csv(String),
    Run(Box<(slung::Trace, Team)>),
}

/// A thread pool of `threads` workers (all cores when None).
fn rayon_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, String> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        b = b.num_threads(t);
    }
    b.build().map_err(|e| format!("thread pool: {e}"))
}

/// Merges the CSVs of every shard of one sweep into the CSV of the whole sweep, exactly
/// as `slung sweep merge` does (shards in any order; each once).
#[pyfunction]
pub(crate) fn merge_shards(parts: Vec<String>) -> PyResult<String> {
    slung::pipeline::merge_sweep_csv(&parts).map_err(value_error)
}

/// The run indices of shard `k` of `n` (1-based) of a sweep of `runs` runs.
#[pyfunction]
pub(crate) fn shard_runs(runs: usize, k: usize, n: usize) -> PyResult<Vec<usize>> {
    slung::pipeline::shard_runs(runs, k, n).map_err(value_error)
}

/// Writes `text` to `path` whole or not at all (`slung::io::write_whole`: a temporary
/// file beside it, renamed; a stream or device written into).
#[pyfunction]
pub(crate) fn write_whole(path: std::path::PathBuf, text: &str) -> PyResult<()> {
    slung::io::write_whole(&path, text.as_bytes())
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("writing {}: {e}", path.display())))
}
