//! Python bindings of slung (`crates/slung-py/README.md`). A thin layer: conversions
//! between numpy arrays and the library's slices, Python exceptions for the library's
//! errors, and the GIL (released in every long call, which checks for Ctrl-C). Every
//! algorithm is the Rust library's.

use faer::Mat;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyIndexError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySlice};
use slung::control::{Controller, Lqr, LqrController, LqrWeights, TimeVaryingLqr, TvlqrController};
use slung::flatness::FlatPlan;
use slung::{Equilibrium, Team};
use std::sync::Mutex;

mod plans;
mod sweeps;

create_exception!(
    _slung,
    SolverError,
    PyRuntimeError,
    "A solver stopped without an answer: `.status` names how, `.diagnostics` (a dict) says how far it got."
);

/// A `ValueError` carrying the library's message (which names the field and the fix).
pub(crate) fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A [`SolverError`] with `status` and `diagnostics` set.
pub(crate) fn solver_error(
    py: Python<'_>,
    message: String,
    status: String,
    diagnostics: Bound<'_, PyDict>,
) -> PyErr {
    let err = SolverError::new_err(message);
    let value = err.value(py);
    // Setting attributes on a fresh exception instance cannot fail.
    let _ = value.setattr("status", status);
    let _ = value.setattr("diagnostics", diagnostics);
    err
}

/// Runs `work` on a helper thread with the GIL released, looking for Ctrl-C every 10 ms
/// on this one. On a signal it asks the library to stop ([`slung::limits::interrupt`]:
/// solvers, sweeps and simulations return at their next check), waits for the helper
/// and raises the signal's exception (`KeyboardInterrupt`), whatever the helper returned.
pub(crate) fn interruptible<T: Send>(py: Python<'_>, work: impl FnOnce() -> T + Send) -> PyResult<T> {
    use std::sync::Condvar;
    use std::time::Duration;
    slung::limits::clear_interrupt();
    let done = (Mutex::new(false), Condvar::new());
    std::thread::scope(|scope| {
        let handle = scope.spawn(|| {
            let result = work();
            *done.0.lock().unwrap_or_else(|p| p.into_inner()) = true;
            done.1.notify_all();
            result
        });
        loop {
            let finished = py.allow_threads(|| {
                let guard = done.0.lock().unwrap_or_else(|p| p.into_inner());
                let (guard, _) = done
                    .1
                    .wait_timeout_while(guard, Duration::from_millis(10), |d| !*d)
                    .unwrap_or_else(|p| p.into_inner());
                *guard
            });
            if finished || handle.is_finished() {
                break;
            }
            if let Err(e) = py.check_signals() {
                slung::limits::interrupt();
                let _ = handle.join();
                slung::limits::clear_interrupt();
                return Err(e);
            }
        }
        handle
            .join()
            .map_err(|_| PyRuntimeError::new_err("slung panicked (a bug: please report it)"))
    })
}

/// A float vector from a numpy array (fast path) or any sequence, of length `len`.
pub(crate) fn vector(obj: &Bound<'_, PyAny>, name: &str, len: Option<usize>) -> PyResult<Vec<f64>> {
    let v: Vec<f64> = if let Ok(a) = obj.downcast::<PyArray1<f64>>() {
        let r = a.readonly();
        match r.as_slice() {
            Ok(s) => s.to_vec(),
            Err(_) => r.as_array().iter().copied().collect(),
        }
    } else {
        obj.extract::<Vec<f64>>().map_err(|_| {
            PyValueError::new_err(format!(
                "{name} must be a 1-D sequence of floats (a float64 numpy array is fastest)"
            ))
        })?
    };
    if let Some(n) = len
        && v.len() != n
    {
        return Err(PyValueError::new_err(format!(
            "{name} has {} entries; this team needs {n}",
            v.len()
        )));
    }
    Ok(v)
}

/// A matrix as a 2-D numpy array.
pub(crate) fn matrix<'py>(py: Python<'py>, m: &Mat<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// Row-major samples as a 2-D numpy array of `width` columns.
pub(crate) fn rows<'py>(py: Python<'py>, data: &[f64], width: usize) -> Bound<'py, PyArray2<f64>> {
    let count = data.len().checked_div(width).unwrap_or(0);
    Array2::from_shape_vec((count, width), data.to_vec())
        .expect("whole rows")
        .into_pyarray(py)
}

/// A square matrix from a 2-D array-like of `size x size`.
fn square(obj: &Bound<'_, PyAny>, name: &str, size: usize) -> PyResult<Mat<f64>> {
    let rows: Vec<Vec<f64>> = obj
        .extract()
        .map_err(|_| PyValueError::new_err(format!("{name} must be a 2-D array of floats")))?;
    if rows.len() != size || rows.iter().any(|r| r.len() != size) {
        return Err(PyValueError::new_err(format!(
            "{name} must be {size} x {size} (the error state or input layout)"
        )));
    }
    Ok(Mat::from_fn(size, size, |i, j| rows[i][j]))
}

/// LQR weights: the paper's, or `Q`, `R` given.
fn weights(team: &Team, q: Option<&Bound<'_, PyAny>>, r: Option<&Bound<'_, PyAny>>) -> PyResult<LqrWeights> {
    let lay = team.layout();
    let mut w = LqrWeights::paper(lay);
    if let Some(q) = q {
        w.q = square(q, "Q", lay.error_len())?;
    }
    if let Some(r) = r {
        w.r = square(r, "R", lay.input_len())?;
    }
    Ok(w)
}

/// Two matrices.
type Pair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// A team: quadrotors, cables and the load (MODEL.md's scenario).
#[pyclass(name = "Team", module = "slung", frozen)]
#[derive(Clone)]
pub(crate) struct PyTeam {
    pub(crate) team: Team,
}

#[pymethods]
impl PyTeam {
    /// A built-in scenario by name (`paper3`, `box4`, ...) or a scenario TOML file's path.
    #[staticmethod]
    fn open(name: &str) -> PyResult<Self> {
        Team::open(name).map(|team| Self { team }).map_err(value_error)
    }

    /// A team from scenario TOML text.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        slung::Scenario::parse(text)
            .and_then(|s| s.team())
            .map(|team| Self { team })
            .map_err(value_error)
    }

    /// Names of the built-in scenarios.
    #[staticmethod]
    fn builtin() -> Vec<&'static str> {
        slung::model::builtin_names()
    }

    #[getter]
    fn name(&self) -> String {
        self.team.name().to_string()
    }
    #[getter]
    fn n(&self) -> usize {
        self.team.n()
    }
    #[getter]
    fn gravity(&self) -> f64 {
        self.team.gravity()
    }
    #[getter]
    fn load_mass(&self) -> f64 {
        self.team.load().mass
    }
    /// `"point"` or `"rigid"`.
    #[getter]
    fn load_kind(&self) -> &'static str {
        if self.team.rigid_body().is_some() {
            "rigid"
        } else {
            "point"
        }
    }
    /// A rigid load's diagonal inertia (kg m^2), or None.
    #[getter]
    fn load_inertia(&self) -> Option<[f64; 3]> {
        self.team.rigid_body().map(|b| b.inertia)
    }
    /// A rigid load's attachment points (m, body frame), or None.
    #[getter]
    fn attachments(&self) -> Option<Vec<[f64; 3]>> {
        self.team.rigid_body().map(|b| b.attachments.clone())
    }
    /// Every quadrotor's parameters, as dicts.
    #[getter]
    fn quadrotors<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.team
            .quads()
            .iter()
            .map(|q| {
                let d = PyDict::new(py);
                d.set_item("mass", q.mass)?;
                d.set_item("inertia", q.inertia)?;
                d.set_item("arm_length", q.arm_length)?;
                d.set_item("torque_constant", q.torque_constant)?;
                d.set_item("max_rotor_thrust", q.max_rotor_thrust)?;
                Ok(d)
            })
            .collect()
    }
    /// Every cable's parameters, as dicts.
    #[getter]
    fn cables<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.team
            .cables()
            .iter()
            .map(|c| {
                let d = PyDict::new(py);
                d.set_item("length", c.length)?;
                d.set_item("stiffness", c.stiffness)?;
                d.set_item("damping", c.damping)?;
                Ok(d)
            })
            .collect()
    }
    /// The state, input and error-state layout (named slices).
    #[getter]
    fn layout(&self) -> PyLayout {
        PyLayout {
            lay: self.team.layout(),
        }
    }

    /// `dx/dt = f(x, u)`: the hybrid dynamics (MODEL.md), `x` of length `state_len`,
    /// `u` of `input_len`; returns a new float64 array of `state_len`.
    fn f<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let lay = self.team.layout();
        let out = PyArray1::<f64>::zeros(py, lay.state_len(), false);
        {
            let mut w = out.readwrite();
            let dx = w.as_slice_mut().expect("a new array is contiguous");
            let fast = match (x.downcast::<PyArray1<f64>>(), u.downcast::<PyArray1<f64>>()) {
                (Ok(xa), Ok(ua)) => {
                    let (xr, ur) = (xa.readonly(), ua.readonly());
                    match (xr.as_slice(), ur.as_slice()) {
                        (Ok(xs), Ok(us)) if xs.len() == lay.state_len() && us.len() == lay.input_len() => {
                            self.team.f(xs, us, dx);
                            true
                        }
                        _ => false,
                    }
                }
                _ => false,
            };
            if !fast {
                let xv = vector(x, "x", Some(lay.state_len()))?;
                let uv = vector(u, "u", Some(lay.input_len()))?;
                self.team.f(&xv, &uv, dx);
            }
        }
        Ok(out)
    }

    /// The Jacobians `(A, B)` of the dynamics in the error state (MODEL.md: quaternions
    /// as body-frame rotation vectors), `(12n+6) x (12n+6)` and `(12n+6) x 4n` (with a
    /// rigid load `12n+12`), by dual numbers (exact).
    fn jacobians<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Pair<'py>> {
        let lay = self.team.layout();
        let xv = vector(x, "x", Some(lay.state_len()))?;
        let uv = vector(u, "u", Some(lay.input_len()))?;
        lay.check_state(&xv).map_err(|e| value_error(format!("x: {e}")))?;
        let l = slung::linearize::linearize(&self.team, &xv, &uv);
        Ok((matrix(py, &l.a), matrix(py, &l.b)))
    }

    /// Cable tensions at state `x` (N).
    fn tensions<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let xv = vector(x, "x", Some(self.team.layout().state_len()))?;
        Ok(self.team.tensions(&xv).into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        format!(
            "Team({:?}, n={}, load={})",
            self.team.name(),
            self.team.n(),
            self.load_kind()
        )
    }
}

/// Where each quantity sits in the state, input and error-state vectors.
#[pyclass(name = "Layout", module = "slung", frozen)]
pub(crate) struct PyLayout {
    lay: slung::Layout,
}

/// `slice(start, stop)` (step None, as Python writes it).
fn slice(py: Python<'_>, r: std::ops::Range<usize>) -> Bound<'_, PySlice> {
    let s = PySlice::new(py, r.start as isize, r.end as isize, 1);
    py.import("builtins")
        .and_then(|b| b.getattr("slice"))
        .and_then(|f| f.call1((r.start, r.end)))
        .ok()
        .and_then(|v| v.downcast_into::<PySlice>().ok())
        .unwrap_or(s)
}

impl PyLayout {
    fn quad(&self, i: usize) -> PyResult<()> {
        if i < self.lay.n() {
            Ok(())
        } else {
            Err(PyIndexError::new_err(format!(
                "quadrotor {i}: the team has {}",
                self.lay.n()
            )))
        }
    }
}

#[pymethods]
impl PyLayout {
    #[getter]
    fn n(&self) -> usize {
        self.lay.n()
    }
    #[getter]
    fn state_len(&self) -> usize {
        self.lay.state_len()
    }
    #[getter]
    fn input_len(&self) -> usize {
        self.lay.input_len()
    }
    #[getter]
    fn error_len(&self) -> usize {
        self.lay.error_len()
    }
    fn quad_position<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PySlice>> {
        self.quad(i)?;
        Ok(slice(py, self.lay.quad_position(i)))
    }
    fn quad_quaternion<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PySlice>> {
        self.quad(i)?;
        Ok(slice(py, self.lay.quad_quaternion(i)))
    }
    fn quad_velocity<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PySlice>> {
        self.quad(i)?;
        Ok(slice(py, self.lay.quad_velocity(i)))
    }
    fn quad_rate<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PySlice>> {
        self.quad(i)?;
        Ok(slice(py, self.lay.quad_rate(i)))
    }
    fn quad_input<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PySlice>> {
        self.quad(i)?;
        Ok(slice(py, self.lay.quad_input(i)))
    }
    #[getter]
    fn load_position<'py>(&self, py: Python<'py>) -> Bound<'py, PySlice> {
        slice(py, self.lay.load_position())
    }
    #[getter]
    fn load_velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PySlice> {
        slice(py, self.lay.load_velocity())
    }
    /// A rigid load's quaternion slice, or None.
    #[getter]
    fn load_quaternion<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PySlice>> {
        self.lay.load_quaternion().map(|r| slice(py, r))
    }
    /// A rigid load's body-rate slice, or None.
    #[getter]
    fn load_rate<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PySlice>> {
        self.lay.load_rate().map(|r| slice(py, r))
    }
    /// MODEL.md's trajectory CSV column names: `t`, the state, the inputs, the tensions.
    #[getter]
    fn columns(&self) -> Vec<String> {
        slung::io::trajectory_header(self.lay)
    }
}

/// An equilibrium: state, input and cable tensions.
#[pyclass(name = "Equilibrium", module = "slung", frozen)]
#[derive(Clone)]
pub(crate) struct PyEquilibrium {
    pub(crate) eq: Equilibrium,
}

#[pymethods]
impl PyEquilibrium {
    /// An equilibrium of `team` given as a state and input (the tensions follow).
    #[new]
    fn new(team: &PyTeam, state: &Bound<'_, PyAny>, input: &Bound<'_, PyAny>) -> PyResult<Self> {
        let lay = team.team.layout();
        let state = vector(state, "state", Some(lay.state_len()))?;
        let input = vector(input, "input", Some(lay.input_len()))?;
        lay.check_state(&state)
            .map_err(|e| value_error(format!("state: {e}")))?;
        let tensions = team.team.tensions(&state);
        Ok(Self {
            eq: Equilibrium {
                state,
                input,
                tensions,
            },
        })
    }
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.eq.state.clone().into_pyarray(py)
    }
    #[getter]
    fn input<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.eq.input.clone().into_pyarray(py)
    }
    #[getter]
    fn tensions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.eq.tensions.clone().into_pyarray(py)
    }
    fn __repr__(&self) -> String {
        format!("Equilibrium(tensions={:?})", self.eq.tensions)
    }
}

/// The result of `find_equilibrium`.
#[pyclass(name = "EquilibriumSolution", module = "slung", frozen, get_all)]
pub(crate) struct PyEquilibriumSolution {
    equilibrium: PyEquilibrium,
    cost: f64,
    residual: f64,
    violation: f64,
    status: String,
    iterations: usize,
    starts_tried: usize,
    wall_time: f64,
}

/// The closed-form symmetric formation: every cable at `cable_angle` (rad) from
/// vertical, the load at `load_position`, every quadrotor with yaw `yaw` (rad).
#[pyfunction]
#[pyo3(signature = (team, cable_angle=0.5235987755982988, load_position=[0.0, 0.0, 0.0], yaw=0.0))]
fn symmetric_formation(
    team: &PyTeam,
    cable_angle: f64,
    load_position: [f64; 3],
    yaw: f64,
) -> PyResult<PyEquilibrium> {
    slung::symmetric_formation(&team.team, cable_angle, load_position, yaw)
        .map(|eq| PyEquilibrium { eq })
        .map_err(value_error)
}

/// The paper's equilibrium program (interior point, with restarts).
#[pyfunction]
#[pyo3(signature = (team, *, delta=None, d_min=None, yaw=None, seed=None, restarts=None))]
fn find_equilibrium(
    py: Python<'_>,
    team: &PyTeam,
    delta: Option<f64>,
    d_min: Option<f64>,
    yaw: Option<f64>,
    seed: Option<u64>,
    restarts: Option<usize>,
) -> PyResult<PyEquilibriumSolution> {
    use slung::equilibrium::{EquilibriumError, EquilibriumSettings};
    let mut s = EquilibriumSettings::default();
    if let Some(v) = delta {
        s.delta = v;
    }
    if let Some(v) = d_min {
        s.d_min = v;
    }
    if yaw.is_some() {
        s.yaw = yaw;
    }
    if let Some(v) = seed {
        s.seed = v;
    }
    if let Some(v) = restarts {
        s.restarts = v;
    }
    let t = &team.team;
    match interruptible(py, || slung::equilibrium::find_equilibrium(t, &s))? {
        Ok(sol) => Ok(PyEquilibriumSolution {
            equilibrium: PyEquilibrium { eq: sol.equilibrium },
            cost: sol.cost,
            residual: sol.residual,
            violation: sol.violation,
            status: format!("{:?}", sol.info.status),
            iterations: sol.info.iterations,
            starts_tried: sol.starts_tried,
            wall_time: sol.wall_time,
        }),
        Err(e @ EquilibriumError::Settings { .. }) => Err(value_error(e)),
        Err(
            ref e @ EquilibriumError::NotFound {
                tried,
                ref last,
                violation,
            },
        ) => {
            let d = PyDict::new(py);
            d.set_item("starts_tried", tried)?;
            d.set_item("violation", violation)?;
            Err(solver_error(py, e.to_string(), format!("{last:?}"), d))
        }
    }
}

/// `(x, u)` of an equilibrium object or a pair of arrays.
fn operating_point(team: &Team, at: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let lay = team.layout();
    if let Ok(e) = at.downcast::<PyEquilibrium>() {
        let e = &e.get().eq;
        if e.state.len() != lay.state_len() {
            return Err(PyValueError::new_err("the equilibrium is of another team"));
        }
        return Ok((e.state.clone(), e.input.clone()));
    }
    let (x, u): (Bound<'_, PyAny>, Bound<'_, PyAny>) = at
        .extract()
        .map_err(|_| PyValueError::new_err("give an Equilibrium or a pair (x, u)"))?;
    Ok((
        vector(&x, "x", Some(lay.state_len()))?,
        vector(&u, "u", Some(lay.input_len()))?,
    ))
}

/// An infinite-horizon LQR design: `A, B` (error state), `K`, `S`; a controller for
/// `simulate`.
#[pyclass(name = "Lqr", module = "slung", frozen)]
pub(crate) struct PyLqr {
    lqr: Lqr,
    team: Team,
}

#[pymethods]
impl PyLqr {
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.lqr.linearization.a)
    }
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.lqr.linearization.b)
    }
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.lqr.care.k)
    }
    #[getter(S)]
    fn s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.lqr.care.s)
    }
    #[getter]
    fn x_nominal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.lqr.x_nom.clone().into_pyarray(py)
    }
    #[getter]
    fn u_nominal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.lqr.u_nom.clone().into_pyarray(py)
    }
    /// The CARE's relative residual.
    #[getter]
    fn care_residual(&self) -> f64 {
        self.lqr.care.residual
    }
    /// The largest real part of the closed loop's eigenvalues (1/s).
    #[getter]
    fn max_closed_loop_real(&self) -> f64 {
        self.lqr.care.max_closed_loop_real
    }
    /// The controller's rotor thrusts at `(t, x)`, before saturation: what `simulate`
    /// applies (clamped to `[0, u_max]`).
    fn control<'py>(
        &self,
        py: Python<'py>,
        t: f64,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let team = &self.team;
        let x = vector(x, "x", Some(team.layout().state_len()))?;
        let mut u = vec![0.0; team.layout().input_len()];
        LqrController::new(&self.lqr, team).control(t, &x, &mut u);
        Ok(u.into_pyarray(py))
    }
}

/// Infinite-horizon LQR about `at` (an Equilibrium or `(x, u)`); `Q`, `R` default to
/// the paper's weights.
#[pyfunction]
#[pyo3(signature = (team, at, Q=None, R=None))]
#[allow(non_snake_case)]
fn lqr(
    py: Python<'_>,
    team: &PyTeam,
    at: &Bound<'_, PyAny>,
    Q: Option<&Bound<'_, PyAny>>,
    R: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyLqr> {
    let (x, u) = operating_point(&team.team, at)?;
    team.team
        .layout()
        .check_state(&x)
        .map_err(|e| value_error(format!("x: {e}")))?;
    let w = weights(&team.team, Q, R)?;
    let t = &team.team;
    py.allow_threads(|| slung::control::lqr(t, &x, &u, &w))
        .map(|lqr| PyLqr { lqr, team: t.clone() })
        .map_err(value_error)
}

/// A time-varying LQR design (finite horizon or about a trajectory): knot `times`, gains
/// `K` (knots x 4n x error) and `S` (knots x error x error); a controller for `simulate`.
#[pyclass(name = "TimeVaryingLqr", module = "slung", frozen)]
pub(crate) struct PyTimeVarying {
    pub(crate) tv: TimeVaryingLqr,
    pub(crate) team: Team,
}

impl PyTimeVarying {
    /// The linearisation `(A, B)` about the nominal at every knot.
    fn linearizations(&self) -> Vec<slung::linearize::Linearization> {
        let lay = self.team.layout();
        let (mut x, mut u) = (vec![0.0; lay.state_len()], vec![0.0; lay.input_len()]);
        self.tv
            .times
            .iter()
            .map(|t| {
                self.tv.nominal.state_input(*t, &mut x, &mut u);
                slung::linearize::linearize(&self.team, &x, &u)
            })
            .collect()
    }
}

fn stack<'py>(py: Python<'py>, mats: &[Mat<f64>]) -> Bound<'py, PyArray3<f64>> {
    let (r, c) = mats.first().map_or((0, 0), |m| (m.nrows(), m.ncols()));
    Array3::from_shape_fn((mats.len(), r, c), |(k, i, j)| mats[k][(i, j)]).into_pyarray(py)
}

#[pymethods]
impl PyTimeVarying {
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.tv.times.clone().into_pyarray(py)
    }
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        stack(py, &self.tv.k)
    }
    #[getter(S)]
    fn s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        stack(py, &self.tv.s)
    }
    /// `A` at every knot (knots x error x error), the linearisation about the nominal.
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let l: Vec<Mat<f64>> = self.linearizations().into_iter().map(|l| l.a).collect();
        stack(py, &l)
    }
    /// `B` at every knot (knots x error x 4n).
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let l: Vec<Mat<f64>> = self.linearizations().into_iter().map(|l| l.b).collect();
        stack(py, &l)
    }
}

/// Finite-horizon LQR about `at` over `horizon` s (the final cost defaults to the CARE's
/// `S`, which makes the gain constant; give `Qf` for another).
#[pyfunction]
#[pyo3(signature = (team, at, horizon, Q=None, R=None, Qf=None))]
#[allow(non_snake_case)]
fn finite_horizon_lqr(
    py: Python<'_>,
    team: &PyTeam,
    at: &Bound<'_, PyAny>,
    horizon: f64,
    Q: Option<&Bound<'_, PyAny>>,
    R: Option<&Bound<'_, PyAny>>,
    Qf: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyTimeVarying> {
    let (x, u) = operating_point(&team.team, at)?;
    let w = weights(&team.team, Q, R)?;
    let qf = Qf
        .map(|m| square(m, "Qf", team.team.layout().error_len()))
        .transpose()?;
    let t = &team.team;
    let settings = slung::control::RiccatiSettings::default();
    interruptible(py, || {
        slung::control::finite_horizon_lqr(t, &x, &u, &w, qf.as_ref().map(|m| m.as_ref()), horizon, &settings)
    })?
    .map(|tv| PyTimeVarying { tv, team: t.clone() })
    .map_err(value_error)
}

/// TVLQR about a `Plan` or a collocation `DircolSolution`, ending on the infinite-horizon
/// gain of its last state (so holding it after the end stabilises the rest).
#[pyfunction]
#[pyo3(signature = (team, trajectory, Q=None, R=None))]
#[allow(non_snake_case)]
fn tvlqr(
    py: Python<'_>,
    team: &PyTeam,
    trajectory: &Bound<'_, PyAny>,
    Q: Option<&Bound<'_, PyAny>>,
    R: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyTimeVarying> {
    let w = weights(&team.team, Q, R)?;
    let t = &team.team;
    let settings = slung::control::RiccatiSettings::default();
    let result = if let Ok(p) = trajectory.downcast::<plans::PyPlan>() {
        let plan: &FlatPlan = &p.get().plan;
        interruptible(py, || slung::pipeline::tvlqr_to_rest(t, plan, &w, &settings))?
    } else if let Ok(d) = trajectory.downcast::<plans::PyDircol>() {
        let traj = &d.get().solution.trajectory;
        interruptible(py, || slung::pipeline::tvlqr_to_rest(t, traj, &w, &settings))?
    } else {
        return Err(PyValueError::new_err(
            "trajectory must be a Plan or a DircolSolution",
        ));
    };
    result
        .map(|tv| PyTimeVarying { tv, team: t.clone() })
        .map_err(value_error)
}

/// A discrete-time LQR design at a control rate: `Phi`, `Gamma` (one period, error
/// state), `K`, `S` (the DARE's); a controller for `simulate` with flight conditions
/// that set that control rate.
#[pyclass(name = "DiscreteLqr", module = "slung", frozen)]
pub(crate) struct PyDiscreteLqr {
    d: slung::control::discrete::DiscreteLqr,
}

#[pymethods]
impl PyDiscreteLqr {
    #[getter(Phi)]
    fn phi<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.d.phi)
    }
    #[getter(Gamma)]
    fn gamma<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.d.gamma)
    }
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.d.dare.k)
    }
    #[getter(S)]
    fn s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.d.dare.x)
    }
    /// The control rate (Hz).
    #[getter]
    fn rate(&self) -> f64 {
        self.d.rate
    }
    /// The DARE's relative residual.
    #[getter]
    fn dare_residual(&self) -> f64 {
        self.d.dare.residual
    }
}

/// Discrete LQR at `rate` Hz about `at` (zero-order hold, DARE by doubling), the
/// paper's weights; `integral` adds integral action on the load's position with that
/// weight.
#[pyfunction]
#[pyo3(signature = (team, at, rate, integral=None))]
fn dlqr(
    py: Python<'_>,
    team: &PyTeam,
    at: &Bound<'_, PyAny>,
    rate: f64,
    integral: Option<f64>,
) -> PyResult<PyDiscreteLqr> {
    let (x, u) = operating_point(&team.team, at)?;
    let t = &team.team;
    let w = LqrWeights::paper(t.layout());
    let d = py.allow_threads(|| match integral {
        None => slung::control::discrete::dlqr(t, &x, &u, &w, rate),
        Some(wi) => slung::control::discrete::dlqr_integral(t, &x, &u, &w, rate, wi),
    });
    d.map(|d| PyDiscreteLqr { d }).map_err(value_error)
}

/// The geometric controller (load PD, cable-force allocation, SE(3) attitude law)
/// holding an Equilibrium or tracking a Plan.
#[pyclass(name = "Geometric", module = "slung", frozen)]
pub(crate) struct PyGeometric {
    reference: HeldOrTracked,
    gains: slung::control::geometric::GeometricGains,
}

/// A controller's reference: an equilibrium held, or a plan tracked (the geometric
/// controller's and the NMPC's).
#[derive(Clone)]
enum HeldOrTracked {
    Hold(slung::trajectory::SampledTrajectory),
    Plan(Box<FlatPlan>),
}

/// An Equilibrium (held) or a Plan (tracked) as a controller's reference.
fn reference_of(t: &Team, reference: &Bound<'_, PyAny>) -> PyResult<HeldOrTracked> {
    if let Ok(e) = reference.downcast::<PyEquilibrium>() {
        let e = &e.get().eq;
        Ok(HeldOrTracked::Hold(
            slung::trajectory::SampledTrajectory::constant(t.layout(), &e.state, &e.input, 0.0, 1.0)
                .map_err(value_error)?,
        ))
    } else if let Ok(p) = reference.downcast::<plans::PyPlan>() {
        Ok(HeldOrTracked::Plan(Box::new(p.get().plan.clone())))
    } else {
        Err(PyValueError::new_err(
            "reference must be an Equilibrium or a Plan",
        ))
    }
}

impl PyGeometric {
    fn build(&self, team: &Team) -> PyResult<slung::control::geometric::GeometricController> {
        use slung::control::geometric::GeometricController;
        match &self.reference {
            HeldOrTracked::Hold(r) => GeometricController::new(team, r.clone(), self.gains),
            HeldOrTracked::Plan(p) => GeometricController::new(team, p.as_ref().clone(), self.gains),
        }
        .map_err(value_error)
    }
}

/// The geometric controller of `team` holding `reference` (an Equilibrium) or tracking
/// it (a Plan); `gains` is a `[geometric]` TOML table (default: the documented gains).
#[pyfunction]
#[pyo3(signature = (team, reference, gains=None))]
fn geometric(team: &PyTeam, reference: &Bound<'_, PyAny>, gains: Option<&str>) -> PyResult<PyGeometric> {
    let t = &team.team;
    let gains = match gains {
        Some(text) => slung::control::geometric::GeometricGains::parse(text).map_err(value_error)?,
        None => Default::default(),
    };
    let reference = reference_of(t, reference)?;
    let g = PyGeometric { reference, gains };
    g.build(t)?;
    Ok(g)
}

/// The nonlinear MPC (slung::mpc) holding an Equilibrium or tracking a Plan; it runs at
/// the flight's control rate, so `simulate` needs flight conditions with `control_rate`.
#[pyclass(name = "Nmpc", module = "slung", frozen)]
pub(crate) struct PyNmpc {
    reference: HeldOrTracked,
    settings: slung::mpc::NmpcSettings,
    times: std::sync::Arc<Mutex<Vec<f64>>>,
}

impl PyNmpc {
    fn build(&self, team: &Team) -> PyResult<slung::mpc::Nmpc> {
        use slung::mpc::Nmpc;
        match &self.reference {
            HeldOrTracked::Hold(r) => Nmpc::new(team, r.clone(), self.settings.clone()),
            HeldOrTracked::Plan(p) => Nmpc::new(team, p.as_ref().clone(), self.settings.clone()),
        }
        .map_err(value_error)
    }
}

#[pymethods]
impl PyNmpc {
    /// Wall time (s) of every control step of the most recent `simulate` with this
    /// controller.
    #[getter]
    fn step_times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let t = self.times.lock().unwrap_or_else(|p| p.into_inner()).clone();
        t.into_pyarray(py)
    }
}

/// The NMPC of `team` holding `reference` (an Equilibrium) or tracking it (a Plan):
/// `nodes` intervals over `horizon` s, `iterations` Gauss-Newton QPs per control step,
/// every predicted cable tension within `tension_band` (N; default from a twentieth of
/// the least tension at the reference's start up) unless `tension_constraints` is false,
/// and every pair of quadrotors at least `separation` m apart if given.
#[pyfunction]
#[pyo3(signature = (team, reference, horizon=1.0, nodes=20, iterations=1, tension_band=None, tension_constraints=true, separation=None))]
#[allow(clippy::too_many_arguments)]
fn nmpc(
    team: &PyTeam,
    reference: &Bound<'_, PyAny>,
    horizon: f64,
    nodes: usize,
    iterations: usize,
    tension_band: Option<(f64, f64)>,
    tension_constraints: bool,
    separation: Option<f64>,
) -> PyResult<PyNmpc> {
    let t = &team.team;
    let reference = reference_of(t, reference)?;
    let settings = slung::mpc::NmpcSettings {
        horizon,
        nodes,
        iterations,
        tension_band: tension_band.map(|(a, b)| [a, b]),
        tension_constraints,
        separation,
        ..Default::default()
    };
    let n = PyNmpc {
        reference,
        settings,
        times: Default::default(),
    };
    n.build(t)?;
    Ok(n)
}

/// Flight conditions from a flight file's TOML text (MODEL.md "Flight conditions").
fn flight(team: &Team, text: Option<&str>) -> PyResult<Option<slung::flight::Flight>> {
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
struct Callback {
    f: Py<PyAny>,
    error: Mutex<Option<PyErr>>,
    len: usize,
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
enum ControllerSpec {
    Dlqr(Box<slung::control::discrete::DiscreteLqr>),
    Geometric(Box<slung::control::geometric::GeometricController>),
    Nmpc(Box<slung::mpc::Nmpc>),
    Lqr(Lqr),
    TimeVarying(TimeVaryingLqr),
    Hover(Vec<f64>),
    Callable(Py<PyAny>),
}

fn controller_spec(team: &Team, c: &Bound<'_, PyAny>) -> PyResult<ControllerSpec> {
    if let Ok(d) = c.downcast::<PyDiscreteLqr>() {
        return Ok(ControllerSpec::Dlqr(Box::new(d.get().d.clone())));
    }
    if let Ok(g) = c.downcast::<PyGeometric>() {
        return Ok(ControllerSpec::Geometric(Box::new(g.get().build(team)?)));
    }
    if let Ok(l) = c.downcast::<PyLqr>() {
        return Ok(ControllerSpec::Lqr(l.get().lqr.clone()));
    }
    if let Ok(m) = c.downcast::<PyNmpc>() {
        let m = m.get();
        m.times.lock().unwrap_or_else(|p| p.into_inner()).clear();
        return Ok(ControllerSpec::Nmpc(Box::new(
            m.build(team)?.with_time_sink(m.times.clone()),
        )));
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

/// Simulates the closed loop from `x0` at t = 0 for `t_final` s, sampled every
/// `sample_dt` s. `flight` is a flight file's TOML text (control rate, latency, noise,
/// motor lag, wind, faults: MODEL.md "Flight conditions"); `truth` is the team flown
/// when the controller was designed on another (same n and load kind). `integrator` is `"adaptive"` (Dormand-Prince at `rtol`, `atol`, every
/// cable switch located) or `"rk4"` (fixed step `dt`). The GIL is released except to
/// call a Python controller; Ctrl-C stops the run at its next sample
/// (`KeyboardInterrupt`).
#[pyfunction]
#[pyo3(signature = (team, controller, x0, t_final=10.0, sample_dt=0.01, integrator="adaptive", rtol=1e-8, atol=1e-8, dt=0.001, flight=None, truth=None))]
fn simulate(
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
    let conditions =
        self::flight(&flown, flight)?.or_else(|| truth.map(|_| slung::flight::Flight::default()));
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
    let spec = controller_spec(t, controller)?;
    let callback_error: Mutex<Option<PyErr>> = Mutex::new(None);
    if matches!(spec, ControllerSpec::Dlqr(_) | ControllerSpec::Nmpc(_))
        && conditions.as_ref().and_then(|f| f.control_rate).is_none()
    {
        return Err(PyValueError::new_err(
            "a DiscreteLqr or an Nmpc runs at a control rate: give flight conditions with `control_rate`",
        ));
    }
    let latency = conditions.as_ref().map_or(0.0, |f| f.latency);
    let result = interruptible(py, || {
        let run = |c: &dyn Controller| match &conditions {
            Some(f) => slung::flight::fly(&flown, c, &x0, &settings, f, None),
            None => slung::simulate(&flown, c, &x0, &settings, None),
        };
        match spec {
            ControllerSpec::Dlqr(d) => run(&slung::control::discrete::DiscreteLqrController::new(
                &d, t, latency,
            )),
            ControllerSpec::Geometric(g) => run(g.as_ref()),
            ControllerSpec::Nmpc(m) => run(m.as_ref()),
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
        .map(|trace| PyTrace {
            trace,
            team: flown.clone(),
        })
        .map_err(value_error)
}

/// Moves the files under `from` into `to` (made if missing), replacing files of the same
/// name and leaving every other file of `to` as it was.
fn move_into(from: &std::path::Path, to: &std::path::Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let dest = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            move_into(&entry.path(), &dest)?;
        } else {
            std::fs::rename(entry.path(), dest)?;
        }
    }
    Ok(())
}

/// Writes the HTML report of a run (3D replay, plots, summary) into `out_dir` (made if
/// missing; other files in it are left as they are): written in full beside it first, then
/// moved in file by file, so a failed report changes nothing. Returns the index page's path.
#[pyfunction]
#[pyo3(signature = (trace, out_dir, title="run"))]
fn report(py: Python<'_>, trace: &PyTrace, out_dir: std::path::PathBuf, title: &str) -> PyResult<String> {
    let t = &trace.team;
    let stage = out_dir.with_extension(format!("partial-{}", std::process::id()));
    let result = py.allow_threads(|| -> Result<std::path::PathBuf, String> {
        let mut run = slung_report::Run::from_trace(t, &trace.trace, title);
        run.summary = vec![("scenario".into(), format!("{} (n = {})", t.name(), t.n()))];
        let report = slung_report::Report {
            title: title.to_string(),
            intro: vec![format!("{} samples, from Python.", trace.trace.len())],
            sections: vec![slung_report::Section {
                title: title.to_string(),
                dir: String::new(),
                text: Vec::new(),
                run: Some(run),
            }],
        };
        if out_dir.exists() && !out_dir.is_dir() {
            return Err(format!(
                "out_dir {} is a file, not a directory; give a directory for the report",
                out_dir.display()
            ));
        }
        let _ = std::fs::remove_dir_all(&stage);
        std::fs::create_dir_all(&stage).map_err(|e| format!("creating {}: {e}", stage.display()))?;
        report.write(&stage).map_err(|e| e.to_string())?;
        move_into(&stage, &out_dir)
            .map_err(|e| format!("moving the report into {}: {e}", out_dir.display()))?;
        let _ = std::fs::remove_dir_all(&stage);
        Ok(out_dir.join("index.html"))
    });
    match result {
        Ok(p) => Ok(p.display().to_string()),
        Err(e) => {
            let _ = std::fs::remove_dir_all(&stage);
            Err(value_error(e))
        }
    }
}

/// The compiled part of the `slung` package (import `slung`, not this).
#[pymodule]
fn _slung(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SolverError", m.py().get_type::<SolverError>())?;
    m.add_class::<PyTeam>()?;
    m.add_class::<PyLayout>()?;
    m.add_class::<PyEquilibrium>()?;
    m.add_class::<PyEquilibriumSolution>()?;
    m.add_class::<PyLqr>()?;
    m.add_class::<PyTimeVarying>()?;
    m.add_class::<PyTrace>()?;
    m.add_class::<PyDiscreteLqr>()?;
    m.add_class::<PyGeometric>()?;
    m.add_class::<PyNmpc>()?;
    m.add_function(wrap_pyfunction!(dlqr, m)?)?;
    m.add_function(wrap_pyfunction!(geometric, m)?)?;
    m.add_function(wrap_pyfunction!(nmpc, m)?)?;
    m.add_class::<plans::PyPlan>()?;
    m.add_class::<plans::PyDircol>()?;
    m.add_function(wrap_pyfunction!(symmetric_formation, m)?)?;
    m.add_function(wrap_pyfunction!(find_equilibrium, m)?)?;
    m.add_function(wrap_pyfunction!(lqr, m)?)?;
    m.add_function(wrap_pyfunction!(finite_horizon_lqr, m)?)?;
    m.add_function(wrap_pyfunction!(tvlqr, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(report, m)?)?;
    m.add_function(wrap_pyfunction!(plans::plan, m)?)?;
    m.add_function(wrap_pyfunction!(plans::dircol, m)?)?;
    m.add_function(wrap_pyfunction!(plans::moved, m)?)?;
    m.add_function(wrap_pyfunction!(sweeps::sweep_shard, m)?)?;
    m.add_function(wrap_pyfunction!(sweeps::merge_shards, m)?)?;
    m.add_function(wrap_pyfunction!(sweeps::shard_runs, m)?)?;
    Ok(())
}
