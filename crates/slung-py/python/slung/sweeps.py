"""Monte Carlo sweeps on this machine (every core), as ``slung sweep`` runs them."""

from __future__ import annotations

import io
import os
from typing import Any

from ._slung import merge_shards, shard_runs, sweep_shard, write_whole


def write_atomically(path: str | os.PathLike, text: str) -> None:
    """Writes ``text`` to ``path`` whole or not at all (the library's ``write_whole``: a
    temporary file beside it, renamed; a stream or device such as ``/dev/null`` written
    into, never replaced)."""
    write_whole(os.fspath(path), text)


def frame(csv: str):
    """A sweep's CSV as a pandas DataFrame (the ``#`` header lines dropped; needs pandas)."""
    try:
        import pandas as pd
    except ImportError as e:  # pragma: no cover - the message is the point
        raise ImportError("slung.sweeps.frame needs pandas: pip install pandas") from e
    return pd.read_csv(io.StringIO(csv), comment="#")


def sweep(scenario: str = "paper3", *, out: str | os.PathLike | None = None, threads: int | None = None, **settings: Any) -> str:
    """Runs a whole sweep on this machine and returns its CSV, byte for byte what
    ``slung sweep --out`` writes with the same settings.

    ``settings`` are ``slung sweep``'s flags as keywords (``runs``, ``seed``,
    ``controller``, ``load_offset``, ``attitude`` in degrees, ``t_final``, ...; see
    ``slung._slung.sweep_shard``). ``out`` also writes the CSV (atomically).
    """
    csv = sweep_shard(scenario, threads=threads, **settings)
    if out is not None:
        write_atomically(out, csv)
    return csv


def replay(scenario: str = "paper3", *, run: int, **settings: Any):
    """Flies run ``run`` of the sweep that ``settings`` describe alone, exactly as the sweep
    flies it (its start, its noise and gusts), and returns its ``Trace``: a row of
    ``sweep``'s CSV replayed to be looked at (``slung.report``, ``Trace.to_pandas``), as
    ``slung sweep --replay`` writes it. ``settings`` are ``sweep``'s, without ``shard``.
    """
    return sweep_shard(scenario, replay=run, **settings)


__all__ = ["frame", "merge_shards", "replay", "shard_runs", "sweep", "sweep_shard", "write_atomically"]
