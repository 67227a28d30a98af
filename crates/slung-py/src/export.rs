//! The MuJoCo export: `export_mjcf` and the state map `mujoco_state`.

use crate::convert::{value_error, vector};
use crate::equilibria::PyEquilibrium;
use crate::team::PyTeam;
use crate::world::PyEnvironment;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The team as a MuJoCo model (MJCF text), as `slung export mjcf` writes it: free bodies
/// `quad0`.. and `load` with their masses and inertias, rotor motors `quad{i}.u{j}` with
/// the mixer's yaw torque and `ctrlrange` [0, u_max], cables as tendons `cable{i}` that
/// pull beyond their length and never push, RK4 at `timestep`, the obstacles of `env` as
/// geoms (contacts off without one), and the keyframe `start`: an `Equilibrium`, a
/// `(state, input)` pair, or None for the closed-form formation at 30 degrees about the
/// origin with its hover thrusts. A damped cable is refused (MuJoCo's tendon damping is
/// two-sided). `mujoco_state` maps a slung state onto the model's `qpos`, `qvel`.
#[pyfunction]
#[pyo3(signature = (team, env=None, start=None, timestep=0.001))]
pub(crate) fn export_mjcf(
    team: &PyTeam,
    env: Option<&PyEnvironment>,
    start: Option<&Bound<'_, PyAny>>,
    timestep: f64,
) -> PyResult<String> {
    let t = &team.team;
    let lay = t.layout();
    let (x, u) = match start {
        None => {
            let eq = slung::symmetric_formation(t, 30f64.to_radians(), [0.0; 3], 0.0).map_err(value_error)?;
            (eq.state, eq.input)
        }
        Some(s) => {
            if let Ok(e) = s.downcast::<PyEquilibrium>() {
                let e = &e.get().eq;
                (e.state.clone(), e.input.clone())
            } else if let Ok((x, u)) = s.extract::<(Bound<'_, PyAny>, Bound<'_, PyAny>)>() {
                (
                    vector(&x, "start state", Some(lay.state_len()))?,
                    vector(&u, "start input", Some(lay.input_len()))?,
                )
            } else {
                return Err(PyValueError::new_err(
                    "start must be an Equilibrium or a (state, input) pair",
                ));
            }
        }
    };
    let settings = slung::export::MjcfSettings { timestep };
    slung::export::mjcf(t, env.map(|e| &e.env), (&x, &u), &settings).map_err(value_error)
}

/// MuJoCo's `(qpos, qvel)` of a slung state in a model from `export_mjcf`: each free
/// body's position and quaternion (w x y z), its world velocity and body rate; a point
/// load with the identity quaternion and no rate.
#[pyfunction]
pub(crate) fn mujoco_state(team: &PyTeam, x: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let t = &team.team;
    let x = vector(x, "state", Some(t.layout().state_len()))?;
    Ok(slung::export::mujoco_state(t, &x))
}

/// Each quadrotor's path of a plan (a `Plan` or a `DircolSolution`) as the piecewise
/// polynomials Crazyflie tools upload, as `slung export crazyflie` writes them: pieces
/// of degree 7 in x, y, z and yaw on local time, continuous to the jerk, every sample of
/// the plan (taken every `sample` s) within `tolerance` m. Returns one dict per
/// quadrotor: `csv` (`duration,x^0..x^7,y^0..y^7,z^0..z^7,yaw^0..yaw^7`, one row a
/// piece), `pieces` and `max_error` (m). Raises `ValueError` when a path needs more
/// pieces than a Crazyflie's trajectory memory holds (31).
#[pyfunction]
#[pyo3(signature = (plan, tolerance=1e-3, sample=0.01))]
pub(crate) fn export_crazyflie<'py>(
    py: Python<'py>,
    plan: &Bound<'py, PyAny>,
    tolerance: f64,
    sample: f64,
) -> PyResult<Vec<Bound<'py, pyo3::types::PyDict>>> {
    use slung::trajectory::Trajectory;
    if !(sample > 0.0 && sample <= 1.0) {
        return Err(PyValueError::new_err(format!(
            "sample must be in (0, 1] s, got {sample}"
        )));
    }
    let sampled = |t: &dyn Trajectory| -> PyResult<(Vec<f64>, Vec<f64>)> {
        let (a, b) = (t.start(), t.end());
        let count = ((b - a) / sample).ceil() as usize;
        if count > 10_000_000 {
            return Err(PyValueError::new_err(
                "the plan is too long for this sample spacing",
            ));
        }
        let d = t.layout().state_len();
        let times: Vec<f64> = (0..=count).map(|k| (a + k as f64 * sample).min(b)).collect();
        let mut states = vec![0.0; times.len() * d];
        for (k, &s) in times.iter().enumerate() {
            t.state(s, &mut states[k * d..(k + 1) * d]);
        }
        // Local times from the plan's start, as the Crazyflie flies them.
        Ok((times.iter().map(|s| s - a).collect(), states))
    };
    let (layout, (times, states)) = if let Ok(p) = plan.downcast::<crate::plans::PyPlan>() {
        let p = &p.get().plan;
        (p.layout(), sampled(p)?)
    } else if let Ok(c) = plan.downcast::<crate::plans::PyDircol>() {
        let t = &c.get().solution.trajectory;
        (t.layout(), sampled(t)?)
    } else {
        return Err(PyValueError::new_err("plan must be a Plan or a DircolSolution"));
    };
    let trajectories =
        slung::export::crazyflie_trajectories(layout, &times, &states, tolerance).map_err(value_error)?;
    trajectories
        .iter()
        .map(|c| {
            let d = pyo3::types::PyDict::new(py);
            d.set_item("csv", c.csv())?;
            d.set_item("pieces", c.pieces.len())?;
            d.set_item("max_error", c.max_error)?;
            Ok(d)
        })
        .collect()
}
