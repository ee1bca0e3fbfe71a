"""Many scenarios in lockstep: ``mujoco.batch.Batch``, with each snake's controller in C inside its step.

``simulate_batch(scenarios, duration)`` steps B snakes at once and returns a ``BatchTrajectory`` whose
arrays are (B, T, ...). It is a backend of the one simulation loop (``snake_mj.sim``), not a second
controller: each snake runs the C form of its scenario's controller (``snake_mj.ccontrol``, the same
kernels as a single run, with a call back into Python for a part that has no kernel), evaluated by the
native friction callback's stage hook in the first forward pass of its step, exactly as a single run
with ``friction="native"`` does. The physics runs in MuJoCo's batch API (C threads; Python only once per
control period, to arm the controllers and to copy out a row of samples). Runs equal the single runs
(``Scenario.simulate()``) bit for bit on every stock path, with and without Coulomb friction
(``tests/test_batch.py`` checks 1e-9).

Each snake has its own slot, memory and record; ``data.userdata`` of each snake names its controller
(``snake_mj/_csnake.h``). A part without a C kernel is called back in Python from the batch's threads
(the batch releases the GIL while it steps, so that works, serialised on the GIL). A controller that is
not a ``PathFollowingController`` has no C form and is refused with ParameterError.

The control period is a whole number of timesteps, the torques are held over it (as in ``snake_mj.sim``),
and row k of the trajectory holds the state at t_k = k * control_period and the torques computed from it.

Scope: every scenario must have the same N, timestep, control period and integrator; the physical
parameters and the parts may differ per scenario (each distinct set of physical parameters gets its own
compiled model, ``Batch.set_models``). The native library is needed (``snake_mj.native``): without it
``simulate_batch`` raises ``NativeUnavailable``; the ``friction`` of the scenarios must be "auto" or
"native".
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from snake_mj import native, signals
from snake_mj.ccontrol import CODE, HOOK_FAILED, TICK, CController, native_support
from snake_mj.faults import ControllerFault
from snake_mj.model import CONTROL_USERDATA, build_model
from snake_mj.params import ParameterError, SnakeParams, check_int, check_positive
from snake_mj.plant import Plant
from snake_mj.sim import check_period
from snake_mj.state import SnakeState, params_match_state

__all__ = ["BatchTrajectory", "MAX_RECORD_BYTES", "simulate_batch"]

#: Largest trajectory simulate_batch allocates [bytes]; raise record_every for longer or larger batches.
MAX_RECORD_BYTES = 4 * 2**30

_STAGE_ACC = mujoco.mjtStage.mjSTAGE_ACC
_STAGE_NONE = mujoco.mjtStage.mjSTAGE_NONE


@dataclass(frozen=True, eq=False)
class BatchTrajectory:
    """Samples of B snakes at the kept control instants (every ``record_every``-th one, and the last).

    Snake b's rows hold the state at t[k] and what its controller computed from it, as in
    ``snake_mj.Trajectory``; the rows of a snake that stopped early are NaN after its stop. Every signal
    of ``snake_mj.signals.SIGNALS`` is an attribute, (B, T) or (B, T, width), except ``t``: (T,).

    Attributes:
        table: (B, T, W) the samples, columns as in ``snake_mj.signals.SIGNALS``.
        n_links: N.
        status: (B,) "completed", "diverged", "controller_fault" or "interrupted" per snake.
        message: (B,) why a snake stopped ("" when completed).
        record_every: control periods between two samples; control_period [s]; steps: physics steps per
            snake in a completed run; wall_time: seconds spent in the loop (all snakes).
        controller_backend: (B,) "native" or "mixed" per snake.
    """

    table: np.ndarray
    n_links: int
    times: np.ndarray
    status: tuple[str, ...]
    message: tuple[str, ...]
    record_every: int
    control_period: float
    steps: int
    wall_time: float
    controller_backend: tuple[str, ...]

    @property
    def n_snakes(self) -> int:
        return self.table.shape[0]

    @property
    def completed(self) -> bool:
        """True if every snake completed."""
        return all(s == "completed" for s in self.status)

    def __len__(self) -> int:
        return self.times.size

    @property
    def t(self) -> np.ndarray:
        """(T,) sample times, the same for every snake [s]."""
        return self.times

    def signal(self, name: str) -> np.ndarray:
        lo, hi = signals.SIGNALS.offsets(self.n_links)[name]
        return self.table[..., lo] if signals.SIGNALS[name].width == "1" else self.table[..., lo:hi]


def _accessor(name: str):
    def get(self):
        return self.signal(name)
    s = signals.SIGNALS[name]
    get.__doc__ = f"(B, T{'' if s.width == '1' else ', ' + s.width}) {s.doc} [{s.unit}]"
    return property(get)


for _s in signals.SIGNALS:
    if _s.name != "t":
        setattr(BatchTrajectory, _s.name, _accessor(_s.name))


def _is_run(s) -> bool:
    """A run description: what ``snake_mj.scenario.Scenario`` offers (the batch needs no more)."""
    return all(hasattr(s, name) for name in ("params", "make_controller", "initial_state", "n_links",
                                              "timestep", "control_period", "integrator", "friction",
                                              "duration"))


def _normalise(scenarios) -> tuple[list, list[SnakeState]]:
    """(scenarios, initial states) from a list of scenarios or a pair (scenario, initial states)."""
    if (isinstance(scenarios, tuple) and len(scenarios) == 2 and _is_run(scenarios[0])
            and not _is_run(scenarios[1])):
        base, initial = scenarios
        initial = list(initial)
        if not initial:
            raise ParameterError("initial_states", initial, "at least one SnakeState")
        for k, state in enumerate(initial):
            if not isinstance(state, SnakeState):
                raise ParameterError(f"initial_states[{k}]", state, "a SnakeState")
        return [base] * len(initial), initial
    scenarios = list(scenarios)
    if not scenarios:
        raise ParameterError("scenarios", scenarios, "at least one Scenario")
    for k, s in enumerate(scenarios):
        if not _is_run(s):
            raise ParameterError(f"scenarios[{k}]", s, "a snake_mj.scenario.Scenario")
    return scenarios, [s.initial_state() for s in scenarios]


def _common(scenarios: list, name: str):
    values = {getattr(s, name) for s in scenarios}
    if len(values) > 1:
        raise ParameterError(name, sorted(values), "the same value for every scenario of a batch")
    return values.pop()


def _warning_names(counts: np.ndarray) -> str:
    """"mjWARN_BADQVEL (1x), ..." for the non-zero warning counters of one snake."""
    warns = [w for w in mujoco.mjtWarning.__members__.values() if w != mujoco.mjtWarning.mjNWARNING]
    return ", ".join(f"{w.name} ({int(counts[int(w)])}x)" for w in warns if counts[int(w)] > 0)


def simulate_batch(scenarios, duration: float | None = None, record_every: int = 1, *,
                   nthread: int = 0, persistent: bool = False,
                   progress: Callable[[float, float], None] | None = None) -> BatchTrajectory:
    """Simulate B scenarios in lockstep (see the module docstring).

    Args:
        scenarios: a list of ``snake_mj.scenario.Scenario`` (each starts from its ``initial_state()``; the
            batch reads only what a scenario offers, so it imports no application module), or a pair
            ``(scenario, initial_states)``: one scenario from B initial ``SnakeState``.
        duration: simulated time [s], a whole number of control periods (default: the scenarios'
            common ``duration``).
        record_every: keep every ``record_every``-th control instant (0, r, 2r, ...) and the last one
            (as ``sample_every`` of ``snake_mj.simulate``); the controllers run at every control period.
        nthread: threads of the MuJoCo batch (0: all CPUs).
        persistent: keep one MjData per snake (``mujoco.batch.Batch(persistent=True)``); results are
            identical either way.
        progress: optional callable ``(t, duration)``, called about every 1 % of the run.

    Returns:
        A ``BatchTrajectory`` with arrays (B, T, ...), T = n_periods // record_every + 1 (+ 1 when
        record_every does not divide n_periods).
    """
    scenarios, initial = _normalise(scenarios)
    if not native.available():
        raise native.NativeUnavailable(f"simulate_batch runs the controllers in C: {native.why_unavailable()}")
    n_links = _common(scenarios, "n_links")
    timestep = _common(scenarios, "timestep")
    control_period = _common(scenarios, "control_period")
    integrator = _common(scenarios, "integrator")
    for k, s in enumerate(scenarios):
        if getattr(s, "obstacles", None):
            raise ParameterError(f"scenarios[{k}].obstacles", f"{len(s.obstacles)} obstacles", "none: the batch "
                                 "does not take obstacles yet (run such scenarios with snake_mj.sweep.sweep or "
                                 "Scenario.simulate)")
    for s in scenarios:
        if s.friction not in ("auto", "native"):
            raise ParameterError("friction", s.friction, "'auto' or 'native' in the batch (the native friction "
                                 "callback runs the controllers inside the batch's steps)")
    if duration is None:
        duration = _common(scenarios, "duration")
    duration = check_positive("duration", duration)
    record_every = check_int("record_every", record_every, 1)
    nthread = check_int("nthread", nthread, 0)
    substeps = check_period(control_period, timestep, "control_period", "timestep")
    n_ticks = check_period(duration, control_period, "duration", "control period")
    n_sim = len(scenarios)
    rows = n_ticks // record_every + 1 + (n_ticks % record_every != 0)  # ... and the last instant
    width = signals.SIGNALS.size(n_links)
    if n_sim * rows * width * 8 > MAX_RECORD_BYTES:
        raise ParameterError("record_every", record_every,
                             f"a value that keeps the trajectory under {MAX_RECORD_BYTES / 2**30:g} GiB "
                             f"({n_sim} snakes x {rows} rows x {width} values would take "
                             f"{n_sim * rows * width * 8 / 2**30:.1f} GiB)")

    # one compiled model (and plant, for the indices and the initial qpos/qvel) per parameter set
    params = [s.params() for s in scenarios]
    plants: dict[SnakeParams, Plant] = {}
    for p in params:
        if p not in plants:
            m = build_model(p, timestep=timestep, integrator=integrator)
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)  # as snake_mj.sim
            plants[p] = Plant(p, m)
    controllers, fast = [], []
    records = np.full((n_sim, width), np.nan)
    for k, (s, p) in enumerate(zip(scenarios, params)):
        ctrl = s.make_controller()
        why = native_support(ctrl, plants[p])
        if why:
            raise ParameterError(f"scenarios[{k}]", s.heading.name, f"a controller with a C form in the batch "
                                 f"({why})")
        c = CController(ctrl, plants[p], any_data=True, record=records[k])
        ctrl.reset(control_period, p)
        c.reset(control_period)
        controllers.append(ctrl)
        fast.append(c)
    qpos0 = np.empty((n_sim, plants[params[0]].model.nq))
    qvel0 = np.empty((n_sim, plants[params[0]].model.nv))
    for k, (p, state) in enumerate(zip(params, initial)):
        params_match_state(p, state)
        plants[p].set_state(state)
        qpos0[k], qvel0[k] = plants[p].data.qpos, plants[p].data.qvel

    model = plants[params[0]].model
    batch = mujoco.batch.Batch(model, n_sim, nthread, persistent)
    # always: the batch then steps these very models, which the controllers were attached to
    batch.set_models([plants[p].model for p in params])
    qpos, qvel, ctrl = batch.bind("qpos"), batch.bind("qvel"), batch.bind("ctrl")
    ud = batch.bind("userdata")
    batch.reset(stage=_STAGE_NONE)
    qpos[:], qvel[:], ctrl[:] = qpos0, qvel0, 0.0

    table = np.full((n_sim, rows, width), np.nan)
    t_col = signals.SIGNALS.offsets(n_links)["t"][0]
    times = np.append(np.arange(n_ticks // record_every + 1) * record_every,
                      [n_ticks] if n_ticks % record_every else []) * control_period
    alive = np.ones(n_sim, dtype=bool)
    status, message = ["completed"] * n_sim, [""] * n_sim
    progress_every = max(1, n_ticks // 100)
    warning_counts = batch.warning[:, :, 1]  # (B, mjNWARNING), live: (lastinfo, number)[..., 1]

    def stop(ids, why: str, text) -> None:
        """Stop the snakes ``ids`` (mask); ``text`` is a message or a function of the snake."""
        for i in np.flatnonzero(ids & alive):
            alive[i], status[i] = False, why
            message[i] = text(i) if callable(text) else text
        ctrl[~alive] = 0.0
        ud[~alive, TICK] = -1.0

    started = time.perf_counter()
    with contextlib.ExitStack() as stack:
        stack.enter_context(native.native_friction(*(pl.model for pl in plants.values()), ud))
        for k, c in enumerate(fast):
            ud[k, :CONTROL_USERDATA] = c.arm_values(control_period)
        stack.callback(lambda: [c.detach() for c in fast])
        try:
            for k in range(n_ticks + 1):
                t = k * control_period
                everyone = alive.all()
                if everyone:
                    ud[:, TICK] = k
                else:
                    ud[alive, TICK] = k
                ids = None if everyone else np.flatnonzero(alive)
                try:
                    if k < n_ticks:   # evaluates each controller at t_k in the step's first forward pass
                        batch.step(ids, nstep=1, stage=_STAGE_NONE)
                    else:             # the last instant: evaluated, not integrated
                        batch.forward(ids, stage=_STAGE_ACC)
                except mujoco.batch.SimulationError as exc:  # those snakes kept their previous state
                    failed = np.zeros(n_sim, dtype=bool)
                    failed[exc.ids] = True
                    stop(failed, "diverged", lambda i: f"t = {t:.4f} s: MuJoCo raised: {batch.error(int(i))}")
                codes = ud[:, CODE]
                if (ud[:, TICK] != -1.0).any():   # each ran once (stopped snakes hold -1)
                    raise RuntimeError("the native controllers did not run inside the batch's steps: another "
                                       "control callback replaced the native one")
                if codes.any():
                    _faults(fast, codes.astype(int), alive, stop, t, warning_counts)
                keep = k % record_every == 0 or k == n_ticks
                if keep:
                    r = k // record_every if k % record_every == 0 else rows - 1
                    table[alive, r] = records[alive]
                    table[alive, r, t_col] = t
                if progress is not None and k % progress_every == 0:
                    progress(t, duration)
                if k == n_ticks or not alive.any():
                    break
                if substeps > 1:
                    batch.step(None if alive.all() else np.flatnonzero(alive), nstep=substeps - 1,
                               stage=_STAGE_NONE)
                # a state that became non-finite is found by the controller at the next instant, t + period
                # (code 1: "the state became non-finite"), or at the last one, which is evaluated too
        except KeyboardInterrupt:
            stop(alive.copy(), "interrupted", "interrupted")
        finally:
            ud[:, :CONTROL_USERDATA] = 0.0
    wall = time.perf_counter() - started
    if progress is not None and all(s == "completed" for s in status):
        progress(duration, duration)
    return BatchTrajectory(table=table, n_links=n_links, times=times, status=tuple(status),
                           message=tuple(message), record_every=record_every, control_period=control_period,
                           steps=n_ticks * substeps, wall_time=wall,
                           controller_backend=tuple(c.backend for c in fast))


def _faults(fast, codes, alive, stop, t, warning_counts) -> None:
    """Stop the snakes whose controller reported a fault or divergence at t (as snake_mj.sim does)."""
    bad = alive & (codes != 0)
    for i in np.flatnonzero(bad):
        code = int(codes[i])
        mask = np.zeros_like(alive)
        mask[i] = True
        if code in (1, 2):
            stop(mask, "diverged", f"t = {t:.4f} s: " + ("the state became non-finite" if code == 1
                                                       else f"MuJoCo warned: {_warning_names(warning_counts[i])}"))
        elif code == HOOK_FAILED:
            err = fast[i].take_hook_error()
            if not isinstance(err, (ControllerFault, np.linalg.LinAlgError)):
                raise err if err is not None else RuntimeError("a Python part failed")
            stop(mask, "controller_fault", f"t = {t:.4f} s: {err}")
        else:
            stop(mask, "controller_fault", f"t = {t:.4f} s: native controller: {fast[i].explain(code)}")
