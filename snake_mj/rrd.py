"""Read snake_mj recordings (``.rrd`` files) back into numpy, without a viewer; recover unfinished ones.

The entities and their layout are described in ``docs/recording.md`` (written by
:class:`snake_mj.recording.Recorder`). Entity paths may be given with or without the leading ``/``.

Example::

    from snake_mj import rrd
    sig = rrd.read_signals("run.rrd")          # {"t": (T,), "cm": (T, 2), "heading": (T,), ...}
    traj = rrd.read_trajectory("run.rrd")      # a snake_mj.Trajectory with the recorded signals
    t, cm = rrd.read_series("run.rrd", "signals/cm")          # one entity: t (T,) [s], cm (T, 2)
    assert rrd.verify("run.rrd")

``read_signals`` and ``read_trajectory`` take the signals, their entities and their column order from
``snake_mj.signals.SIGNALS``, as the recorder does: a signal declared there with an entity is read back
without a change here. Reading uses ``rerun.chunk.RrdReader(path).stream()``; each call reads the file
again. A file without its footer (the writer was killed before ``close()``) is still readable here, with a
RerunWarning silenced by this module, but fails :func:`verify`; :func:`repair` rewrites it and
:func:`recover` turns the partial file a killed run left into a complete recording at its target::

    python -m snake_mj.rrd recover runs/slope.rrd     # after the run writing runs/slope.rrd was killed
    python -m snake_mj.rrd verify runs/slope.rrd
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr

from snake_mj import signals as _signals
from snake_mj.recording.contract import TIMELINE, signal_entities
from snake_mj.recording.sinks import lock_path, partial_files, partial_pid

__all__ = ["TIMELINE", "read_series", "read_component", "read_static", "read_signals", "read_trajectory",
           "entities", "has_blueprint", "verify", "repair", "recover", "rerun_executable"]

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
    return _rows(_chunks(path, entity, is_static=False), f"{path}", entity, component, timeline)


def _rows(chunks, where: str, entity: str, component: str, timeline: str = TIMELINE):
    """read_component's work on chunks already read."""
    times, values = [], []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if component not in names or timeline not in names:
            continue
        valid, v = _values(batch.column(component), f"{entity}:{component}")
        ns = batch.column(timeline).cast(pa.int64()).to_numpy(zero_copy_only=False)
        times.append(np.asarray(ns)[valid])
        values.append(v)
    if not times:
        raise KeyError(f"{where}: no temporal {component!r} on {_entity_path(entity)!r} "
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


def read_signals(path, layout=None) -> dict[str, np.ndarray]:
    """Every recorded signal, by its name in ``snake_mj.signals.SIGNALS`` (or ``layout``).

    Returns:
        ``{"t": (T,) [s], "n_links": N, name: (T,) or (T, width), ...}`` for each signal that declares an
        entity and is in the file. Columns are split by the layout's widths for the N the file was
        written with (found from the widths of the recorded entities). ``theta_d`` comes back as
        recorded: on the branch of ``heading`` (θ̄ + wrap(θ_d − θ̄), equal to θ_d modulo 2π).

    Raises:
        KeyError: the file holds none of the signal entities.
        ValueError: the entities hold different sample times, or widths that fit no N.
    """
    layout = _signals.SIGNALS if layout is None else layout
    by_entity: dict[str, list] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for chunk in _reader(path).stream().filter(is_static=False).to_chunks():
            by_entity.setdefault(chunk.entity_path.strip("/"), []).append(chunk)
    out: dict = {}
    t_ref, n_links = None, None
    for entity, sigs in signal_entities(layout).items():
        if entity not in by_entity:
            continue
        t, values = _rows(by_entity[entity], str(path), entity, SCALARS)
        if t_ref is None:
            t_ref = t
        elif t.shape != t_ref.shape or np.any(t != t_ref):
            raise ValueError(f"{path}: {entity} holds other sample times than the other signals")
        n = _links_for(sigs, values.shape[1], entity)
        if n is not None:
            if n_links is not None and n != n_links:
                raise ValueError(f"{path}: {entity} was written for N = {n}, other entities for N = {n_links}")
            n_links = n
        col = 0
        for s in sigs:
            k = s.size(n if n is not None else 2)
            out[s.name] = values[:, col] if s.width == "1" else values[:, col:col + k]
            col += k
    if t_ref is None:
        raise KeyError(f"{path}: none of the signal entities of snake_mj.signals is in the file")
    out["t"] = t_ref
    out["n_links"] = n_links
    return out


def _links_for(sigs, width: int, entity: str) -> int | None:
    """The N for which the signals ``sigs`` take ``width`` columns (None if no signal depends on N)."""
    if all(s.width in ("1", "2") for s in sigs):
        return None
    for n in range(2, width + 3):
        if sum(s.size(n) for s in sigs) == width:
            return n
    raise ValueError(f"{entity}: {width} columns fit no number of links")


def read_trajectory(path):
    """The recording as a ``snake_mj.Trajectory``: the table of ``SIGNALS`` with the recorded signals
    (``read_signals``) and NaN in the columns of the signals that are not recorded (``link_angles``,
    the rates, ``gamma``, ...). ``status`` is the one written in ``run/status`` ("unknown" if the run
    did not report it)."""
    from snake_mj.trajectory import Trajectory

    sig = read_signals(path)
    n = sig["n_links"]
    if n is None:
        raise ValueError(f"{path}: no recorded signal tells the number of links")
    layout = _signals.SIGNALS
    table = np.full((sig["t"].size, layout.size(n)), np.nan)
    for name, (lo, hi) in layout.offsets(n).items():
        if name in sig:
            table[:, lo:hi] = np.reshape(sig[name], (sig["t"].size, hi - lo))
    return Trajectory(table, n, status=_recorded_status(path))


def _recorded_status(path) -> str:
    from snake_mj.recording.contract import RUN_STATUS

    try:
        doc = read_static(path, RUN_STATUS, "TextDocument:text")
    except KeyError:
        return "unknown"
    first = (doc[0] if isinstance(doc, list) else str(doc)).splitlines()[0]
    word = first.split("Status:", 1)[-1].strip()
    if "(" in word:
        return word.split("(", 1)[1].rstrip(")")
    return word if word in ("completed", "interrupted") else "unknown"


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


def recover(target, *, partial=None, timeout_s: float = 300.0) -> Path:
    """Turn the partial file of a run that did not end (killed, machine stopped) into a complete
    recording at ``target``: ``rerun rrd migrate`` writes its footer, then it is renamed onto ``target``
    (a file already there is replaced), and the killed run's stale ``.lock`` removed. ``partial``: which partial file (default: the newest one of
    ``target`` whose run is not still writing). Returns ``target``.

    Raises:
        FileNotFoundError: no partial file of ``target`` (or ``partial`` does not exist).
        RuntimeError: ``rerun rrd migrate`` could not complete the file (the partial file is kept).
    """
    target = Path(target)
    if partial is None:
        live = _live_writer(target)
        found = [p for p in partial_files(target) if live is None or partial_pid(p) != live]
        if not found:
            raise FileNotFoundError(f"no partial recording of {target} to recover"
                                    + (f" (the run with pid {live} is still writing one)" if live else ""))
        partial = found[-1]
    partial = Path(partial)
    if not partial.is_file():
        raise FileNotFoundError(f"no such file: {partial}")
    if not repair(partial, timeout_s=timeout_s):
        raise RuntimeError(f"`rerun rrd migrate` could not complete {partial}; it is left as it was")
    os.replace(partial, target)
    backup = partial.with_name(partial.stem + ".backup" + partial.suffix)
    if backup.exists():
        backup.unlink()
    _remove_stale_lock(target)
    return target


def _remove_stale_lock(target: Path) -> None:
    """Remove the lock file a killed run left beside ``target`` (no process holds it); a lock a live run
    holds stays."""
    try:
        import fcntl
    except ImportError:
        return
    path = lock_path(target)
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return                     # a live run holds it
    try:
        if os.fstat(fd).st_ino == os.stat(path).st_ino:
            os.unlink(path)        # while holding it, as a run that finishes does
    except OSError:
        pass
    finally:
        os.close(fd)


def _live_writer(target: Path) -> int | None:
    """The pid of the run holding ``target``'s lock, or None."""
    try:
        import fcntl
    except ImportError:
        return None
    path = lock_path(target)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        try:
            return int(path.read_text().strip())
        except (OSError, ValueError):
            return -1
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


PROG = "python -m snake_mj.rrd"


def _body(argv, signals) -> int:
    from snake_mj import command
    from snake_mj.params import ParameterError

    p = command.ArgumentParser(prog=PROG, description="Check and recover recordings.")
    sub = p.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("recover", help="complete the partial file a killed run left and move it to TARGET")
    rec.add_argument("target", help="the recording the run was writing (its --save path)")
    rec.add_argument("--partial", help="which partial file (default: the newest)")
    ver = sub.add_parser("verify", help="`rerun rrd verify` each file (exit 1 unless all pass)")
    ver.add_argument("files", nargs="+")
    args = p.parse_args(argv)
    if args.command == "recover":
        command.check_output(args.target, "TARGET")
        if args.partial is not None:
            if not Path(args.partial).is_file():
                raise ParameterError("--partial", args.partial, "an existing partial file of TARGET")
            command.check_distinct({"TARGET": args.target}, {"--partial": args.partial})
        try:
            out = recover(args.target, partial=args.partial)
        except (FileNotFoundError, RuntimeError) as exc:
            raise command.Failure(str(exc)) from None
        try:
            t = read_signals(out)["t"]
            command.say(f"recovered {out}: {t.size} samples up to t = {t[-1]:.3f} s")
        except KeyError:
            command.say(f"recovered {out}: no samples (the run was killed before the first block reached the "
                        "file)")
        return 0
    for f in args.files:
        if not Path(f).is_file():
            raise ParameterError("FILE", f, "an existing recording (.rrd) file")
    bad = [f for f in args.files if not verify(f)]
    for f in args.files:
        command.say(f"{f}: {'ok' if f not in bad else 'FAILED'}")
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    """``python -m snake_mj.rrd recover TARGET [--partial FILE]`` | ``verify FILE...`` under the commands'
    contract (``snake_mj.command``): 0 done (every file verifies), 1 a file fails or cannot be recovered
    (one line), 2 invalid input (a missing file, a TARGET that cannot be written), 130/143/129 on a
    signal (``rerun`` is a child process: it is ended too)."""
    from snake_mj import command

    return command.Command(PROG, "the recovery").main(_body, argv)


if __name__ == "__main__":
    sys.exit(main())
