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
import threading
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
from snake_mj.instant import Instant
from snake_mj.sim import _blank_controller_signals, _Exclusive, _replace_part, check_period, start_instant
from snake_mj.state import SnakeState, params_match_state

__all__ = ["BatchTrajectory", "MAX_RECORD_BYTES", "SimulationBatch", "simulate_batch"]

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


class SimulationBatch:
    """B snakes stepped together, each as its own ``snake_mj.Simulation`` with friction "native" would be
    stepped, bit for bit: per-snake ``reset``, ``set_part`` and ``observe``, and ``advance`` for all.

    Each snake has its own control instant k_i (a reset puts one snake back to its t0 while the others go
    on), its own controller and C form (``snake_mj.ccontrol``), evaluated inside its step on MuJoCo's batch
    threads (see the module docstring). A snake that stops (diverged, controller fault) stays stopped, its
    rows NaN, until ``reset(i)``.

    Args:
        scenarios: as ``simulate_batch``: a list of ``snake_mj.scenario.Scenario`` or ``(scenario,
            initial_states)``; every scenario has the same N, timestep, control period and integrator.
        nthread: threads of the MuJoCo batch (0: all CPUs); persistent: ``mujoco.batch.Batch(persistent=)``.
        initial_states: a ``SnakeState`` per scenario (default: each scenario's ``initial_state()``).

    Attributes:
        n_snakes: B; n_links: N; control_period [s]; timestep [s]; controllers: each snake's controller;
        k: (B,) the control instant of each snake (a copy); t: (B,) its time [s];
        status: (B,) "completed", "diverged", "controller_fault" or "interrupted"; message: (B,) why.

    Use it as a context manager, or call ``close()``, to give the native controller slots back (also done
    when it is garbage collected).
    """

    def __init__(self, scenarios, *, nthread: int = 0, persistent: bool = False, initial_states=None):
        scenarios, initial = _normalise(scenarios)
        if initial_states is not None:
            initial = list(initial_states)
            if len(initial) != len(scenarios):
                raise ParameterError("initial_states", f"{len(initial)} states", f"one per scenario "
                                     f"({len(scenarios)})")
        if not native.available():
            raise native.NativeUnavailable(f"the batch runs the controllers in C: {native.why_unavailable()}")
        self.n_links = _common(scenarios, "n_links")
        self.timestep = _common(scenarios, "timestep")
        self.control_period = _common(scenarios, "control_period")
        self.integrator = _common(scenarios, "integrator")
        for k, s in enumerate(scenarios):
            _check_friction(s)
            _check_obstacles(s, f"scenarios[{k}].obstacles")
        self.nthread = check_int("nthread", nthread, 0)
        self.substeps = check_period(self.control_period, self.timestep, "control_period", "timestep")
        self.n_snakes = len(scenarios)
        self.width = signals.SIGNALS.size(self.n_links)
        self._sig = signals.SIGNALS.offsets(self.n_links)
        self._plants: dict[SnakeParams, Plant] = {}
        self._records = np.full((self.n_snakes, self.width), np.nan)
        self._scenarios = list(scenarios)
        self._initial = list(initial)
        self._params = [s.params() for s in scenarios]
        self.controllers: list = [None] * self.n_snakes
        self._fast: list = [None] * self.n_snakes
        for i in range(self.n_snakes):
            self._install(i, scenarios[i], self._params[i])
        self._batch = mujoco.batch.Batch(self._plants[self._params[0]].model, self.n_snakes, self.nthread,
                                         persistent)
        self._set_models()
        b = self._batch
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._ud, self._time = b.bind("userdata"), b.bind("time")
        self._xfrc, self._warm = b.bind("xfrc_applied"), b.bind("qacc_warmstart")
        self._warnings = b.warning[:, :, 1]   # (B, mjNWARNING), live
        self._k = np.zeros(self.n_snakes, dtype=np.int64)
        self._alive = np.ones(self.n_snakes, dtype=bool)
        self._status = ["completed"] * self.n_snakes
        self._message = [""] * self.n_snakes
        self.wall_time = 0.0
        self._lock = threading.Lock()
        b.reset(stage=_STAGE_NONE)
        for i in range(self.n_snakes):
            self._start(i, self._initial[i], 0)

    # -- set-up ----------------------------------------------------------------------------------------
    def _plant(self, p: SnakeParams) -> Plant:
        """One compiled model (and plant, for the indices and the initial qpos/qvel) per parameter set."""
        if p not in self._plants:
            m = build_model(p, timestep=self.timestep, integrator=self.integrator)
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)  # as snake_mj.sim
            self._plants[p] = Plant(p, m)
        return self._plants[p]

    def _install(self, i: int, scenario, p: SnakeParams) -> None:
        """Snake i's controller and its C form, on the model of ``p``."""
        plant = self._plant(p)
        ctrl = scenario.make_controller()
        why = native_support(ctrl, plant)
        if why:
            raise ParameterError(f"scenarios[{i}]", getattr(scenario.heading, "name", scenario.heading),
                                 f"a controller with a C form in the batch ({why})")
        c = CController(ctrl, plant, any_data=True, record=self._records[i])
        if self._fast[i] is not None:
            self._fast[i].detach()
        self.controllers[i], self._fast[i] = ctrl, c

    def _set_models(self) -> None:
        # always: the batch then steps these very models, which the controllers were attached to
        self._batch.set_models([self._plants[p].model for p in self._params])

    def _start(self, i: int, state: SnakeState, k0: int) -> None:
        """Snake i at control instant k0 from ``state``: its data, its controller's memory, its status."""
        p = self._params[i]
        params_match_state(p, state)
        plant = self._plants[p]
        self._batch.reset([i], stage=_STAGE_NONE)
        plant.set_state(state)
        self._qpos[i], self._qvel[i], self._ctrl[i] = plant.data.qpos, plant.data.qvel, 0.0
        self._time[i] = k0 * self.control_period
        self.controllers[i].reset(self.control_period, p)
        self._fast[i].reset(self.control_period)
        self._k[i] = k0
        self._alive[i] = True
        self._status[i], self._message[i] = "completed", ""

    # -- state -----------------------------------------------------------------------------------------
    @property
    def k(self) -> np.ndarray:
        return self._k.copy()

    @property
    def t(self) -> np.ndarray:
        return self._k * self.control_period

    @property
    def status(self) -> tuple[str, ...]:
        return tuple(self._status)

    @property
    def message(self) -> tuple[str, ...]:
        return tuple(self._message)

    @property
    def controller_backend(self) -> tuple[str, ...]:
        """(B,) "native" or "mixed" per snake."""
        return tuple(c.backend for c in self._fast)

    def _index(self, i) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < self.n_snakes:
            raise ParameterError("i", i, f"a snake of the batch, 0 <= i < {self.n_snakes}")
        return int(i)

    def reset(self, i: int, state: SnakeState | None = None, *, t0: float = 0.0, phase: float | None = None,
              scenario=None) -> None:
        """Start snake i again from ``state`` (default: its initial state) at time ``t0`` or gait phase
        ``phase``, as ``Simulation.reset``. ``scenario``: run another scenario on that snake from now on
        (same N, timestep, control period and integrator as the batch; its physical parameters and parts
        may differ, e.g. a randomised friction); its ``initial_state()`` is then the default state.
        ParameterError, changing nothing, for bad values."""
        with _Exclusive(self._lock, "reset", "SimulationBatch"):
            return self._reset(i, state, t0=t0, phase=phase, scenario=scenario)

    def _reset(self, i: int, state: SnakeState | None = None, *, t0: float = 0.0, phase: float | None = None,
              scenario=None) -> None:
        i = self._index(i)
        if scenario is not None:
            if not _is_run(scenario):
                raise ParameterError("scenario", scenario, "a snake_mj.scenario.Scenario")
            for name in ("n_links", "timestep", "control_period", "integrator"):
                if getattr(scenario, name) != getattr(self, name):
                    raise ParameterError(name, getattr(scenario, name), f"the batch's {name} "
                                         f"({getattr(self, name)})")
            _check_friction(scenario)
            _check_obstacles(scenario, "scenario.obstacles")
            p = scenario.params()
            state = state if state is not None else scenario.initial_state()
            params_match_state(p, state)
            controller = scenario.make_controller()
            k0 = start_instant(controller, self.control_period, t0, phase)
            self._install(i, scenario, p)
            self._scenarios[i], self._params[i], self._initial[i] = scenario, p, state
            self._set_models()
        else:
            state = state if state is not None else self._initial[i]
            params_match_state(self._params[i], state)
            k0 = start_instant(self.controllers[i], self.control_period, t0, phase)
        self._start(i, state, k0)

    def set_part(self, i: int, kind: str, part) -> None:
        """Replace snake i's part of ``kind``, as ``Simulation.set_part`` (in place in its C form where the
        kernel is the same; checked before anything changes)."""
        with _Exclusive(self._lock, "set_part", "SimulationBatch"):
            return self._set_part(i, kind, part)

    def _set_part(self, i: int, kind: str, part) -> None:
        i = self._index(i)

        def rebuild(old, kind, fresh):
            plant = self._plants[self._params[i]]
            c = CController(self.controllers[i], plant, any_data=True, record=self._records[i])
            c.set_control_period(self.control_period)
            c.adopt_memory(old, fresh=kind if fresh else None)
            old.detach()
            self._fast[i] = c
            return c

        _replace_part(self.controllers[i], kind, part, self.control_period, self._params[i], self._fast[i],
                      rebuild)

    # -- running ---------------------------------------------------------------------------------------
    @contextlib.contextmanager
    def _armed(self):
        """The native friction on every snake and each controller armed in its snake's userdata."""
        ud = self._ud
        with contextlib.ExitStack() as stack:
            stack.enter_context(native.native_friction(*(pl.model for pl in self._plants.values()), ud))
            for i, c in enumerate(self._fast):
                ud[i, :CONTROL_USERDATA] = c.arm_values(self.control_period)
            try:
                yield ud
            finally:
                ud[:, :CONTROL_USERDATA] = 0.0

    def _stop(self, ids, why: str, text) -> None:
        """Stop the snakes ``ids`` (mask); ``text`` is a message or a function of the snake."""
        alive = self._alive
        for i in np.flatnonzero(ids & alive):
            alive[i], self._status[i] = False, why
            self._message[i] = text(i) if callable(text) else text
        self._ctrl[~alive] = 0.0
        self._ud[~alive, TICK] = -1.0

    def _evaluate(self, ud, step: bool, t_of) -> None:
        """Evaluate the alive snakes' controllers at their instants, in a step's first forward pass
        (``step``) or in a forward pass alone; stop those that fault."""
        alive = self._alive
        everyone = alive.all()
        if everyone:
            ud[:, TICK] = self._k
        else:
            ud[alive, TICK] = self._k[alive]
        ids = None if everyone else np.flatnonzero(alive)
        try:
            if step:     # evaluates each controller at t_k in the step's first forward pass
                self._batch.step(ids, nstep=1, stage=_STAGE_NONE)
            else:        # evaluated, not integrated
                self._batch.forward(ids, stage=_STAGE_ACC)
        except mujoco.batch.SimulationError as exc:  # those snakes kept their previous state
            failed = np.zeros(self.n_snakes, dtype=bool)
            failed[exc.ids] = True
            self._stop(failed, "diverged", lambda i: f"t = {t_of(i):.4f} s: MuJoCo raised: "
                                                     f"{self._batch.error(int(i))}")
        codes = ud[:, CODE]
        if (ud[:, TICK] != -1.0).any():   # each ran once (stopped snakes hold -1)
            raise RuntimeError("the native controllers did not run inside the batch's steps: another "
                               "control callback replaced the native one")
        if codes.any():
            _faults(self._fast, codes.astype(int), alive, self._stop, t_of, self._warnings)

    def advance(self, duration: float, *, record_every: int = 1, progress=None) -> np.ndarray | None:
        """Simulate ``duration`` seconds (a whole number of control periods) for every running snake.

        Returns the samples of the instants stepped from, (B, rows, width) with the columns of
        ``snake_mj.signals.SIGNALS`` (each snake's own t in column "t"; NaN where a snake had stopped):
        every ``record_every``-th one from this call's first instant (rows = ceil(n / record_every) for n
        control periods), as ``Simulation.advance`` returns them; ``record_every=0``: keep none and return
        None (the cheapest). ``progress``: optional ``(t, duration)``, about every 1 %.
        """
        with _Exclusive(self._lock, "advance", "SimulationBatch"):
            return self._advance(duration, record_every=record_every, progress=progress)

    def _advance(self, duration: float, *, record_every: int = 1, progress=None) -> np.ndarray | None:
        n = check_period(check_positive("duration", duration), self.control_period, "duration", "control period")
        record_every = check_int("record_every", record_every, 0)
        rows = -(-n // record_every) if record_every else 0
        if self.n_snakes * rows * self.width * 8 > MAX_RECORD_BYTES:
            raise ParameterError("record_every", record_every,
                                 f"a value that keeps the samples under {MAX_RECORD_BYTES / 2**30:g} GiB "
                                 f"({self.n_snakes} snakes x {rows} rows x {self.width} values would take "
                                 f"{self.n_snakes * rows * self.width * 8 / 2**30:.1f} GiB)")
        table = np.full((self.n_snakes, rows, self.width), np.nan) if record_every else None
        records, alive, dt, t_col = self._records, self._alive, self.control_period, self._sig["t"][0]
        progress_every = max(1, n // 100)
        substeps = self.substeps
        started = time.perf_counter()
        with self._armed() as ud:
            try:
                for j in range(n):
                    if not alive.any():
                        break
                    self._evaluate(ud, True, lambda i: self._k[i] * dt)
                    if record_every and j % record_every == 0:
                        r = j // record_every
                        table[alive, r] = records[alive]
                        table[alive, r, t_col] = self._k[alive] * dt
                    if progress is not None and j % progress_every == 0:
                        progress(j * dt, duration)
                    if substeps > 1 and alive.any():
                        self._batch.step(None if alive.all() else np.flatnonzero(alive), nstep=substeps - 1,
                                         stage=_STAGE_NONE)
                    self._k[alive] += 1
                    # a state that became non-finite is found by the controller at the next instant
                    # (code 1: "the state became non-finite"), or at the last one, which is evaluated too
            except KeyboardInterrupt:
                self._stop(alive.copy(), "interrupted", "interrupted")
            finally:
                self.wall_time += time.perf_counter() - started
        return table

    def evaluate(self) -> np.ndarray:
        """Evaluate every running snake's controller at its current instant without stepping, and return
        the rows (B, width) (NaN for stopped snakes; a snake that faults here stops). This is
        ``Simulation.finish``'s last row; ``simulate_batch`` ends with it. Unlike ``observe`` the
        controllers' memories move on (as after a control instant)."""
        with _Exclusive(self._lock, "evaluate", "SimulationBatch"):
            return self._evaluate_now()

    def _evaluate_now(self) -> np.ndarray:
        out = np.full((self.n_snakes, self.width), np.nan)
        dt = self.control_period
        started = time.perf_counter()
        with self._armed() as ud:
            if self._alive.any():
                self._evaluate(ud, False, lambda i: self._k[i] * dt)
            alive = self._alive
            out[alive] = self._records[alive]
            out[alive, self._sig["t"][0]] = self._k[alive] * dt
        self.wall_time += time.perf_counter() - started
        return out

    def observe(self) -> list:
        """The current instant of every snake as ``Simulation.observe`` gives it: a list of B
        ``snake_mj.instant.Instant`` (the heading law's inputs, e, theta~, theta_d, gamma, the state and the
        row the next ``advance`` keeps first). Nothing of the run changes. A stopped snake's Instant holds
        its state, its controller signals NaN and ``fault`` its status."""
        with _Exclusive(self._lock, "observe", "SimulationBatch"):
            return self._observe()

    def _observe(self) -> list:
        saved = [c.memory_state() for c in self._fast]
        ctrl, xfrc, warm = self._ctrl.copy(), self._xfrc.copy(), self._warm.copy()
        rows = np.full((self.n_snakes, self.width), np.nan)
        ok = self._alive.copy()
        dt, n = self.control_period, self.n_links
        codes = np.zeros(self.n_snakes, dtype=int)
        try:
            with self._armed() as ud:
                if ok.any():
                    ud[ok, TICK] = self._k[ok]
                    ud[~ok, TICK] = -1.0
                    self._batch.forward(None if ok.all() else np.flatnonzero(ok), stage=_STAGE_ACC)
                    codes = ud[:, CODE].astype(int)
                rows[ok] = self._records[ok]
            out = []
            for i, c in enumerate(self._fast):
                row = rows[i]
                fault = ""
                if not ok[i]:
                    row = self._state_row(i)
                    fault = f"{self._status[i]}: {self._message[i]}"
                elif codes[i]:
                    fault = c.explain(codes[i]) if codes[i] != HOOK_FAILED else \
                        f"a part in Python raised: {c.take_hook_error()!r}"
                    _blank_controller_signals(row, n)
                row[self._sig["t"][0]] = self._k[i] * dt
                out.append(Instant.from_row(int(self._k[i]), dt, n, row,
                                            None if fault else c.feed_forward(), fault))
            return out
        finally:
            for c, m in zip(self._fast, saved):
                c.set_memory_state(m)
            self._ctrl[:], self._xfrc[:], self._warm[:] = ctrl, xfrc, warm

    def _state_row(self, i: int) -> np.ndarray:
        """A signal row with snake i's state only."""
        plant = self._plants[self._params[i]]
        plant.data.qpos[:], plant.data.qvel[:] = self._qpos[i], self._qvel[i]
        cm, heading, q, cmv, hr, qd, theta = plant.state_arrays()
        row = np.full(self.width, np.nan)
        off = self._sig
        row[off["heading"][0]], row[off["heading_rate"][0]] = heading, hr
        for name, value in (("cm", cm), ("joint_angles", q), ("link_angles", theta), ("cm_velocity", cmv),
                            ("joint_rates", qd)):
            lo, hi = off[name]
            row[lo:hi] = value
        return row

    def close(self) -> None:
        """Give the native controller slots back."""
        for c in self._fast:
            if c is not None:
                c.detach()

    def __enter__(self) -> SimulationBatch:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_obstacles(s, name: str) -> None:
    """ParameterError for a scenario with obstacles: the batch builds its models without them."""
    if getattr(s, "obstacles", None):
        raise ParameterError(name, f"{len(s.obstacles)} obstacles", "none: the batch does not take "
                             "obstacles yet (run such scenarios with snake_mj.sweep.sweep or Scenario.simulate)")


def _check_friction(s) -> None:
    if s.friction not in ("auto", "native"):
        raise ParameterError("friction", s.friction, "'auto' or 'native' in the batch (the native friction "
                             "callback runs the controllers inside the batch's steps)")


def simulate_batch(scenarios, duration: float | None = None, record_every: int = 1, *,
                   nthread: int = 0, persistent: bool = False,
                   progress: Callable[[float, float], None] | None = None) -> BatchTrajectory:
    """Simulate B scenarios in lockstep (see the module docstring): a ``SimulationBatch`` advanced by
    ``duration``, then evaluated at the last instant.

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
    control_period = _common(scenarios, "control_period")
    _common(scenarios, "timestep")
    _common(scenarios, "integrator")
    for k, s in enumerate(scenarios):
        _check_friction(s)
        _check_obstacles(s, f"scenarios[{k}].obstacles")
    if duration is None:
        duration = _common(scenarios, "duration")
    duration = check_positive("duration", duration)
    record_every = check_int("record_every", record_every, 1)
    check_int("nthread", nthread, 0)
    n_ticks = check_period(duration, control_period, "duration", "control period")
    n_sim = len(scenarios)
    rows = n_ticks // record_every + 1 + (n_ticks % record_every != 0)  # ... and the last instant
    width = signals.SIGNALS.size(n_links)
    if n_sim * rows * width * 8 > MAX_RECORD_BYTES:
        raise ParameterError("record_every", record_every,
                             f"a value that keeps the trajectory under {MAX_RECORD_BYTES / 2**30:g} GiB "
                             f"({n_sim} snakes x {rows} rows x {width} values would take "
                             f"{n_sim * rows * width * 8 / 2**30:.1f} GiB)")
    with SimulationBatch(scenarios, initial_states=initial, nthread=nthread, persistent=persistent) as sb:
        stepped = sb.advance(duration, record_every=record_every, progress=progress)
        last = sb.evaluate()
        status = sb.status
        table = np.concatenate([stepped, last[:, None]], axis=1)
        if progress is not None and all(s == "completed" for s in status):
            progress(duration, duration)
        times = np.append(np.arange(n_ticks // record_every + 1) * record_every,
                          [n_ticks] if n_ticks % record_every else []) * control_period
        return BatchTrajectory(table=table, n_links=n_links, times=times, status=status, message=sb.message,
                               record_every=record_every, control_period=control_period,
                               steps=n_ticks * sb.substeps, wall_time=sb.wall_time,
                               controller_backend=sb.controller_backend)


def _faults(fast, codes, alive, stop, t_of, warning_counts) -> None:
    """Stop the snakes whose controller reported a fault or divergence at their instant ``t_of(i)`` (as
    snake_mj.sim does)."""
    bad = alive & (codes != 0)
    for i in np.flatnonzero(bad):
        code = int(codes[i])
        t = t_of(i)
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
