"""What a worker does with a chunk of runs: build each scenario, simulate it, summarize it as a row.

``run_chunk(base, axes, tasks, options, code)`` runs every task ``(run_index, run_id, axis values)`` of
the chunk one after the other in this process and returns ``(rows, trajectories)``:

* one row per run, a dict of the results table's columns: ``run_index``, ``run_id``, the axis values,
  ``status``, ``message``, ``worker``, ``wall_time`` and the rest of ``snake_mj.run.summarize`` (the
  summary JSON of ``python -m snake_mj.run``: its metrics from ``snake_mj.metrics.run_metrics`` under
  the same names, ``details`` as JSON text). A run that stops early is a row with the trajectory's
  status; a run that raises (e.g. a ParameterError when its parts are built) is a row with status
  ``"error"`` and the exception in ``message``, its metrics null.
* the downsampled trajectories, one dict of equal-length columns per run, when
  ``options["trajectory_every"]`` is set (else an empty list).

A run interrupted by Ctrl-C inside this process (status ``"interrupted"``) is not a result: the chunk
raises ``RunInterrupted`` and is run again later. A worker whose code differs from the driver's
(``code_version``) refuses the chunk with ``CodeMismatch``: results of two codes are never mixed.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import socket
import time
import warnings
from pathlib import Path

import numpy as np

__all__ = ["CodeMismatch", "RunInterrupted", "code_difference", "code_files", "code_origin", "code_version",
           "run_chunk", "worker_name"]


class CodeMismatch(RuntimeError):
    """The worker runs other code than the driver."""


class RunInterrupted(RuntimeError):
    """A run of the chunk was interrupted (Ctrl-C reached the worker); the chunk has no result."""


#: the files of the package that make its code: what a run imports or compiles
CODE_SUFFIXES = (".py", ".c", ".h")


@functools.cache
def code_files() -> dict[str, str]:
    """``{relative path: 16 hex digits of its SHA-256}`` of every ``*.py``, ``*.c`` and ``*.h`` file of the
    ``snake_mj`` package that Python imports here, paths relative to the package's directory and
    ``/``-separated. The walk follows the ``controllers`` link of the source tree, so that the source tree
    and an installed copy of the same commit (where ``controllers/`` is a plain directory) give the same
    files; ``__pycache__``, hidden directories and build products are left out."""
    import snake_mj

    root = Path(snake_mj.__file__).parent
    files = {}
    for folder, dirs, names in os.walk(root, followlinks=True):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__" and not d.startswith("."))
        for name in names:
            if name.endswith(CODE_SUFFIXES) and not name.startswith("."):
                path = Path(folder, name)
                files[path.relative_to(root).as_posix()] = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    return dict(sorted(files.items()))


def code_origin() -> str:
    """Where the code comes from: ``"the source tree DIR"`` (a checkout: its parent holds pyproject.toml)
    or ``"the installed copy DIR"``."""
    import snake_mj

    root = Path(snake_mj.__file__).parent
    kind = "source tree" if (root.parent / "pyproject.toml").is_file() else "installed copy"
    return f"the {kind} {root}"


def code_difference(theirs: dict[str, str], mine: dict[str, str] | None = None) -> str:
    """The files in which two ``code_files()`` differ, in words (at most 8 named), or "" if none do."""
    mine = code_files() if mine is None else mine
    changed = sorted(k for k in mine.keys() & theirs.keys() if mine[k] != theirs[k])
    only_theirs, only_mine = sorted(theirs.keys() - mine.keys()), sorted(mine.keys() - theirs.keys())

    def names(keys):
        return ", ".join(keys[:8]) + (f" and {len(keys) - 8} more" if len(keys) > 8 else "")

    parts = ([f"changed: {names(changed)}"] if changed else []) + \
        ([f"only there: {names(only_theirs)}"] if only_theirs else []) + \
        ([f"only here: {names(only_mine)}"] if only_mine else [])
    return "; ".join(parts)


@functools.cache
def code_version() -> str:
    """``"<snake-mj version>+<12 hex digits>"``: a hash of ``code_files()`` (each file's relative path
    and content: the same code gives the same version wherever Python starts, source tree or installed
    copy), the MuJoCo version and whether the native library loads (its friction and controller agree
    with Python's to 1e-12, not bit for bit)."""
    import mujoco

    import snake_mj
    from snake_mj import native

    h = hashlib.sha256()
    for rel, digest in code_files().items():
        h.update(f"{rel}\0{digest}\0".encode())
    h.update(f"mujoco {mujoco.__version__} native {native.available()}".encode())
    return f"{snake_mj.__version__}+{h.hexdigest()[:12]}"


def worker_name() -> str:
    """The Dask worker's address inside a Dask worker, else ``host:pid``."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def run_chunk(base: dict, axes: tuple, tasks: list, options: dict, code: str) -> tuple[list, list]:
    """Run the chunk's tasks (see the module docstring)."""
    if code != code_version():
        theirs = options.get("code_files")
        differ = code_difference(theirs) if theirs else ""
        raise CodeMismatch(f"worker {worker_name()} runs snake-mj {code_version()} from {code_origin()}, the "
                           f"driver {code}" + (f" ({differ})" if differ else "") +
                           ": install the same code on every worker")
    from snake_mj.sweep.spec import merge

    worker = worker_name()
    rows, trajectories = [], []
    for index, rid, values in tasks:
        row = {"run_index": index, "run_id": rid, **dict(zip(axes, values)), "worker": worker}
        start = time.perf_counter()
        try:
            traj, scenario, summary = _simulate(merge(base, axes, values), options)
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - a run that raises (or whose part exits) is a
            # row, not the end of the sweep nor of its worker
            row.update(status="error", message=f"{type(exc).__name__}: {exc}",
                       wall_time=time.perf_counter() - start)
            rows.append(row)
            continue
        if traj.status == "interrupted":
            raise RunInterrupted(f"run {index} ({rid}) was interrupted: {traj.message}")
        summary["details"] = json.dumps(summary["details"], sort_keys=True)
        row.update(summary)
        rows.append(row)
        if options.get("trajectory_every"):
            trajectories.append(_downsampled(rid, traj, scenario, options))
    return rows, trajectories


def _simulate(mapping: dict, options: dict):
    from snake_mj.run import summarize
    from snake_mj.scenario import Scenario

    with warnings.catch_warnings():   # what building the scenario warns of is in the spec's notes
        warnings.simplefilter("ignore", UserWarning)
        scenario = Scenario.from_dict(mapping)
    traj = scenario.simulate(sample_every=options["sample_every"],
                             controller_backend=options["controller_backend"])
    return traj, scenario, summarize(traj, scenario.duration, scenario.make_path())


#: the trajectory columns kept in the trajectories dataset (1-D per sample; 2-D ones are lists per sample)
TRAJECTORY_COLUMNS = ("t", "cm", "heading", "cross_track", "heading_error", "phi0", "joint_angles",
                      "torques")


def _downsampled(rid: str, traj, scenario, options: dict) -> dict:
    """Every k-th kept sample, k = round(trajectory_every / (sample_every * control_period)) >= 1."""
    dt = options["sample_every"] * scenario.control_period
    k = max(1, int(round(options["trajectory_every"] / dt)))
    out = {"run_id": np.full(len(traj.t[::k]), rid)}
    for name in TRAJECTORY_COLUMNS:
        a = np.asarray(getattr(traj, name))[::k]
        if name == "cm":
            out["cm_x"], out["cm_y"] = a[:, 0], a[:, 1]
        else:
            out[name] = a
    return out
