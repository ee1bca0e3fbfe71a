"""The seam between the sweep and what runs its tasks: Dask distributed, or a local process pool.

An engine runs ``fn(*args)`` somewhere and hands back the result. Both engines have the same small
surface, which is all the driver (``snake_mj.sweep.waves``) uses:

* ``capacity()``: how many tasks run at once (worker threads), to size the waves;
* ``submit(key, fn, *args)`` -> a future; ``completed()`` -> an ``as_completed`` that accepts ``add``;
* ``result(future)``: the value, the task's own exception, or ``WorkerLost`` when the process running it
  died (``exhausted``: the engine already retried it and gave up);
* ``cancel(futures)``, ``close()``; ``describe()`` for the summary.

``DaskEngine``: an embedded ``distributed.LocalCluster`` (``workers`` processes of one thread on
127.0.0.1, no dashboard; the default) or an existing cluster at ``scheduler`` (``tcp://HOST:PORT``).
A worker that dies is restarted by its nanny and its task rescheduled on another worker; after
``distributed.scheduler.allowed-failures`` (3) deaths with the same task, the task fails with
``KilledWorker`` (here ``WorkerLost(exhausted=True)``).

``LocalEngine``: the no-dependency fallback, ``concurrent.futures.ProcessPoolExecutor`` with spawned
workers started by ``snake_mj.command.worker_init``: they ignore SIGINT (Ctrl-C stops the driver, which
then ends them) and die with their driver (a SIGKILLed driver leaves none). A worker that dies breaks
the pool (every task in flight fails with ``WorkerLost(exhausted=False)``); the next ``submit`` starts a
new pool, and the driver resubmits.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os

from snake_mj import command

__all__ = ["DaskEngine", "LocalEngine", "WorkerLost", "check_engine", "dask_available", "make_engine",
           "probe_scheduler"]


class WorkerLost(RuntimeError):
    """The process running a task died. ``exhausted``: the engine retried it and gave up."""

    def __init__(self, message: str, exhausted: bool):
        super().__init__(message)
        self.exhausted = exhausted

    def __reduce__(self):
        return type(self), (str(self), self.exhausted)


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def make_engine(engine: str = "auto", workers: int | None = None, scheduler: str | None = None):
    """``"dask"``, ``"local"``, or ``"auto"``: Dask when ``distributed`` imports, else the local pool.
    ``scheduler`` (or the environment's ``DASK_SCHEDULER_ADDRESS``) needs Dask."""
    from snake_mj.params import ParameterError

    scheduler = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if engine not in ("auto", "dask", "local"):
        raise ParameterError("engine", engine, "one of auto, dask, local")
    if engine == "local":
        if scheduler:
            raise ParameterError("--scheduler", scheduler, "not given with the local engine")
        return LocalEngine(workers)
    if not dask_available():
        if engine == "dask" or scheduler:
            raise ParameterError("--scheduler" if scheduler else "engine", scheduler or engine,
                                 "Dask distributed installed: pip install 'snake-mj[distributed]'")
        return LocalEngine(workers)
    if scheduler and workers is not None:
        raise ParameterError("--workers", workers, "not given with --scheduler (the cluster has its own)")
    return DaskEngine(workers, scheduler)


def _default_workers(workers: int | None) -> int:
    from snake_mj.limits import check_workers

    return check_workers(workers if workers is not None else os.cpu_count() or 1)


def check_engine(engine: str = "auto", workers: int | None = None, scheduler: str | None = None) -> None:
    """ParameterError before anything is started or written: the choices of ``make_engine`` (which engine,
    ``--workers`` within ``snake_mj.limits.check_workers``), and a ``scheduler`` (or
    ``DASK_SCHEDULER_ADDRESS``) that answers as a Dask scheduler within ``limits.SCHEDULER_TIMEOUT_S``."""
    from snake_mj.params import ParameterError

    scheduler = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if engine not in ("auto", "dask", "local"):
        raise ParameterError("engine", engine, "one of auto, dask, local")
    if workers is not None:
        _default_workers(workers)
    if scheduler and engine != "local" and dask_available():
        probe_scheduler(scheduler)


def probe_scheduler(address: str, timeout: float | None = None) -> dict:
    """The identity of the Dask scheduler at ``address`` (its ``identity`` call), asked within ``timeout``
    seconds (default ``snake_mj.limits.SCHEDULER_TIMEOUT_S``); ParameterError("--scheduler", ...) in one
    line if the address is not one, nothing listens there, or what answers is not a Dask scheduler."""
    import asyncio

    from snake_mj.limits import SCHEDULER_TIMEOUT_S
    from snake_mj.params import ParameterError

    timeout = SCHEDULER_TIMEOUT_S if timeout is None else timeout
    accepted = f"the address of a Dask scheduler that answers within {timeout:g} s (tcp://HOST:PORT)"
    from distributed.comm import parse_address
    from distributed.core import rpc

    try:
        scheme, loc = parse_address(address)
        host, _, port = loc.rpartition(":")
        if scheme in ("tcp", "tls") and not (host and port.isdigit()):
            raise ValueError("HOST:PORT expected")
    except (ValueError, TypeError) as exc:
        raise ParameterError("--scheduler", address, f"{accepted}; it is not an address ({exc})") from None

    async def ask():
        async with rpc(address, timeout=timeout) as scheduler:
            return await scheduler.identity()

    try:
        identity = asyncio.run(asyncio.wait_for(ask(), timeout))
    except (asyncio.TimeoutError, TimeoutError):
        raise ParameterError("--scheduler", address, f"{accepted}; it did not answer as Dask in time") from None
    except Exception as exc:  # noqa: BLE001 - refused connection, a protocol that is not Dask's, ...
        raise ParameterError("--scheduler", address, f"{accepted}; {type(exc).__name__}: "
                             f"{' '.join(str(exc).split())[:200]}") from None
    if not isinstance(identity, dict) or identity.get("type") != "Scheduler":
        raise ParameterError("--scheduler", address, f"{accepted}; what answers is not a Dask scheduler")
    return identity


class DaskEngine:
    """Tasks on a Dask distributed cluster (see the module docstring)."""

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None, connect_timeout: float = 20.0):
        import distributed

        self._distributed = distributed
        self.cluster = None
        if scheduler:
            try:
                self.client = distributed.Client(scheduler, timeout=connect_timeout)
            except OSError as exc:
                raise ConnectionError(f"no Dask scheduler at {scheduler}: {exc}") from None
            self.where = f"the Dask cluster at {scheduler}"
        else:
            n = _default_workers(workers)
            # processes: the C library is process-global, one run per process at a time; 127.0.0.1 and no
            # dashboard: nothing binds or probes beyond this machine
            self.cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                    host="127.0.0.1", dashboard_address=None)
            self.client = distributed.Client(self.cluster)
            from snake_mj.sweep.dask_plugins import IgnoreSigint

            self.client.register_plugin(IgnoreSigint(), name="snake-mj-ignore-sigint")
            self.where = f"an embedded Dask LocalCluster of {n} worker processes"
        self._quiet_when_closed()

    def _quiet_when_closed(self) -> None:
        """A result awaited when Ctrl-C or SIGTERM stopped the driver fails with ``AllExit`` once the
        client closes; asyncio would print it as a "Task exception was never retrieved" traceback."""
        loop = getattr(getattr(self.client, "loop", None), "asyncio_loop", None)
        all_exit = getattr(self._distributed.client, "AllExit", None)
        if loop is None or all_exit is None:
            return

        def handler(loop, context):
            if not isinstance(context.get("exception"), all_exit):
                loop.default_exception_handler(context)

        loop.set_exception_handler(handler)

    def describe(self) -> str:
        return self.where

    def capacity(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def submit(self, key: str, fn, *args):
        return self.client.submit(fn, *args, key=key, pure=False)

    def completed(self):
        return self._distributed.as_completed()

    def result(self, future):
        try:
            return future.result()
        except self._distributed.KilledWorker as exc:
            raise WorkerLost(f"its worker died {exc.allowed_failures + 1} times while running it "
                             f"(KilledWorker; last worker {exc.last_worker.address})", exhausted=True) from None
        finally:
            future.release()

    def cancel(self, futures) -> None:
        futures = list(futures)
        if futures and self.client.status == "running":
            self.client.cancel(futures)

    def close(self, terminate: bool = False) -> None:
        """Close the client, and the embedded cluster with its workers (an existing cluster stays up;
        a task already running on it finishes there)."""
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


class _Completed:
    """``as_completed`` over concurrent.futures futures that accepts more futures while it is iterated."""

    def __init__(self):
        self._pending: set = set()

    def add(self, future) -> None:
        self._pending.add(future)

    def __iter__(self):
        while self._pending:
            done, _ = concurrent.futures.wait(self._pending, return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                self._pending.discard(future)
                yield future


class LocalEngine:
    """Tasks on spawned worker processes of this machine (see the module docstring)."""

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = _default_workers(workers)
        self._pool = None
        self._pool_of: dict = {}

    def describe(self) -> str:
        return f"a local pool of {self.workers} worker processes"

    def capacity(self) -> int:
        return self.workers

    def _current(self) -> concurrent.futures.ProcessPoolExecutor:
        if self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                self.workers, mp_context=multiprocessing.get_context("spawn"), initializer=command.worker_init)
        return self._pool

    def submit(self, key: str, fn, *args):
        pool = self._current()
        try:
            future = pool.submit(fn, *args)
        except concurrent.futures.process.BrokenProcessPool:
            # a worker died and no failed result has told ``result`` yet (a task that completed just
            # before is handed out first, and the next one is submitted to the broken pool): a new pool
            self._drop(pool)
            pool = self._current()
            future = pool.submit(fn, *args)
        self._pool_of[future] = pool
        return future

    def _drop(self, pool) -> None:
        if pool is self._pool:
            self._pool = None
            pool.shutdown(wait=False, cancel_futures=True)

    def completed(self):
        return _Completed()

    def result(self, future):
        pool = self._pool_of.pop(future, None)
        try:
            return future.result()
        except concurrent.futures.process.BrokenProcessPool as exc:
            self._drop(pool)   # the first failure of this pool: start a new one at the next submit
            raise WorkerLost(f"a worker process died ({exc})", exhausted=False) from None

    def cancel(self, futures) -> None:
        for future in futures:
            future.cancel()

    def close(self, terminate: bool = False) -> None:
        """Shut the pool down; ``terminate``: end the workers now instead of waiting for their tasks."""
        pool, self._pool = self._pool, None
        self._pool_of.clear()
        if pool is None:
            return
        if terminate:
            kill = getattr(pool, "terminate_workers", None)  # Python >= 3.14
            if kill is not None:
                kill()
            else:  # before 3.14 the pool has no public way to end its workers; its process table is it
                for process in list(getattr(pool, "_processes", {}).values()):
                    process.terminate()
        pool.shutdown(wait=not terminate, cancel_futures=terminate)
