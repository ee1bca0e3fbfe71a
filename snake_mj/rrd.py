"""Read snake_mj recordings (``.rrd`` files) back into numpy, without a viewer.

The entities and their layout are described in ``docs/recording.md`` (written by
:class:`snake_mj.recording.Recorder`). Entity paths may be given with or without the leading ``/``.

Example::

    from snake_mj import rrd
    t, cm = rrd.read_series("run.rrd", "signals/cm")          # t (T,) [s], cm (T, 2) = [p_x, p_y]
    t, heading = rrd.read_series("run.rrd", "signals/heading") # heading[:, 0] = θ̄, heading[:, 1] = θ_d
    assert rrd.verify("run.rrd")

Reading uses ``rerun.chunk.RrdReader(path).stream()``; each call reads the file again, so read the
series you need once. A file without its footer (the writer was killed before ``close()``) is still
readable here, with a RerunWarning silenced by this module, but fails :func:`verify`; :func:`repair`
rewrites it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr

from snake_mj.recording import TIMELINE

__all__ = ["TIMELINE", "read_series", "read_component", "read_static", "entities", "has_blueprint",
           "verify", "repair", "rerun_executable"]

SCALARS = "Scalars:scalars"      # the component holding a scalar series
VERIFIED = "1 file verified"     # what `rerun rrd verify` prints for one good file


def _entity_path(entity: str) -> str:
    return "/" + str(entity).strip("/")


def _reader(path) -> rr.chunk.RrdReader:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    with warnings.catch_warnings():
        # "RRD file has no footer/manifest": an unfinished file; it is read by scanning instead.
        warnings.simplefilter("ignore")
        return rr.chunk.RrdReader(path)


def _chunks(path, entity: str, is_static: bool) -> list:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _reader(path).stream().filter(content=_entity_path(entity), is_static=is_static).to_chunks()


def _values(column: pa.Array, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Flatten a list<...> component column: (row mask of non-null rows, values (rows, n, ...))."""
    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    valid = ~np.asarray(column.is_null().to_numpy(zero_copy_only=False), dtype=bool)
    column = column.filter(pa.array(valid))
    lengths = np.asarray(column.value_lengths().to_numpy(zero_copy_only=False))
    flat = column.flatten()
    inner: tuple[int, ...] = ()
    while pa.types.is_fixed_size_list(flat.type):
        inner = inner + (flat.type.list_size,)
        flat = flat.flatten()
    values = np.asarray(flat.to_numpy(zero_copy_only=False))
    if lengths.size and np.any(lengths != lengths[0]):
        raise ValueError(f"{name}: rows hold different numbers of instances ({sorted(set(lengths))}); "
                         "read them with the pyarrow chunks instead")
    width = int(lengths[0]) if lengths.size else 0
    return valid, values.reshape((lengths.size, width) + inner)


def read_component(path, entity: str, component: str, *, timeline: str = TIMELINE
                   ) -> tuple[np.ndarray, np.ndarray]:
    """All temporal rows of one component of one entity, sorted by time.

    Args:
        path: the .rrd file.
        entity: entity path, e.g. ``"world/snake"``.
        component: component column name, e.g. ``"Capsules3D:translations"`` or ``"Scalars:scalars"``.
        timeline: the time index to sort by (a duration timeline).

    Returns:
        t (T,) in seconds (float64, from the timeline's integer nanoseconds) and values (T, n, ...):
        n instances per row, followed by the component's fixed inner shape (3 for a position). Rows at
        equal times keep the order in which they were written.

    Raises:
        KeyError: the file has no temporal data for this entity and component.
        ValueError: rows hold different numbers of instances.
    """
    times, values = [], []
    for chunk in _chunks(path, entity, is_static=False):
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if component not in names or timeline not in names:
            continue
        valid, v = _values(batch.column(component), f"{entity}:{component}")
        ns = batch.column(timeline).cast(pa.int64()).to_numpy(zero_copy_only=False)
        times.append(np.asarray(ns)[valid])
        values.append(v)
    if not times:
        raise KeyError(f"{path}: no temporal {component!r} on {_entity_path(entity)!r} "
                       f"along timeline {timeline!r}")
    widths = {v.shape[1:] for v in values}
    if len(widths) > 1:
        raise ValueError(f"{entity}:{component}: chunks hold different shapes {sorted(widths)}")
    ns = np.concatenate(times)
    order = np.argsort(ns, kind="stable")
    return ns[order] / 1e9, np.concatenate(values)[order]


def read_series(path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """A scalar series (``rr.Scalars``) of the recording: t (T,) [s] and values (T, k), sorted by sim_time.

    ``k`` is the number of series on the entity, in the order of its static ``SeriesLines`` names
    (see :func:`read_static` with ``"SeriesLines:names"``). NaN values come back as NaN.
    """
    return read_component(path, entity, SCALARS)


def read_static(path, entity: str, component: str):
    """The static value of a component (the last one written): a numpy array (n, ...) for numeric
    components, a list for others (e.g. ``"SeriesLines:names"`` gives the series names)."""
    found = None
    for chunk in _chunks(path, entity, is_static=True):
        batch = chunk.to_record_batch()
        if component in batch.schema.names and batch.num_rows:
            found = batch.column(component)[batch.num_rows - 1]
    if found is None:
        raise KeyError(f"{path}: no static {component!r} on {_entity_path(entity)!r}")
    values = found.values
    if pa.types.is_fixed_size_list(values.type) or pa.types.is_floating(values.type) \
            or pa.types.is_integer(values.type):
        _, v = _values(pa.array([found.as_py()], type=found.type), component)
        return v[0]
    return found.as_py()


def entities(path) -> set[str]:
    """The entity paths with data in the file's recording (without the leading ``/``; Rerun's internal
    entities such as ``__properties`` are left out)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = _reader(path)
        try:
            found = set(reader.store().schema().entity_paths())    # from the footer's manifest
        except Exception:                                           # no footer: scan the chunks
            found = {chunk.entity_path for chunk in reader.stream().to_chunks()}
    return {p.strip("/") for p in found if not p.strip("/").startswith("__")}


def has_blueprint(path) -> bool:
    """Whether the file holds a blueprint store for the application of its recording.

    A blueprint is written as a separate store (kind ``"blueprint"``) next to the recording store; a
    viewer opening the file uses it as the default layout of that application id.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = _reader(path)
        apps = {r.application_id for r in reader.recordings()}
        return any(b.application_id in apps for b in reader.blueprints())


def rerun_executable() -> str:
    """The ``rerun`` CLI: next to the running Python (a venv), else on PATH."""
    beside = Path(sys.executable).with_name("rerun.exe" if os.name == "nt" else "rerun")
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    found = shutil.which("rerun")
    if found is None:
        raise FileNotFoundError("the `rerun` executable was found neither next to "
                                f"{sys.executable} nor on PATH")
    return found


def _run_rerun(*args: str, timeout_s: float) -> subprocess.CompletedProcess:
    env = dict(os.environ, RERUN_APP_ONLY="true")    # no first-run analytics banner in the output
    return subprocess.run([rerun_executable(), *args], capture_output=True, text=True, timeout=timeout_s,
                          env=env, check=False)


def verify(path, *, timeout_s: float = 120.0) -> bool:
    """``rerun rrd verify path`` passes: exit code 0 *and* "1 file verified" in its output.

    (The command exits 0 on a file that is not an .rrd at all, printing "0 files verified".)
    """
    if not Path(path).is_file():
        return False
    proc = _run_rerun("rrd", "verify", str(path), timeout_s=timeout_s)
    return proc.returncode == 0 and VERIFIED in (proc.stdout + proc.stderr)


def repair(path, *, timeout_s: float = 300.0) -> bool:
    """Rewrite an unfinished file (no footer, e.g. the writer was killed) with ``rerun rrd migrate``;
    the original is kept as ``<name>.backup.rrd``. Returns :func:`verify` of the result."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"no such file: {path}")
    proc = _run_rerun("rrd", "migrate", str(path), timeout_s=timeout_s)
    return proc.returncode == 0 and verify(path)
