"""The documented limits of a run: sizes and resources checked before anything is simulated.

Each limit is a module constant, checked where the value enters (``SnakeParams``, ``Scenario``,
``Simulation``, the command line), with a ``ParameterError`` that names the value and the limit:

* ``N_LINKS_MAX`` = 200 links. The cost of a control step grows about as N^3 (the mass matrix and the
  PFL's Schur complement are dense): measured on the 2-core reference machine with the C controller,
  0.3 ms per 1 ms step at N = 32, 21 ms at N = 200 (a 200 s run: about 70 min), 2.3 s at N = 1000.
  The native library refuses sizes beyond ``snake_mj/_ccontrol.c``'s own bound (10000) in any case.
* ``TIMESTEP_MIN`` .. ``TIMESTEP_MAX`` = 1e-6 .. 1 s for the physics timestep.
* ``CONTROL_PERIOD_MAX`` = 10 s (and the control period is a whole number of timesteps).
* ``STEPS_MAX`` = 1e10 physics steps in one run (``duration / timestep``): about 28 h of wall time at
  the C path's 10 us per step; a 1e-300 s timestep or a 1e308 s duration is refused, not started.
* ``SAMPLE_BYTES_MAX`` = 4 GiB for the samples a run keeps in memory (``snake_mj.Trajectory``, one row
  of ``snake_mj.signals.SIGNALS`` per kept control instant, 8 bytes a number), and never more than
  ``AVAILABLE_FRACTION`` of the memory the system reports available when the run starts
  (``MemAvailable`` of /proc/meminfo, where there is one). Keep fewer samples (``sample_every``, the
  CLI's ``--record-rate``) for longer runs; a program may raise the constant itself
  (``snake_mj.limits.SAMPLE_BYTES_MAX = ...``), the available memory still bounds it.

Bounds of the commands' plans and inputs (checked before any work starts, ``--dry-run`` included):

* ``WAYPOINTS_MAX`` = 10000 points of a waypoint path (its pieces are searched per step).
* ``OBSTACLES_MAX`` = 20000 obstacles in one layout (``snake_mj.obstacles``): each is a geom of the
  world body; MuJoCo's broadphase keeps the cost of the ones far from the snake low, but compiling and
  drawing the model still grow with their number. Counted (a lattice's bound, a random field's count)
  before any peg is placed.
* ``SWEEP_RUNS_MAX`` = 100000 runs in one sweep plan, counted from the spec's axes before any run's
  scenario is built (each run's scenario is then checked before anything runs: measured 0.5 ms a run,
  10^4 runs planned in 7 s, so 10^5 in about a minute); and the plan's memory (``PLAN_BYTES_PER_RUN`` a
  run) at most ``AVAILABLE_FRACTION`` of the available memory.
* ``WORKERS_PER_CORE_MAX`` = 4 worker processes per core for ``--workers`` (each worker is a process
  running one simulation at a time: more than a few per core only adds memory and switching).
* ``SCHEDULER_TIMEOUT_S`` = 10 s for a Dask scheduler (``--scheduler``) to answer as Dask.

``docs/reliability.md`` lists these limits with what happens at each.
"""

from __future__ import annotations

from snake_mj.params import ParameterError

__all__ = ["AVAILABLE_FRACTION", "CONTROL_PERIOD_MAX", "N_LINKS_MAX", "OBSTACLES_MAX", "PLAN_BYTES_PER_RUN",
           "SAMPLE_BYTES_MAX", "SCHEDULER_TIMEOUT_S", "STEPS_MAX", "SWEEP_RUNS_MAX", "TIMESTEP_MAX", "TIMESTEP_MIN",
           "WAYPOINTS_MAX", "WORKERS_PER_CORE_MAX", "available_memory", "check_control_period", "check_count",
           "check_plan", "check_sample_memory", "check_steps", "check_timestep", "check_workers", "kept_rows",
           "row_bytes", "sample_memory_limit"]

N_LINKS_MAX = 200
OBSTACLES_MAX = 20000
TIMESTEP_MIN = 1e-6      # [s]
TIMESTEP_MAX = 1.0       # [s]
CONTROL_PERIOD_MAX = 10.0  # [s]
STEPS_MAX = 10**10
WAYPOINTS_MAX = 10_000
SWEEP_RUNS_MAX = 100_000
PLAN_BYTES_PER_RUN = 2 * 2**10   # [B] measured: < 1 KiB a run (10^4 runs of 4 axes: +1 MiB resident)
WORKERS_PER_CORE_MAX = 4
SCHEDULER_TIMEOUT_S = 10.0       # [s]
SAMPLE_BYTES_MAX = 4 * 2**30
AVAILABLE_FRACTION = 0.5


def check_timestep(timestep: float, name: str = "timestep") -> float:
    """``timestep`` [s] if within [TIMESTEP_MIN, TIMESTEP_MAX], else ParameterError."""
    if not (TIMESTEP_MIN <= timestep <= TIMESTEP_MAX):
        raise ParameterError(name, timestep, f"a timestep in [{TIMESTEP_MIN:g}, {TIMESTEP_MAX:g}] s "
                             "(snake_mj.limits)")
    return timestep


def check_control_period(control_period: float, name: str = "control_period") -> float:
    """``control_period`` [s] if at most CONTROL_PERIOD_MAX, else ParameterError."""
    if not control_period <= CONTROL_PERIOD_MAX:
        raise ParameterError(name, control_period, f"a control period of at most {CONTROL_PERIOD_MAX:g} s "
                             "(snake_mj.limits)")
    return control_period


def check_steps(duration: float, timestep: float, name: str = "duration") -> int:
    """The number of physics steps of ``duration`` [s] at ``timestep`` [s], or ParameterError when it is
    more than STEPS_MAX."""
    steps = duration / timestep
    if not steps <= STEPS_MAX:
        raise ParameterError(name, duration, f"at most {STEPS_MAX:.0e} physics steps of the timestep "
                             f"({timestep:g} s), i.e. a duration <= {STEPS_MAX * timestep:g} s "
                             "(snake_mj.limits)", related=("timestep",))
    return int(round(steps))


def check_count(name: str, count: int, most: int, what: str) -> int:
    """``count`` if at most ``most``, else ParameterError naming ``name`` and the limit (``what``: of what,
    e.g. "waypoints")."""
    if not count <= most:
        raise ParameterError(name, count, f"at most {most} {what} (snake_mj.limits)")
    return count


def check_workers(workers: int, name: str = "--workers") -> int:
    """``workers`` if it is an integer in [1, WORKERS_PER_CORE_MAX x the cores], else ParameterError."""
    import os

    from snake_mj.params import check_int

    workers = check_int(name, workers, 1)
    cores = os.cpu_count() or 1
    most = WORKERS_PER_CORE_MAX * cores
    if workers > most:
        raise ParameterError(name, workers, f"at most {most} worker processes ({WORKERS_PER_CORE_MAX} per core, "
                             f"{cores} cores; snake_mj.limits.WORKERS_PER_CORE_MAX)")
    return workers


def check_plan(runs: int, name: str = "spec") -> int:
    """``runs`` if a plan of that many runs is within SWEEP_RUNS_MAX and its memory (PLAN_BYTES_PER_RUN a
    run) within AVAILABLE_FRACTION of the available memory; else ParameterError. Called with the count
    computed from the axes, before the plan is built."""
    if not runs <= SWEEP_RUNS_MAX:
        raise ParameterError(name, runs, f"a plan of at most {SWEEP_RUNS_MAX} runs (snake_mj.limits."
                             "SWEEP_RUNS_MAX); split the sweep into several specs")
    need = runs * PLAN_BYTES_PER_RUN
    avail = available_memory()
    if avail is not None and need > AVAILABLE_FRACTION * avail:
        raise ParameterError(name, runs, f"a plan whose memory fits: {runs} runs need about {_gib(need)}, more "
                             f"than {AVAILABLE_FRACTION:g} of the {_gib(avail)} available")
    return runs


def row_bytes(n_links: int) -> int:
    """Bytes of one kept sample (a row of ``snake_mj.signals.SIGNALS``) for N links."""
    from snake_mj import signals

    return 8 * signals.SIGNALS.size(n_links)


def kept_rows(duration: float, control_period: float, sample_every: int) -> int:
    """The rows a run of ``duration`` keeps: every ``sample_every``-th control instant and the last."""
    periods = int(round(duration / control_period))
    return periods // sample_every + 2


def available_memory() -> int | None:
    """Bytes the system reports available now (MemAvailable of /proc/meminfo), or None where unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def sample_memory_limit() -> tuple[int, str]:
    """(bytes, why): the most the kept samples may take now: SAMPLE_BYTES_MAX, or less when the system
    has less than twice that available."""
    limit, why = int(SAMPLE_BYTES_MAX), "snake_mj.limits.SAMPLE_BYTES_MAX"
    avail = available_memory()
    if avail is not None and AVAILABLE_FRACTION * avail < limit:
        limit, why = int(AVAILABLE_FRACTION * avail), f"{AVAILABLE_FRACTION:g} of the {_gib(avail)} available"
    return limit, why


def check_sample_memory(rows: int, n_links: int, name: str = "duration", value: object = None,
                        hint: str = "keep fewer samples (sample_every) or simulate less") -> int:
    """The bytes ``rows`` kept samples of N links take, or ParameterError (about ``name`` = ``value``)
    when that is more than ``sample_memory_limit()``; ``hint`` says how to keep fewer."""
    need = rows * row_bytes(n_links)
    limit, why = sample_memory_limit()
    if need > limit:
        most = max(limit // row_bytes(n_links), 0)
        raise ParameterError(name, value, f"a run whose kept samples fit in memory: {rows} samples of "
                             f"{row_bytes(n_links)} B = {_gib(need)}, more than {_gib(limit)} ({why}); at "
                             f"most {most} samples: {hint}")
    return need


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB" if n >= 2**30 or n == 0 else f"{n / 2**20:.3g} MiB"
