//! Simulation: flight conditions, the trace, a Python callable as a controller, and
//! `simulate` (runs through `slung::run`).

use crate::{
    PyDiscreteLqr, PyEquilibrium, PyGeometric, PyLqr, PyNmpc, PyTeam, PyTimeVarying, interruptible, rows,
    value_error, vector,
};
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use slung::Team;
use slung::control::{Controller, Lqr, LqrController, TimeVaryingLqr, TvlqrController};
use std::sync::Mutex;

/// Flight conditions from a flight file's TOML text (MODEL.md "Flight conditions").
pub(crate) fn flight(team: &Team, text: Option<&str>) -> PyResult<Option<slung::flight::Flight>> {
    text.map(|t| {
        let spec = slung::model::FlightFile::parse(t).map_err(value_error)?;
        slung::flight::Flight::new(&spec, team).map_err(value_error)
    })
    .transpose()
}

/// A sampled run: times, states, inputs, tensions and the cable switches.
#[pyclass(name = "Trace", module = "slung", frozen)]
pub(crate) struct PyTrace {
    pub(crate) trace: slung::Trace,
    pub(crate) team: Team,
}

#[pymethods]
impl PyTrace {
    /// Sample times (s).
    #[getter]
    fn t<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.trace.times.clone().into_pyarray(py)
    }
    /// States, samples x state_len.
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        rows(py, &self.trace.states, self.trace.layout.state_len())
    }
    /// Applied (saturated) rotor thrusts, samples x input_len.
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        rows(py, &self.trace.inputs, self.trace.layout.input_len())
    }
    /// Cable tensions, samples x n.
    #[getter]
    fn tension<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        rows(py, &self.trace.tensions, self.trace.layout.n())
    }
    /// Every cable switch, in time order: `(t, cable, "taut" | "slack")`.
    #[getter]
    fn switches(&self) -> Vec<(f64, usize, &'static str)> {
        self.trace
            .switches
            .iter()
            .map(|s| {
                let to = match s.to {
                    slung::sim::CableState::Taut => "taut",
                    slung::sim::CableState::Slack => "slack",
                };
                (s.t, s.cable, to)
            })
            .collect()
    }
    /// The rotor commands given (samples x input_len) when the flight had motor lag
    /// (the thrusts `u` then lag them); empty otherwise.
    #[getter]
    fn commands<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        rows(py, &self.trace.commands, self.trace.layout.input_len())
    }
    /// The estimate the controller read at each sample (samples x state_len), when the
    /// run had sensors; empty otherwise.
    #[getter]
    fn estimate<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let e = self
            .trace
            .estimation
            .as_ref()
            .map_or(&[][..], |e| &e.estimates[..]);
        rows(py, e, self.trace.layout.state_len())
    }
    /// Three standard deviations of every error-state entry at each sample (samples x
    /// error_len, the attitude's as a rotation vector), when the run had sensors.
    #[getter]
    fn sigma3<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let e = self.trace.estimation.as_ref().map_or(&[][..], |e| &e.sigma3[..]);
        rows(py, e, self.trace.layout.error_len())
    }
    /// Each filter's NEES at each sample (samples x (n + 1): the quadrotors' with 15
    /// degrees of freedom, then the load's with 6), when the run had sensors.
    #[getter]
    fn nees<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let e = self.trace.estimation.as_ref().map_or(&[][..], |e| &e.nees[..]);
        rows(py, e, self.trace.layout.n() + 1)
    }
    /// The least clearance at each sample, when the run was given `env=`; empty
    /// otherwise.
    #[getter]
    fn clearance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        crate::world::clearance_array(py, &self.trace)
    }
    /// Each pair's first contact in `env=`: `(t, body, other)`, in time order.
    #[getter]
    fn contacts(&self) -> Vec<(f64, String, String)> {
        self.trace
            .contacts
            .iter()
            .map(|c| (c.t, c.body.to_string(), c.other.to_string()))
            .collect()
    }
    /// The tightest pair in `env=`: `(t, body, other, value)`, or None.
    #[getter]
    fn tightest(&self) -> Option<(f64, String, String, f64)> {
        self.trace.tightest.map(|t| {
            (
                t.t,
                t.clearance.body.to_string(),
                t.clearance.other.to_string(),
                t.clearance.value,
            )
        })
    }
    /// The faults that happened: `(t, what)`.
    #[getter]
    fn faults(&self) -> Vec<(f64, String)> {
        self.trace.faults.iter().map(|f| (f.t, f.what.clone())).collect()
    }
    /// The run's statistics: steps, derivative evaluations, wall time (s).
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let s = &self.trace.stats;
        d.set_item("steps", s.ode.steps)?;
        d.set_item("rejected_steps", s.ode.rejected)?;
        d.set_item("rhs_evaluations", s.ode.evals)?;
        d.set_item("wall_time", s.wall_time)?;
        d.set_item("saturated_fraction", s.saturated_fraction)?;
        Ok(d)
    }
    /// MODEL.md's trajectory CSV of the run, the bytes `slung simulate --out` writes.
    fn to_csv(&self) -> PyResult<String> {
        let mut bytes = Vec::new();
        self.trace.write_csv(&mut bytes).map_err(value_error)?;
        String::from_utf8(bytes).map_err(value_error)
    }
    /// Column names of `to_csv` (and of `to_pandas`).
    #[getter]
    fn columns(&self) -> Vec<String> {
        slung::io::trajectory_header(self.trace.layout)
    }
    /// The run as a pandas DataFrame with MODEL.md's column names (needs pandas).
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pd = py.import("pandas").map_err(|_| {
            pyo3::exceptions::PyImportError::new_err("Trace.to_pandas needs pandas: pip install pandas")
        })?;
        let lay = self.trace.layout;
        let columns = slung::io::trajectory_header(lay);
        let parts: [(&[f64], usize); 3] = [
            (&self.trace.states, lay.state_len()),
            (&self.trace.inputs, lay.input_len()),
            (&self.trace.tensions, lay.n()),
        ];
        let data = PyDict::new(py);
        data.set_item(&columns[0], self.trace.times.clone().into_pyarray(py))?;
        let mut name = columns[1..].iter();
        for (values, width) in parts {
            for j in 0..width {
                let column: Vec<f64> = values.iter().skip(j).step_by(width).copied().collect();
                data.set_item(name.next().expect("a name per column"), column.into_pyarray(py))?;
            }
        }
        pd.call_method1("DataFrame", (data,))
    }
    fn __len__(&self) -> usize {
        self.trace.len()
    }
}

/// A Python callable `u = k(t, x)` as a controller. An exception inside it stops the
/// run (the callback's thrusts become NaN, which the simulator refuses) and is raised
/// again afterwards.
pub(crate) struct Callback {
    pub(crate) f: Py<PyAny>,
    pub(crate) error: Mutex<Option<PyErr>>,
    pub(crate) len: usize,
}

impl Controller for Callback {
    fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        let got = Python::with_gil(|py| -> PyResult<Vec<f64>> {
            let xa = PyArray1::from_slice(py, x);
            let out = self.f.bind(py).call1((t, xa))?;
            vector(&out, "the controller's return value", Some(self.len))
        });
        match got {
            Ok(v) => u.copy_from_slice(&v),
            Err(e) => {
                let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
                if slot.is_none() {
                    *slot = Some(e);
                }
                u.fill(f64::NAN);
            }
        }
    }
    fn name(&self) -> String {
        "a Python callable".into()
    }
}

/// What `simulate` was given as its controller.
pub(crate) enum ControllerSpec {
    Dlqr(Box<slung::control::discrete::DiscreteLqr>),
    Geometric(Box<slung::Design>),
    Nmpc(Py<PyNmpc>),
    Lqr(Lqr),
    TimeVarying(TimeVaryingLqr),
    Hover(Vec<f64>),
    Callable(Py<PyAny>),
}

pub(crate) fn controller_spec(
    team: &Team,
    c: &Bound<'_, PyAny>,
    flight: Option<&slung::flight::Flight>,
) -> PyResult<ControllerSpec> {
    if let Ok(d) = c.downcast::<PyDiscreteLqr>() {
        return Ok(ControllerSpec::Dlqr(Box::new(d.get().d.clone())));
    }
    if let Ok(g) = c.downcast::<PyGeometric>() {
        return Ok(ControllerSpec::Geometric(Box::new(g.get().design(team, flight)?)));
    }
    if let Ok(l) = c.downcast::<PyLqr>() {
        return Ok(ControllerSpec::Lqr(l.get().lqr.clone()));
    }
    if let Ok(m) = c.downcast::<PyNmpc>() {
        return Ok(ControllerSpec::Nmpc(m.clone().unbind()));
    }
    if let Ok(l) = c.downcast::<PyTimeVarying>() {
        return Ok(ControllerSpec::TimeVarying(l.get().tv.clone()));
    }
    if let Ok(e) = c.downcast::<PyEquilibrium>() {
        let input = e.get().eq.input.clone();
        if input.len() != team.layout().input_len() {
            return Err(PyValueError::new_err("the equilibrium is of another team"));
        }
        return Ok(ControllerSpec::Hover(input));
    }
    if c.is_callable() {
        return Ok(ControllerSpec::Callable(c.clone().unbind()));
    }
    Err(PyValueError::new_err(
        "controller must be an Lqr, a TimeVaryingLqr, a DiscreteLqr, a Geometric, an Nmpc, an Equilibrium (its thrusts held) or a callable u = k(t, x)",
    ))
}

/// `flight` with the sensors of `sensors` (TOML text with a `[sensors]` table, replacing
/// `[flight.noise]`) and the estimator named `estimator`, as `slung simulate --sensors
/// --estimator`.
fn sensed(
    team: &Team,
    flight: Option<slung::flight::Flight>,
    sensors: Option<&str>,
    estimator: &str,
) -> PyResult<Option<slung::flight::Flight>> {
    let kind: slung::estimate::EstimatorKind =
        estimator.parse().map_err(|e: String| PyValueError::new_err(e))?;
    let mut flight = match sensors {
        None => flight,
        Some(text) => {
            let spec = slung::model::FlightFile::parse(text)
                .map_err(value_error)?
                .sensors
                .ok_or_else(|| {
                    PyValueError::new_err(
                        "sensors has no [sensors] table; an empty `[sensors]` takes MODEL.md's defaults",
                    )
                })?;
            let s = slung::estimate::Sensors::new(&spec, team.n()).map_err(value_error)?;
            let f = flight.ok_or_else(|| {
                PyValueError::new_err("sensors need flight conditions with a control rate: give flight=")
            })?;
            Some(f.with_sensors(s, team).map_err(value_error)?)
        }
    };
    match flight.as_mut() {
        Some(f) if f.sensors.is_some() => f.estimator = kind,
        _ if estimator != "default" => {
            return Err(PyValueError::new_err("estimator needs sensors: give sensors="));
        }
        _ => {}
    }
    Ok(flight)
}

/// Simulates the closed loop from `x0` at t = 0 for `t_final` s, sampled every
/// `sample_dt` s. `flight` is a flight file's TOML text (control rate, latency, noise,
/// motor lag, wind, faults: MODEL.md "Flight conditions"); `sensors` a `[sensors]`
/// table's (MODEL.md "Sensors and estimation": the controller then reads the
/// estimator's estimate, `Trace.estimate`) and `estimator` its name; `truth` is the team flown
/// when the controller was designed on another (same n and load kind). `integrator` is `"adaptive"` (Dormand-Prince at `rtol`, `atol`, every
/// cable switch located) or `"rk4"` (fixed step `dt`). The GIL is released except to
/// call a Python controller; Ctrl-C stops the run at its next sample
/// (`KeyboardInterrupt`).
#[pyfunction]
#[pyo3(signature = (team, controller, x0, t_final=10.0, sample_dt=0.01, integrator="adaptive", rtol=1e-8, atol=1e-8, dt=0.001, flight=None, truth=None, env=None, sensors=None, estimator="default"))]
pub(crate) fn simulate(
    py: Python<'_>,
    team: &PyTeam,
    controller: &Bound<'_, PyAny>,
    x0: &Bound<'_, PyAny>,
    t_final: f64,
    sample_dt: f64,
    integrator: &str,
    rtol: f64,
    atol: f64,
    dt: f64,
    flight: Option<&str>,
    truth: Option<&PyTeam>,
    env: Option<&crate::world::PyEnvironment>,
    sensors: Option<&str>,
    estimator: &str,
) -> PyResult<PyTrace> {
    let t = &team.team;
    let flown = match truth {
        Some(tr) if tr.team.layout() != t.layout() => {
            return Err(PyValueError::new_err(
                "truth must have the same number of quadrotors and the same kind of load as team",
            ));
        }
        Some(tr) => tr.team.clone(),
        None => t.clone(),
    };
    // As `slung simulate --truth`: a wrong model flies the flight loop (ideal conditions
    // unless given), which records the commands beside the thrusts.
    let conditions = sensed(&flown, self::flight(&flown, flight)?, sensors, estimator)?
        .or_else(|| truth.map(|_| slung::flight::Flight::default()));
    let x0 = vector(x0, "x0", Some(t.layout().state_len()))?;
    let integrator = match integrator {
        "adaptive" => slung::ode::Integrator::adaptive(rtol, atol),
        "rk4" => slung::ode::Integrator::Rk4 { dt },
        other => {
            return Err(PyValueError::new_err(format!(
                "integrator must be \"adaptive\" or \"rk4\", got {other:?}"
            )));
        }
    };
    let settings = slung::SimSettings {
        t_final,
        integrator,
        sample_dt,
    };
    let spec = controller_spec(t, controller, conditions.as_ref())?;
    let callback_error: Mutex<Option<PyErr>> = Mutex::new(None);
    if matches!(spec, ControllerSpec::Dlqr(_) | ControllerSpec::Nmpc(_))
        && conditions.as_ref().and_then(|f| f.control_rate).is_none()
    {
        return Err(PyValueError::new_err(
            "a DiscreteLqr or an Nmpc runs at a control rate: give flight conditions with `control_rate`",
        ));
    }
    let latency = conditions.as_ref().map_or(0.0, |f| f.latency);
    // The NMPC is designed for the flight it flies in; its step times go to its object.
    let nmpc = match &spec {
        ControllerSpec::Nmpc(m) => {
            let m = m.get();
            m.times.lock().unwrap_or_else(|p| p.into_inner()).clear();
            Some((m.design(t, conditions.as_ref())?, m.times.clone()))
        }
        _ => None,
    };
    let result = interruptible(py, || {
        let run = |c: &dyn Controller| slung::run(&flown, c, &x0, &settings, conditions.as_ref(), None);
        match spec {
            ControllerSpec::Dlqr(d) => run(&slung::control::discrete::DiscreteLqrController::new(
                &d, t, latency,
            )),
            ControllerSpec::Geometric(g) => run(g.build().as_ref()),
            ControllerSpec::Nmpc(_) => {
                let (design, times) = nmpc.expect("designed above");
                run(design.build_timed(Some(times)).as_ref())
            }
            ControllerSpec::Lqr(l) => run(&LqrController::new(&l, t)),
            ControllerSpec::TimeVarying(d) => run(&TvlqrController::new(&d, t)),
            ControllerSpec::Hover(thrusts) => run(&slung::HoverController { thrusts }),
            ControllerSpec::Callable(f) => {
                let c = Callback {
                    f,
                    error: Mutex::new(None),
                    len: t.layout().input_len(),
                };
                let r = run(&c);
                *callback_error.lock().unwrap_or_else(|p| p.into_inner()) =
                    c.error.into_inner().unwrap_or_else(|p| p.into_inner());
                r
            }
        }
    })?;
    if let Some(e) = callback_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    result
        .map(|mut trace| {
            if let Some(e) = env {
                trace.check_world(&flown, &e.env);
            }
            PyTrace {
                trace,
                team: flown.clone(),
            }
        })
        .map_err(value_error)
}
