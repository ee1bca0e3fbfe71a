"""The simulation loop: the one place where the snake is stepped, as an object and as a function.

``Simulation(params, controller, ...)`` keeps the MuJoCo model, its data and the controller's C form
alive between calls: ``reset(state)``, ``advance(duration)`` (as often as wanted), ``finish()``, with the
current ``state`` and the ``trajectory`` so far. ``simulate(params, controller, duration, initial)`` is
``Simulation(...).advance(duration)`` followed by ``finish()``, and returns the ``Trajectory``.

The controller is evaluated once per control period (the timestep by default) at t_k = k *
control_period and its torques are held until the next evaluation (zero-order hold, like a digital
controller). The control period is part of the model: a torque held for 1 ms is not the same input as a
continuous one. ``advance(d)`` evaluates the controller at the instants it steps from (not at the one it
ends at); the next ``advance`` starts there; ``finish()`` evaluates the final instant, which adds the
run's last row. Splitting a run into several ``advance`` calls gives the same samples as one call, bit for
bit; between calls a part may be replaced (``set_part``), e.g. a new offset or gait parameter every 50 ms,
and takes effect from the next control instant.

Between calls the object answers without stepping: ``observe()`` gives the current instant's signals as
the controller sees them (an ``snake_mj.instant.Instant``: e, theta~, theta_d, gamma, the state and the
rest of the heading law's inputs); ``reset(state, t0=... or phase=...)`` starts at a time or a gait phase;
``snapshot()`` / ``restore()`` (and pickling, which is a snapshot with the settings) continue bit for bit.
One call at a time: a second thread calling in meanwhile gets a RuntimeError at once. ``model`` and
``data`` are MuJoCo's (see their docstrings for what may be changed).

Friction (eqs. 10-16) is written into ``xfrc_applied`` at every integrator stage (4 per RK4 step), so the
integrator keeps its order. ``friction=`` chooses how:

* ``"native"``: by the compiled C control callback (``snake_mj.native``), no Python in the loop.
* ``"stage"``: by the Python ``snake_mj.friction.LinkFriction`` in MuJoCo's control callback; the plain
  reference the native one is tested against.
* ``"auto"`` (default): ``"native"`` when the compiled library is available, else ``"stage"``.
* ``"held"``: computed once before each physics step and held over it. This is first order in the
  timestep with RK4; it exists to measure that error, not for production runs.
* ``"actuators"``: MuJoCo velocity actuators at the link CMs produce the same viscous forces inside the
  engine (viscous friction only; tested against ``"stage"``).

A controller is any callable ``(t, state) -> torques`` of shape (N-1,) in the paper's convention
(positive tau_i drives q_i positive). ``state`` is an ``Observation``: a ``SnakeState`` (its arrays are
read-only) that can also answer ``state.dynamics()`` (mass matrix, bias and friction forces; see
``snake_mj.plant.Dynamics``). If the controller has ``reset(control_period)`` it is called first; if it
has ``last`` (a ``controllers.ControlInfo``) after a call, its internal signals are recorded. Among
obstacles (``obstacles=``) ``state.contacts`` holds the contacts of the last completed step
(``snake_mj.contacts``: one physics step old; none at t = 0), and the contact signals are recorded.

``controller_backend=`` chooses how a ``controllers.PathFollowingController`` (or ``GaitController``) is
evaluated (``snake_mj.ccontrol``):

* ``"auto"`` (default): in C, inside the step, with each part's C kernel; a part without one (your own
  heading law, say) is called back in Python once per control period while the rest stays in C
  (``"mixed"``). Any other controller runs in Python.
* ``"native"``: in C with every part's kernel, or ParameterError saying which part has none.
* ``"python"``: always the Python object (the plain reference the C form is tested against).

In C the controller is evaluated inside the first forward pass of the step when the friction is
"native" (the C callback is installed and its stage hook evaluates the armed controller), else by a
call of its own before the step. ``Trajectory.controller_backend`` says which backend ran.

The run stops early, keeping everything computed so far, when the controller raises
``snake_mj.ControllerFault`` or numpy.linalg.LinAlgError, or returns non-finite torques (status
``"controller_fault"``; the C form reports the same cases by a return code), when the state becomes
non-finite or MuJoCo warns (``"diverged"``), or on KeyboardInterrupt (``"interrupted"``). Any other
exception from the controller (a bug in it), SystemExit included, propagates after the loop has cleaned up
and recorded every sample so far; the exception carries them as ``exc.trajectory`` (status ``"failed"``,
its message naming the exception and the last instant kept), and the run cannot be advanced further.
"""

from __future__ import annotations

import contextlib
import copy
import math
import threading
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from snake_mj import ccontrol, limits, native
from snake_mj.ccontrol import CODE, HOOK_FAILED, TICK
from snake_mj.controllers.path_following import PathFollowingController
from snake_mj.faults import ControllerFault
from snake_mj.friction import stage_friction
from snake_mj.instant import Instant, Snapshot
from snake_mj.model import INTEGRATORS, USERDATA, build_model, friction_numeric, FRICTION_NUMERIC
from snake_mj.params import ParameterError, SnakeParams, check_int, check_positive
from snake_mj.plant import Dynamics, Plant
from snake_mj.signals import SIGNALS
from snake_mj.state import SnakeState, params_match_state
from snake_mj.trajectory import SampleTable, Trajectory

__all__ = ["CONTROLLER_BACKENDS", "FRICTION_MODES", "Instant", "Observation", "Simulation", "Snapshot",
           "Trajectory", "check_part", "check_period", "resolve_friction", "simulate", "start_instant"]

FRICTION_MODES = ("auto", "native", "stage", "held", "actuators")
CONTROLLER_BACKENDS = ("auto", "native", "python")
#: samples handed to a recorder at a time (0.5 s of simulated time at the CLI's 100 Hz record rate)
RECORD_BLOCK = 50

_WARNINGS = [w for w in mujoco.mjtWarning.__members__.values() if w != mujoco.mjtWarning.mjNWARNING]
_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
             mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL)


@dataclass(frozen=True, eq=False)
class Observation(SnakeState):
    """The state handed to a controller; ``dynamics()`` asks the plant for M, h and tau_f (eq. 9)."""

    plant: Plant | None = field(default=None, repr=False)
    #: the contacts of the last completed step (``snake_mj.contacts.Contacts``); None without obstacles
    contacts: object = field(default=None, repr=False)

    def dynamics(self, nominal: SnakeParams | None = None) -> Dynamics:
        """M, h, tau_f at this state (``snake_mj.Plant.dynamics``; ``nominal``: a controller's own
        friction model)."""
        if self.plant is None:
            raise RuntimeError("this observation is not attached to a plant")
        return self.plant.dynamics(nominal)

    @classmethod
    def _trusted(cls, plant: Plant, cm, heading, q, cm_velocity, heading_rate, q_dot, contacts=None) -> Observation:
        """Build without validation (the simulation loop's values are fresh, checked arrays), read-only."""
        for a in (cm, q, cm_velocity, q_dot):
            a.setflags(write=False)
        obs = object.__new__(cls)
        obs.__dict__.update(cm=cm, heading=heading, joint_angles=q, cm_velocity=cm_velocity,
                            heading_rate=heading_rate, joint_rates=q_dot, plant=plant, contacts=contacts)
        return obs


def resolve_friction(friction: str) -> str:
    """The friction mode ``friction`` stands for ("auto" -> "native" if the C library loads, else "stage");
    ParameterError for an unknown mode or an unavailable native library."""
    if friction not in FRICTION_MODES:
        raise ParameterError("friction", friction, f"one of {', '.join(FRICTION_MODES)}")
    if friction == "auto":
        return "native" if native.available() else "stage"
    if friction == "native" and not native.available():
        raise ParameterError("friction", friction, f"'stage' (the native library is unavailable: "
                             f"{native.why_unavailable()})")
    return friction


def check_period(duration: float, period: float, name: str = "duration", of: str = "timestep") -> int:
    """Number of whole periods in ``duration``; ParameterError unless it is a whole number."""
    ratio = duration / period
    if not math.isfinite(ratio) or ratio > 2**53:
        raise ParameterError(name, duration, f"a positive whole multiple of the {of} ({period:g} s) of at "
                             "most 2^53 periods")
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ParameterError(name, duration, f"a positive whole multiple of the {of} ({period:g} s)")
    return n


def _c_form(backend: str, controller, plant: Plant, friction: str):
    """The C form of ``controller`` (a ``snake_mj.ccontrol.CController``) or None, per ``backend``."""
    if backend not in CONTROLLER_BACKENDS:
        raise ParameterError("controller_backend", backend, f"one of {', '.join(CONTROLLER_BACKENDS)}")
    if backend == "python":
        return None
    try:
        if friction == "actuators":
            raise ccontrol.NoCForm("the friction 'actuators' has no native friction for the C controller "
                                   "to map")
        return ccontrol.compile_controller(controller, plant, strict=backend == "native")
    except ccontrol.NoCForm as why:
        if backend == "native":
            raise ParameterError("controller_backend", backend, f"'python' or 'auto' ({why})") from None
        return None


def _check_model(model: mujoco.MjModel, params: SnakeParams, timestep: float, integrator: str,
                 friction: str) -> None:
    """ParameterError unless a prebuilt ``model`` is the one ``build_model`` makes for these settings."""
    if model.opt.timestep != timestep:
        raise ParameterError("model", f"timestep {model.opt.timestep:g} s", f"a model built for timestep "
                             f"{timestep:g} s (snake_mj.build_model)")
    if model.opt.integrator != INTEGRATORS[integrator]:
        raise ParameterError("model", f"integrator {mujoco.mjtIntegrator(model.opt.integrator).name}",
                             f"a model built for integrator {integrator!r}")
    actuators = any(model.actuator(i).name.startswith("drag_") for i in range(model.nu))
    if actuators != (friction == "actuators"):
        raise ParameterError("model", "with" + ("" if actuators else "out") + " friction actuators",
                             f"a model built with friction_actuators={friction == 'actuators'} for "
                             f"friction {friction!r}")
    if friction == "native" and model.nuserdata < USERDATA:
        raise ParameterError("model", f"with {model.nuserdata} userdata entries", f"a model built by "
                             f"snake_mj.build_model ({USERDATA} userdata entries, by which a data opts into "
                             "the native friction), or friction 'stage'")
    if not actuators:
        try:
            data = model.numeric(FRICTION_NUMERIC).data
        except KeyError:
            raise ParameterError("model", "without the friction numeric",
                                 "a model built by snake_mj.build_model") from None
        if list(data) != friction_numeric(params):
            raise ParameterError("model", f"friction numeric {list(data)}", "a model built for these params "
                                 f"({friction_numeric(params)})")
    if list(model.opt.gravity) != list(params.gravity_vector()):
        raise ParameterError("model", f"gravity {list(model.opt.gravity)}", f"a model built for these params "
                             f"(gravity {list(params.gravity_vector())})")
    limited = params.torque_limit > 0
    for i in range(1, params.n_links):
        u = model.actuator(f"motor_{i}").id
        if bool(model.actuator_forcelimited[u]) != limited or (
                limited and list(model.actuator_forcerange[u]) != [-params.torque_limit, params.torque_limit]):
            raise ParameterError("model", f"motor_{i} force range {list(model.actuator_forcerange[u])}",
                                 f"a model built for torque_limit = {params.torque_limit:g} N m")
    for i in range(1, params.n_links + 1):
        body = model.body(f"link_{i}")
        if body.mass[0] != params.link_mass or body.inertia[2] != params.link_inertia:
            raise ParameterError("model", f"link_{i} mass {body.mass[0]:g}, inertia {body.inertia[2]:g}",
                                 "a model built for these params")


class _Exclusive:
    """``with``: take ``lock`` without waiting, or RuntimeError naming the call ``owner.what``."""

    __slots__ = ("lock", "what", "owner")

    def __init__(self, lock: threading.Lock, what: str, owner: str = "Simulation"):
        self.lock, self.what, self.owner = lock, what, owner

    def __enter__(self) -> None:
        if not self.lock.acquire(blocking=False):
            raise RuntimeError(f"{self.owner}.{self.what}: this {self.owner} is in use by another call "
                               f"(another thread); a {self.owner} is not thread-safe: use one per thread")

    def __exit__(self, *exc) -> None:
        self.lock.release()


def _check_obstacles(model: mujoco.MjModel, obstacles) -> None:
    """ParameterError unless a prebuilt ``model`` has exactly the obstacles ``obstacles`` (or none)."""
    from snake_mj.model import obstacle_name

    have = sum(1 for g in range(model.ngeom) if model.geom(g).name.startswith("obstacle_"))
    want = len(obstacles) if obstacles is not None else 0
    contacts = not (model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT))
    if have != want or contacts != (want > 0):
        raise ParameterError("model", f"{have} obstacle geoms, contacts {'on' if contacts else 'off'}",
                             f"a model built with these {want} obstacles (snake_mj.build_model(obstacles=))")
    if want:
        caps = obstacles.capsules
        for k in (1, want):
            if model.geom(obstacle_name(k)).size[0] != caps[k - 1, 4]:
                raise ParameterError("model", f"obstacle {k} of radius {model.geom(obstacle_name(k)).size[0]:g}",
                                     "a model built with these obstacles")


class Simulation:
    """The one simulation loop, kept alive between calls; see the module docstring.

    Args:
        params: the robot (``SnakeParams``).
        controller: callable ``(t, state) -> torques (N-1,)``; see the module docstring.
        timestep: physics timestep [s].
        control_period: controller period [s], a whole number of timesteps (default: ``timestep``).
        integrator: "rk4" (default), "euler", "implicit" or "implicitfast".
        friction: "auto" (default), "native", "stage", "held" or "actuators"; see the module docstring.
        controller_backend: "auto" (default), "native" or "python"; see the module docstring.
        recorder: optional ``snake_mj.recording.Recorder``; gets the samples in blocks of
            ``RECORD_BLOCK`` rows of the sample table as they are computed (``append_rows``), and the
            rest when ``advance`` or ``finish`` returns, however it returns.
        sample_every: keep (and record) every ``sample_every``-th control instant, and the last one;
            the controller still runs at every control period.
        progress: optional callable ``(t, t_end)``, called about every 1 % of each ``advance``.
        model: optional prebuilt model; ParameterError unless it is the one ``build_model`` makes for
            ``params``, ``timestep``, ``integrator`` and ``friction``.
        initial: the state at t = 0 (default: straight, at rest, CM at the origin, heading 0).
        obstacles: optional ``snake_mj.obstacles.Obstacles`` (pegs, walls) the links touch; a layout
            that overlaps the initial body (or the one given to ``reset``) is a ParameterError before
            any step. None or ``Obstacles()``: the model without contacts, exactly as without it.
    """

    def __init__(self, params: SnakeParams, controller, *, timestep: float = 1e-3,
                 control_period: float | None = None, integrator: str = "rk4", friction: str = "auto",
                 controller_backend: str = "auto", recorder=None, sample_every: int = 1, progress=None,
                 model: mujoco.MjModel | None = None, initial: SnakeState | None = None, obstacles=None):
        if obstacles is not None:
            from snake_mj.obstacles import Obstacles

            if not isinstance(obstacles, Obstacles):
                raise TypeError(f"obstacles must be snake_mj.obstacles.Obstacles, got {type(obstacles).__name__}")
        self.obstacles = obstacles if obstacles else None
        if not isinstance(params, SnakeParams):
            raise TypeError(f"params must be SnakeParams, got {type(params).__name__}")
        if not callable(controller):
            raise TypeError(f"controller must be callable (t, state) -> torques, got {type(controller).__name__}")
        self.params = params
        self.controller = controller
        self.timestep = limits.check_timestep(check_positive("timestep", timestep))
        self.control_period = self.timestep if control_period is None else limits.check_control_period(
            check_positive("control_period", control_period))
        self.substeps = check_period(self.control_period, self.timestep, "control_period", "timestep")
        self.sample_every = check_int("sample_every", sample_every, 1)
        if integrator not in INTEGRATORS:
            raise ParameterError("integrator", integrator, f"one of {', '.join(INTEGRATORS)}")
        self.friction = resolve_friction(friction)
        if self.friction == "actuators" and params.has_coulomb:
            raise ParameterError("friction", friction, "'native', 'stage' or 'held' when Coulomb friction is on")
        if model is None:
            model = build_model(params, timestep=self.timestep, integrator=integrator,
                                friction_actuators=self.friction == "actuators", obstacles=self.obstacles)
        else:
            _check_model(model, params, self.timestep, integrator, self.friction)
            _check_obstacles(model, self.obstacles)
        self.recorder = recorder
        self.progress = progress
        self.plant = Plant(params, model)
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)  # let divergence show
        self._backend_name = controller_backend
        from snake_mj.contacts import ContactReader, contact_block

        self._contact_cols = contact_block(params.n_links)
        self._contact_row = np.zeros(self._contact_cols[1] - self._contact_cols[0])
        self._contacts = ContactReader(model, self.plant.idx) if self.obstacles is not None else None
        self._fast = _c_form(controller_backend, controller, self.plant, self.friction)
        self._lock = threading.Lock()
        self.reset(initial)

    def _exclusive(self, what: str) -> _Exclusive:
        """One call at a time: a second thread that calls in while another call runs gets a RuntimeError at
        once, and the running call continues untouched."""
        return _Exclusive(self._lock, what)

    # -- state ---------------------------------------------------------------------------------------
    @property
    def controller_backend(self) -> str:
        """"native", "mixed" or "python": how the controller is evaluated."""
        return "python" if self._fast is None else self._fast.backend

    @property
    def k(self) -> int:
        """The current control instant (t = k * control_period)."""
        return self._k

    @property
    def t(self) -> float:
        return self._k * self.control_period

    @property
    def state(self) -> SnakeState:
        """The current state in the paper's coordinates."""
        return self.plant.state()

    @property
    def status(self) -> str:
        return self._status

    @property
    def trajectory(self) -> Trajectory:
        """The samples so far."""
        return self._trajectory(0, self._table.rows)

    def _trajectory(self, lo: int, hi: int) -> Trajectory:
        return Trajectory(self._table.view(lo, hi).copy(), self.params.n_links, status=self._status,
                          message=self._message, details=dict(self._details), wall_time=self._wall,
                          controller_backend=self.controller_backend)

    @property
    def model(self) -> mujoco.MjModel:
        """The MuJoCo model being stepped (``snake_mj.build_model``'s). Read it freely (names, sizes,
        ``opt``); changing it (masses, friction numeric, timestep, integrator, actuators) makes the run
        another than ``params`` and the C form describe: build a new ``Simulation`` (or pass ``model=``)
        instead."""
        return self.plant.model

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data of the current instant. Read it freely between calls (``qpos``, ``qvel``,
        ``xpos``, ...; derived fields are those of the last step); to set a state use ``reset(state)``
        or ``restore(snapshot)``: a direct write of ``qpos``/``qvel`` is not seen by the samples already
        kept, and ``userdata`` (which arms the C controller) and ``ctrl`` (overwritten at every control
        instant) must not be written."""
        return self.plant.data

    def reset(self, state: SnakeState | None = None, *, t0: float = 0.0, phase: float | None = None) -> None:
        """Start again from ``state`` (default: straight, at rest, at the origin) at time ``t0`` [s], a whole
        number of control periods (the gait and every time-dependent part then start at t0), or at the
        gait phase ``phase`` [rad]: t0 = the control instant nearest to phase / omega (mod 2 pi, for a
        gait with a frequency ``omega``, e.g. the serpenoid's omega t of eq. 28), at most omega *
        control_period / 2 from the phase asked for. The data, the controller's memory and the samples are
        reset; the model and the C form are kept. ParameterError (nothing changed) for a bad t0 or phase,
        or both given."""
        with self._exclusive("reset"):
            state = state if state is not None else SnakeState.straight(self.params.n_links)
            params_match_state(self.params, state)
            if self.obstacles is not None:
                from snake_mj.obstacles import check_start

                check_start(self.params, state, self.obstacles)
            k0 = self._start_instant(t0, phase)
            m, d = self.plant.model, self.plant.data
            mujoco.mj_resetData(m, d)
            self.plant.set_state(state)
            d.time = k0 * self.control_period
            if hasattr(self.controller, "reset"):
                if self._fast is not None or _takes_robot(self.controller):
                    self.controller.reset(self.control_period, self.params)
                else:
                    self.controller.reset(self.control_period)
            if self._fast is not None:
                self._fast.reset(self.control_period)
            self._k = k0
            self._contact_row[:] = 0.0   # no step completed yet
            self._table = SampleTable(self.params.n_links)
            self._approved_rows = 0
            self._recorded = 0
            self._status, self._message, self._details = "completed", "", {}
            self._wall = 0.0
            self._finished = False

    def _start_instant(self, t0: float, phase: float | None) -> int:
        """The control instant a reset starts at (see ``reset``)."""
        return start_instant(self.controller, self.control_period, t0, phase)

    def set_part(self, kind: str, part) -> None:
        """Replace the controller's part of ``kind`` ("path", "guidance", "heading", "gait", "joint") between
        ``advance`` calls; it takes effect from the current control instant. The part's memory (a filter,
        an integrator) is kept if it is of the same class, else it starts afresh. The C form keeps running:
        where the new part runs as the same kernel (or is called back in Python as the old one was) its
        parameters are rewritten in the C configuration in place, nothing is rebuilt; only a part of
        another kernel rebuilds the C form (the closest-point hint and the other parts' memories are
        carried over).

        Raises (changing nothing): ParameterError for a kind this controller has no part of, TypeError
        for a part of another kind (``part.kind`` must be ``kind``), ParameterError when the backend cannot
        run the new part (``controller_backend="native"`` and a part without a C kernel), ValueError when
        the C configuration refuses its numbers."""
        with self._exclusive("set_part"):
            _replace_part(self.controller, kind, part, self.control_period, self.params, self._fast,
                          self._rebuild)

    def _rebuild(self, old_fast, kind: str, fresh: bool):
        """A new C form of the controller after its part ``kind`` changed kernel; it continues from
        ``old_fast``."""
        try:
            fast = ccontrol.compile_controller(self.controller, self.plant, strict=self._backend_name == "native")
        except ccontrol.NoCForm as why:
            raise ParameterError("controller_backend", self._backend_name, f"'python' or 'auto' ({why})") \
                from None
        fast.set_control_period(self.control_period)
        fast.adopt_memory(old_fast, fresh=kind if fresh else None)
        self._fast = fast
        return fast

    # -- running ---------------------------------------------------------------------------------------
    def advance(self, duration: float) -> Trajectory:
        """Simulate ``duration`` seconds (a whole number of control periods) from the current instant;
        returns the samples of this call (``trajectory`` has all of them). A run that stopped (status not
        "completed") cannot advance further. ParameterError, before any step, when this call would pass
        a bound of ``snake_mj.limits`` (physics steps, memory of the kept samples). RuntimeError at once,
        changing nothing, when another thread is inside a call of this Simulation."""
        with self._exclusive("advance"):
            return self._advance(duration)

    def _advance(self, duration: float) -> Trajectory:
        n = check_period(check_positive("duration", duration), self.control_period, "duration",
                         "control period")
        limits.check_steps(duration, self.timestep)
        lo = self._table.rows
        rows = lo + n // self.sample_every + 2
        if rows > self._approved_rows:   # checked once for as many rows (it reads /proc/meminfo)
            limits.check_sample_memory(rows, self.params.n_links, "duration", duration)
            self._approved_rows = rows
        self._run(self._k + n, final=False)
        return self._trajectory(lo, self._table.rows)

    def finish(self) -> Trajectory:
        """Evaluate the controller at the current instant and keep that last row (without stepping);
        returns the whole trajectory. ``simulate`` calls it at the end of the run."""
        with self._exclusive("finish"):
            if self._status == "completed" and not self._finished:
                self._run(self._k, final=True)
                self._finished = True
            return self.trajectory

    # -- the current instant, snapshots --------------------------------------------------------------
    def observe(self) -> Instant:
        """The signals of the current control instant as the controller sees them, without stepping: an
        ``snake_mj.instant.Instant`` (the heading law's inputs, e, theta~, theta_d, gamma, the state, and
        the whole signal row the next ``advance`` keeps first). The controller is evaluated on copies of
        its memories: nothing of the run changes (its memories, ``data.ctrl``, ``controller.last``). A
        controller other than a ``PathFollowingController`` is not called (its signals are NaN)."""
        with self._exclusive("observe"):
            return self._observe()

    def _observe(self) -> Instant:
        n, k, dt = self.params.n_links, self._k, self.control_period
        plant, d = self.plant, self.plant.data
        motors = plant.idx.motors
        ctrl = d.ctrl[motors].copy()
        saved = _controller_memory(self.controller) if self._fast is None else None  # C: fast's own memory
        try:
            if self._fast is not None:
                return _observe_c(self._fast, k, dt, n)
            return _observe_python(self.controller, plant, k, dt, n)
        finally:
            d.ctrl[motors] = ctrl
            if saved is not None:
                _set_controller_memory(self.controller, saved)

    def snapshot(self, samples: bool = True) -> Snapshot:
        """This simulation at the current control instant as plain, picklable data (``snake_mj.instant.
        Snapshot``): time, MuJoCo's state, the controller's memories, the C form's memory and the parts;
        with ``samples``, also the samples kept so far. ``restore`` continues from it bit for bit."""
        with self._exclusive("snapshot"):
            return self._snapshot(samples)

    def _snapshot(self, samples: bool) -> Snapshot:
        m, d = self.plant.model, self.plant.data
        state = np.empty(mujoco.mj_stateSize(m, _STATE_SPEC))
        mujoco.mj_getState(m, d, state, _STATE_SPEC)
        warnings = np.array([[d.warning[w].lastinfo, d.warning[w].number] for w in range(len(d.warning))])
        parts = getattr(self.controller, "parts", None)
        return Snapshot(k=self._k, t=self.t, setup=self._setup_key(), mj_state=state, mj_spec=_STATE_SPEC,
                        warnings=warnings, parts=dict(parts) if parts is not None else None,
                        controller_memory=_controller_memory(self.controller),
                        c_memory=self._fast.memory_state() if self._fast is not None else None,
                        status=self._status, message=self._message, details=copy.deepcopy(self._details),
                        finished=self._finished, samples=self._table.array() if samples else None,
                        contacts=self._contact_row.copy())

    def restore(self, snapshot: Snapshot) -> None:
        """Continue from ``snapshot`` (of this simulation, or of one with the same setup): the state, the
        time, the controller's parts and memories, the C form's memory, the status and (if the snapshot
        has them) the samples; without them the samples start afresh at the snapshot's instant. The run
        that follows is the one that followed the snapshot, bit for bit. ParameterError for a snapshot of
        another setup; RuntimeError with a recorder attached (it would receive time going backwards)."""
        with self._exclusive("restore"):
            if not isinstance(snapshot, Snapshot):
                raise TypeError(f"restore: expected a snake_mj.instant.Snapshot, got {type(snapshot).__name__}")
            if snapshot.setup != self._setup_key():
                raise ParameterError("snapshot", f"a snapshot of {snapshot.setup}", f"a snapshot of a simulation "
                                     f"with this setup ({self._setup_key()})")
            if self.recorder is not None:
                raise RuntimeError("restore: a recorder is attached, and it would receive the samples of a "
                                   "time going backwards; restore into a Simulation without a recorder")
            if snapshot.parts is not None:
                for kind, part in snapshot.parts.items():
                    if part is not None and self.controller.parts[kind] is not part:
                        _replace_part(self.controller, kind, part, self.control_period, self.params,
                                      self._fast, self._rebuild)
            m, d = self.plant.model, self.plant.data
            mujoco.mj_setState(m, d, snapshot.mj_state, snapshot.mj_spec)
            for w, (lastinfo, number) in enumerate(snapshot.warnings):
                d.warning[w].lastinfo, d.warning[w].number = int(lastinfo), int(number)
            if snapshot.controller_memory is not None:
                _set_controller_memory(self.controller, snapshot.controller_memory)
            if self._fast is not None:
                self._fast.set_memory_state(snapshot.c_memory)
            self._k = snapshot.k
            if snapshot.contacts is not None:
                self._contact_row[:] = snapshot.contacts
            self._table = SampleTable(self.params.n_links)
            if snapshot.samples is not None:
                for row in snapshot.samples:
                    self._table.append()[:] = row
            self._recorded = self._table.rows
            self._approved_rows = 0
            self._status, self._message = snapshot.status, snapshot.message
            self._details = copy.deepcopy(snapshot.details)
            self._finished = snapshot.finished

    def __getstate__(self) -> dict:
        """Pickling: the settings, the model, the controller and a ``snapshot()`` (samples included); the
        copy continues bit for bit as this one would. TypeError with a recorder or a progress callback
        attached (they write to this process)."""
        if self.recorder is not None or self.progress is not None:
            raise TypeError("a Simulation with a recorder or a progress callback cannot be pickled; pickle "
                            "one without them (or its snapshot())")
        with self._exclusive("__getstate__"):
            integrator = next(k for k, v in INTEGRATORS.items() if v == self.plant.model.opt.integrator)
            return dict(params=self.params, controller=self.controller, timestep=self.timestep,
                        control_period=self.control_period, integrator=integrator, friction=self.friction,
                        controller_backend=self._backend_name, sample_every=self.sample_every,
                        model=self.plant.model, snapshot=self._snapshot(True))

    def __setstate__(self, state: dict) -> None:
        state = dict(state)
        snapshot = state.pop("snapshot")
        self.__init__(**state)
        self.restore(snapshot)

    def _setup_key(self) -> tuple:
        return (self.params, self.timestep, self.control_period, mujoco.mjtIntegrator(
            self.plant.model.opt.integrator).name, self.friction, self.controller_backend, self.obstacles)

    def _run(self, k_end: int, final: bool) -> None:
        if self._status != "completed":
            raise RuntimeError(f"the run stopped ({self._status}: {self._message}); reset() to start again")
        if self._finished:
            raise RuntimeError("the run was finished; reset() to start again")
        started = time.perf_counter()
        try:
            if self._fast is not None:
                self._run_native(k_end, final)
            else:
                self._run_python(k_end, final)
            if self._status == "completed" and final and _warned(self.plant.data):
                self._stop("diverged", f"MuJoCo warned during the run: {_warned(self.plant.data)}", {})
        except KeyboardInterrupt:
            table = self._table
            t_last = table.view(table.rows - 1, table.rows)[0, 0] if table.rows else 0.0
            self._stop("interrupted", f"interrupted at t = {t_last:.4f} s", {})
        except (Exception, SystemExit) as exc:   # a bug in a part, or a part that exits: stop, then propagate
            self._wall += time.perf_counter() - started
            started = time.perf_counter()
            t_k = self._k * self.control_period      # the instant the loop had reached
            self._stop("failed", f"t = {t_k:.4f} s: {type(exc).__name__}: {exc}", {"t": t_k})
            exc.trajectory = self._trajectory(0, self._table.rows)   # what was simulated, for the caller
            raise
        finally:
            self._wall += time.perf_counter() - started
            if self.recorder is not None and self._table.rows > self._recorded:
                self._record(self._recorded, self._table.rows)
        if self.progress is not None and self._status == "completed" and final:
            self.progress(self.t, self.t)

    def _stop(self, status: str, message: str, details: dict) -> None:
        self._status, self._message, self._details = status, message, details

    def _friction_context(self):
        m, d = self.plant.model, self.plant.data
        if self.friction == "stage":
            return stage_friction(d, self.plant.friction)
        if self.friction == "native":
            return native.native_friction(d)
        return contextlib.nullcontext()

    def _run_python(self, k_end: int, final: bool) -> None:
        plant, controller = self.plant, self.controller
        m, d = plant.model, plant.data
        motors, fr, n = plant.idx.motors, plant.friction, self.params.n_links
        table, off = self._table, self._table.offsets
        unstable = [d.warning[w] for w in _UNSTABLE]
        dt, steps_per, every = self.control_period, self.substeps, self.sample_every
        held = self.friction == "held"
        k0 = self._k
        last = k_end if final else k_end - 1
        progress_every = max(1, (last - k0 + 1) // 100)
        columns = [(name, *off[name]) for name in SIGNALS.names if name in _INFO_SIGNALS]
        state_columns = [off[name] for name in ("cm", "joint_angles", "link_angles", "cm_velocity",
                                                "joint_rates", "torques")]
        i_t, i_heading, i_rate = off["t"][0], off["heading"][0], off["heading_rate"][0]
        (ia_lo, ia_hi), applied = off["applied_torques"], plant.applied_torques
        isfinite, state_arrays, trusted, step = math.isfinite, plant.state_arrays, Observation._trusted, \
            mujoco.mj_step
        observe = self.recorder is not None or self.progress is not None
        reader, crow, (c_lo, c_hi) = self._contacts, self._contact_row, self._contact_cols
        if reader is not None:
            from snake_mj.contacts import Contacts
        with self._friction_context() as stage:
            stage_errors = stage.errors if stage is not None else ()  # raised inside a step (signals)
            for k in range(k0, last + 1):
                t = k * dt
                cm, heading, q, cmv, hr, qd, theta = state_arrays()
                obs = trusted(plant, cm, heading, q, cmv, hr, qd,
                              Contacts.from_block(crow, n) if reader is not None else None)
                fault = None
                try:
                    tau = np.asarray(controller(t, obs), dtype=float)
                except ControllerFault as exc:
                    fault, tau = exc, np.full(n - 1, np.nan)
                except np.linalg.LinAlgError as exc:   # e.g. a mass matrix wrecked by a blow-up
                    fault = ControllerFault(f"linear algebra failed: {exc}")
                    tau = np.full(n - 1, np.nan)
                if tau.shape != (n - 1,):
                    raise ValueError(f"controller returned torques of shape {tau.shape}, expected ({n - 1},)")
                finite = isfinite(sum(tau.tolist()))   # a NaN or an infinity propagates into the sum
                if k % every == 0 or (final and k == last) or not finite or fault is not None:
                    row = table.append()
                    row[i_t], row[i_heading], row[i_rate] = t, heading, hr
                    for (lo, hi), value in zip(state_columns, (cm, q, theta, cmv, qd, tau)):
                        row[lo:hi] = value
                    row[ia_lo:ia_hi] = applied(tau)
                    row[c_lo:c_hi] = crow
                    info = getattr(controller, "last", None) if fault is None else None
                    if info is not None:
                        for name, lo, hi in columns:
                            row[lo:hi] = getattr(info, name)
                    elif fault is not None:
                        row[off["sum_beta"][0]] = fault.details.get("sum_beta", np.nan)
                        row[off["phi0_demanded"][0]] = fault.details.get("phi0_demanded", np.nan)
                if fault is not None:
                    self._stop("controller_fault", f"t = {t:.4f} s: {fault}", {"t": t, **fault.details})
                    break
                if not finite:
                    self._stop("controller_fault", f"t = {t:.4f} s: controller returned {tau}", {"t": t})
                    break
                d.ctrl[motors] = tau
                self._k = k
                if observe:
                    self._after_tick(k, k0, last, progress_every)
                if k == k_end:
                    break
                for _ in range(steps_per):
                    if held:
                        mujoco.mj_fwdPosition(m, d)
                        mujoco.mj_fwdVelocity(m, d)
                        fr.apply(m, d)
                    step(m, d)
                if stage_errors:
                    raise stage_errors[0]
                if reader is not None:
                    reader.read(d, crow)
                self._k = k + 1
                if not isfinite(sum(d.qpos.tolist()) + sum(d.qvel.tolist())):
                    self._stop("diverged", f"t = {t + dt:.4f} s: the state became non-finite", {"t": t + dt})
                    break
                if any(w.number for w in unstable) or (k % 1000 == 999 and _warned(d)):
                    self._stop("diverged", f"t = {t + dt:.4f} s: {_warned(d)}", {"t": t + dt})
                    break

    def _run_native(self, k_end: int, final: bool) -> None:
        fast, plant = self._fast, self.plant
        m, d = plant.model, plant.data
        table = self._table
        dt, steps_per = self.control_period, self.substeps
        k0 = self._k
        last = k_end if final else k_end - 1
        progress_every = max(1, (last - k0 + 1) // 100)
        in_step = self.friction == "native" and fast.runs_in_step
        record = fast.record
        observe = self.recorder is not None or self.progress is not None
        every = self.sample_every
        with self._friction_context() as stage, (fast.in_step(dt) if in_step else contextlib.nullcontext()) as ud:
            stage_errors = stage.errors if stage is not None else ()  # raised inside a step (signals)
            for k in range(k0, last + 1):
                t = k * dt
                steps = steps_per
                if ud is not None and k < k_end:
                    ud[TICK] = k
                    mujoco.mj_step(m, d)  # evaluates the controller at t_k, then integrates
                    steps -= 1
                    if ud[TICK] != -1.0:
                        raise RuntimeError("the native controller did not run inside mj_step: another "
                                           "control callback replaced the native one")
                    code = int(ud[CODE])
                else:
                    code = fast(t)
                if code == 1 or code == 2:
                    self._stop("diverged", f"t = {t:.4f} s: " + ("the state became non-finite" if code == 1
                                                               else _warned(d)), {"t": t})
                    break
                if code == HOOK_FAILED:
                    err = fast.take_hook_error()
                    if not isinstance(err, (ControllerFault, np.linalg.LinAlgError)):
                        raise err if err is not None else RuntimeError("a Python part failed")
                    if isinstance(err, np.linalg.LinAlgError):
                        err = ControllerFault(f"linear algebra failed: {err}")
                    self._store_native(table, t, record, faulted=True, fault=err)
                    self._stop("controller_fault", f"t = {t:.4f} s: {err}", {"t": t, **err.details})
                    break
                if code or k % every == 0 or (final and k == last):   # as the Python loop keeps them
                    self._store_native(table, t, record, faulted=code != 0)
                if code:
                    self._stop("controller_fault", f"t = {t:.4f} s: native controller: {fast.explain(code)}",
                               {"t": t, "code": code})
                    break
                self._k = k
                if observe:
                    self._after_tick(k, k0, last, progress_every)
                if k == k_end:
                    break
                for _ in range(steps):
                    mujoco.mj_step(m, d)
                if stage_errors:
                    raise stage_errors[0]
                if self._contacts is not None and ((k + 1) % every == 0 or k + 1 == last):
                    # only for the rows kept (the C controller does not read them)
                    self._contacts.read(d, self._contact_row)
                self._k = k + 1
                if k % 1000 == 999 and _warned(d):
                    self._stop("diverged", f"t = {t + dt:.4f} s: {_warned(d)}", {"t": t + dt})
                    break
        if hasattr(self.controller, "last"):
            self.controller.last = fast.info()   # as after a Python run: the last instant's signals

    def _store_native(self, table: SampleTable, t: float, record: np.ndarray, faulted: bool,
                      fault: ControllerFault | None = None) -> None:
        """Append the row of the C controller's last evaluation (the state only, if it faulted)."""
        row = table.append()
        row[:] = record
        row[table.offsets["t"][0]] = t
        lo, hi = self._contact_cols
        row[lo:hi] = self._contact_row
        if faulted:  # as a faulted Python controller: the state, and NaN for what it did not compute
            for name in _INFO_SIGNALS + ("torques", "applied_torques"):
                lo, hi = table.offsets[name]
                row[lo:hi] = np.nan
            if fault is not None:
                row[table.offsets["sum_beta"][0]] = fault.details.get("sum_beta", np.nan)
                row[table.offsets["phi0_demanded"][0]] = fault.details.get("phi0_demanded", np.nan)

    def _after_tick(self, k: int, k0: int, last: int, progress_every: int) -> None:
        if self.recorder is not None and self._table.rows - self._recorded >= RECORD_BLOCK:
            self._record(self._recorded, self._table.rows)
        if self.progress is not None and (k - k0) % progress_every == 0:
            self.progress(k * self.control_period, last * self.control_period)

    def _record(self, lo: int, hi: int) -> None:
        """Hand rows lo..hi-1 of the sample table to the recorder as one block (its columns are
        ``snake_mj.signals.SIGNALS``; the recorder takes what it sends from there)."""
        self._recorded = hi
        self.recorder.append_rows(self._table.view(lo, hi))


#: the MuJoCo state a snapshot keeps: everything an integration reads, except the userdata (which only
#: arms the C controller inside an advance)
_STATE_SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION) & ~int(mujoco.mjtState.mjSTATE_USERDATA)
#: what a PathFollowingController carries from one control instant to the next
_MEMORY_ATTRIBUTES = ("_hint", "_guidance_mem", "_heading_mem", "last")


def start_instant(controller, control_period: float, t0: float, phase: float | None) -> int:
    """The control instant k0 a reset at time ``t0`` or gait phase ``phase`` starts at (``Simulation.reset``);
    ParameterError naming ``t0`` or ``phase``."""
    if phase is not None:
        if t0 != 0.0:
            raise ParameterError("phase", phase, "either t0 or phase, not both")
        omega = getattr(getattr(controller, "gait", None), "omega", None)
        if omega is None or not (isinstance(phase, (int, float)) and math.isfinite(phase)):
            raise ParameterError("phase", phase, "a finite gait phase [rad], for a controller whose gait has a "
                                 "frequency omega (e.g. the serpenoid)")
        if omega <= 0:
            raise ParameterError("phase", phase, f"a gait with omega > 0 (omega = {omega:g} rad/s)")
        return int(round((phase % (2 * math.pi)) / (omega * control_period)))
    if not isinstance(t0, (int, float)) or not math.isfinite(t0) or t0 < 0:
        raise ParameterError("t0", t0, "a finite start time >= 0 [s], a whole number of control periods")
    if t0 == 0.0:
        return 0
    return check_period(t0, control_period, "t0", "control period")


def _controller_memory(controller) -> dict | None:
    """Deep copies of what ``controller`` carries between control instants (a PathFollowingController's
    hint, part memories and ``last``), or None for another controller."""
    if not _takes_robot(controller):
        return None
    return copy.deepcopy({name: getattr(controller, name, None) for name in _MEMORY_ATTRIBUTES})


def _set_controller_memory(controller, memory: dict) -> None:
    for name, value in copy.deepcopy(memory).items():
        setattr(controller, name, value)


def _observe_c(fast, k: int, dt: float, n: int) -> Instant:
    """The C form evaluated once at instant k on copies of its memory (restored after)."""
    saved = fast.memory_state()
    try:
        code = fast(k * dt)
        row = fast.record              # restored with the memory below; Instant.from_row copies it
        row[_T_COLUMN] = k * dt
        fault = ""
        if code == HOOK_FAILED:
            fault = f"a part in Python raised: {fast.take_hook_error()!r}"
        elif code:
            fault = fast.explain(code)
        if fault:
            _blank_controller_signals(row, n)
        return Instant.from_row(k, dt, n, row, None if fault else fast.feed_forward(), fault)
    finally:
        fast.set_memory_state(saved)


def _observe_python(controller, plant: Plant, k: int, dt: float, n: int) -> Instant:
    """The Python controller evaluated once at instant k (the caller restores its memories); the heading
    law's context is taken as the law receives it."""
    table = SampleTable(n)
    off = table.offsets
    row = np.full(table.width, np.nan)
    cm, heading, q, cmv, hr, qd, theta = plant.state_arrays()
    row[off["t"][0]], row[off["heading"][0]], row[off["heading_rate"][0]] = k * dt, heading, hr
    for name, value in (("cm", cm), ("joint_angles", q), ("link_angles", theta), ("cm_velocity", cmv),
                        ("joint_rates", qd)):
        lo, hi = off[name]
        row[lo:hi] = value
    if not _takes_robot(controller):
        return Instant.from_row(k, dt, n, row, None)
    seen = {}
    law = controller.heading_law

    class _Spy:        # takes the context the heading law receives, and calls the law
        kind = "heading"

        def __call__(self, ctx, mem):
            seen["ctx"] = ctx
            return law(ctx, mem)

    controller.heading_law = _Spy()
    fault = ""
    try:
        obs = Observation._trusted(plant, cm, heading, q, cmv, hr, qd)
        tau = np.asarray(controller(k * dt, obs), dtype=float)
        info = controller.last
        lo, hi = off["torques"]
        row[lo:hi] = tau
        lo, hi = off["applied_torques"]
        row[lo:hi] = plant.applied_torques(tau)
        for name in _INFO_SIGNALS:
            lo, hi = off[name]
            row[lo:hi] = getattr(info, name)
    except (ControllerFault, np.linalg.LinAlgError) as exc:
        fault = f"{type(exc).__name__}: {exc}"
    finally:
        controller.heading_law = law
    ctx = seen.get("ctx")
    inputs = None if ctx is None or fault else (float(ctx.theta_d_dot), float(ctx.theta_d_ddot),
                                                tuple(np.array(a, dtype=float) for a in ctx.gait))
    return Instant.from_row(k, dt, n, row, inputs, fault)


def _blank_controller_signals(row: np.ndarray, n: int) -> None:
    off = SIGNALS.offsets(n)
    for name in _INFO_SIGNALS + ("torques", "applied_torques"):
        lo, hi = off[name]
        row[lo:hi] = np.nan


_T_COLUMN = SIGNALS.offsets(2)["t"][0]   # the first column, whatever N
_PART_ATTRIBUTES = {"path": "path", "guidance": "guidance", "heading": "heading_law", "gait": "gait",
                    "joint": "joint_law"}


def check_part(controller, kind: str, part) -> None:
    """ParameterError unless ``controller`` has a part of ``kind``; TypeError unless ``part`` is a part of
    that kind (``part.kind == kind``). Checked before anything is replaced."""
    parts = getattr(controller, "parts", None)
    if parts is None or kind not in parts or parts[kind] is None:
        raise ParameterError("kind", kind, f"a kind of part this controller has: "
                             f"{', '.join(k for k, v in (parts or {}).items() if v is not None)}")
    got = getattr(part, "kind", None)
    if got != kind:
        what = f"a {got} part" if isinstance(got, str) and got else "not a part"
        raise TypeError(f"set_part({kind!r}, ...): expected a {kind} part (a controllers part whose kind is "
                        f"{kind!r}), got {type(part).__name__} ({what})")


def _replace_part(controller, kind: str, part, control_period: float, params: SnakeParams, fast,
                  rebuild) -> None:
    """Put ``part`` into ``controller`` (``Simulation.set_part``; also the batch's): checked first; the C form
    ``fast`` (or None) takes it in place, or ``rebuild(fast, kind, fresh)`` makes a new one. On any failure
    the controller, its memories and the C form are as before."""
    check_part(controller, kind, part)
    attribute = _PART_ATTRIBUTES[kind]
    old = getattr(controller, attribute)
    fresh = type(part) is not type(old)
    memory_attribute = f"_{kind}_mem"
    old_memory = getattr(controller, memory_attribute, None)
    setattr(controller, attribute, part)
    try:
        if kind in ("guidance", "heading") and fresh:
            setup = controller.setup(control_period, params.n_links, params)
            setattr(controller, memory_attribute, part.init(setup))
        if fast is not None and not fast.replace_part(kind, fresh):
            rebuild(fast, kind, fresh)
    except BaseException:
        setattr(controller, attribute, old)
        if kind in ("guidance", "heading"):
            setattr(controller, memory_attribute, old_memory)
        raise


#: the signals a controller's ``last`` (ControlInfo) gives
_INFO_SIGNALS = ("q_ref", "phi0", "theta_d", "heading_error", "cross_track", "gamma", "gamma_closest",
                 "sum_beta", "phi0_demanded")


def _takes_robot(controller) -> bool:
    return isinstance(controller, PathFollowingController)


def _warned(d: mujoco.MjData) -> str:
    bad = [f"{w.name} ({d.warning[w].number}x)" for w in _WARNINGS if d.warning[w].number > 0]
    return ", ".join(bad)


def simulate(params: SnakeParams, controller, duration: float, initial: SnakeState | None = None,
             timestep: float = 1e-3, *, control_period: float | None = None, integrator: str = "rk4",
             friction: str = "auto", recorder=None, sample_every: int = 1, progress=None,
             model: mujoco.MjModel | None = None, controller_backend: str = "auto", save=None,
             obstacles=None) -> Trajectory:
    """Simulate ``controller`` on the snake ``params`` for ``duration`` seconds: ``Simulation(...)``, then
    ``advance(duration)`` and ``finish()``. The arguments are those of ``Simulation``; ``duration`` [s] is a
    whole number of control periods. ``save``: a path; the run is also written there as a ``.rrd``
    recording (``snake_mj.saving``: the CLI's recorder, with the parameters, the log and the status; every
    ``sample_every``-th control instant), replacing a file there; not together with ``recorder``.

    Returns:
        A ``Trajectory``; check ``status`` for runs that stopped early.
    """
    if save is not None:
        if recorder is not None:
            raise TypeError("simulate: give save= or recorder=, not both")
        from snake_mj.saving import recorded_run, simulation_recorder

        duration = check_positive("duration", duration)
        rec = simulation_recorder(params, controller, save, duration, timestep, control_period, initial,
                                  integrator=integrator, friction=friction, controller_backend=controller_backend,
                                  sample_every=sample_every)
        return recorded_run(rec, lambda r: simulate(
            params, controller, duration, initial, timestep, control_period=control_period, integrator=integrator,
            friction=friction, recorder=r, sample_every=sample_every, progress=progress, model=model,
            controller_backend=controller_backend, obstacles=obstacles))
    sim = Simulation(params, controller, timestep=timestep, control_period=control_period,
                     integrator=integrator, friction=friction, controller_backend=controller_backend,
                     recorder=recorder, sample_every=sample_every, progress=progress, model=model,
                     initial=initial, obstacles=obstacles)
    duration = check_positive("duration", duration)
    check_period(duration, sim.control_period, "duration", "control period")
    sim.advance(duration)
    return sim.finish()
