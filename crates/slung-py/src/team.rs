//! Teams and their layouts: parameters as properties, the dynamics, Jacobians and
//! tensions, named slices of the state.

use crate::{Pair, matrix, value_error, vector};
use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::exceptions::PyIndexError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySlice};
use slung::Team;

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
    pub(crate) lay: slung::Layout,
}

/// `slice(start, stop)` (step None, as Python writes it).
pub(crate) fn slice(py: Python<'_>, r: std::ops::Range<usize>) -> Bound<'_, PySlice> {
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
