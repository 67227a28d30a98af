"""The Python binding: every entry point, arrays equal to the CLI's files for the same
run (to the last bit: both print shortest round-trip numbers), a Python controller that
gives the built-in one's run, the right exceptions for bad input, a Dask LocalCluster
sweep byte-identical to ``slung sweep``, and Ctrl-C during a long simulation.

The CLI comparisons run the ``slung`` binary: ``SLUNG_BIN`` names it, else the
repository's ``target/release/slung`` (``cargo build --release`` makes it).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import slung
import slung.experiments

REPO = Path(__file__).resolve().parents[3]


def slung_bin() -> str:
    for candidate in (os.environ.get("SLUNG_BIN"), str(REPO / "target" / "release" / "slung"), shutil.which("slung")):
        if candidate and os.path.exists(candidate):
            return candidate
    pytest.fail("the slung binary is needed for the CLI comparisons: set SLUNG_BIN or run cargo build --release")


def cli(*args: str, status: int = 0) -> subprocess.CompletedProcess:
    out = subprocess.run([slung_bin(), *args], capture_output=True, text=True, timeout=600)
    assert out.returncode == status, out.stderr
    return out


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    data = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return header, data


@pytest.fixture(scope="module")
def paper3():
    return slung.Team.open("paper3")


def formation(team):
    return slung.symmetric_formation(team, math.radians(30.0))


# -- Team, layout, dynamics --------------------------------------------------------


def test_team_properties_and_layout(paper3):
    assert paper3.n == 3 and paper3.name == "paper3" and paper3.load_kind == "point"
    assert paper3.quadrotors[0]["mass"] == 0.775 and paper3.cables[0]["length"] == 1.0
    lay = paper3.layout
    assert (lay.state_len, lay.input_len, lay.error_len) == (45, 12, 42)
    assert lay.quad_position(1) == slice(13, 16)
    assert lay.load_position == slice(39, 42) and lay.load_velocity == slice(42, 45)
    assert lay.load_quaternion is None
    assert lay.columns[:2] == ["t", "quad0.x"] and len(lay.columns) == 1 + 45 + 12 + 3
    with pytest.raises(IndexError):
        lay.quad_position(3)
    box = slung.Team.open("box4")
    assert box.load_kind == "rigid" and box.layout.load_quaternion == slice(55, 59)
    assert box.attachments[0] == [0.4, 0.0, 0.1]
    text = "[load]\nmass = 0.7\n[team]\ncount = 2\n"
    t = slung.Team.from_toml(text)
    assert t.n == 2 and t.load_mass == 0.7
    assert "paper3" in slung.Team.builtin()


def test_f_and_jacobians(paper3):
    eq = formation(paper3)
    dx = paper3.f(eq.state, eq.input)
    assert dx.dtype == np.float64 and dx.shape == (45,)
    # The closed-form formation is an equilibrium to rounding.
    assert np.max(np.abs(dx)) < 1e-12
    # Lists work too, with the same answer.
    assert np.array_equal(paper3.f(list(eq.state), list(eq.input)), dx)
    a, b = paper3.jacobians(eq.state, eq.input)
    assert a.shape == (42, 42) and b.shape == (42, 12)
    # B against a central difference of f in the input (velocity and rate rows).
    h = 1e-6
    u = eq.input.copy()
    u[0] += h
    up = paper3.f(eq.state, u)
    u[0] -= 2 * h
    um = paper3.f(eq.state, u)
    fd = (up - um) / (2 * h)
    lay = paper3.layout
    # Quad 0's velocity rows: state 7..10, error 6..9.
    assert np.allclose(fd[7:10], b[6:9, 0], atol=1e-8)
    assert np.allclose(paper3.tensions(eq.state), eq.tensions)
    assert lay.state_len == len(eq.state)


def test_lqr_matches_the_cli_json(tmp_path, paper3):
    out = tmp_path / "gains.json"
    cli("lqr", "--scenario", "paper3", "--out", str(out))
    j = json.loads(out.read_text())
    design = slung.lqr(paper3, formation(paper3))
    for key in ("A", "B", "K", "S"):
        assert np.array_equal(np.array(j[key.lower()]), getattr(design, key)), key
    assert design.care_residual < 1e-11
    # (x, u) pairs work as well as an Equilibrium.
    eq = formation(paper3)
    assert np.array_equal(slung.lqr(paper3, (eq.state, eq.input)).K, design.K)


def test_simulate_matches_the_cli_csv(tmp_path, paper3):
    out = tmp_path / "run.csv"
    cli("simulate", "--scenario", "paper3", "--controller", "lqr", "--start", "slack-drop", "0.3",
        "--t-final", "3", "--out", str(out))
    eq = formation(paper3)
    x0 = eq.state.copy()
    x0[paper3.layout.load_position.start + 2] += 0.3
    trace = slung.simulate(paper3, slung.lqr(paper3, eq), x0, t_final=3.0)
    assert trace.to_csv() == out.read_text()
    header, data = read_csv(out)
    assert header == trace.columns
    assert np.array_equal(data[:, 0], trace.t)
    assert np.array_equal(data[:, 1:46], trace.x)
    assert np.array_equal(data[:, 46:58], trace.u)
    assert np.array_equal(data[:, 58:61], trace.tension)
    assert len(trace.switches) > 0 and trace.switches[0][2] in ("taut", "slack")
    frame = trace.to_pandas()
    assert list(frame.columns) == header and np.array_equal(frame["load.z"].to_numpy(), data[:, header.index("load.z")])
    assert trace.stats["steps"] > 0 and len(trace) == len(trace.t)


BALL = '[[obstacle]]\nkind = "sphere"\ncenter = [0.0, 0.0, -0.1]\nradius = 0.1\n'


def test_environments_clearances_and_contacts_match_the_cli(tmp_path, paper3):
    env_file = tmp_path / "ball.toml"
    env_file.write_text(BALL)
    env = slung.Environment.open(str(env_file))
    assert env.obstacles == [{"kind": "sphere", "center": [0.0, 0.0, -0.1], "radius": 0.1}] and env.bounds is None
    eq = formation(paper3)
    # The load (a point: radius 0) rests on the ball's top.
    c = env.clearance(paper3, eq.state)
    assert c["body"] == "load" and c["other"] == "obstacle 0" and abs(c["value"]) < 1e-15
    # The gradient in the configuration: the load's z moves the clearance one for one.
    n = paper3.n
    assert c["gradient"].shape == (3 * n + 3,) and abs(c["gradient"][3 * n + 2] - 1.0) < 1e-12
    assert len(env.clearances(paper3, eq.state)) == 7 + 3 + 6
    # A drop onto the ball: the same bytes and contacts as `slung simulate --env`.
    out = tmp_path / "run.csv"
    summary = json.loads(cli("simulate", "--controller", "lqr", "--start", "slack-drop", "0.3", "--t-final", "1",
                             "--env", str(env_file), "--json", "--out", str(out)).stdout)
    x0 = eq.state.copy()
    x0[paper3.layout.load_position.start + 2] += 0.3
    trace = slung.simulate(paper3, slung.lqr(paper3, eq), x0, t_final=1.0, env=env)
    assert trace.to_csv() == out.read_text()
    assert [(t, b, o) for t, b, o in trace.contacts] == [(c["t"], c["body"], c["other"]) for c in summary["contacts"]]
    assert trace.tightest[3] == summary["clearance"]["least"] < 0.0
    assert trace.clearance.shape == trace.t.shape
    # A collocation past a short post beside the straight line keeps clear of it.
    post = slung.Environment.from_toml('[[obstacle]]\nkind = "cylinder"\ncenter = [1.0, 0.1, 0.0]\nradius = 0.05\nheight = 0.6\n')
    goal = slung.moved(paper3, eq, [2.0, 0.0, 0.0])
    sol = slung.dircol(paper3, eq, goal, taut=False, min_spacing=0.46, env=post, margin=0.03)
    least = min(post.clearance(paper3, x)["value"] for x in sol.sample(0.001)["x"])
    assert least >= 0.0, least
    # An NMPC keeping clear of it is built (and refuses a bad margin).
    assert slung.nmpc(paper3, eq, env=env, margin=0.02) is not None
    with pytest.raises(ValueError, match="margin must be a clearance"):
        slung.nmpc(paper3, eq, env=env, margin=-1.0)
    with pytest.raises(ValueError, match="give env= too"):
        slung.dircol(paper3, eq, goal, margin=0.1)
    # The report draws the world: a clearance plot beside the others.
    index = slung.report(trace, tmp_path / "rep", env=env)
    assert list((tmp_path / "rep").rglob("clearance.svg")) and "contacts" in Path(index).read_text()
    with pytest.raises(ValueError, match=r"obstacle\[0\]\.radius"):
        slung.Environment.from_toml('[[obstacle]]\nkind = "sphere"\ncenter = [0.0, 0.0, 0.0]\nradius = -1.0\n')


def test_a_formation_on_the_way_guides_the_collocation_through_a_window():
    data = Path(__file__).resolve().parents[2] / "slung" / "tests" / "data" / "dynobench"
    cf3 = slung.Team.open(str(data / "crazyflie3.toml"))
    env = slung.Environment.open(str(data / "window_3robots.env.toml"))
    start = slung.rest_formation(cf3, [-0.5, 0.0, 0.0], [[-0.499784871421, 0.270151067278, 0.420735492404],
                                                         [-0.229848847066, 0.0, 0.420735492404],
                                                         [-0.632444526124, -0.235457199787, 0.420735492404]])
    # In a line along x, every cable in the x-z plane: narrow enough for the 0.4 m gap.
    s, c = 0.5 * math.sin(math.radians(40)), 0.5 * math.cos(math.radians(40))
    via = [slung.rest_formation(cf3, [x, 0.0, 0.0], [[x, 0.0, 0.5], [x + s, 0.0, c], [x - s, 0.0, c]]) for x in (0.0, 0.5, 1.0)]
    # Each is at rest: every state derivative zero to rounding.
    assert max(np.abs(cf3.f(v.state, v.input)).max() for v in via) < 1e-9
    goal = slung.moved(cf3, start, [2.0, 0.0, 0.0])
    sol = slung.dircol(cf3, start, goal, knots=31, duration=2.5, taut_margin=0.0002, min_spacing=0.21,
                       env=env, margin=0.03, via=via)
    least = min(env.clearance(cf3, x)["value"] for x in sol.sample(0.001)["x"])
    assert sol.status == "Solved" and least >= 0.0, least
    with pytest.raises(ValueError, match="drop guess="):
        slung.dircol(cf3, start, goal, guess="paper", via=via)
    with pytest.raises(ValueError, match="has 1 positions for a team of 3"):
        slung.rest_formation(cf3, [0.0, 0.0, 0.0], [[0.0, 0.0, 0.5]])


def test_a_python_controller_gives_the_built_in_run(paper3):
    eq = formation(paper3)
    design = slung.lqr(paper3, eq)
    x0 = eq.state.copy()
    x0[paper3.layout.load_position] += [0.05, -0.02, 0.1]
    built_in = slung.simulate(paper3, design, x0, t_final=2.0)
    calls = []

    def k(t, x):
        calls.append(t)
        return design.control(t, x)

    python = slung.simulate(paper3, k, x0, t_final=2.0)
    assert len(calls) > 100
    assert np.array_equal(built_in.x, python.x) and np.array_equal(built_in.u, python.u)
    # The thrusts held open loop, as an Equilibrium or a callable.
    held = slung.simulate(paper3, eq, eq.state, t_final=1.0)
    same = slung.simulate(paper3, lambda t, x: eq.input, eq.state, t_final=1.0)
    assert np.array_equal(held.x, same.x)


OUTDOOR = (REPO / "scenarios" / "flight" / "outdoor.toml").read_text()


def test_flight_conditions_and_the_digital_controller_match_the_cli(tmp_path, paper3):
    out = tmp_path / "outdoor.csv"
    cli("simulate", "--scenario", "paper3", "--controller", "dlqr", "--integral", "1e4", "--flight",
        str(REPO / "scenarios" / "flight" / "outdoor.toml"), "--start", "slack-drop", "0.3", "--t-final", "3",
        "--out", str(out))
    eq = formation(paper3)
    x0 = eq.state.copy()
    x0[paper3.layout.load_position.start + 2] += 0.3
    d = slung.dlqr(paper3, eq, 100.0, integral=1e4)
    assert d.rate == 100.0 and d.dare_residual < 1e-12 and d.Phi.shape == (42, 42)
    trace = slung.simulate(paper3, d, x0, t_final=3.0, flight=OUTDOOR)
    assert trace.to_csv() == out.read_text()
    assert trace.commands.shape == trace.u.shape and trace.faults == []
    with pytest.raises(ValueError, match="control_rate"):
        slung.simulate(paper3, d, x0, t_final=1.0)
    with pytest.raises(ValueError, match="flight"):
        slung.simulate(paper3, d, x0, t_final=1.0, flight="[flight]\ncontrol_rate = -5.0\n")


def test_the_geometric_controller_and_a_wrong_model_match_the_cli(tmp_path, paper3):
    out = tmp_path / "geometric.csv"
    cli("simulate", "--scenario", "paper3", "--controller", "geometric", "--start", "slack-drop", "0.2",
        "--t-final", "3", "--truth", "paper3", "--out", str(out))
    eq = formation(paper3)
    x0 = eq.state.copy()
    x0[paper3.layout.load_position.start + 2] += 0.2
    trace = slung.simulate(paper3, slung.geometric(paper3, eq), x0, t_final=3.0, truth=paper3)
    assert trace.to_csv() == out.read_text()
    heavy = slung.Team.from_toml("[load]\nmass = 0.65\n[team]\ncount = 3\n")
    wrong = slung.simulate(paper3, slung.lqr(paper3, eq), eq.state, t_final=3.0, truth=heavy)
    assert wrong.x[-1][paper3.layout.load_position.start + 2] < eq.state[paper3.layout.load_position.start + 2]
    with pytest.raises(ValueError, match="truth"):
        slung.simulate(paper3, eq, eq.state, truth=slung.Team.open("paper2"))
    with pytest.raises(ValueError):
        slung.geometric(paper3, eq, gains="[geometric]\nload_frequency = -1.0\n")


def test_the_geometric_controller_under_flight_conditions_matches_the_cli(tmp_path, paper3):
    # Designed for the loop the flight gives it (gains, prediction across the latency),
    # a gains file's absent keys included, as `slung simulate --gains --flight` is.
    gains = (REPO / "scenarios" / "gains" / "geometric_observer.toml")
    out = tmp_path / "geometric_outdoor.csv"
    cli("simulate", "--scenario", "paper3", "--controller", "geometric", "--gains", str(gains), "--flight",
        str(REPO / "scenarios" / "flight" / "outdoor.toml"), "--start", "slack-drop", "0.3", "--t-final", "2",
        "--out", str(out))
    eq = formation(paper3)
    x0 = eq.state.copy()
    x0[paper3.layout.load_position.start + 2] += 0.3
    c = slung.geometric(paper3, eq, gains=gains.read_text())
    trace = slung.simulate(paper3, c, x0, t_final=2.0, flight=OUTDOOR)
    assert trace.to_csv() == out.read_text()


def test_the_nmpc_matches_the_cli_and_reports_its_step_times(tmp_path, paper3):
    out = tmp_path / "nmpc.csv"
    rate = "[flight]\ncontrol_rate = 50.0\n"
    (tmp_path / "f.toml").write_text(rate)
    # The load falls onto slack cables, so the tension band has no point inside it at
    # half the steps: the CLI writes the run and exits 3 saying so.
    failed = cli("simulate", "--scenario", "paper3", "--controller", "nmpc", "--flight", str(tmp_path / "f.toml"),
                 "--start", "slack-drop", "0.1", "--t-final", "1", "--out", str(out), status=3)
    assert "the tension band was dropped" in failed.stderr
    eq = formation(paper3)
    x0 = eq.state.copy()
    x0[paper3.layout.load_position.start + 2] += 0.1
    controller = slung.nmpc(paper3, eq)
    trace = slung.simulate(paper3, controller, x0, t_final=1.0, flight=rate)
    assert trace.to_csv() == out.read_text()
    assert controller.step_times.shape == (51,) and (controller.step_times > 0).all()
    with pytest.raises(ValueError, match="control rate"):
        slung.simulate(paper3, controller, x0, t_final=1.0)
    with pytest.raises(ValueError, match="tension_band"):
        slung.nmpc(paper3, eq, tension_band=(3.0, 1.0))
    with pytest.raises(ValueError, match="separation"):
        slung.nmpc(paper3, eq, separation=-1.0)
    with pytest.raises(ValueError, match="band_iterations must be at least 1"):
        slung.nmpc(paper3, eq, band_iterations=0)
    # With a separation the CLI's run again, byte for byte.
    sep = tmp_path / "nmpc-sep.csv"
    cli("simulate", "--scenario", "paper3", "--controller", "nmpc", "--flight", str(tmp_path / "f.toml"),
        "--start", "slack-drop", "0.1", "--t-final", "0.5", "--nmpc-separation", "0.5", "--out", str(sep), status=3)
    trace = slung.simulate(paper3, slung.nmpc(paper3, eq, separation=0.5), x0, t_final=0.5, flight=rate)
    assert trace.to_csv() == sep.read_text()
    # In the loop of a flight file (latency, motors, wind), with the observer, the
    # integral and weights: the CLI's run, byte for byte.
    loop = "[flight]\ncontrol_rate = 100.0\nlatency = 0.01\nmotor_time_constant = 0.02\n" \
        "[flight.wind]\nmean = [3.0, 0.0, 0.0]\nquadrotor_drag = 0.02\nload_drag = 0.015\n"
    (tmp_path / "loop.toml").write_text(loop)
    obs = tmp_path / "nmpc-obs.csv"
    cli("simulate", "--scenario", "paper3", "--controller", "nmpc", "--flight", str(tmp_path / "loop.toml"),
        "--start", "formation", "--t-final", "0.5", "--nmpc-observer", "0.1", "--nmpc-integral", "1",
        "--nmpc-weights", "300", "1", "1", "--out", str(obs))
    c = slung.nmpc(paper3, eq, observer=0.1, integral=1.0, weights=(300.0, 1.0, 1.0))
    trace = slung.simulate(paper3, c, eq.state, t_final=0.5, flight=loop)
    assert trace.to_csv() == obs.read_text()
    with pytest.raises(ValueError, match="observer"):
        slung.nmpc(paper3, eq, observer=-1.0)
    with pytest.raises(ValueError, match="weights"):
        slung.nmpc(paper3, eq, weights=(1.0, 1.0, 0.0))


def test_rk4_and_a_rigid_load():
    box = slung.Team.open("box4")
    sol = slung.find_equilibrium(box)
    assert sol.status == "Solved" and sol.residual < 1e-9
    design = slung.lqr(box, sol.equilibrium)
    assert design.A.shape == (60, 60)
    trace = slung.simulate(box, design, sol.equilibrium.state, t_final=0.5, integrator="rk4", dt=1e-3)
    assert trace.x.shape == (51, 65)
    assert np.max(np.abs(trace.x[-1] - sol.equilibrium.state)) < 1e-9


# -- Planning and collocation -------------------------------------------------------

WAYPOINTS = [
    {"t": 0.0, "load": [0.0, 0.0, 0.0]},
    {"t": 2.0, "load": [1.0, 0.5, 0.25]},
    {"t": 4.0, "load": [2.0, 0.0, 0.0]},
]


def test_plan_matches_the_cli_and_is_tracked(tmp_path, paper3):
    out = tmp_path / "plan.csv"
    cli("plan", "--scenario", "paper3", "--out", str(out))
    p = slung.plan(paper3, WAYPOINTS)
    assert p.to_csv(0.01) == out.read_text()
    toml = "".join(f"[[waypoint]]\nt = {w['t']}\nload = {w['load']}\n\n" for w in WAYPOINTS)
    q = slung.plan(paper3, toml)
    s, r = p.sample(0.05), q.sample(0.05)
    assert np.array_equal(s["x"], r["x"]) and s["x"].shape == (81, 45)
    assert p.margins["max_residual"] < 2e-12 and p.violations == [] and p.tightest is None
    assert (p.start, p.end) == (0.0, 4.0)
    # Checked against a post on the path: the CLI's clearance column and violation.
    env_file = tmp_path / "post.toml"
    env_file.write_text('[[obstacle]]\nkind = "cylinder"\ncenter = [1.0, 0.5, 0.0]\nradius = 0.1\nheight = 1.0\n')
    post = slung.Environment.open(str(env_file))
    blocked = slung.plan(paper3, WAYPOINTS, env=post, margin=0.05)
    assert blocked.tightest["value"] < 0.0 and blocked.tightest["margin"] == 0.05
    assert [v for v in blocked.violations if v.startswith("clearance: ")] == [blocked.violations[-1]]
    fenced = tmp_path / "fenced.csv"
    cli("plan", "--scenario", "paper3", "--env", str(env_file), "--margin", "0.05", "--warn-only", "--out", str(fenced))
    assert blocked.to_csv(0.01) == fenced.read_text() and fenced.read_text().splitlines()[0].endswith(",clearance")
    tv = slung.tvlqr(paper3, p)
    assert tv.K.shape[1:] == (12, 42) and len(tv.times) == tv.K.shape[0]
    run = slung.simulate(paper3, tv, p.state(0.0), t_final=5.0)
    err = np.abs(run.x[-1][paper3.layout.load_position] - p.state(4.0)[paper3.layout.load_position])
    assert np.max(err) < 1e-6


def test_rigid_plan_and_band():
    box = slung.Team.open("box4")
    w = [{"t": 0.0, "load": [0, 0, 0]}, {"t": 4.0, "load": [2, 0, 0], "load_attitude": [0, 0, math.pi / 2]}]
    p = slung.plan(box, w)
    assert p.margins["max_residual"] < 5e-12 and p.violations == []
    banded = slung.plan(box, w, tensions="band", band=(2.7, 6.0))
    assert banded.margins["min_tension"]["value"] > 2.7
    assert any("quadrotors" in v for v in banded.violations)


def test_finite_horizon_lqr_and_dircol():
    team = slung.Team.open("paper2")
    start = slung.symmetric_formation(team, math.radians(30))
    fh = slung.finite_horizon_lqr(team, start, 2.0)
    assert fh.K.shape[1:] == (8, 30) and fh.S.shape[1:] == (30, 30)
    a, b = slung.lqr(team, start).A, slung.lqr(team, start).B
    assert np.array_equal(fh.A[0], a) and np.array_equal(fh.B[-1], b)
    goal = slung.moved(team, start, [1.0, 0.0, 0.0])
    sol = slung.dircol(team, start, goal, knots=11, duration=2.0, seed=3)
    assert sol.status == "Solved" and sol.quality["slack"] is False
    assert sol.states.shape == (11, 32) and sol.times[-1] == pytest.approx(2.0)
    assert slung.tvlqr(team, sol).K.shape[1:] == (8, 30)
    assert sol.sample(0.1)["x"].shape == (21, 32)


# -- Errors --------------------------------------------------------------------------


def test_bad_input_raises_value_error(paper3):
    eq = formation(paper3)
    with pytest.raises(ValueError, match="needs 45"):
        paper3.f(eq.state[:-1], eq.input)
    with pytest.raises(ValueError):
        paper3.f("not numbers", eq.input)
    with pytest.raises(ValueError, match="unknown"):
        slung.Team.from_toml("[load]\nmas = 1.0\n[team]\ncount = 3\n")
    with pytest.raises(ValueError):
        slung.Team.open("no-such-scenario")
    with pytest.raises(ValueError, match="integrator"):
        slung.simulate(paper3, eq, eq.state, integrator="euler")
    with pytest.raises(ValueError, match="t_final"):
        slung.simulate(paper3, eq, eq.state, t_final=-1.0)
    with pytest.raises(ValueError, match="controller"):
        slung.simulate(paper3, 42, eq.state)
    with pytest.raises(ValueError, match="return value"):
        slung.simulate(paper3, lambda t, x: [1.0, 2.0], eq.state, t_final=0.1)
    with pytest.raises(ValueError, match="Q must be"):
        slung.lqr(paper3, eq, Q=np.eye(3))
    with pytest.raises(ValueError, match="strictly increasing"):
        slung.plan(paper3, [{"t": 0.0, "load": [0, 0, 0]}, {"t": 0.0, "load": [1, 0, 0]}])
    with pytest.raises(ValueError, match="band"):
        slung.plan(paper3, WAYPOINTS, tensions="band")

    class Boom(Exception):
        pass

    def broken(t, x):
        raise Boom("inside the controller")

    with pytest.raises(Boom):
        slung.simulate(paper3, broken, eq.state, t_final=1.0)


def test_hostile_input_raises_never_crashes(paper3):
    """Seeded garbage through every entry point: each call returns or raises an
    ordinary exception (a Rust panic would arrive as PanicException, a BaseException,
    and fail this test)."""
    rng = np.random.default_rng(0)
    eq = formation(paper3)
    specials = [np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0, -1.0]
    expected = (ValueError, TypeError, OverflowError, IndexError, slung.SolverError)

    def garbage(n):
        v = rng.normal(size=n) * 10.0 ** rng.integers(-3, 8)
        for i in rng.integers(0, n, size=rng.integers(0, 3)):
            v[i] = specials[rng.integers(len(specials))]
        return v

    calls = 0
    for _ in range(60):
        size = int(rng.choice([44, 45, 46, 0]))
        x = garbage(size) if size else np.array([])
        u = garbage(12)
        for call in (
            lambda: paper3.f(x, u),
            lambda: paper3.jacobians(x, u),
            lambda: paper3.tensions(x),
            lambda: slung.lqr(paper3, (x, u)),
            lambda: slung.simulate(paper3, eq, x, t_final=float(rng.choice([0.05, -1.0, np.nan, 1e12]))),
            lambda: slung.simulate(paper3, eq, eq.state, t_final=0.05, sample_dt=float(rng.choice([0.0, -0.1, 1e-9, np.inf]))),
            lambda: slung.plan(paper3, [{"t": float(t), "load": list(garbage(3))} for t in np.sort(garbage(3))]),
            lambda: slung.Equilibrium(paper3, x, u),
            lambda: slung.Team.from_toml(f"[load]\nmass = {garbage(1)[0]}\n[team]\ncount = {int(rng.integers(-2, 80))}\n"),
            lambda: slung.sweep("paper3", runs=int(rng.integers(0, 3)), t_final=float(garbage(1)[0]) % 2.0,
                                load_offset=float(abs(garbage(1)[0]))),
        ):
            calls += 1
            try:
                call()
            except expected:
                pass
    assert calls == 600


def test_a_failed_solver_raises_solver_error(paper3):
    with pytest.raises(slung.SolverError) as e:
        # Quadrotors 2.1 m apart on 1 m cables: within reach, but not with these thrusts.
        slung.find_equilibrium(paper3, d_min=2.1, restarts=1)
    assert "RestorationFailed" in e.value.status and e.value.diagnostics["starts_tried"] == 2
    # A setting no equilibrium can meet is bad input, not a solver failure.
    with pytest.raises(ValueError, match="d_min"):
        slung.find_equilibrium(paper3, d_min=5.0)
    assert isinstance(e.value, RuntimeError)


# -- Sweeps ----------------------------------------------------------------------------

SWEEP = dict(runs=24, seed=5, load_offset=0.3, t_final=4.0)


@pytest.fixture(scope="module")
def cli_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "sweep.csv"
    cli("sweep", "--runs", "24", "--seed", "5", "--load-offset", "0.3", "--t-final", "4", "--out", str(out))
    return out.read_text()


def test_a_local_sweep_is_the_cli_sweep(tmp_path, cli_sweep):
    out = tmp_path / "local.csv"
    assert slung.sweep("paper3", out=out, **SWEEP) == cli_sweep
    assert out.read_text() == cli_sweep
    parts = [slung.sweep_shard("paper3", shard=(k, 3), **SWEEP) for k in (3, 1, 2)]
    assert slung.merge_shards(parts) == cli_sweep
    # A cable angle shapes only the closed-form formation.
    with pytest.raises(ValueError, match="drop cable_angle"):
        slung.sweep_shard("paper3", runs=1, equilibrium="solve", cable_angle=20.0)
    assert slung.shard_runs(10, 2, 3) == [1, 4, 7]
    # A wrong model and the geometric controller's gains, as the CLI's --truth and --gains.
    gains_file = tmp_path / "gains.toml"
    gains_file.write_text("[geometric]\nload_frequency = 1.5\n")
    wrong = tmp_path / "wrong.csv"
    heavy = "[load]\nmass = 0.6\n[team]\ncount = 3\n"
    (tmp_path / "heavy.toml").write_text(heavy)
    cli("sweep", "--runs", "6", "--seed", "2", "--controller", "geometric", "--gains", str(gains_file),
        "--truth", str(tmp_path / "heavy.toml"), "--load-offset", "0.1", "--t-final", "3", "--out", str(wrong))
    assert slung.sweep("paper3", runs=6, seed=2, controller="geometric", gains=gains_file.read_text(),
                       truth=str(tmp_path / "heavy.toml"), load_offset=0.1, t_final=3.0) == wrong.read_text()
    frame = slung.frame(cli_sweep)
    assert len(frame) == 24 and "success" in frame.columns
    # One row replayed alone: the CLI's --replay trace, sample for sample.
    trace = slung.replay("paper3", run=7, **SWEEP)
    replayed = tmp_path / "run7.csv"
    cli("sweep", "--runs", "24", "--seed", "5", "--load-offset", "0.3", "--t-final", "4", "--replay", "7",
        "--out", str(replayed))
    table = np.genfromtxt(replayed, delimiter=",", skip_header=1)
    assert np.array_equal(trace.t, table[:, 0])
    assert np.array_equal(trace.x, table[:, 1:1 + trace.x.shape[1]])
    assert not np.array_equal(trace.x[0], slung.replay("paper3", run=8, **SWEEP).x[0])
    with pytest.raises(ValueError, match="drop shard"):
        slung.sweep_shard("paper3", shard=(1, 2), replay=0, **SWEEP)
    with pytest.raises(ValueError, match="outside 0..24"):
        slung.replay("paper3", run=24, **SWEEP)
    with pytest.raises(ValueError, match="controller"):
        slung.sweep("paper3", controller="pid", **SWEEP)


def test_a_dask_local_cluster_sweep_is_the_cli_sweep(cli_sweep):
    distributed = pytest.importorskip("distributed")
    import slung.distributed

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            csv = slung.distributed.sweep(client, "paper3", shards=4, **SWEEP)
    assert csv == cli_sweep


# -- Report, Ctrl-C ----------------------------------------------------------------------


def test_report(tmp_path, paper3):
    eq = formation(paper3)
    trace = slung.simulate(paper3, slung.lqr(paper3, eq), eq.state, t_final=0.5)
    index = slung.report(trace, tmp_path / "rep")
    assert Path(index).exists() and list((tmp_path / "rep").rglob("replay.html"))
    # Written again over the old one, whole; a file of the user's beside it is kept.
    (tmp_path / "rep" / "notes.txt").write_text("mine")
    slung.report(trace, tmp_path / "rep", title="again")
    assert "again" in (tmp_path / "rep" / "index.html").read_text()
    assert (tmp_path / "rep" / "notes.txt").read_text() == "mine"
    assert not list(tmp_path.glob("*partial*"))
    # A file is not a directory to write into, and is left as it was.
    with pytest.raises(ValueError, match="is a file"):
        slung.report(trace, tmp_path / "rep" / "notes.txt")
    assert (tmp_path / "rep" / "notes.txt").read_text() == "mine"


def sigint_soon(delay=0.5):
    main = threading.main_thread().ident

    def interrupt():
        time.sleep(delay)
        signal.pthread_kill(main, signal.SIGINT)

    threading.Thread(target=interrupt, daemon=True).start()


@pytest.fixture(scope="module")
def demo_figures(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    cli("demo", "--out", str(out / "demo"))
    return json.loads((out / "demo" / "demo.json").read_text())


def test_the_experiments_give_the_demo_s_figures(demo_figures):
    ex = slung.experiments
    box4 = slung.Team.open("box4")
    caught = ex.rigid_catch(box4)
    fig = demo_figures["rigid_catch"]
    assert caught["final_position_error"] == fig["final_load_position_error_m"]
    assert caught["final_attitude_error"] == fig["final_load_attitude_error_rad"]
    assert caught["equilibrium_cost"] == fig["equilibrium_cost"]
    assert len(caught["trace"].switches) == fig["switches"]
    carried = ex.rigid_carry(box4)
    fig = demo_figures["rigid_carry"]
    assert carried["rms_load_error"] == fig["rms_load_error_m"]
    assert carried["attitude_error"][2] == fig["final_attitude_error_rad"]
    assert carried["violations"] == fig["violations"] and len(carried["slack_intervals"]) == fig["slack_intervals"]
    assert carried["plan"].violations == []
    lost = ex.lost_vehicle(slung.Team.open("paper4"))
    assert lost["recovery"]["switched_at"] == 3.0 and lost["recovery"]["warm_start"]
    assert lost["stopped_recovery"]["equilibrium"] is not None
    x = lost["alone"].x
    hover = lost["equilibrium"].state
    lay = slung.Team.open("paper4").layout
    off = np.linalg.norm(x[:, lay.load_position] - hover[lay.load_position], axis=1)
    assert lost["alone"].t[np.argmax(off > 0.5)] == demo_figures["cable_break"]["alone_lost_after_s"]
    drop = ex.slack_drop(slung.Team.open("paper3"))
    assert drop["first_all_taut"] is not None and drop["max_tension"] > drop["equilibrium_tension"]


def test_the_outdoor_catch_and_a_tracked_plan(paper3):
    ex = slung.experiments
    eq = slung.find_equilibrium(paper3).equilibrium
    p = slung.plan(paper3, WAYPOINTS, equilibrium=eq)
    flight = (REPO / "scenarios/flight/outdoor.toml").read_text()
    out = ex.outdoor_catch(paper3, eq, p, flight, runs=2)
    assert out["settled"] == 2 and out["paper_settled"] == 0
    assert [r[0] for r in out["digital"]] == [r[0] for r in out["held"]]
    exact = ex.plan_track(paper3, p)
    assert exact["rms_load_error"] < 1e-8
    off = ex.plan_track(paper3, p, offset=[0.05, 0.0, 0.0])
    assert 1e-3 < off["rms_load_error"] < 0.05
    with pytest.raises(ValueError, match="rigid load"):
        ex.rigid_catch(paper3)
    with pytest.raises(ValueError, match="lost quadrotor"):
        ex.lost_vehicle(paper3, lost=5)


def test_the_docs_are_current_and_their_examples_run():
    import doctest
    import importlib.util

    assert doctest.testmod(slung, raise_on_error=False).failed == 0
    assert doctest.testmod(slung.experiments, raise_on_error=False).failed == 0
    spec = importlib.util.spec_from_file_location("api_reference", REPO / "crates/slung-py/tools/api_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.render() == (REPO / "crates/slung-py/API.md").read_text(), \
        "API.md is stale: python crates/slung-py/tools/api_reference.py > crates/slung-py/API.md"


def test_an_equilibrium_from_arrays(paper3):
    eq = formation(paper3)
    again = slung.Equilibrium(paper3, eq.state, eq.input)
    # Recomputed from the stretch, K (|d| - L): a rounding of |d| is K eps = 4e-14 N.
    assert np.allclose(again.tensions, eq.tensions, rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match="needs 12"):
        slung.Equilibrium(paper3, eq.state, eq.input[:-1])


def test_ctrl_c_stops_a_long_simulation(paper3):
    eq = formation(paper3)
    sigint_soon()
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        # Half a minute of work or more uninterrupted (1e5 simulated seconds).
        slung.simulate(paper3, slung.lqr(paper3, eq), eq.state, t_final=1e5, sample_dt=1.0)
    assert time.monotonic() - start < 10.0
    # The next call runs normally: the request to stop was for that call only.
    assert len(slung.simulate(paper3, eq, eq.state, t_final=0.1)) == 11


def test_ctrl_c_stops_a_long_sweep():
    sigint_soon()
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        # Minutes of work uninterrupted.
        slung.sweep("paper3", runs=100_000, load_offset=0.3)
    assert time.monotonic() - start < 10.0


def test_plan_task_matches_the_cli():
    # window_2robots through its 0.4 m window: planned, flown clear to the goal, and
    # the same plan as `slung plan --task` (same seed, same summary figures).
    task = REPO / "crates" / "slung" / "tests" / "data" / "dynobench" / "window_2robots.task.toml"
    plan, summary = slung.plan_task(str(task), track=True)
    assert summary["solved"] and summary["failure"] is None
    assert summary["stage"] == "flatness"
    assert summary["least_clearance"] >= 0.0
    assert summary["goal_error"] <= 0.05 and summary["contacts"] == []
    assert isinstance(plan, slung.Plan)
    assert abs(plan.end - plan.start - summary["duration"]) < 1e-9
    out = cli("plan", "--task", str(task), "--json")
    printed = json.loads(out.stdout)
    assert printed["solved"] and printed["duration"] == summary["duration"]
    assert printed["energy"] == summary["energy"]
    with pytest.raises(ValueError, match="max samples must be"):
        slung.plan_task(str(task), max_samples=0)


def test_dask_bench_tasks_is_the_cli_table(tmp_path):
    # Two tasks, one a future on a LocalCluster: every column of the CLI's table but the
    # two measured times, row for row.
    distributed = pytest.importorskip("distributed")
    import slung.distributed

    data = REPO / "crates" / "slung" / "tests" / "data" / "dynobench"
    only = ["empty_2robots", "window_2robots"]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            table = slung.distributed.bench_tasks(client, data, only=only, track=True, out=tmp_path / "dask.csv")
    assert (tmp_path / "dask.csv").read_text() == table
    cli("bench-tasks", str(data), "--only", only[0], "--only", only[1], "--track", "--out", str(tmp_path / "cli.csv"))

    def untimed(text):
        rows = [r.split(",") for r in text.strip().split("\n")]
        return [r[:3] + r[5:] for r in rows]

    got, want = untimed(table), untimed((tmp_path / "cli.csv").read_text())
    assert got[0] == slung.TASK_TABLE_HEADER.split(",")[:3] + slung.TASK_TABLE_HEADER.split(",")[5:]
    assert len(got) == 3 and got == want
    assert all(r[2] == "true" for r in got[1:])
    with pytest.raises(ValueError, match="give track=True too"):
        slung.bench_task(str(data / "empty_2robots.task.toml"), controller="geometric")


def test_export_crazyflie_follows_the_plan(paper3):
    # Each quadrotor's polynomials within 1 mm of the plan at 1 ms steps, ten times as
    # fine as the export sampled it (the fit is checked at its samples only; this plan
    # is smooth enough that between them it stays within the tolerance too).
    plan = slung.plan(paper3, WAYPOINTS)
    out = slung.export_crazyflie(plan, tolerance=1e-3)
    assert len(out) == 3
    lay = paper3.layout
    for i, q in enumerate(out):
        rows = [list(map(float, line.split(","))) for line in q["csv"].strip().split("\n")[1:]]
        assert len(rows) == q["pieces"] <= 31 and q["max_error"] <= 1e-3
        starts = np.cumsum([0.0] + [r[0] for r in rows])
        for t in np.arange(plan.start, plan.end, 0.001):
            k = min(np.searchsorted(starts, t - plan.start, side="right") - 1, len(rows) - 1)
            tau = t - plan.start - starts[k]
            got = [np.polyval(rows[k][1 + 8 * a : 9 + 8 * a][::-1], tau) for a in range(3)]
            assert np.linalg.norm(np.array(got) - plan.state(t)[lay.quad_position(i)]) <= 1e-3
    with pytest.raises(ValueError, match="trajectory memory holds 31"):
        slung.export_crazyflie(plan, tolerance=1e-9)
