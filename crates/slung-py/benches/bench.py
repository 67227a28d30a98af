"""The binding's overhead, one run on this machine; BENCHMARKS.md has the
figures. Run after `pip install ./crates/slung-py` and `cargo build --release`:

    SLUNG_BIN=target/release/slung python crates/slung-py/benches/bench.py

1. one `team.f` call from Python (the Rust call alone: `cargo bench -p slung --bench
   dynamics -- derivative`);
2. the 10 s paper3 LQR catch (load raised 0.3 m) from Python, built-in controller and a
   Python callable, against `slung simulate` doing the same (process included);
3. a 1,000-run sweep on a 2-worker Dask LocalCluster against `slung sweep` on the same
   two cores.
"""

import math
import os
import statistics
import subprocess
import sys
import time
import timeit

import slung
import slung.distributed

BIN = os.environ.get("SLUNG_BIN", "target/release/slung")


def median_time(fn, repeat=7):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main():
    team = slung.Team.open("paper3")
    eq = slung.symmetric_formation(team, math.radians(30))
    x, u = eq.state, eq.input
    n = 200_000
    per_call = min(timeit.repeat(lambda: team.f(x, u), number=n, repeat=5)) / n
    print(f"team.f from Python: {per_call * 1e6:.2f} us per call (best of 5 x {n})")

    x0 = eq.state.copy()
    x0[team.layout.load_position.start + 2] += 0.3

    def python_builtin():
        slung.simulate(team, slung.lqr(team, eq), x0, t_final=10.0)

    design = slung.lqr(team, eq)

    def python_callable():
        slung.simulate(team, design.control, x0, t_final=10.0)

    def cli():
        subprocess.run([BIN, "simulate", "--scenario", "paper3", "--controller", "lqr", "--start", "slack-drop", "0.3",
                        "--t-final", "10", "--out", "/dev/null"], check=True, capture_output=True)

    a, b, c = median_time(python_builtin), median_time(python_callable, 3), median_time(cli)
    print(f"10 s LQR catch: Python {a * 1e3:.1f} ms, Python callable {b * 1e3:.1f} ms, CLI {c * 1e3:.1f} ms "
          f"(Python / CLI = {a / c:.2f}, callable / built-in = {b / a:.1f})")

    settings = dict(runs=1000, seed=0, load_offset=0.3, t_final=10.0)
    t = time.perf_counter()
    subprocess.run([BIN, "sweep", "--runs", "1000", "--seed", "0", "--load-offset", "0.3", "--threads", "2",
                    "--out", "/tmp/bench_sweep.csv"], check=True, capture_output=True)
    cli_sweep = time.perf_counter() - t
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        t = time.perf_counter()
        csv = slung.distributed.sweep(client, "paper3", shards=8, **settings)
        dask_sweep = time.perf_counter() - t
    same = csv == open("/tmp/bench_sweep.csv").read()
    print(f"1,000-run sweep: slung sweep --threads 2 {cli_sweep:.2f} s, Dask LocalCluster (2 workers, 8 shards) "
          f"{dask_sweep:.2f} s ({dask_sweep / cli_sweep:.2f}x), byte-identical: {same}")


if __name__ == "__main__":
    sys.exit(main())
