"""Type stubs of slung's compiled module. Arrays are float64 numpy arrays in C order;
shapes use n (quadrotors), S = state_len (13n + 6, or 13n + 13 with a rigid load),
E = error_len (12n + 6 or 12n + 12), M = input_len (4n), K = samples or knots."""

from collections.abc import Callable, Sequence
from os import PathLike
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike

class SolverError(RuntimeError):
    """A solver stopped without an answer."""
    status: str
    diagnostics: dict[str, Any]

class Layout:
    n: int
    state_len: int
    input_len: int
    error_len: int
    load_position: slice
    load_velocity: slice
    load_quaternion: slice | None
    load_rate: slice | None
    columns: list[str]
    def quad_position(self, i: int) -> slice: ...
    def quad_quaternion(self, i: int) -> slice: ...
    def quad_velocity(self, i: int) -> slice: ...
    def quad_rate(self, i: int) -> slice: ...
    def quad_input(self, i: int) -> slice: ...

class Team:
    name: str
    n: int
    gravity: float
    load_mass: float
    load_kind: Literal["point", "rigid"]
    load_inertia: list[float] | None
    attachments: list[list[float]] | None
    quadrotors: list[dict[str, Any]]
    cables: list[dict[str, float]]
    layout: Layout
    @staticmethod
    def open(name: str) -> Team: ...
    @staticmethod
    def from_toml(text: str) -> Team: ...
    @staticmethod
    def builtin() -> list[str]: ...
    def f(self, x: ArrayLike, u: ArrayLike) -> Array:
        """dx/dt, shape (S,)."""
    def jacobians(self, x: ArrayLike, u: ArrayLike) -> tuple[Array, Array]:
        """(A, B) in the error state, shapes (E, E) and (E, M)."""
    def tensions(self, x: ArrayLike) -> Array:
        """Cable tensions (N), shape (n,)."""

class Equilibrium:
    state: Array
    input: Array
    tensions: Array
    def __init__(self, team: Team, state: ArrayLike, input: ArrayLike) -> None: ...

class EquilibriumSolution:
    equilibrium: Equilibrium
    cost: float
    residual: float
    violation: float
    status: str
    iterations: int
    starts_tried: int
    wall_time: float

class Lqr:
    A: Array  # (E, E)
    B: Array  # (E, M)
    K: Array  # (M, E)
    S: Array  # (E, E)
    x_nominal: Array
    u_nominal: Array
    care_residual: float
    max_closed_loop_real: float
    def control(self, t: float, x: ArrayLike) -> Array: ...

class TimeVaryingLqr:
    times: Array  # (K,)
    A: Array  # (K, E, E), about the nominal at each knot
    B: Array  # (K, E, M)
    K: Array  # (K, M, E)
    S: Array  # (K, E, E)

class DiscreteLqr:
    Phi: Array  # (E, E), one control period
    Gamma: Array  # (E, M)
    K: Array  # (M, E), or (M, E + 3) with integral action
    S: Array
    rate: float
    dare_residual: float

class Geometric:
    """The geometric controller, holding an Equilibrium or tracking a Plan."""

class Nmpc:
    """The nonlinear MPC, holding an Equilibrium or tracking a Plan (needs a control rate)."""
    step_times: Array  # (steps,) wall time of each control step of the last simulate, s

class Trace:
    t: Array  # (K,)
    x: Array  # (K, S)
    u: Array  # (K, M)
    tension: Array  # (K, n)
    switches: list[tuple[float, int, Literal["taut", "slack"]]]
    commands: Array  # (K, M) with motor lag, else empty
    faults: list[tuple[float, str]]
    clearance: Array  # (K,) with env=, else empty
    estimate: Array  # (K, S) with sensors=, else empty
    sigma3: Array  # (K, E) with sensors=, else empty
    nees: Array  # (K, n + 1) with sensors=, else empty
    contacts: list[tuple[float, str, str]]  # (t, body, other)
    tightest: tuple[float, str, str, float] | None  # (t, body, other, value)
    stats: dict[str, float]
    columns: list[str]
    def to_csv(self) -> str: ...
    def to_pandas(self) -> Any: ...
    def __len__(self) -> int: ...

class Environment:
    obstacles: list[dict[str, Any]]
    bounds: tuple[list[float], list[float]] | None
    @staticmethod
    def open(path: str) -> Environment: ...
    @staticmethod
    def from_toml(text: str) -> Environment: ...
    def clearance(self, team: Team, state: ArrayLike) -> dict[str, Any] | None: ...
    def clearances(self, team: Team, state: ArrayLike) -> list[dict[str, Any]]: ...

class Plan:
    start: float
    end: float
    margins: dict[str, Any]
    violations: list[str]
    tightest: dict[str, Any] | None
    def state(self, t: float) -> Array: ...
    def input(self, t: float) -> Array: ...
    def sample(self, dt: float = 0.01) -> dict[str, Array]: ...
    def to_csv(self, dt: float = 0.01) -> str: ...

class DircolSolution:
    status: str
    iterations: int
    cost: float
    attempts: int
    wall_time: float
    quality: dict[str, Any]
    times: Array
    states: Array
    inputs: Array
    def sample(self, dt: float = 0.01) -> dict[str, Array]: ...

Controller = Lqr | TimeVaryingLqr | DiscreteLqr | Geometric | Nmpc | Equilibrium | Callable[[float, Array], ArrayLike]

def symmetric_formation(team: Team, cable_angle: float = ..., load_position: Sequence[float] = ..., yaw: float = 0.0) -> Equilibrium: ...
def rest_formation(team: Team, load: Sequence[float], quadrotors: Sequence[Sequence[float]],
                   load_attitude: Sequence[float] | None = None, yaw: Sequence[float] | None = None) -> Equilibrium: ...
def find_equilibrium(team: Team, *, delta: float | None = None, d_min: float | None = None, yaw: float | None = None,
                     seed: int | None = None, restarts: int | None = None) -> EquilibriumSolution: ...
def lqr(team: Team, at: Equilibrium | tuple[ArrayLike, ArrayLike], Q: ArrayLike | None = None, R: ArrayLike | None = None) -> Lqr: ...
def finite_horizon_lqr(team: Team, at: Equilibrium | tuple[ArrayLike, ArrayLike], horizon: float, Q: ArrayLike | None = None,
                       R: ArrayLike | None = None, Qf: ArrayLike | None = None) -> TimeVaryingLqr: ...
def tvlqr(team: Team, trajectory: Plan | DircolSolution, Q: ArrayLike | None = None, R: ArrayLike | None = None) -> TimeVaryingLqr: ...
def simulate(team: Team, controller: Controller, x0: ArrayLike, t_final: float = 10.0, sample_dt: float = 0.01,
             integrator: Literal["adaptive", "rk4"] = "adaptive", rtol: float = 1e-8, atol: float = 1e-8, dt: float = 0.001,
             flight: str | None = None, truth: Team | None = None, env: Environment | None = None,
             sensors: str | None = None, estimator: str = "default") -> Trace: ...
def dlqr(team: Team, at: Equilibrium | tuple[ArrayLike, ArrayLike], rate: float, integral: float | None = None) -> DiscreteLqr: ...
def geometric(team: Team, reference: Equilibrium | Plan, gains: str | None = None) -> Geometric: ...
def nmpc(team: Team, reference: Equilibrium | Plan, horizon: float = 1.0, nodes: int = 20, iterations: int = 1,
         tension_band: tuple[float, float] | None = None, tension_constraints: bool = True,
         separation: float | None = None, env: Environment | None = None, margin: float = 0.0,
         observer: float | None = None, integral: float | None = None,
         weights: tuple[float, float, float] | None = None, band_iterations: int = 5) -> Nmpc: ...
def report(trace: Trace, out_dir: str | PathLike[str], title: str = "run", env: Environment | None = None) -> str: ...
def plan(team: Team, waypoints: str | Sequence[dict[str, Any]], equilibrium: Equilibrium | None = None,
         tensions: Literal["share", "hold", "waypoints", "band"] = "share", band: tuple[float, float] | None = None,
         band_smoothing: float = 0.05, min_tension: float = 0.0, max_tilt: float | None = None, min_separation: float = 0.5,
         max_load_tilt: float | None = None, env: Environment | None = None, margin: float = 0.0) -> Plan: ...
def dircol(team: Team, start: Equilibrium, goal: Equilibrium, knots: int = 21, duration: float = 3.0,
           cost: Literal["none", "effort", "hover"] = "effort", taut: bool = True, taut_margin: float = 0.002,
           min_spacing: float | None = None, guess: Literal["paper", "flatness"] | None = None, seed: int | None = None,
           env: Environment | None = None, margin: float = 0.0, via: Sequence[Equilibrium] | None = None) -> DircolSolution: ...
def moved(team: Team, start: Equilibrium, offset: Sequence[float], yaw: float = 0.0) -> Equilibrium: ...
def plan_task(task: str, seed: int = 1, max_samples: int = 100000, speed: float = 1.0, duration: float | None = None,
              track: bool = False, controller: str | None = None) -> tuple[Plan | DircolSolution, dict[str, Any]]: ...
def bench_task(task: str, seed: int = 1, max_samples: int = 100000, speed: float = 1.0, duration: float | None = None,
               track: bool = False, controller: str | None = None) -> str: ...
TASK_TABLE_HEADER: str
def export_mjcf(team: Team, env: Environment | None = None, start: Equilibrium | tuple[ArrayLike, ArrayLike] | None = None,
                timestep: float = 0.001) -> str: ...
def mujoco_state(team: Team, x: ArrayLike) -> tuple[list[float], list[float]]: ...
def export_crazyflie(plan: Plan | DircolSolution, tolerance: float = 1e-3, sample: float = 0.01) -> list[dict[str, Any]]: ...
def sweep_shard(scenario: str = "paper3", *, runs: int = 100, seed: int = 0, controller: str = "lqr", equilibrium: str = "solve",
                cable_angle: float | None = None, waypoints: str | None = None, position: float = 0.0, velocity: float = 0.0,
                attitude: float = 0.0, rate: float = 0.0, load_offset: float = 0.0, slack_rise: float = 0.0,
                load_attitude: float = 0.0, attitude_tolerance: float = 1.0, exact: bool = False, t_final: float = 10.0,
                tolerance: float = 0.01, hold: float = 1.0, flight: str | None = None, integral: float | None = None,
                load_only: bool = False, settle_at_end: bool = False, truth: str | None = None,
                gains: str | None = None, shard: tuple[int, int] | None = None,
                threads: int | None = None, replay: int | None = None) -> str | Trace: ...
def merge_shards(parts: list[str]) -> str: ...
def write_whole(path: str | PathLike[str], text: str) -> None: ...
def shard_runs(runs: int, k: int, n: int) -> list[int]: ...
def experiment_slack_drop(team: Team, rise: float = 0.3, cable_angle: float = 30.0, t_final: float = 5.0) -> dict[str, Any]: ...
def experiment_lqr_catch(team: Team, equilibrium: Equilibrium, x0: ArrayLike, t_final: float = 10.0, flight: str | None = None,
                         discrete: bool = False, integral: float | None = None) -> dict[str, Any]: ...
def experiment_plan_track(team: Team, plan: Plan, offset: Sequence[float] | None = None,
                          attitude_offset: Sequence[float] | None = None, flight: str | None = None,
                          discrete: bool = False) -> dict[str, Any]: ...
def experiment_rigid_catch(team: Team, rise: float = 0.25, tilt: float = 10.0) -> dict[str, Any]: ...
def experiment_rigid_carry(team: Team, moved: Sequence[float] = (2.0, 0.0, 0.0), duration: float = 4.0,
                           attitude: Sequence[float] = (0.0, 0.0, 90.0), offset: Sequence[float] = (0.05, 0.0, 0.0),
                           attitude_offset: Sequence[float] = (0.0, 5.0, 0.0)) -> dict[str, Any]: ...
def experiment_outdoor_catch(team: Team, equilibrium: Equilibrium, plan: Plan, flight: str, runs: int = 100,
                             tolerance: float = 0.02, hold: float = 2.0, rise: float = 0.3,
                             integral: float = 1e4) -> dict[str, Any]: ...
def experiment_lost_vehicle(team: Team, lost: int = 0, t_fault: float = 3.0, control_rate: float = 100.0) -> dict[str, Any]: ...
