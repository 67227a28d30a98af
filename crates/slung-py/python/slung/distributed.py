"""Sweeps on a Dask cluster: ``K`` shard tasks, gathered and merged exactly as
``slung sweep merge`` does, so the CSV is byte-identical to a single-machine
``slung sweep`` with the same settings and seed; and the task benchmark of
``slung bench-tasks``, one task a future (``bench_tasks``).

Any ``distributed.Client`` works (a ``LocalCluster``, SSH, Kubernetes, Slurm through
dask-jobqueue). Workers need only this package installed; each task is a pure function
of its settings (``slung._slung.sweep_shard``).

>>> from dask.distributed import Client, LocalCluster          # doctest: +SKIP
>>> import slung.distributed
>>> with Client(LocalCluster(n_workers=2, threads_per_worker=1)) as client:  # doctest: +SKIP
...     csv = slung.distributed.sweep(client, "paper3", shards=8, runs=1000, load_offset=0.3)

On Slurm (dask-jobqueue)::

    from dask_jobqueue import SLURMCluster
    cluster = SLURMCluster(cores=8, memory="8GB", walltime="01:00:00")
    cluster.scale(jobs=4)
    with Client(cluster) as client:
        csv = slung.distributed.sweep(client, "paper3", shards=32, runs=100_000,
                                      load_offset=0.3, threads=8)
"""

from __future__ import annotations

import functools
import os
from typing import Any

from pathlib import Path

from ._slung import TASK_TABLE_HEADER, bench_task, merge_shards, sweep_shard
from .sweeps import write_atomically


def sweep(client, scenario: str = "paper3", *, shards: int, out: str | os.PathLike | None = None,
          threads: int | None = 1, **settings: Any) -> str:
    """Submits ``shards`` shard tasks of one sweep to ``client``, gathers their CSVs and
    merges them; returns the sweep's CSV (and writes it to ``out``, atomically).

    ``threads`` is each task's worker threads (default 1: one task per Dask thread; the
    result does not depend on it). ``settings`` are ``slung sweep``'s flags as keywords.
    """
    if not isinstance(shards, int) or shards < 1:
        raise ValueError(f"shards must be a positive integer, got {shards!r}")
    runs = settings.get("runs", 100)
    if shards > max(runs, 1):
        raise ValueError(f"shards ({shards}) must not exceed runs ({runs})")
    task = functools.partial(sweep_shard, scenario, threads=threads, **settings)
    futures = [client.submit(task, shard=(k, shards), key=f"slung-sweep-{k}-of-{shards}-{os.getpid()}-{id(task)}",
                             pure=False) for k in range(1, shards + 1)]
    parts = client.gather(futures)
    csv = merge_shards(list(parts))
    if out is not None:
        write_atomically(out, csv)
    return csv


def bench_tasks(client, directory: str | os.PathLike, *, only: tuple[str, ...] | list[str] = (),
                out: str | os.PathLike | None = None, **settings: Any) -> str:
    """The benchmark of ``slung bench-tasks DIR`` on ``client``: every task file of
    ``directory`` (``*.task.toml``, in name order; with ``only``, those whose file name
    contains one of its strings) planned, and flown with ``track=True``, one future a
    task; returns the table (CSV, ``TASK_TABLE_HEADER``'s columns, one row a task in
    name order) and writes it to ``out`` atomically.

    ``settings`` are ``slung.bench_task``'s keywords (``seed``, ``max_samples``,
    ``speed``, ``duration``, ``track``, ``controller``). Every column equals the CLI's
    table for the same settings but ``search_s`` and ``local_s``, the measured times.
    The workers read the task files: give a directory they all see.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(f"{directory} is not a directory of task files")
    files = sorted(p for p in directory.iterdir() if p.name.endswith(".task.toml")
                   and (not only or any(o in p.name for o in only)))
    if not files:
        raise ValueError(f"{directory} holds no task file (*.task.toml)" + (" matching only" if only else ""))
    task = functools.partial(bench_task, **settings)
    futures = [client.submit(task, str(path.resolve()), key=f"slung-task-{path.name}-{os.getpid()}-{id(task)}",
                             pure=False) for path in files]
    rows = client.gather(futures)
    table = TASK_TABLE_HEADER + "\n" + "".join(row + "\n" for row in rows)
    if out is not None:
        write_atomically(out, table)
    return table


__all__ = ["bench_tasks", "sweep"]
