//! Python bindings of slung (`crates/slung-py/README.md`). A thin layer: conversions
//! between numpy arrays and the library's slices, Python exceptions for the library's
//! errors, and the GIL (released in every long call, which checks for Ctrl-C). Every
//! algorithm is the Rust library's.

use pyo3::prelude::*;

mod controllers;
mod convert;
mod equilibria;
mod experiments;
mod export;
mod plans;
mod report;
mod simulate;
mod sweeps;
mod team;
mod world;

pub(crate) use controllers::*;
pub(crate) use convert::*;
pub(crate) use equilibria::*;
pub(crate) use simulate::*;
pub(crate) use team::*;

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
    m.add_class::<world::PyEnvironment>()?;
    m.add_class::<PyDiscreteLqr>()?;
    m.add_class::<PyGeometric>()?;
    m.add_class::<PyNmpc>()?;
    m.add_function(wrap_pyfunction!(dlqr, m)?)?;
    m.add_function(wrap_pyfunction!(geometric, m)?)?;
    m.add_function(wrap_pyfunction!(nmpc, m)?)?;
    m.add_class::<plans::PyPlan>()?;
    m.add_class::<plans::PyDircol>()?;
    m.add_function(wrap_pyfunction!(symmetric_formation, m)?)?;
    m.add_function(wrap_pyfunction!(equilibria::rest_formation, m)?)?;
    m.add_function(wrap_pyfunction!(find_equilibrium, m)?)?;
    m.add_function(wrap_pyfunction!(lqr, m)?)?;
    m.add_function(wrap_pyfunction!(finite_horizon_lqr, m)?)?;
    m.add_function(wrap_pyfunction!(tvlqr, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(report::report, m)?)?;
    m.add_function(wrap_pyfunction!(plans::plan, m)?)?;
    m.add_function(wrap_pyfunction!(plans::dircol, m)?)?;
    m.add_function(wrap_pyfunction!(plans::moved, m)?)?;
    m.add_function(wrap_pyfunction!(plans::plan_task, m)?)?;
    m.add_function(wrap_pyfunction!(plans::bench_task, m)?)?;
    m.add_function(wrap_pyfunction!(export::export_mjcf, m)?)?;
    m.add_function(wrap_pyfunction!(export::mujoco_state, m)?)?;
    m.add_function(wrap_pyfunction!(export::export_crazyflie, m)?)?;
    m.add("TASK_TABLE_HEADER", slung::pipeline::TASK_TABLE_HEADER)?;
    m.add_function(wrap_pyfunction!(sweeps::sweep_shard, m)?)?;
    m.add_function(wrap_pyfunction!(sweeps::write_whole, m)?)?;
    m.add_function(wrap_pyfunction!(experiments::experiment_slack_drop, m)?)?;
    m.add_function(wrap_pyfunction!(experiments::experiment_lqr_catch, m)?)?;
    m.add_function(wrap_pyfunction!(experiments::experiment_plan_track, m)?)?;
    m.add_function(wrap_pyfunction!(experiments::experiment_rigid_catch, m)?)?;
    m.add_function(wrap_pyfunction!(experiments::experiment_rigid_carry, m)?)?;
    m.add_function(wrap_pyfunction!(experiments::experiment_outdoor_catch, m)?)?;
    m.add_function(wrap_pyfunction!(experiments::experiment_lost_vehicle, m)?)?;
    m.add_function(wrap_pyfunction!(sweeps::merge_shards, m)?)?;
    m.add_function(wrap_pyfunction!(sweeps::shard_runs, m)?)?;
    Ok(())
}
