"""The paper's Fig. 4 from Python: solve the equilibrium, design LQR, catch the load
dropped onto slack cables, plot its height. Writes catch.png (or the path given)."""
import sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import slung

team = slung.Team.open("paper3")
eq = slung.find_equilibrium(team).equilibrium
design = slung.lqr(team, eq)  # the paper's weights, in the error state
x0 = eq.state.copy()
x0[team.layout.load_position.start + 2] += 0.3  # load raised 0.3 m: every cable slack
trace = slung.simulate(team, design, x0, t_final=10.0)
z = trace.x[:, team.layout.load_position.start + 2]
plt.plot(trace.t, z - eq.state[team.layout.load_position.start + 2])
plt.xlabel("t (s)"); plt.ylabel("load height error (m)")
plt.title(f"{len(trace.switches)} cable switches; final error {abs(z[-1] - z[0] + 0.3):.1e} m")
plt.savefig(sys.argv[1] if len(sys.argv) > 1 else "catch.png")
