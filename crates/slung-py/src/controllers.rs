//! Controllers: LQR, finite-horizon and time-varying LQR, discrete LQR, the geometric
//! cascade and the NMPC (designed by `slung::registry`).

use crate::{
    PyEquilibrium, PyTeam, interruptible, matrix, operating_point, plans, square, value_error, vector,
    weights,
};
use faer::Mat;
use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use slung::control::{Controller, Lqr, LqrController, LqrWeights, TimeVaryingLqr};
use slung::flatness::FlatPlan;
use slung::{ControllerKind, Reference, Team};
use std::sync::Mutex;

/// An infinite-horizon LQR design: `A, B` (error state), `K`, `S`; a controller for
/// `simulate`.
#[pyclass(name = "Lqr", module = "slung", frozen)]
pub(crate) struct PyLqr {
    pub(crate) lqr: Lqr,
    pub(crate) team: Team,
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
pub(crate) fn lqr(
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

pub(crate) fn stack<'py>(py: Python<'py>, mats: &[Mat<f64>]) -> Bound<'py, PyArray3<f64>> {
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
pub(crate) fn finite_horizon_lqr(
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
pub(crate) fn tvlqr(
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
        interruptible(py, || slung::control::tvlqr_to_rest(t, plan, &w, &settings))?
    } else if let Ok(d) = trajectory.downcast::<plans::PyDircol>() {
        let traj = &d.get().solution.trajectory;
        interruptible(py, || slung::control::tvlqr_to_rest(t, traj, &w, &settings))?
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
    pub(crate) d: slung::control::discrete::DiscreteLqr,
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
pub(crate) fn dlqr(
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
    pub(crate) reference: Reference,
    /// The `[geometric]` table given, if any: its absent keys are the defaults, or
    /// under flight conditions the gains designed for the loop.
    pub(crate) gains: Option<String>,
}

/// An Equilibrium (held) or a Plan (tracked) as a controller's reference.
pub(crate) fn reference_of(t: &Team, reference: &Bound<'_, PyAny>) -> PyResult<Reference> {
    if let Ok(e) = reference.downcast::<PyEquilibrium>() {
        Reference::hold(t, &e.get().eq).map_err(value_error)
    } else if let Ok(p) = reference.downcast::<plans::PyPlan>() {
        Ok(Reference::track(p.get().plan.clone()))
    } else {
        Err(PyValueError::new_err(
            "reference must be an Equilibrium or a Plan",
        ))
    }
}

impl PyGeometric {
    /// Its design for `team` in `flight`, as `slung simulate --controller geometric
    /// [--gains FILE] --flight FILE` designs it: for the loop, predicting across its
    /// latency.
    pub(crate) fn design(
        &self,
        team: &Team,
        flight: Option<&slung::flight::Flight>,
    ) -> PyResult<slung::Design> {
        use slung::control::geometric::GeometricGains;
        let gains = match (&self.gains, flight) {
            (Some(text), Some(f)) => Some(
                GeometricGains::parse_for_loop(text, f.control_rate, f.latency, f.motor_time_constant)
                    .map_err(value_error)?,
            ),
            (Some(text), None) => Some(GeometricGains::parse(text).map_err(value_error)?),
            (None, _) => None,
        };
        let settings = slung::DesignSettings {
            gains,
            flight: flight.cloned(),
            ..Default::default()
        };
        slung::registry::design(ControllerKind::Geometric, team, &self.reference, &settings)
            .map_err(value_error)
    }
}

/// The geometric controller of `team` holding `reference` (an Equilibrium) or tracking
/// it (a Plan); `gains` is a `[geometric]` TOML table (default: the documented gains,
/// and under `simulate`'s flight conditions those designed for the loop, the cascade
/// predicting across its latency, as the CLI's).
#[pyfunction]
#[pyo3(signature = (team, reference, gains=None))]
pub(crate) fn geometric(
    team: &PyTeam,
    reference: &Bound<'_, PyAny>,
    gains: Option<&str>,
) -> PyResult<PyGeometric> {
    let t = &team.team;
    let reference = reference_of(t, reference)?;
    // The table's values are checked now; what needs flight conditions (an observer,
    // an integral: a control rate) when `simulate` designs it for them.
    let parsed = gains
        .map(slung::control::geometric::GeometricGains::parse)
        .transpose()
        .map_err(value_error)?
        .unwrap_or_default();
    slung::control::geometric::GeometricController::new(t, reference.trajectory_arc(), parsed)
        .map_err(value_error)?;
    Ok(PyGeometric {
        reference,
        gains: gains.map(str::to_owned),
    })
}

/// The nonlinear MPC (slung::mpc) holding an Equilibrium or tracking a Plan; it runs at
/// the flight's control rate, so `simulate` needs flight conditions with `control_rate`.
#[pyclass(name = "Nmpc", module = "slung", frozen)]
pub(crate) struct PyNmpc {
    pub(crate) reference: Reference,
    pub(crate) settings: slung::mpc::NmpcSettings,
    pub(crate) times: std::sync::Arc<Mutex<Vec<f64>>>,
}

impl PyNmpc {
    /// Its design for `team` in `flight` (which must have a control rate).
    pub(crate) fn design(
        &self,
        team: &Team,
        flight: Option<&slung::flight::Flight>,
    ) -> PyResult<slung::Design> {
        let settings = slung::DesignSettings {
            nmpc: Some(self.settings.clone()),
            flight: flight.cloned(),
            ..Default::default()
        };
        slung::registry::design(ControllerKind::Nmpc, team, &self.reference, &settings).map_err(value_error)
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
/// every pair of quadrotors at least `separation` m apart if given, and with `env` (an
/// Environment) every body's clearance to its obstacles and bounds at least `margin` m at
/// every predicted node. It predicts across the latency and motor lag of the flight
/// `simulate` gives it; `observer` (s) adds a disturbance observer of that time
/// constant, `integral` (1/s) integral action on the load's position, `weights` the
/// diagonal weights (position, other, input; default the paper's 10, 1, 1),
/// `band_iterations` the QP iterations a step with the tension band may take (its
/// real-time budget; an iterate at the limit inside the band is flown).
#[pyfunction]
#[pyo3(signature = (team, reference, horizon=1.0, nodes=20, iterations=1, tension_band=None, tension_constraints=true, separation=None, env=None, margin=0.0, observer=None, integral=None, weights=None, band_iterations=5))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn nmpc(
    team: &PyTeam,
    reference: &Bound<'_, PyAny>,
    horizon: f64,
    nodes: usize,
    iterations: usize,
    tension_band: Option<(f64, f64)>,
    tension_constraints: bool,
    separation: Option<f64>,
    env: Option<&crate::world::PyEnvironment>,
    margin: f64,
    observer: Option<f64>,
    integral: Option<f64>,
    weights: Option<(f64, f64, f64)>,
    band_iterations: usize,
) -> PyResult<PyNmpc> {
    crate::world::check_margin(env, margin)?;
    let t = &team.team;
    if let Some((p, o, i)) = weights
        && !(p.is_finite() && o.is_finite() && i.is_finite() && p >= 0.0 && o >= 0.0 && i > 0.0)
    {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "weights: position and other must be finite and >= 0, input finite and > 0; got {p} {o} {i}"
        )));
    }
    let reference = reference_of(t, reference)?;
    let settings = slung::mpc::NmpcSettings {
        horizon,
        nodes,
        iterations,
        tension_band: tension_band.map(|(a, b)| [a, b]),
        tension_constraints,
        separation,
        clearance: env.map(|e| slung::mpc::ClearanceRows::new(std::sync::Arc::new(e.env.clone()), margin)),
        observer,
        integral,
        weights: weights.map(|(p, o, i)| slung::control::LqrWeights::diagonal(t.layout(), p, o, i)),
        band_iterations,
        ..Default::default()
    };
    let n = PyNmpc {
        reference,
        settings,
        times: Default::default(),
    };
    // Checked now, though it is designed for the flight `simulate` is given.
    slung::mpc::Nmpc::new(t, n.reference.trajectory_arc(), n.settings.clone()).map_err(value_error)?;
    Ok(n)
}
