//! Equilibria: the closed-form formation and the equilibrium program.

use crate::{PyTeam, interruptible, solver_error, value_error, vector};
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use slung::{Equilibrium, Team};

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
    pub(crate) equilibrium: PyEquilibrium,
    pub(crate) cost: f64,
    pub(crate) residual: f64,
    pub(crate) violation: f64,
    pub(crate) status: String,
    pub(crate) iterations: usize,
    pub(crate) starts_tried: usize,
    pub(crate) wall_time: f64,
}

/// The closed-form symmetric formation: every cable at `cable_angle` (rad) from
/// vertical, the load at `load_position`, every quadrotor with yaw `yaw` (rad).
#[pyfunction]
#[pyo3(signature = (team, cable_angle=0.5235987755982988, load_position=[0.0, 0.0, 0.0], yaw=0.0))]
pub(crate) fn symmetric_formation(
    team: &PyTeam,
    cable_angle: f64,
    load_position: [f64; 3],
    yaw: f64,
) -> PyResult<PyEquilibrium> {
    slung::symmetric_formation(&team.team, cable_angle, load_position, yaw)
        .map(|eq| PyEquilibrium { eq })
        .map_err(value_error)
}

/// The team at rest with its quadrotors at `quadrotors` (n positions) and the load at
/// `load` (a rigid load at `load_attitude`, Z-Y-X rad), as a task file's start is built:
/// least-norm tensions, each cable taut at its length along the line to its quadrotor.
#[pyfunction]
#[pyo3(signature = (team, load, quadrotors, load_attitude=None, yaw=None))]
pub(crate) fn rest_formation(
    team: &PyTeam,
    load: [f64; 3],
    quadrotors: Vec<[f64; 3]>,
    load_attitude: Option<[f64; 3]>,
    yaw: Option<Vec<f64>>,
) -> PyResult<PyEquilibrium> {
    slung::world::rest_formation(&team.team, load, load_attitude, &quadrotors, yaw.as_deref())
        .map(|eq| PyEquilibrium { eq })
        .map_err(value_error)
}

/// The paper's equilibrium program (interior point, with restarts).
#[pyfunction]
#[pyo3(signature = (team, *, delta=None, d_min=None, yaw=None, seed=None, restarts=None))]
pub(crate) fn find_equilibrium(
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
pub(crate) fn operating_point(team: &Team, at: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, Vec<f64>)> {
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
