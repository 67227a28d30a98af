//! Flatness plans and direct collocation from Python.

use crate::{PyEquilibrium, PyTeam, rows, solver_error, value_error};
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use slung::flatness::rigid::TensionBand;
use slung::flatness::{Extreme, FlatPlan, FlatSettings, Limits, TensionMode, Waypoints, plan_flat};
use slung::trajectory::Trajectory;
use slung::trajopt::{Cost, DircolSettings, DircolSolution, Duration, Guess};

/// Samples of a trajectory every `dt` from start to end (the end included) as a dict of
/// arrays `t`, `x` (samples x state_len), `u` (samples x input_len).
fn sample<'py, T: Trajectory>(py: Python<'py>, traj: &T, dt: f64) -> PyResult<Bound<'py, PyDict>> {
    let (start, end) = (traj.start(), traj.end());
    if !(dt.is_finite() && dt > 0.0) {
        return Err(PyValueError::new_err(format!(
            "dt must be positive and finite, got {dt}"
        )));
    }
    slung::limits::check(
        "sampling the trajectory",
        slung::limits::count(end - start, dt),
        slung::limits::MAX_SAMPLES,
        "samples",
    )
    .map_err(value_error)?;
    let times = slung::trajectory::sample_times(start, end, dt);
    let lay = traj.layout();
    let (d, m) = (lay.state_len(), lay.input_len());
    let (mut xs, mut us) = (vec![0.0; times.len() * d], vec![0.0; times.len() * m]);
    for (k, t) in times.iter().enumerate() {
        traj.state_input(*t, &mut xs[k * d..(k + 1) * d], &mut us[k * m..(k + 1) * m]);
    }
    let out = PyDict::new(py);
    out.set_item("t", times.into_pyarray(py))?;
    out.set_item("x", rows(py, &xs, d))?;
    out.set_item("u", rows(py, &us, m))?;
    Ok(out)
}

/// A flatness plan: every state and rotor thrust from the load's path (and a rigid
/// load's attitude), exact to rounding while the cables are taut.
#[pyclass(name = "Plan", module = "slung", frozen)]
pub(crate) struct PyPlan {
    pub(crate) plan: FlatPlan,
    pub(crate) violations: Vec<String>,
    /// The environment it was checked against, with the margin, and its tightest pair.
    pub(crate) world: Option<(slung::world::Environment, f64, Option<slung::world::Tightest>)>,
}

fn extreme<'py>(py: Python<'py>, e: &Extreme) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("value", e.value)?;
    d.set_item("t", e.t)?;
    d.set_item("index", e.index)?;
    d.set_item("other", e.other)?;
    Ok(d)
}

#[pymethods]
impl PyPlan {
    #[getter]
    fn start(&self) -> f64 {
        self.plan.start()
    }
    #[getter]
    fn end(&self) -> f64 {
        self.plan.end()
    }
    /// The state at `t` (s).
    fn state<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.plan
            .point(t)
            .map(|p| p.state.into_pyarray(py))
            .map_err(value_error)
    }
    /// The rotor thrusts at `t` (s).
    fn input<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.plan
            .point(t)
            .map(|p| p.input.into_pyarray(py))
            .map_err(value_error)
    }
    /// Samples every `dt` s: a dict of arrays `t`, `x`, `u`.
    #[pyo3(signature = (dt=0.01))]
    fn sample<'py>(&self, py: Python<'py>, dt: f64) -> PyResult<Bound<'py, PyDict>> {
        sample(py, &self.plan, dt)
    }
    /// The margins sampled every 1 ms: each extreme a dict `value, t, index, other`.
    #[getter]
    fn margins<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = self.plan.margins();
        let d = PyDict::new(py);
        d.set_item("samples", m.samples)?;
        d.set_item("min_tension", extreme(py, &m.min_tension)?)?;
        d.set_item("max_rotor", extreme(py, &m.max_rotor)?)?;
        d.set_item("min_rotor", extreme(py, &m.min_rotor)?)?;
        d.set_item("max_tilt", extreme(py, &m.max_tilt)?)?;
        d.set_item("min_separation", extreme(py, &m.min_separation)?)?;
        d.set_item("max_load_tilt", extreme(py, &m.max_load_tilt)?)?;
        d.set_item("load_attitude_error", m.load_attitude_error)?;
        d.set_item("max_residual", m.max_residual)?;
        Ok(d)
    }
    /// The limits the plan breaks, as sentences (empty: none).
    #[getter]
    fn violations(&self) -> Vec<String> {
        self.violations.clone()
    }
    /// With `env`: the tightest pair over the margins' samples, a dict `value, t, body,
    /// other, margin` (None without `env`, or with nothing to check).
    #[getter]
    fn tightest<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some((_, margin, Some(t))) = &self.world else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("value", t.clearance.value)?;
        d.set_item("t", t.t)?;
        d.set_item("body", t.clearance.body.to_string())?;
        d.set_item("other", t.clearance.other.to_string())?;
        d.set_item("margin", *margin)?;
        Ok(Some(d))
    }
    /// MODEL.md's trajectory CSV sampled every `dt` (the bytes `slung plan --out` writes;
    /// with `env`, a `clearance` column).
    #[pyo3(signature = (dt=0.01))]
    fn to_csv(&self, dt: f64) -> PyResult<String> {
        let mut bytes = Vec::new();
        let env = self.world.as_ref().map(|w| &w.0);
        self.plan.write_csv_in(&mut bytes, dt, env).map_err(value_error)?;
        String::from_utf8(bytes).map_err(value_error)
    }
}

/// Waypoints from TOML text or a list of dicts (MODEL.md's keys: `t`, `load`, and
/// optionally `yaw`, `tensions`, `load_attitude`, `cable_forces`).
fn waypoints(py: Python<'_>, team: &slung::Team, w: &Bound<'_, PyAny>) -> PyResult<Waypoints> {
    if let Ok(text) = w.extract::<String>() {
        return Waypoints::parse(&text, team.n()).map_err(value_error);
    }
    let json: String = py.import("json")?.call_method1("dumps", (w,))?.extract()?;
    let file: slung::io::WaypointFile = serde_json::from_str(&format!("{{\"waypoint\": {json}}}"))
        .map_err(|e| PyValueError::new_err(format!("waypoints: {e}")))?;
    Waypoints::from_file(&file, team.n()).map_err(value_error)
}

/// A flatness plan through `waypoints` (TOML text or a list of dicts). `equilibrium`
/// gives the tensions and yaws (default: the equilibrium program's); `tensions` is
/// `"share"`, `"hold"`, `"waypoints"` or `"band"` (rigid loads, with `band=(min, max)`).
/// Limits judge the margins (angles in rad; `max_tilt` 60 degrees and `max_load_tilt` 90
/// by default); `violations` lists what breaks them. With `env` (an Environment) every
/// clearance is checked at the margins' samples against `margin` (m) as `slung plan --env`
/// does: `tightest` names the tightest pair, and one below the margin is a violation.
#[pyfunction]
#[pyo3(signature = (team, waypoints, equilibrium=None, tensions="share", band=None, band_smoothing=0.05, min_tension=0.0, max_tilt=None, min_separation=0.5, max_load_tilt=None, env=None, margin=0.0))]
pub(crate) fn plan(
    py: Python<'_>,
    team: &PyTeam,
    waypoints: &Bound<'_, PyAny>,
    equilibrium: Option<&PyEquilibrium>,
    tensions: &str,
    band: Option<(f64, f64)>,
    band_smoothing: f64,
    min_tension: f64,
    max_tilt: Option<f64>,
    min_separation: f64,
    max_load_tilt: Option<f64>,
    env: Option<&crate::world::PyEnvironment>,
    margin: f64,
) -> PyResult<PyPlan> {
    crate::world::check_margin(env, margin)?;
    let defaults = Limits::default();
    let max_tilt = max_tilt.unwrap_or(defaults.max_tilt);
    let max_load_tilt = max_load_tilt.unwrap_or(defaults.max_load_tilt);
    let t = &team.team;
    let w = self::waypoints(py, t, waypoints)?;
    let mode = match (tensions, band) {
        ("share", None) => TensionMode::Share,
        ("hold", None) => TensionMode::Hold,
        ("waypoints", None) => TensionMode::Waypoints,
        ("band", Some((min, max))) => TensionMode::Band(TensionBand {
            min,
            max,
            smoothing: band_smoothing,
        }),
        ("band", None) => {
            return Err(PyValueError::new_err(
                "tensions=\"band\" needs band=(min, max) in N",
            ));
        }
        (_, Some(_)) => return Err(PyValueError::new_err("band=(min, max) needs tensions=\"band\"")),
        (other, None) => {
            return Err(PyValueError::new_err(format!(
                "tensions must be \"share\", \"hold\", \"waypoints\" or \"band\", got {other:?}"
            )));
        }
    };
    let settings = FlatSettings {
        tensions: mode,
        limits: Limits {
            min_tension,
            max_tilt,
            min_separation,
            max_load_tilt,
        },
        ..FlatSettings::default()
    };
    let given = equilibrium.map(|e| e.eq.clone());
    let result = crate::interruptible(py, || -> Result<FlatPlan, String> {
        let eq = match given {
            Some(e) => e,
            None => {
                slung::equilibrium::find_equilibrium(t, &Default::default())
                    .map_err(|e| e.to_string())?
                    .equilibrium
            }
        };
        plan_flat(t, &eq, &w, &settings).map_err(|e| e.to_string())
    })?;
    let plan = result.map_err(value_error)?;
    let mut violations = plan.margins().violations(&settings.limits);
    let world = match env {
        Some(e) => {
            let tightest = plan.tightest(&e.env, settings.sample_dt).map_err(value_error)?;
            if tightest.is_some_and(|t| t.clearance.value < margin) {
                violations.push(slung::world::margin_line(tightest.as_ref(), margin));
            }
            Some((e.env.clone(), margin, tightest))
        }
        None => None,
    };
    Ok(PyPlan {
        plan,
        violations,
        world,
    })
}

/// A direct-collocation solution: the knots as a trajectory, its quality on the spline.
#[pyclass(name = "DircolSolution", module = "slung", frozen)]
pub(crate) struct PyDircol {
    pub(crate) solution: DircolSolution,
}

#[pymethods]
impl PyDircol {
    #[getter]
    fn status(&self) -> String {
        format!("{:?}", self.solution.info.status)
    }
    #[getter]
    fn iterations(&self) -> usize {
        self.solution.info.iterations
    }
    #[getter]
    fn cost(&self) -> f64 {
        self.solution.cost
    }
    #[getter]
    fn attempts(&self) -> usize {
        self.solution.attempts
    }
    #[getter]
    fn wall_time(&self) -> f64 {
        self.solution.wall_time
    }
    /// The spline's quality: dynamics mismatch (max, RMS), smallest tension, slack.
    #[getter]
    fn quality<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let q = &self.solution.quality;
        let d = PyDict::new(py);
        d.set_item("max_defect", q.max_defect)?;
        d.set_item("rms_defect", q.rms_defect)?;
        d.set_item("min_tension", q.min_tension)?;
        d.set_item("slack", q.slack)?;
        d.set_item("quaternion_error", q.quaternion_error)?;
        Ok(d)
    }
    /// The knot times (s).
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.solution.trajectory.times.clone().into_pyarray(py)
    }
    /// The knot states (knots x state_len).
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let d = self.solution.trajectory.layout().state_len();
        rows(py, &self.solution.trajectory.states, d)
    }
    /// The knot inputs (knots x input_len).
    #[getter]
    fn inputs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let m = self.solution.trajectory.layout().input_len();
        rows(py, &self.solution.trajectory.inputs, m)
    }
    /// The spline sampled every `dt` s: a dict of arrays `t`, `x`, `u`.
    #[pyo3(signature = (dt=0.01))]
    fn sample<'py>(&self, py: Python<'py>, dt: f64) -> PyResult<Bound<'py, PyDict>> {
        sample(py, &self.solution.trajectory, dt)
    }
}

/// Direct collocation (Hermite-Simpson) from `start` to `goal` (Equilibrium objects).
/// `cost` is `"none"`, `"effort"` or `"hover"`; `taut` keeps every cable `taut_margin`
/// past its rest length; `guess` is `"paper"` (default) or `"flatness"`, perturbed by
/// `seed`; `via` (a list of Equilibrium, rest states on the way, as `rest_formation` makes
/// them) is the guess through them instead (as `slung dircol --via`). With `env` (an
/// Environment) every quadrotor, the load (a rigid load's box) and every cable are kept
/// `margin` m clear of its obstacles at every knot and midpoint (as `slung dircol --env`,
/// which adds 3 cm for the spline between them). Raises `SolverError` (with the
/// solution's figures in `diagnostics`) when the solver does not converge.
#[pyfunction]
#[pyo3(signature = (team, start, goal, knots=21, duration=3.0, cost="effort", taut=true, taut_margin=0.002, min_spacing=None, guess=None, seed=None, env=None, margin=0.0, via=None))]
pub(crate) fn dircol(
    py: Python<'_>,
    team: &PyTeam,
    start: &PyEquilibrium,
    goal: &PyEquilibrium,
    knots: usize,
    duration: f64,
    cost: &str,
    taut: bool,
    taut_margin: f64,
    min_spacing: Option<f64>,
    guess: Option<&str>,
    seed: Option<u64>,
    env: Option<&crate::world::PyEnvironment>,
    margin: f64,
    via: Option<Vec<PyRef<'_, PyEquilibrium>>>,
) -> PyResult<PyDircol> {
    crate::world::check_margin(env, margin)?;
    let cost = match cost {
        "none" => Cost::none(),
        "effort" => Cost::effort(),
        "hover" => Cost::hover(),
        other => {
            return Err(PyValueError::new_err(format!(
                "cost must be \"none\", \"effort\" or \"hover\", got {other:?}"
            )));
        }
    };
    let guess = match (guess, via) {
        (None, Some(via)) => Guess::Through {
            via: via.iter().map(|e| e.eq.clone()).collect(),
            seed,
        },
        (Some(_), Some(_)) => {
            return Err(PyValueError::new_err(
                "via= is the guess (through those rest states): drop guess=",
            ));
        }
        (None | Some("paper"), None) => Guess::Paper { seed },
        (Some("flatness"), None) => Guess::Flatness { seed },
        (Some(other), None) => {
            return Err(PyValueError::new_err(format!(
                "guess must be \"paper\" or \"flatness\", got {other:?}"
            )));
        }
    };
    let settings = DircolSettings {
        knots,
        duration: Duration::Fixed(duration),
        cost,
        taut_margin: taut.then_some(taut_margin),
        min_spacing,
        clearance: env.map(|e| slung::world::ClearanceRows::new(std::sync::Arc::new(e.env.clone()), margin)),
        ..DircolSettings::default()
    };
    let t = &team.team;
    let (s, g) = (&start.eq, &goal.eq);
    let solution = crate::interruptible(py, || slung::trajopt::dircol(t, s, g, &settings, &guess, None))?
        .map_err(value_error)?;
    if !solution.info.status.converged() {
        let d = PyDict::new(py);
        d.set_item("iterations", solution.info.iterations)?;
        d.set_item("constraint_violation", solution.info.constraint_violation)?;
        d.set_item("attempts", solution.attempts)?;
        d.set_item("max_defect", solution.quality.max_defect)?;
        let status = format!("{:?}", solution.info.status);
        return Err(solver_error(
            py,
            format!(
                "direct collocation did not converge ({status} after {} iterations, {} attempt(s), constraint violation {:.3e})",
                solution.info.iterations, solution.attempts, solution.info.constraint_violation
            ),
            status,
            d,
        ));
    }
    Ok(PyDircol { solution })
}

/// `start` turned by `yaw` (rad) about the vertical through its load and moved by
/// `offset` (m): a goal for `dircol`.
#[pyfunction]
#[pyo3(signature = (team, start, offset, yaw=0.0))]
pub(crate) fn moved(
    team: &PyTeam,
    start: &PyEquilibrium,
    offset: [f64; 3],
    yaw: f64,
) -> PyResult<PyEquilibrium> {
    if start.eq.state.len() != team.team.layout().state_len() {
        return Err(PyValueError::new_err("the equilibrium is of another team"));
    }
    Ok(PyEquilibrium {
        eq: slung::trajopt::moved(&team.team, &start.eq, offset, yaw),
    })
}

/// The planner's settings and the tracking controller of `plan_task` and `bench_task`.
fn task_settings(
    seed: u64,
    max_samples: usize,
    speed: f64,
    duration: Option<f64>,
    track: bool,
    controller: Option<&str>,
) -> PyResult<(slung::planner::PlanSettings, Option<slung::ControllerKind>)> {
    let mut settings = slung::planner::PlanSettings::default();
    settings.search.seed = seed;
    settings.search.max_samples = max_samples;
    settings.speed = speed;
    settings.duration = duration;
    settings.validate().map_err(value_error)?;
    let tracker = match (track, controller) {
        (false, Some(_)) => {
            return Err(PyValueError::new_err(
                "controller picks the controller that flies the plan: give track=True too",
            ));
        }
        (false, None) => None,
        (true, c) => Some(
            c.map_or(Ok(slung::ControllerKind::Tvlqr), str::parse)
                .map_err(value_error)?,
        ),
    };
    Ok((settings, tracker))
}

/// Plans a task file (MODEL.md "Obstacles, clearance and tasks") from its start to a rest
/// at its goal through its world, as `slung plan --task FILE`: a seeded search over the
/// load's position and the formation, then a flatness plan through the path (or direct
/// collocation when no flatness plan holds). With `track`, a solved plan is flown in the
/// hybrid simulator by `controller` (default `"tvlqr"`; any of the registry's that track).
/// Returns `(plan, summary)`: the plan (a `Plan` or a
/// `DircolSolution`) and a dict (`solved`, `failure`, `stage`, `duration`,
/// `search_time`, `local_time`, `least_clearance`, `tightest`, `min_rotor_thrust`,
/// `rotor_headroom`, `min_tension`, `energy`, `samples`, and with `track`
/// `controller`, `tracking_rms`, `goal_error`, `contacts`). Raises `ValueError` when no
/// path is found (the message names the blocked passage) or a setting is out of range.
#[pyfunction]
#[pyo3(signature = (task, seed=1, max_samples=100_000, speed=1.0, duration=None, track=false, controller=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn plan_task<'py>(
    py: Python<'py>,
    task: &str,
    seed: u64,
    max_samples: usize,
    speed: f64,
    duration: Option<f64>,
    track: bool,
    controller: Option<&str>,
) -> PyResult<(PyObject, Bound<'py, PyDict>)> {
    let (settings, tracker) = task_settings(seed, max_samples, speed, duration, track, controller)?;
    let task = slung::world::Task::open(task).map_err(value_error)?;
    let run = crate::interruptible(py, || slung::pipeline::run_task(&task, &settings, tracker, None))?
        .map_err(value_error)?;
    let s = &run.plan.summary;
    let d = PyDict::new(py);
    d.set_item("solved", run.solved())?;
    d.set_item("failure", run.failure())?;
    d.set_item("stage", run.plan.local.stage())?;
    d.set_item("duration", s.duration)?;
    d.set_item("search_time", s.search_time)?;
    d.set_item("local_time", s.local_time)?;
    d.set_item("least_clearance", s.tightest.map(|t| t.clearance.value))?;
    d.set_item("tightest", s.tightest.map(|t| t.to_string()))?;
    d.set_item("min_rotor_thrust", s.rotor_margins[0])?;
    d.set_item("rotor_headroom", s.rotor_margins[1])?;
    d.set_item("min_tension", s.min_tension)?;
    d.set_item("energy", s.energy)?;
    d.set_item("samples", run.plan.path.samples)?;
    if let Some(f) = &run.flight {
        d.set_item("controller", f.controller.name())?;
        d.set_item("tracking_rms", f.rms_load_error)?;
        d.set_item("goal_error", f.goal_error)?;
        d.set_item(
            "contacts",
            f.trace.contacts.iter().map(|c| c.to_string()).collect::<Vec<_>>(),
        )?;
    }
    let world = (!task.environment.is_empty()).then(|| (task.environment.clone(), task.margin, s.tightest));
    let plan = match run.plan.local {
        slung::planner::LocalPlan::Flat(p) => Py::new(
            py,
            PyPlan {
                plan: *p,
                violations: Vec::new(),
                world,
            },
        )?
        .into_any(),
        slung::planner::LocalPlan::Collocation(c) => Py::new(py, PyDircol { solution: *c })?.into_any(),
    };
    Ok((plan, d))
}

/// One task of the benchmark, as `slung bench-tasks` plans it: the task file planned (and
/// flown with `track`) with these settings, returned as its row of the benchmark table
/// (`TASK_TABLE_HEADER`'s columns; a task that cannot be planned has its error as the
/// failure). Pure in its arguments but for the two time columns, so a Dask cluster runs
/// one a future (`slung.distributed.bench_tasks`).
#[pyfunction]
#[pyo3(signature = (task, seed=1, max_samples=100_000, speed=1.0, duration=None, track=false, controller=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn bench_task(
    py: Python<'_>,
    task: &str,
    seed: u64,
    max_samples: usize,
    speed: f64,
    duration: Option<f64>,
    track: bool,
    controller: Option<&str>,
) -> PyResult<String> {
    let (settings, tracker) = task_settings(seed, max_samples, speed, duration, track, controller)?;
    let path = std::path::Path::new(task);
    let parsed = slung::world::Task::open(path).map_err(value_error)?;
    let run = crate::interruptible(py, || {
        slung::pipeline::run_task(&parsed, &settings, tracker, None)
    })?;
    Ok(slung::pipeline::task_row(
        &slung::pipeline::task_name(path),
        parsed.team.n(),
        &run,
    ))
}
