"""The driver of a table sweep: the plan, what is already done, chunks out in waves, results written.

``run_sweep(spec, out)`` opens (or reopens) the output directory, skips every run whose row is already
there, cuts the rest into chunks of ``chunk_size`` runs (default: about four chunks per worker, between
1 and 64 runs), and sends the chunks to the engine in waves (``snake_mj.sweep.waves``). Each finished
chunk is written at once, atomically (``snake_mj.sweep.store``). Running it again with the same spec
and output directory continues where it stopped, whatever stopped it; the table then equals the one
an uninterrupted sweep writes (apart from ``worker`` and ``wall_time``, which say where and how long).

A chunk whose worker died again and again (``WorkerLost`` with the engine's retries used up) is split
into single runs, and a single run that still kills its workers is a row with status ``"worker_lost"``:
one run that crashes its process does not end a sweep, nor does it take its chunk's other runs with it.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import math
import time
from pathlib import Path

from snake_mj.sweep.engines import WorkerLost, check_engine, make_engine
from snake_mj.sweep.spec import Run, Spec, load_spec
from snake_mj.sweep.store import OutputDir
from snake_mj.sweep.waves import Waves
from snake_mj.sweep.worker import code_files, run_chunk

__all__ = ["SweepFailed", "SweepSummary", "chunk_id", "run_sweep"]

MAX_AUTO_CHUNK = 64


class SweepFailed(RuntimeError):
    """A chunk failed for a reason that is not a run's (e.g. a worker with other code)."""


@dataclasses.dataclass
class SweepSummary:
    """What a session did: ``planned`` runs in the spec, ``done_before`` already in OUT when it started,
    ``ran`` by this session, ``statuses`` of every row in OUT now, ``wall`` seconds from the engine's
    start to the end, of which ``startup`` seconds starting the engine (an embedded Dask cluster takes
    seconds; the rate is over the rest, as the progress bar's is), ``interrupted`` the signal that stopped
    it (or None)."""

    out: Path
    planned: int
    done_before: int
    ran: int
    statuses: dict
    wall: float
    engine: str
    chunk_size: int
    duplicates: int = 0
    interrupted: str | None = None
    startup: float = 0.0

    @property
    def done(self) -> int:
        return sum(self.statuses.values())

    def text(self) -> str:
        running = self.wall - self.startup
        rate = self.ran / running if running > 0 else math.nan
        head = (f"interrupted ({self.interrupted}): " if self.interrupted else "") + \
            f"{self.done} of {self.planned} runs done in {self.out / 'runs'}"
        started = f" after {self.startup:.1f} s starting it" if self.startup >= 0.05 else ""
        session = (f"  this session: {self.ran} runs in {running:.1f} s ({rate:.3g} runs/s) on {self.engine}"
                   f"{started}, chunks of {self.chunk_size}; {self.done_before} were done before")
        if self.ran == 0 and self.done_before == self.done == self.planned:
            session = f"  this session: nothing to run (all {self.planned} were done before; no engine started)"
        lines = [head, session,
                 "  status: " + ", ".join(f"{k} {v}" for k, v in sorted(self.statuses.items()))]
        if self.duplicates:
            lines.append(f"  {self.duplicates} runs of the spec repeat an earlier run's scenario and were "
                         "dropped")
        if self.done < self.planned:
            lines.append("  rerun the same command to run the rest")
        return "\n".join(lines)


def chunk_id(runs) -> str:
    """16 hex digits of a hash of the chunk's run ids (the name of its file)."""
    return hashlib.sha256(",".join(r.run_id for r in runs).encode()).hexdigest()[:16]


def auto_chunk_size(pending: int, capacity: int) -> int:
    return max(1, min(MAX_AUTO_CHUNK, math.ceil(pending / (4 * max(1, capacity)))))


def run_sweep(spec: Spec | str | Path, out, *, engine="auto", workers: int | None = None,
              scheduler: str | None = None, chunk_size: int | None = None, progress=None,
              warn=None) -> SweepSummary:
    """Run the spec's runs that ``out`` does not hold yet; return the session's ``SweepSummary``.

    Args:
        spec: a ``Spec`` or the path of a spec file.
        out: the output directory (created; reopened to resume).
        engine: an engine (``snake_mj.sweep.engines``), left open; or the kind of engine to start
            once the output directory is open, ``make_engine(engine, workers, scheduler)`` ("auto":
            Dask if installed, else the local pool; "dask"; "local"), closed at the end.
        chunk_size: runs per task (default: the spec's, else about four chunks per worker, at most 64).
        progress: called as ``progress(done, total)`` after every chunk, or None.
        warn: called with one line when a corrupt file of an earlier session is set aside (default: a
            ``UserWarning``).

    Raises:
        ParameterError: a bad spec or output directory (before anything runs).
        SweepFailed: a chunk failed for a reason other than its runs'.
        KeyboardInterrupt: Ctrl-C (or SIGTERM, where the CLI maps it so); the exception carries the
            session's ``summary``. Every chunk finished before it is in ``out``.
    """
    spec = spec if isinstance(spec, Spec) else load_spec(spec)
    own_engine = isinstance(engine, str)
    kind, engine = (engine, None) if own_engine else (None, engine)
    if own_engine:   # before OUT is touched: a scheduler that does not answer leaves nothing behind
        check_engine(kind, workers, scheduler)
    store = OutputDir(out, spec, warn=warn).open()
    start = time.perf_counter()
    summary, failed = None, False
    try:
        done = store.done()
        pending = [r for r in spec.runs if r.run_id not in done]
        if own_engine and pending:   # a finished sweep starts no engine (a Dask cluster takes seconds)
            engine = make_engine(kind, workers, scheduler)
        startup = time.perf_counter() - start
        capacity = engine.capacity() if engine is not None else 1
        size = chunk_size or spec.chunk_size or auto_chunk_size(len(pending), capacity)
        summary = SweepSummary(store.path, len(spec.runs), len(done), 0, {}, 0.0,
                               engine.describe() if engine is not None else "no engine (nothing to run)", size,
                               spec.duplicates, startup=startup)
        if progress is not None:
            progress(len(done), len(spec.runs))
        try:
            if pending:
                _execute(spec, store, engine, pending, size, summary, progress)
        except KeyboardInterrupt as exc:
            summary.interrupted = getattr(exc, "signal_name", "SIGINT")
            raise
        finally:
            _finish(summary, store, start)
    except BaseException as exc:
        failed = True
        if summary is not None:
            exc.summary = summary
        raise
    finally:
        if own_engine and engine is not None:
            engine.close(terminate=failed)
        store.close()
    return summary


def _finish(summary: SweepSummary, store: OutputDir, start: float) -> None:
    summary.wall = time.perf_counter() - start
    statuses = collections.Counter()
    for p in store.runs.glob("part-*.parquet"):
        column = store.read_column(p, "status")
        statuses.update(column or [])
    summary.statuses = dict(statuses)
    store.log_session({"ended": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "engine": summary.engine,
                       "ran": summary.ran, "done": summary.done, "planned": summary.planned,
                       "wall_s": round(summary.wall, 3), "interrupted": summary.interrupted})


def _execute(spec: Spec, store: OutputDir, engine, pending: list[Run], size: int, summary: SweepSummary,
             progress) -> None:
    waves = Waves(engine)
    chunks: dict[str, list[Run]] = {}

    def put(runs: list[Run], front: bool = False) -> None:
        cid = chunk_id(runs)
        chunks[cid] = runs
        waves.put(f"sweep-{cid}", run_chunk, spec.base, spec.axes,
                  [(r.index, r.run_id, r.values) for r in runs], _task_options(spec), spec.code, front=front)

    for i in range(0, len(pending), size):
        put(pending[i:i + size])
    for tag, result, error in waves:
        cid = tag.removeprefix("sweep-")
        runs = chunks.pop(cid)
        if isinstance(error, WorkerLost) and len(runs) > 1:
            for r in reversed(runs):  # each run alone, so that only a run that kills its worker is lost
                put([r], front=True)
            continue
        if isinstance(error, WorkerLost):
            rows = [{"run_index": runs[0].index, "run_id": runs[0].run_id,
                     **dict(zip(spec.axes, runs[0].values)), "status": "worker_lost", "message": str(error)}]
            result = (rows, [])
        elif error is not None:
            raise SweepFailed(f"a chunk of {len(runs)} runs failed: {type(error).__name__}: {error}") from error
        rows, trajectories = result
        store.write(cid, rows, trajectories)
        summary.ran += len(rows)
        if progress is not None:
            progress(summary.done_before + summary.ran, summary.planned)


def _task_options(spec: Spec) -> dict:
    # code_files: a worker with other code names the files that differ (snake_mj.sweep.worker)
    return {**spec.options(), "trajectory_every": spec.trajectory_every, "code_files": code_files()}

