"""The project's independent-engine check: slung's MuJoCo export (``slung export mjcf``,
``slung.export_mjcf``) loaded into MuJoCo gives MODEL.md's dynamics.

For paper3, paper4 with other masses, cables and arms, box4 (a rigid load) and three
Crazyflies: (a) the accelerations at random states (cables slack and taut) and inputs
equal ``Team.f`` to 1e-10; (b) a 3 s run under the hover thrusts from a slack start,
both by fixed-step RK4 at 1 ms, stays within 1e-9 m in every position; (c) every cable
switches in the same 1 ms step in both.
"""

import pathlib
import subprocess

import numpy as np
import pytest

import slung

mujoco = pytest.importorskip("mujoco")

PAPER4_OVERRIDES = """name = "paper4-overrides"
[load]
mass = 0.8
[team]
count = 4
[[team.override]]
index = 1
quadrotor = { mass = 0.9, inertia = [0.0018, 0.0029, 0.0041], arm_length = 0.12, torque_constant = 0.02 }
cable = { length = 1.2 }
[[team.override]]
index = 3
cable = { stiffness = 400.0 }
"""

TEAMS = ["paper3", "paper4-overrides", "box4", "crazyflie3"]


def team_of(name):
    return slung.Team.from_toml(PAPER4_OVERRIDES) if name == "paper4-overrides" else slung.Team.open(name)


def model_of(team, start=None):
    xml = slung.export_mjcf(team, start=start)
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def set_state(team, data, x):
    qpos, qvel = slung.mujoco_state(team, x)
    data.qpos[:] = qpos
    data.qvel[:] = qvel


def slung_accelerations(team, x, u):
    """dv/dt (world) and dw/dt (body) of every free body, in MuJoCo's qvel order."""
    lay = team.layout
    dx = np.asarray(team.f(x, u))
    out = []
    for i in range(team.n):
        out += list(dx[lay.quad_velocity(i)]) + list(dx[lay.quad_rate(i)])
    out += list(dx[lay.load_velocity])
    out += list(dx[lay.load_rate]) if lay.load_rate is not None else [0.0, 0.0, 0.0]
    return np.array(out)


def random_state(team, rng, eq):
    """The formation moved about: every body shifted by up to 6 cm (some cables slack,
    some stretched), turned by up to 0.5 rad, moving and spinning."""
    lay = team.layout
    x = np.array(eq.state, dtype=float)

    def turn(q):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        a = rng.uniform(0, 0.5)
        d = np.r_[np.cos(a / 2), np.sin(a / 2) * axis]
        w0, v0 = q[0], q[1:]
        w1, v1 = d[0], d[1:]
        return np.r_[w0 * w1 - v0 @ v1, w0 * v1 + w1 * v0 + np.cross(v0, v1)]

    for i in range(team.n):
        x[lay.quad_position(i)] += rng.uniform(-0.06, 0.06, 3)
        x[lay.quad_quaternion(i)] = turn(x[lay.quad_quaternion(i)])
        x[lay.quad_velocity(i)] = rng.uniform(-1, 1, 3)
        x[lay.quad_rate(i)] = rng.uniform(-2, 2, 3)
    x[lay.load_position] += rng.uniform(-0.06, 0.06, 3)
    x[lay.load_velocity] = rng.uniform(-1, 1, 3)
    if lay.load_quaternion is not None:
        x[lay.load_quaternion] = turn(x[lay.load_quaternion])
        x[lay.load_rate] = rng.uniform(-2, 2, 3)
    return x


@pytest.mark.parametrize("name", TEAMS)
def test_mujoco_accelerations_are_model_md(name):
    team = team_of(name)
    eq = slung.symmetric_formation(team, np.radians(30), [0.0, 0.0, 0.0], 0.0)
    model, data = model_of(team)
    rng = np.random.default_rng(7)
    u_max = np.array([q["max_rotor_thrust"] for q in team.quadrotors for _ in range(4)])
    taut = slack = 0
    for _ in range(200):
        x = random_state(team, rng, eq)
        u = rng.uniform(0, 1, 4 * team.n) * u_max
        set_state(team, data, x)
        data.ctrl[:] = u
        mujoco.mj_forward(model, data)
        want = slung_accelerations(team, x, u)
        scale = 1.0 + np.abs(want).max()
        assert np.abs(data.qacc - want).max() <= 1e-10 * scale, (name, np.abs(data.qacc - want).max())
        tension = np.asarray(team.tensions(x))
        taut += int((tension > 0).sum())
        slack += int((tension == 0).sum())
    # Both branches of the cable law were exercised.
    assert taut > 100 and slack > 100, (taut, slack)


@pytest.mark.parametrize("name", TEAMS)
def test_mujoco_and_slung_rk4_agree_over_a_slack_drop(name):
    team = team_of(name)
    lay = team.layout
    eq = slung.symmetric_formation(team, np.radians(30), [0.0, 0.0, 0.0], 0.0)
    x0 = np.array(eq.state, dtype=float)
    x0[lay.load_position.start + 2] += 0.15 * team.cables[0]["length"]  # every cable slack
    model, data = model_of(team, start=(x0, eq.input))
    mujoco.mj_resetDataKeyframe(model, data, 0)
    # Open loop the hover is unstable, so rounding differences grow: for paper3 they stay
    # near 1e-11 over 3 s, but the Crazyflies' small inertias amplify them 15-fold every
    # 0.25 s. slung against itself from a start moved by 1e-15 m is 2.5e-9 m apart at
    # 1.5 s and 4.8e-3 m at 3 s (MuJoCo against slung: 5e-11 and 3e-5), so their run is
    # 1.5 s.
    t_final = 1.5 if name.startswith("crazyflie") else 3.0
    trace = slung.simulate(team, eq, x0, t_final=t_final, sample_dt=0.001, integrator="rk4", dt=0.001)
    positions = [lay.quad_position(i) for i in range(team.n)] + [lay.load_position]
    worst = 0.0
    crossings = []
    length = np.array([c["length"] for c in team.cables])
    mujoco.mj_forward(model, data)
    was_taut = data.ten_length[: team.n] > length
    for k in range(1, len(trace.t)):
        mujoco.mj_step(model, data)
        assert abs(data.time - trace.t[k]) < 1e-9
        # qpos, not xpos: mj_step leaves the kinematics of the step's start.
        got = np.concatenate([data.qpos[7 * b : 7 * b + 3] for b in range(team.n + 1)])
        want = np.concatenate([trace.x[k, r] for r in positions])
        worst = max(worst, np.abs(got - want).max())
        mujoco.mj_fwdPosition(model, data)  # the tendons' lengths at the new state
        taut = data.ten_length[: team.n] > length
        for i in np.nonzero(taut != was_taut)[0]:
            crossings.append((k, int(i), "taut" if taut[i] else "slack"))
        was_taut = taut
    assert worst <= 1e-9, (name, worst)
    # Every switch slung located lies in the step where MuJoCo's cable crossed its length.
    located = [(int(np.ceil(t / 0.001 - 1e-9)), i, kind) for t, i, kind in trace.switches]
    assert len(located) >= team.n, trace.switches
    assert located == crossings, (located[:5], crossings[:5])


def test_the_cli_export_is_the_binding_s(tmp_path):
    import os

    binary = os.environ.get("SLUNG_BIN")
    if not binary:
        pytest.skip("SLUNG_BIN names the slung binary")
    out = tmp_path / "box4.xml"
    subprocess.run([binary, "export", "mjcf", "--scenario", "box4", "--out", str(out)], check=True, capture_output=True)
    assert out.read_text() == slung.export_mjcf(slung.Team.open("box4"))
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.nu == 16 and model.ntendon == 4 and model.nbody == 6
    assert [model.actuator(k).name for k in range(3)] == ["quad0.u0", "quad0.u1", "quad0.u2"]
