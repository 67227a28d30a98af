//! The library's experiments (`slung::pipeline`), one function each: settings as keyword
//! arguments, the result as a dict of figures and `Trace`s. `python/slung/experiments.py`
//! gives them their short names.

use crate::plans::PyPlan;
use crate::{PyEquilibrium, PyTeam, PyTrace, flight, interruptible, value_error, vector};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use slung::Team;
use slung::pipeline::{
    LostVehicle, LqrCatch, OutdoorCatch, PlanTrack, PlanTrackRun, RecoveryReport, RigidCarry, RigidCatch,
    SeededCatch, SlackDrop,
};

fn trace(team: &Team, t: slung::Trace) -> PyTrace {
    PyTrace {
        trace: t,
        team: team.clone(),
    }
}

fn tracked<'py>(py: Python<'py>, team: &Team, run: PlanTrackRun) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("rms_load_error", run.rms_load_error)?;
    d.set_item("max_load_error", run.max_load_error)?;
    d.set_item("final_load_error", run.final_load_error)?;
    d.set_item("attitude_error", run.attitude_error.to_vec())?;
    d.set_item(
        "slack_intervals",
        run.slack
            .iter()
            .map(|s| (s.cable, s.from, s.to))
            .collect::<Vec<_>>(),
    )?;
    d.set_item("trace", trace(team, run.trace))?;
    Ok(d)
}

/// The slack-start drop: the closed-form formation (cables `cable_angle` degrees from
/// vertical) with the load raised `rise` m, hover thrusts held open loop for `t_final` s.
#[pyfunction]
#[pyo3(signature = (team, rise=0.3, cable_angle=30.0, t_final=5.0))]
pub(crate) fn experiment_slack_drop<'py>(
    py: Python<'py>,
    team: &PyTeam,
    rise: f64,
    cable_angle: f64,
    t_final: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let mut e = SlackDrop {
        rise,
        cable_angle: cable_angle.to_radians(),
        ..SlackDrop::default()
    };
    e.settings.t_final = t_final;
    let t = &team.team;
    let r = interruptible(py, || e.run(t, None))?.map_err(value_error)?;
    let d = PyDict::new(py);
    d.set_item("first_all_taut", r.first_all_taut)?;
    d.set_item("max_tension", r.max_tension)?;
    d.set_item("equilibrium_tension", r.equilibrium_tension)?;
    d.set_item("trace", trace(t, r.trace))?;
    Ok(d)
}

/// The paper's Fig. 4: LQR about `equilibrium` from `x0` for `t_final` s; under `flight`
/// (a flight file's TOML) the continuous gain held, or with `discrete` the discrete LQR
/// at its control rate (integral action of weight `integral` on the load).
#[pyfunction]
#[pyo3(signature = (team, equilibrium, x0, t_final=10.0, flight=None, discrete=false, integral=None))]
pub(crate) fn experiment_lqr_catch<'py>(
    py: Python<'py>,
    team: &PyTeam,
    equilibrium: &PyEquilibrium,
    x0: &Bound<'py, PyAny>,
    t_final: f64,
    flight: Option<&str>,
    discrete: bool,
    integral: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let t = &team.team;
    let x0 = vector(x0, "x0", Some(t.layout().state_len()))?;
    let mut e = LqrCatch {
        flight: self::flight(t, flight)?,
        discrete,
        integral,
        ..LqrCatch::default()
    };
    e.settings.t_final = t_final;
    let eq = &equilibrium.eq;
    let r = interruptible(py, || e.run(t, eq, &x0))?.map_err(value_error)?;
    let d = PyDict::new(py);
    d.set_item("first_all_taut", r.first_all_taut)?;
    d.set_item("stays_taut_from", r.stays_taut_from)?;
    d.set_item("final_load_error", r.final_load_error)?;
    d.set_item("final_quad_error", r.final_quad_error)?;
    d.set_item("trace", trace(t, r.trace))?;
    Ok(d)
}

/// The paper's Fig. 6: TVLQR tracking `plan` from its start moved by `offset` (m) and,
/// for a rigid load, turned by `attitude_offset` (a body-frame rotation vector, degrees);
/// under `flight`, with `discrete` the discrete TVLQR on its control grid.
#[pyfunction]
#[pyo3(signature = (team, plan, offset=None, attitude_offset=None, flight=None, discrete=false))]
pub(crate) fn experiment_plan_track<'py>(
    py: Python<'py>,
    team: &PyTeam,
    plan: &PyPlan,
    offset: Option<[f64; 3]>,
    attitude_offset: Option<[f64; 3]>,
    flight: Option<&str>,
    discrete: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let t = &team.team;
    let e = PlanTrack {
        flight: self::flight(t, flight)?,
        discrete,
        ..PlanTrack::default()
    };
    let p = &plan.plan;
    let r = interruptible(py, || {
        e.run_offset(t, p, offset.as_ref(), attitude_offset.as_ref())
    })?
    .map_err(value_error)?;
    tracked(py, t, r)
}

/// A rigid load raised `rise` m and tilted `tilt` degrees, caught by LQR about its
/// solved equilibrium (10 s).
#[pyfunction]
#[pyo3(signature = (team, rise=0.25, tilt=10.0))]
pub(crate) fn experiment_rigid_catch<'py>(
    py: Python<'py>,
    team: &PyTeam,
    rise: f64,
    tilt: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let t = &team.team;
    let e = RigidCatch {
        rise,
        tilt: tilt.to_radians(),
        ..RigidCatch::default()
    };
    let r = interruptible(py, || e.run(t))?.map_err(value_error)?;
    let d = PyDict::new(py);
    d.set_item("equilibrium_cost", r.solution.cost)?;
    d.set_item("equilibrium_residual", r.solution.residual)?;
    d.set_item("care_residual", r.lqr.care.residual)?;
    d.set_item("final_position_error", r.final_position_error)?;
    d.set_item("final_attitude_error", r.final_attitude_error)?;
    d.set_item(
        "equilibrium",
        PyEquilibrium {
            eq: r.solution.equilibrium,
        },
    )?;
    d.set_item("trace", trace(t, r.trace))?;
    Ok(d)
}

/// A rigid load carried `moved` m in `duration` s while it turns to `attitude` (Z-Y-X
/// roll, pitch, yaw in degrees), planned by flatness and tracked by TVLQR from
/// `offset` m and `attitude_offset` degrees off.
#[pyfunction]
#[pyo3(signature = (team, moved=[2.0, 0.0, 0.0], duration=4.0, attitude=[0.0, 0.0, 90.0], offset=[0.05, 0.0, 0.0], attitude_offset=[0.0, 5.0, 0.0]))]
pub(crate) fn experiment_rigid_carry<'py>(
    py: Python<'py>,
    team: &PyTeam,
    moved: [f64; 3],
    duration: f64,
    attitude: [f64; 3],
    offset: [f64; 3],
    attitude_offset: [f64; 3],
) -> PyResult<Bound<'py, PyDict>> {
    let t = &team.team;
    let e = RigidCarry {
        moved,
        duration,
        attitude: attitude.map(f64::to_radians),
        offset,
        attitude_offset,
        ..RigidCarry::default()
    };
    let r = interruptible(py, || e.run(t))?.map_err(value_error)?;
    let d = tracked(py, t, r.track)?;
    d.set_item("plan_wall_time", r.plan_wall)?;
    d.set_item("violations", r.violations.clone())?;
    d.set_item(
        "plan",
        PyPlan {
            plan: r.plan,
            violations: r.violations,
            world: None,
        },
    )?;
    Ok(d)
}

fn seeded(runs: &[SeededCatch]) -> Vec<(u64, Option<f64>, f64, f64)> {
    runs.iter()
        .map(|r| {
            (
                r.seed,
                r.settling_time,
                r.max_load_error_held,
                r.rms_load_error_held,
            )
        })
        .collect()
}

/// Fig. 4 under `flight` (a flight file's TOML, with a control rate) over `runs` seeds:
/// the discrete LQR with integral action against the paper's gain held, and `plan`
/// tracked by TVLQR held and by discrete TVLQR. Seeded runs are `(seed, settling_time,
/// max_load_error_held, rms_load_error_held)`; `settled` counts those within `tolerance`
/// m for the last `hold` s.
#[pyfunction]
#[pyo3(signature = (team, equilibrium, plan, flight, runs=100, tolerance=0.02, hold=2.0, rise=0.3, integral=1e4))]
pub(crate) fn experiment_outdoor_catch<'py>(
    py: Python<'py>,
    team: &PyTeam,
    equilibrium: &PyEquilibrium,
    plan: &PyPlan,
    flight: &str,
    runs: usize,
    tolerance: f64,
    hold: f64,
    rise: f64,
    integral: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let t = &team.team;
    let Some(f) = self::flight(t, Some(flight))? else {
        unreachable!("a flight was given")
    };
    if !(1..=slung::pipeline::MAX_RUNS).contains(&runs) {
        return Err(value_error(format!(
            "runs must be from 1 to {}, got {runs}",
            slung::pipeline::MAX_RUNS
        )));
    }
    let e = OutdoorCatch {
        runs,
        tolerance,
        hold,
        rise,
        integral,
        ..OutdoorCatch::new(f)
    };
    let (eq, p) = (&equilibrium.eq, &plan.plan);
    let r = interruptible(py, || e.run(t, eq, p))?.map_err(value_error)?;
    let d = PyDict::new(py);
    d.set_item("settled", r.settled(&r.digital, hold))?;
    d.set_item("paper_settled", r.settled(&r.held, hold))?;
    d.set_item("digital", seeded(&r.digital))?;
    d.set_item("held", seeded(&r.held))?;
    d.set_item("trace", trace(t, r.shown.trace))?;
    d.set_item("plan_held", tracked(py, t, r.plan_held)?)?;
    d.set_item("plan_digital", tracked(py, t, r.plan_digital)?)?;
    Ok(d)
}

fn report<'py>(py: Python<'py>, r: &RecoveryReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("switched_at", r.switched_at)?;
    d.set_item("warm_start", r.warm)?;
    d.set_item("equilibrium_wall_time", r.equilibrium_wall)?;
    d.set_item("lqr_wall_time", r.lqr_wall)?;
    d.set_item("failure", r.failure.clone())?;
    d.set_item(
        "equilibrium",
        r.equilibrium.clone().map(|eq| PyEquilibrium { eq }),
    )?;
    Ok(d)
}

/// A lost vehicle in a hover under LQR at `control_rate` Hz: cable `lost` breaking at
/// `t_fault` s, flown alone and with the supervisor, and quadrotor `lost` stopping,
/// supervised (15 s each).
#[pyfunction]
#[pyo3(signature = (team, lost=0, t_fault=3.0, control_rate=100.0))]
pub(crate) fn experiment_lost_vehicle<'py>(
    py: Python<'py>,
    team: &PyTeam,
    lost: usize,
    t_fault: f64,
    control_rate: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let t = &team.team;
    let e = LostVehicle {
        lost,
        t_fault,
        control_rate,
        ..LostVehicle::default()
    };
    let r = interruptible(py, || e.run(t))?.map_err(value_error)?;
    let d = PyDict::new(py);
    d.set_item("equilibrium", PyEquilibrium { eq: r.equilibrium })?;
    d.set_item("alone", trace(t, r.alone))?;
    d.set_item("recovered", trace(t, r.recovered))?;
    d.set_item("recovery", report(py, &r.report)?)?;
    d.set_item("stopped", trace(t, r.stopped))?;
    d.set_item("stopped_recovery", report(py, &r.stopped_report)?)?;
    Ok(d)
}
