"""slung: plan, simulate and control a team of quadrotors carrying a cable-suspended load.

The Python face of the Rust library (crates/slung): numpy arrays in and out (float64,
C order), MODEL.md's layouts and units, Python exceptions (``ValueError`` for bad input,
``SolverError`` for a solver that stopped without an answer). Long calls release the GIL
and stop on Ctrl-C (``KeyboardInterrupt``).

>>> import slung
>>> team = slung.Team.open("paper3")
>>> eq = slung.find_equilibrium(team).equilibrium
>>> design = slung.lqr(team, eq)
>>> trace = slung.simulate(team, design, eq.state, t_final=1.0)
>>> trace.x.shape
(101, 45)
"""

from ._slung import (
    DircolSolution,
    DiscreteLqr,
    Environment,
    Geometric,
    Equilibrium,
    EquilibriumSolution,
    Layout,
    Lqr,
    Nmpc,
    Plan,
    SolverError,
    Team,
    TimeVaryingLqr,
    Trace,
    dircol,
    dlqr,
    find_equilibrium,
    geometric,
    finite_horizon_lqr,
    lqr,
    moved,
    nmpc,
    plan,
    plan_task,
    bench_task,
    export_crazyflie,
    export_mjcf,
    mujoco_state,
    TASK_TABLE_HEADER,
    report,
    simulate,
    symmetric_formation,
    rest_formation,
    tvlqr,
)
from .sweeps import frame, merge_shards, replay, shard_runs, sweep, sweep_shard

__all__ = [
    "DircolSolution",
    "DiscreteLqr",
    "Environment",
    "Geometric",
    "Equilibrium",
    "EquilibriumSolution",
    "Layout",
    "Lqr",
    "Nmpc",
    "Plan",
    "SolverError",
    "Team",
    "TimeVaryingLqr",
    "Trace",
    "dircol",
    "dlqr",
    "find_equilibrium",
    "geometric",
    "finite_horizon_lqr",
    "lqr",
    "moved",
    "nmpc",
    "plan",
    "plan_task",
    "bench_task",
    "export_crazyflie",
    "export_mjcf",
    "mujoco_state",
    "TASK_TABLE_HEADER",
    "report",
    "simulate",
    "symmetric_formation",
    "rest_formation",
    "tvlqr",
    "frame",
    "merge_shards",
    "shard_runs",
    "replay",
    "sweep",
    "sweep_shard",
]
