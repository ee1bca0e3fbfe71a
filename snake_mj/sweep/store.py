"""The output directory of a sweep: its Parquet tables, written a chunk at a time, atomically.

    OUT/spec.toml              the spec as first run
    OUT/sweep.json             the plan's identity: digest of every run id, code version, axes, options
    OUT/runs/part-<id>.parquet one file per finished chunk: one row per run (``runs_schema``)
    OUT/trajectories/...       the same for the downsampled trajectories, when the spec asks for them
    OUT/sessions.jsonl         one line per session (command run): when, engine, runs done
    OUT/.lock                  held (``flock``) while a driver writes OUT
    OUT/corrupt/               files of an earlier session that could not be read, set aside (their runs redone)

``pyarrow.parquet.read_table("OUT/runs")`` reads the whole table (files starting with "." are not
read: that is where a chunk is written before its rename). A chunk is written to ``.tmp-...``, flushed
to disk and renamed to ``part-<id>.parquet``, whose id is a hash of the chunk's run ids: a file is
there whole or not at all, so the set of run ids in ``OUT/runs`` is exactly the set of finished runs,
whatever killed the driver. The trajectories of a chunk are renamed into place before its runs, so a
trajectories file without its runs file is the leftover of a killed driver, removed on the next start.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from snake_mj.metrics import METRIC_KEYS
from snake_mj.params import ParameterError
from snake_mj.sweep.worker import code_difference, code_files, code_origin

__all__ = ["RESULT_COLUMNS", "SUMMARY_TYPES", "OutputDir", "read_runs", "runs_schema"]

#: the columns of ``snake_mj.run.summarize`` other than the metrics, with their Parquet types
#: (``details``, a dict there, is JSON text here); ``tests/test_sweep_table.py`` holds this to summarize
SUMMARY_TYPES = {"status": pa.string(), "message": pa.string(), "details": pa.string(),
                 "duration_requested": pa.float64(), "simulated_time": pa.float64(),
                 "wall_time": pa.float64(), "real_time_factor": pa.float64(),
                 "controller_backend": pa.string(), "final_cm": pa.list_(pa.float64()),
                 # snake_mj.metrics.contact_metrics (zero without obstacles)
                 "contact_fraction": pa.float64(), "max_contacts": pa.int64(), "touched_obstacles": pa.int64(),
                 "mean_contact_force": pa.float64(), "max_contact_force": pa.float64()}
#: the results table's columns that are not axes
RESULT_COLUMNS = frozenset({"run_index", "run_id", "worker", *SUMMARY_TYPES, *METRIC_KEYS})
_AXIS_TYPES = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string()}


def runs_schema(axes, axis_types) -> pa.Schema:
    """run_index, run_id, the axes, status, message, worker, wall_time, the metrics, then the rest of the
    summary."""
    first = ("status", "message")
    then = [k for k in SUMMARY_TYPES if k not in first]
    return pa.schema([("run_index", pa.int64()), ("run_id", pa.string()),
                      *((a, _AXIS_TYPES[t]) for a, t in zip(axes, axis_types)),
                      *((k, SUMMARY_TYPES[k]) for k in first), ("worker", pa.string()),
                      ("wall_time", pa.float64()), *((k, pa.float64()) for k in METRIC_KEYS),
                      *((k, SUMMARY_TYPES[k]) for k in then if k != "wall_time")])


def read_runs(out) -> pa.Table:
    """The results table of the sweep in ``out``, sorted by ``run_index`` (the spec's order); with no run
    finished yet, an empty table of the sweep's columns."""
    out = Path(out)
    if not any((out / "runs").glob("part-*.parquet")):
        meta = json.loads((out / "sweep.json").read_text())
        return runs_schema(meta["axes"], meta["axis_types"]).empty_table()
    return pq.read_table(out / "runs").sort_by("run_index")


class OutputDir:
    """One sweep's output directory, held by this process (``flock`` on ``OUT/.lock``) while open."""

    def __init__(self, path, spec, warn=None):
        self.path = Path(path)
        self.warn = warn
        self.spec = spec
        self.schema = runs_schema(spec.axes, spec.axis_types)
        self.runs = self.path / "runs"
        self.trajectories = self.path / "trajectories"
        self._lock = None

    # -- opening: identity, lock, leftovers ----------------------------------------------------------
    def identity(self) -> dict:
        s = self.spec
        return {"format": 1, "plan_digest": s.digest(), "code": s.code, "runs": len(s.runs),
                "duplicates_dropped": s.duplicates, "axes": list(s.axes), "axis_types": list(s.axis_types),
                "options": s.options(), "trajectory_every": s.trajectory_every,
                "code_origin": code_origin(), "code_files": code_files()}

    def open(self) -> OutputDir:
        """Create or reopen the directory for this spec; ParameterError("--out", ...) if it holds another
        sweep, is not a sweep's directory, or another driver holds it."""
        meta = self.path / "sweep.json"
        if self.path.exists() and not self.path.is_dir():
            raise ParameterError("--out", str(self.path), "a directory")
        if self.path.is_dir() and not meta.exists() and any(self.path.iterdir()):
            raise ParameterError("--out", str(self.path), "a new or empty directory, or the directory of "
                                 "this sweep (it has no sweep.json)")
        try:
            self.runs.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ParameterError("--out", str(self.path), f"a writable directory ({exc.strerror})") from None
        self._acquire()
        mine = self.identity()
        if meta.exists():
            theirs = json.loads(meta.read_text())
            if theirs.get("plan_digest") != mine["plan_digest"]:
                why = (_code_changed(theirs, mine) if theirs.get("code") != mine["code"]
                       else "the spec's runs or outputs differ")
                self.close()
                raise ParameterError("--out", str(self.path), f"the directory of this sweep; it holds "
                                     f"another one: {why}. Use a new --out")
        else:
            _atomic_bytes(self.path / "spec.toml", self.spec.text.encode())
            _atomic_bytes(meta, (json.dumps(mine, indent=2) + "\n").encode())
        if self.spec.trajectory_every:
            self.trajectories.mkdir(exist_ok=True)
        self._clean()
        return self

    def _acquire(self) -> None:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock (one driver per directory is then the user's job)
            return
        fh = open(self.path / ".lock", "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip()
            fh.close()
            raise ParameterError("--out", str(self.path), f"a directory no other driver is writing (held by "
                                 f"{holder or 'another process'})") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {os.uname().nodename}\n")
        fh.flush()
        self._lock = fh

    def _clean(self) -> None:
        """Remove what a killed driver left: temporary files, trajectories of chunks whose runs were not
        written."""
        done = {p.name for p in self.runs.glob("part-*.parquet")}
        for folder in (self.runs, self.trajectories):
            if not folder.is_dir():
                continue
            for p in folder.glob(".tmp-*"):
                p.unlink()
            if folder is self.trajectories:
                for p in folder.glob("part-*.parquet"):
                    if p.name not in done:
                        p.unlink()

    def close(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    # -- reading and writing -------------------------------------------------------------------------
    def done(self) -> set[str]:
        """The run ids of the finished runs; RuntimeError if a run id is there twice or is not in the
        plan (which the writing scheme rules out: it means files were added by hand)."""
        seen: set[str] = set()
        plan = {r.run_id for r in self.spec.runs}
        for p in sorted(self.runs.glob("part-*.parquet")):
            ids = self.read_column(p, "run_id")
            if ids is None:
                continue      # corrupt: set aside, its runs are run again
            twice = seen.intersection(ids) or (len(set(ids)) != len(ids))
            foreign = set(ids) - plan
            if twice or foreign:
                raise RuntimeError(f"{p}: {'runs already in another file' if twice else 'runs not in the plan'}"
                                   f" ({sorted(foreign or seen.intersection(ids))[:3]}); this directory was "
                                   "changed by hand")
            seen.update(ids)
        return seen

    def read_column(self, path: Path, name: str) -> list | None:
        """The column ``name`` of the results file ``path``; None if the file cannot be read as this
        sweep's table (truncated, corrupt, without the column): it is then moved to ``OUT/corrupt/`` with its
        trajectories (``snake_mj.command.set_aside``), named in one line, and its runs are run again."""
        try:
            return pq.read_table(path, columns=[name]).column(name).to_pylist()
        except FileNotFoundError:
            return None
        except (OSError, ValueError, pa.ArrowException) as exc:
            self._set_aside(path, f"{type(exc).__name__}: {exc}")
            return None

    def _set_aside(self, path: Path, why: str) -> None:
        from snake_mj import command

        folder = self.path / "corrupt"
        moved = command.set_aside(path, folder, why, prog="", quiet=True)
        traj = self.trajectories / path.name
        if traj.exists():
            command.set_aside(traj, folder / "trajectories", "its results file is corrupt", quiet=True)
        text = f"{path} is corrupt ({' '.join(why.split())[:200]}); moved to {moved}, its runs are run again"
        if self.warn is not None:
            self.warn(text)
        else:
            import warnings

            warnings.warn(text, UserWarning, stacklevel=3)

    def write(self, chunk_id: str, rows: list[dict], trajectories: list[dict]) -> None:
        """Write one finished chunk (trajectories first, see the module docstring)."""
        if trajectories and self.spec.trajectory_every:
            _atomic_table(self.trajectories / f"part-{chunk_id}.parquet", _trajectory_table(trajectories))
        _atomic_table(self.runs / f"part-{chunk_id}.parquet", self.table(rows))

    def table(self, rows: list[dict]) -> pa.Table:
        """The rows as a table of ``self.schema``; ValueError naming a column the schema does not have."""
        names = set(self.schema.names)
        for row in rows:
            extra = set(row) - names
            if extra:
                raise ValueError(f"columns not in the results schema: {sorted(extra)}")
        return pa.Table.from_pylist(rows, schema=self.schema)

    def log_session(self, record: dict) -> None:
        with open(self.path / "sessions.jsonl", "a") as fh:
            fh.write(json.dumps(record, default=str) + "\n")


def _code_changed(theirs: dict, mine: dict) -> str:
    """Why the code versions of a sweep's directory and of this process differ, naming the files."""
    where = f"{theirs['code_origin']} there, {mine['code_origin']} here" if "code_origin" in theirs else \
        f"{mine['code_origin']} here"
    differ = code_difference(theirs["code_files"], mine["code_files"]) if "code_files" in theirs else \
        "the directory does not list its files"
    return f"the code changed since (code version {theirs.get('code')} there, {mine['code']} here; {where}; {differ})"


def _trajectory_table(parts: list[dict]) -> pa.Table:
    columns = {}
    for name in parts[0]:
        arrays = [np.asarray(p[name]) for p in parts]
        if arrays[0].ndim == 2:  # per-sample vectors (joint angles, torques): list<double>
            lengths = np.concatenate([np.full(a.shape[0], a.shape[1]) for a in arrays])
            offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32)
            values = pa.array(np.concatenate([a.ravel() for a in arrays]).astype(float))
            columns[name] = pa.ListArray.from_arrays(pa.array(offsets), values)
        else:
            columns[name] = pa.array(np.concatenate(arrays))
    return pa.table(columns)


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):  # not every platform can open a directory
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _atomic_table(path: Path, table: pa.Table) -> None:
    tmp = path.with_name(f".tmp-{path.stem}-{os.getpid()}-{time.monotonic_ns()}.parquet")
    with open(tmp, "wb") as fh:
        pq.write_table(table, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _atomic_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".tmp-{path.name}-{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)
