"""The benchmark's cells: the runs of one law on one path under one case (one per seeded start), summed up.

``cells(records, duration, reach)`` groups the records by (law, path, case) and gives, per cell, the number
of runs, the success rate, and for every metric of ``STAT_KEYS`` its median, its quartiles (the spread
reported is the interquartile range q25-q75) and its largest value over the runs that gave one:

* a run **succeeds** when it completed, |e| < 5 cm holds from a time t <= ``suite.SUCCESS_TIME`` on to its
  end (``time_to_5cm``), and, on a path with ``must_reach``, its progress along the path passed the end
  of the path's first turn (``reach[path]`` [m]);
* ``reached`` is the share of runs with that progress (1 on the other paths);
* ``saturation_ok``: phi0 was saturated less than ``SATURATION_LIMIT`` (1 %) of the steady-state time in
  every run of the cell (the rule a target must meet).

``write_table(records, path)`` writes the records as one Parquet table (pyarrow), one row per run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snake_mj import command
from snake_mj.metrics import METRIC_KEYS

__all__ = ["SATURATION_LIMIT", "STAT_KEYS", "cells", "find_cell", "write_table"]

#: a target is met only where phi0 is saturated less than this share of the steady-state time
SATURATION_LIMIT = 0.01

#: the metrics summed up per cell (those of the report's tables and discussion)
STAT_KEYS = tuple(k for k in METRIC_KEYS if k not in ("final_cross_track", "final_heading_error"))


def _stats(values: list) -> dict:
    x = np.array([v for v in values if v is not None], float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"median": None, "q25": None, "q75": None, "max": None, "n": 0}
    q25, med, q75 = np.percentile(x, [25, 50, 75])
    return {"median": float(med), "q25": float(q25), "q75": float(q75), "max": float(x.max()), "n": int(x.size)}


def _reached(record: dict, reach: float | None) -> bool:
    return reach is None or (record.get("progress") is not None and record["progress"] >= reach)


def succeeded(record: dict, success_time: float, reach: float | None = None) -> bool:
    """Whether a run succeeded (module docstring)."""
    t5 = record.get("time_to_5cm")
    return record["status"] == "completed" and t5 is not None and t5 <= success_time and _reached(record, reach)


def cells(records: list[dict], success_time: float, reach: dict | None = None) -> list[dict]:
    """One summary per (law, path, case), in the order of first appearance in ``records``."""
    reach = reach or {}
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault((r["law"], r["path"], r["case"]), []).append(r)
    out = []
    for (law, path, case), rows in groups.items():
        at = reach.get(path)
        sat = [r.get("phi0_saturated_fraction") for r in rows]
        out.append({
            "law": law, "path": path, "case": case, "runs": len(rows),
            "completed": sum(r["status"] == "completed" for r in rows),
            "success_rate": float(np.mean([succeeded(r, success_time, at) for r in rows])),
            "reached": float(np.mean([_reached(r, at) for r in rows])),
            "saturation_ok": all(s is not None and s < SATURATION_LIMIT for s in sat),
            "initial_cross_track": _stats([abs(r["initial_cross_track"]) if r.get("initial_cross_track")
                                           is not None else None for r in rows]),
            "stats": {k: _stats([r.get(k) for r in rows]) for k in STAT_KEYS},
        })
    return out


def find_cell(table: list[dict], law: str, path: str, case: str) -> dict | None:
    """The cell of (law, path, case), or None."""
    return next((c for c in table if c["law"] == law and c["path"] == path and c["case"] == case), None)


def write_table(records: list[dict], path) -> Path:
    """The records as a Parquet table at ``path`` (one row per run; None where a value is missing)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    keys = list(dict.fromkeys(k for r in records for k in r))
    columns = {}
    for k in keys:
        values = [r.get(k) for r in records]
        if all(v is None or isinstance(v, str) for v in values):
            columns[k] = pa.array(values, pa.string())
        elif all(v is None or isinstance(v, bool) for v in values):
            columns[k] = pa.array(values, pa.bool_())
        else:
            columns[k] = pa.array([None if v is None else float(v) for v in values], pa.float64())
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(columns), sink)
    command.write_atomic(path, sink.getvalue().to_pybytes())   # never a half-written table at ``path``
    return path
