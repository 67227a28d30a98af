"""Sensors and an estimator in the loop from Python: the estimate beside the truth, its
columns, and clear errors."""
import os

import numpy as np
import pytest

import slung

ROOT = os.path.join(os.path.dirname(__file__), "..", "..", "..")
FLIGHT = "[flight]\ncontrol_rate = 100.0\nmotor_time_constant = 0.02\nseed = 3\n"


def _sensors():
    with open(os.path.join(ROOT, "scenarios", "sensors", "pixhawk.toml")) as f:
        return f.read()


def test_simulate_reads_the_estimate():
    team = slung.Team.open("paper3")
    eq = slung.symmetric_formation(team, 0.5)
    x0 = eq.state.copy()
    x0[team.layout.load_position.start + 2] += 0.3
    design = slung.dlqr(team, eq, 100.0)
    trace = slung.simulate(team, design, x0, t_final=2.0, flight=FLIGHT, sensors=_sensors())
    assert trace.estimate.shape == trace.x.shape
    assert trace.sigma3.shape[1] == 12 * 3 + 6 and trace.nees.shape[1] == 4
    lp = team.layout.load_position
    err = np.linalg.norm(trace.x[-1, lp] - trace.estimate[-1, lp])
    assert err < 0.02, err
    header = trace.to_csv().splitlines()[0].split(",")
    assert "est.load.x" in header and "sigma3.quad0.ex" in header
    # Without sensors the estimate is empty.
    plain = slung.simulate(team, design, x0, t_final=0.2, flight=FLIGHT)
    assert plain.estimate.shape[0] == 0


def test_sensors_errors_are_clear():
    team = slung.Team.open("paper3")
    eq = slung.symmetric_formation(team, 0.5)
    with pytest.raises(ValueError, match="control rate"):
        slung.simulate(team, eq, eq.state, t_final=0.1, sensors="[sensors]\n")
    with pytest.raises(ValueError, match="sensors.fix"):
        slung.simulate(team, eq, eq.state, t_final=0.1, flight=FLIGHT, sensors='[sensors]\nfix = "laser"\n')
    with pytest.raises(ValueError, match="estimator"):
        slung.simulate(team, eq, eq.state, t_final=0.1, flight=FLIGHT, estimator="ukf")
