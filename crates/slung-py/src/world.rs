//! Environments and clearances (MODEL.md "Obstacles, clearance and tasks").

use crate::{PyTeam, value_error, vector};
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use slung::world::{Clearance, Environment, Obstacle};

/// An environment: obstacles (numbered from 0 in file order) and optional bounds.
#[pyclass(name = "Environment", module = "slung", frozen)]
pub(crate) struct PyEnvironment {
    pub(crate) env: Environment,
}

fn clearance_dict<'py>(
    py: Python<'py>,
    c: &Clearance,
    team: &slung::Team,
    x: &[f64],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("value", c.value)?;
    d.set_item("body", c.body.to_string())?;
    d.set_item("other", c.other.to_string())?;
    d.set_item("gradient", c.gradient(team, x).into_pyarray(py))?;
    Ok(d)
}

#[pymethods]
impl PyEnvironment {
    /// Reads an environment file.
    #[staticmethod]
    fn open(path: &str) -> PyResult<Self> {
        Environment::open(path)
            .map(|env| Self { env })
            .map_err(value_error)
    }

    /// Reads an environment from its TOML text.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        Environment::parse(text)
            .map(|env| Self { env })
            .map_err(value_error)
    }

    /// The obstacles as dicts (`kind`, `center`, and `size`/`yaw`, `radius`/`height`
    /// or `radius`).
    #[getter]
    fn obstacles<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.env
            .obstacles()
            .iter()
            .map(|o| {
                let d = PyDict::new(py);
                d.set_item("kind", o.kind())?;
                match *o {
                    Obstacle::Box { center, size, yaw } => {
                        d.set_item("center", center.to_vec())?;
                        d.set_item("size", size.to_vec())?;
                        d.set_item("yaw", yaw)?;
                    }
                    Obstacle::Cylinder {
                        center,
                        radius,
                        height,
                    } => {
                        d.set_item("center", center.to_vec())?;
                        d.set_item("radius", radius)?;
                        d.set_item("height", height)?;
                    }
                    Obstacle::Sphere { center, radius } => {
                        d.set_item("center", center.to_vec())?;
                        d.set_item("radius", radius)?;
                    }
                }
                Ok(d)
            })
            .collect()
    }

    /// The workspace box `(min, max)`, or None.
    #[getter]
    fn bounds(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.env.bounds().map(|b| (b.min.to_vec(), b.max.to_vec()))
    }

    /// The least clearance at `state` as a dict: `value` (m), `body`, `other`, and
    /// `gradient` in the configuration (3 n quadrotor positions, the load's position,
    /// and a rigid load's body-frame attitude); None when there is nothing to check.
    fn clearance<'py>(
        &self,
        py: Python<'py>,
        team: &PyTeam,
        state: &Bound<'py, PyAny>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let x = vector(state, "state", Some(team.team.layout().state_len()))?;
        slung::world::least_clearance(&team.team, &self.env, &x)
            .map(|c| clearance_dict(py, &c, &team.team, &x))
            .transpose()
    }

    /// Every clearance MODEL.md lists at `state`, each as [`Environment.clearance`]'s dict.
    fn clearances<'py>(
        &self,
        py: Python<'py>,
        team: &PyTeam,
        state: &Bound<'py, PyAny>,
    ) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let x = vector(state, "state", Some(team.team.layout().state_len()))?;
        slung::world::clearances(&team.team, &self.env, &x)
            .iter()
            .map(|c| clearance_dict(py, c, &team.team, &x))
            .collect()
    }

    fn __repr__(&self) -> String {
        format!(
            "Environment({} obstacles{})",
            self.env.obstacles().len(),
            if self.env.bounds().is_some() {
                ", bounds"
            } else {
                ""
            }
        )
    }
}

/// The least clearance at each sample of a trace checked against an environment.
pub(crate) fn clearance_array<'py>(py: Python<'py>, trace: &slung::Trace) -> Bound<'py, PyArray1<f64>> {
    trace.clearance.clone().into_pyarray(py)
}

/// `margin=` is a clearance from 0 to 10 m, and kept only from an `env=`.
pub(crate) fn check_margin(env: Option<&PyEnvironment>, margin: f64) -> PyResult<()> {
    if !(margin.is_finite() && (0.0..=10.0).contains(&margin)) {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "margin must be a clearance from 0 to 10 m, got {margin}"
        )));
    }
    if env.is_none() && margin != 0.0 {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "margin= is the clearance kept from an environment: give env= too",
        ));
    }
    Ok(())
}
