"""The simulation loop: the one place where the snake is stepped.

``simulate(params, controller, duration, initial, timestep)`` runs a controller against the MuJoCo model
of the snake and returns a ``Trajectory``. The controller is evaluated once per control period (the
timestep by default) at t_k = k * control_period and its torques are held until the next evaluation
(zero-order hold, like a digital controller). The control period is part of the model: a torque held for
1 ms is not the same input as a continuous one.

Friction (eqs. 10-16) is written into ``xfrc_applied`` at every integrator stage (4 per RK4 step), so the
integrator keeps its order. ``friction=`` chooses how:

* ``"native"``: by the compiled C control callback (``snake_mj.native``), no Python in the loop.
* ``"stage"``: by the Python ``snake_mj.friction.LinkFriction`` in MuJoCo's control callback; the plain
  reference the native one is tested against.
* ``"auto"`` (default): ``"native"`` when the compiled library is available, else ``"stage"``.
* ``"held"``: computed once before each physics step and held over it. This is first order in the
  timestep with RK4; it exists to measure that error, not for production runs.
* ``"actuators"``: MuJoCo velocity actuators at the link CMs produce the same viscous forces inside the
  engine (viscous friction only; the route ``snake_mj.batch`` uses, tested against ``"stage"``).

A controller is any callable ``(t, state) -> torques`` of shape (N-1,) in the paper's convention
(positive tau_i drives q_i positive). ``state`` is an ``Observation``: a ``SnakeState`` that can also answer
``state.dynamics()`` (mass matrix, bias and friction forces; see ``snake_mj.plant.Dynamics``). If the
controller has ``reset(control_period)`` it is called first; if it has ``last`` (a
``controllers.ControlInfo``) after a call, its internal signals are recorded.

``controller_backend=`` chooses how the controller is evaluated:

* ``"auto"`` (default): in C when it has a C form (``controllers.native``: a ``PathFollowingController``
  or ``GaitController`` made of the stock parts, on a model with the native friction), else in Python.
* ``"native"``: in C, or ParameterError saying why it has no C form.
* ``"python"``: always the Python object (the plain reference the C form is tested against).

In C the controller is evaluated once per control period, inside the first forward pass of the step
when the friction is "native" (the C callback is installed; ``controllers.native`` explains), else by a
call of its own before the step, and the state is converted to the paper's coordinates inside it. The
run's ``Trajectory.controller_backend`` says which backend ran. Custom controllers and custom parts
always run in Python.

The run stops early, keeping everything computed so far, when the controller raises
``snake_mj.ControllerFault`` or numpy.linalg.LinAlgError, or returns non-finite torques (status
``"controller_fault"``; the C form reports the same cases by a return code), when
the state becomes non-finite or MuJoCo warns (``"diverged"``), or on KeyboardInterrupt
(``"interrupted"``).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from snake_mj import native
from snake_mj.faults import ControllerFault
from snake_mj.friction import stage_friction
from snake_mj.model import build_model
from snake_mj.params import ParameterError, SnakeParams, check_int, check_positive
from snake_mj.plant import Dynamics, Plant
from snake_mj.state import SnakeState, link_positions, params_match_state

__all__ = ["CONTROLLER_BACKENDS", "FRICTION_MODES", "Observation", "Trajectory", "check_period",
           "resolve_friction", "simulate"]

FRICTION_MODES = ("auto", "native", "stage", "held", "actuators")
CONTROLLER_BACKENDS = ("auto", "native", "python")
#: samples handed to a recorder at a time (0.5 s of simulated time at the CLI's 100 Hz record rate)
RECORD_BLOCK = 50

_WARNINGS = [w for w in mujoco.mjtWarning.__members__.values() if w != mujoco.mjtWarning.mjNWARNING]


@dataclass(frozen=True, eq=False)
class Observation(SnakeState):
    """The state handed to a controller; ``dynamics()`` asks the plant for M, h and tau_f (eq. 9)."""

    plant: Plant | None = field(default=None, repr=False)

    def dynamics(self) -> Dynamics:
        if self.plant is None:
            raise RuntimeError("this observation is not attached to a plant")
        return self.plant.dynamics()

    @classmethod
    def _trusted(cls, plant: Plant, cm, heading, q, cm_velocity, heading_rate, q_dot) -> Observation:
        """Build without validation (the simulation loop's values are already checked arrays)."""
        obs = object.__new__(cls)
        obs.__dict__.update(cm=cm, heading=heading, joint_angles=q, cm_velocity=cm_velocity,
                            heading_rate=heading_rate, joint_rates=q_dot, plant=plant)
        return obs


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples at the control instants t_k (every ``sample_every``-th one), in the paper's coordinates.

    Row k holds the state at t_k and the torques the controller computed from it (applied on
    [t_k, t_{k+1})). Internal controller signals are NaN where the controller does not define them.

    Attributes:
        t: (T,) [s]; cm: (T, 2) [m]; heading: (T,) theta_bar [rad]; joint_angles: (T, N-1) q [rad];
        link_angles: (T, N) theta_i [rad]; cm_velocity: (T, 2) [m/s]; heading_rate: (T,) [rad/s];
        joint_rates: (T, N-1) [rad/s]; torques: (T, N-1) [N m]; q_ref: (T, N-1) [rad]; phi0: (T,) [rad];
        theta_d: (T,) [rad]; heading_error: (T,) [rad]; cross_track: (T,) [m]; sum_beta: (T,) [-];
        phi0_demanded: (T,) [rad].
        status: "completed", "controller_fault", "diverged" or "interrupted".
        message: why the run stopped early ("" when completed). details: numbers of a fault.
        wall_time: seconds spent in the loop.
        controller_backend: "native" if the controller ran in its C form, else "python".
    """

    t: np.ndarray
    cm: np.ndarray
    heading: np.ndarray
    joint_angles: np.ndarray
    link_angles: np.ndarray
    cm_velocity: np.ndarray
    heading_rate: np.ndarray
    joint_rates: np.ndarray
    torques: np.ndarray
    q_ref: np.ndarray
    phi0: np.ndarray
    theta_d: np.ndarray
    heading_error: np.ndarray
    cross_track: np.ndarray
    sum_beta: np.ndarray
    phi0_demanded: np.ndarray
    status: str = "completed"
    message: str = ""
    details: dict = field(default_factory=dict)
    wall_time: float = 0.0
    controller_backend: str = "python"

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    def __len__(self) -> int:
        return self.t.size

    def link_positions(self, half_length: float) -> np.ndarray:
        """Link CM positions (T, N, 2) (eqs. 3, 6)."""
        return link_positions(self.cm, self.link_angles, half_length)


#: the per-sample array fields of Trajectory
_TRAJECTORY_FIELDS = ("t", "cm", "heading", "joint_angles", "link_angles", "cm_velocity", "heading_rate",
                      "joint_rates", "torques", "q_ref", "phi0", "theta_d", "heading_error", "cross_track",
                      "sum_beta", "phi0_demanded")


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


def _native_form(backend: str, controller, plant: Plant):
    """The C form of ``controller`` (a ``controllers.native.NativeController``) or None, per ``backend``."""
    if backend not in CONTROLLER_BACKENDS:
        raise ParameterError("controller_backend", backend, f"one of {', '.join(CONTROLLER_BACKENDS)}")
    if backend == "python":
        return None
    from controllers import native as native_controllers  # controllers import snake_mj

    try:
        return native_controllers.compile_controller(controller, plant)
    except native_controllers.NoCForm as why:
        if backend == "native":
            raise ParameterError("controller_backend", backend, f"'python' or 'auto' ({why})") from None
        return None


def check_period(duration: float, period: float, name: str = "duration", of: str = "timestep") -> int:
    """Number of whole periods in ``duration``; ParameterError unless it is a whole number."""
    ratio = duration / period
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ParameterError(name, duration, f"a positive whole multiple of the {of} ({period:g} s)")
    return n


class _Buffers:
    """Preallocated trajectory arrays, filled row by row: named column views ``a`` of one table whose
    columns are t, the record of the C controller in its own order (``native.control_record_fields``;
    one row of it is one copy) and sum_beta. NaN where nothing is stored."""

    def __init__(self, rows: int, n: int):
        fields = native.control_record_fields(n)
        width = 2 + sum(w for _, w in fields)
        self.table = np.full((rows, width), np.nan)
        self.rows = 0
        self.record = slice(1, width - 1)
        self.a = {"t": self.table[:, 0], "sum_beta": self.table[:, width - 1]}
        c = 1
        for name, w in fields:
            if name in _TRAJECTORY_FIELDS:
                one = name in native.CONTROL_RECORD_SCALARS
                self.a[name] = self.table[:, c] if one else self.table[:, c:c + w]
            c += w

    def trimmed(self) -> dict:
        return {k: v[: self.rows].copy() for k, v in self.a.items()}


def simulate(params: SnakeParams, controller, duration: float, initial: SnakeState | None = None,
             timestep: float = 1e-3, *, control_period: float | None = None, integrator: str = "rk4",
             friction: str = "auto", recorder=None, sample_every: int = 1, progress=None,
             model: mujoco.MjModel | None = None, controller_backend: str = "auto") -> Trajectory:
    """Simulate ``controller`` on the snake ``params`` for ``duration`` seconds.

    Args:
        params: the robot (``SnakeParams``).
        controller: callable ``(t, state) -> torques (N-1,)``; see the module docstring.
        duration: simulated time [s], a whole number of control periods.
        initial: the state at t = 0 (default: straight, at rest, CM at the origin, heading 0).
        timestep: physics timestep [s].
        control_period: controller period [s], a whole number of timesteps (default: ``timestep``).
        integrator: "rk4" (default), "euler", "implicit" or "implicitfast".
        friction: "auto" (default), "native", "stage", "held" or "actuators"; see the module docstring.
        recorder: optional ``snake_mj.recording.Recorder``; gets the samples in blocks of
            ``RECORD_BLOCK`` as they are computed (``append_block``), and the rest when the run ends,
            however it ends.
        sample_every: keep (and record) every ``sample_every``-th control instant, and the last one;
            the controller still runs at every control period. 1 (default) keeps all; a larger value
            bounds the memory of long runs.
        progress: optional callable ``(t, duration)``, called about every 1 % of the run.
        model: optional prebuilt model (must match params, timestep, integrator and friction mode).
        controller_backend: "auto" (default), "native" or "python"; see the module docstring.

    Returns:
        A ``Trajectory``; check ``status`` for runs that stopped early.
    """
    if not isinstance(params, SnakeParams):
        raise TypeError(f"params must be SnakeParams, got {type(params).__name__}")
    duration = check_positive("duration", duration)
    timestep = check_positive("timestep", timestep)
    control_period = timestep if control_period is None else check_positive("control_period",
                                                                             control_period)
    substeps = check_period(control_period, timestep, "control_period", "timestep")
    sample_every = check_int("sample_every", sample_every, 1)
    n_ticks = check_period(duration, control_period, "duration", "control period")
    friction = resolve_friction(friction)
    if friction == "actuators" and params.has_coulomb:
        raise ParameterError("friction", friction, "'native', 'stage' or 'held' when Coulomb friction is on")
    initial = initial if initial is not None else SnakeState.straight(params.n_links)
    params_match_state(params, initial)
    if model is None:
        model = build_model(params, timestep=timestep, integrator=integrator,
                            friction_actuators=friction == "actuators")
    plant = Plant(params, model)
    m, d = plant.model, plant.data
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)  # let divergence show, not reset
    plant.set_state(initial)
    motors, fr = plant.idx.motors, plant.friction
    n = params.n_links

    fast = _native_form(controller_backend, controller, plant)
    if hasattr(controller, "reset"):
        controller.reset(control_period)
    if fast is not None:
        fast.reset()
    buf = _Buffers(n_ticks // sample_every + 2, n)
    a = buf.a
    status, message, details = "completed", "", {}
    # MuJoCo's "Nan, Inf or huge value" checks, looked at after every control period
    unstable = [d.warning[w] for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                       mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL)]
    progress_every = max(1, n_ticks // 100)
    recorded = 0  # rows handed to the recorder
    started = time.perf_counter()
    if friction == "stage":
        context = stage_friction(d, fr)
    elif friction == "native":
        context = native.native_friction(m)
    else:
        context = contextlib.nullcontext()
    # the C controller runs inside mj_step's own first forward pass when the C friction callback is
    # installed (it calls it there), else by a call of its own between the steps
    in_step = fast is not None and friction == "native" and fast.runs_in_step
    if in_step:
        from controllers.native import CODE, TICK
    try:
        with contextlib.ExitStack() as stack:
            stack.enter_context(context)
            ud = stack.enter_context(fast.in_step(control_period)) if in_step else None
            for k in range(n_ticks + 1):
                t = k * control_period
                steps = substeps  # physics steps still to take in this control period
                if fast is not None:
                    # the C controller: it checks the state (and MuJoCo's warnings) itself, so the
                    # checks after the step below are left to it
                    if ud is not None and k < n_ticks:
                        ud[TICK] = k
                        mujoco.mj_step(m, d)  # evaluates the controller at t_k, then integrates
                        steps -= 1
                        if ud[TICK] != -1.0:
                            raise RuntimeError("the native controller did not run inside mj_step: "
                                               "another control callback replaced the native one")
                        code = int(ud[CODE])
                    else:
                        code = fast(t)
                    if code == 1 or code == 2:
                        status = "diverged"
                        message = f"t = {t:.4f} s: " + ("the state became non-finite" if code == 1
                                                        else _warned(d))
                        details = {"t": t}
                        break
                    if code or k % sample_every == 0 or k == n_ticks:
                        _store_native(buf, t, fast, faulted=code != 0)
                    if code:
                        status = "controller_fault"
                        message = f"t = {t:.4f} s: native controller: {fast.explain(code)}"
                        details = {"t": t, "code": code}
                        break
                else:
                    cm, heading, q, cmv, hr, qd, theta = plant.state_arrays()
                    obs = Observation._trusted(plant, cm, heading, q, cmv, hr, qd)
                    fault = None
                    try:
                        tau = np.asarray(controller(t, obs), dtype=float)
                    except ControllerFault as exc:
                        fault, tau = exc, np.full(n - 1, np.nan)
                    except np.linalg.LinAlgError as exc:   # e.g. a mass matrix wrecked by a blow-up
                        fault = ControllerFault(f"linear algebra failed: {exc}")
                        tau = np.full(n - 1, np.nan)
                    if tau.shape != (n - 1,):
                        raise ValueError(f"controller returned torques of shape {tau.shape}, expected "
                                         f"({n - 1},)")
                    finite = bool(np.isfinite(tau).all())
                    if k % sample_every == 0 or k == n_ticks or not finite:
                        r = buf.rows
                        _store_state(buf, t, cm, heading, q, cmv, hr, qd, theta)
                        a["torques"][r] = tau
                        info = getattr(controller, "last", None) if fault is None else None
                        if info is not None:
                            _store_info(buf, info.q_ref, info.phi0, info.theta_d, info.heading_error,
                                        info.cross_track, info.sum_beta, info.phi0_demanded)
                        elif fault is not None:
                            a["sum_beta"][r] = fault.details.get("sum_beta", np.nan)
                            a["phi0_demanded"][r] = fault.details.get("phi0_demanded", np.nan)
                        buf.rows += 1
                    if fault is not None:
                        status, message = "controller_fault", f"t = {t:.4f} s: {fault}"
                        details = {"t": t, **fault.details}
                        break
                    if not finite:
                        status, message = "controller_fault", f"t = {t:.4f} s: controller returned {tau}"
                        details = {"t": t}
                        break
                    d.ctrl[motors] = tau
                if recorder is not None and buf.rows - recorded >= RECORD_BLOCK:
                    _record(recorder, a, recorded, buf.rows, params)
                    recorded = buf.rows
                if progress is not None and k % progress_every == 0:
                    progress(t, duration)
                if k == n_ticks:
                    break
                for _ in range(steps):
                    if friction == "held":
                        mujoco.mj_fwdPosition(m, d)
                        mujoco.mj_fwdVelocity(m, d)
                        fr.apply(m, d)
                    mujoco.mj_step(m, d)
                if fast is None:
                    if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
                        status = "diverged"
                        message = f"t = {t + control_period:.4f} s: the state became non-finite"
                        details = {"t": t + control_period}
                        break
                    if any(w.number for w in unstable):
                        status, message = "diverged", f"t = {t + control_period:.4f} s: {_warned(d)}"
                        details = {"t": t + control_period}
                        break
                if k % 1000 == 999 and _warned(d):
                    status, message = "diverged", f"t = {t + control_period:.4f} s: {_warned(d)}"
                    details = {"t": t + control_period}
                    break
        if status == "completed" and _warned(d):
            status, message = "diverged", f"MuJoCo warned during the run: {_warned(d)}"
    except KeyboardInterrupt:
        status = "interrupted"
        message = f"interrupted at t = {a['t'][max(buf.rows - 1, 0)]:.4f} s"
    finally:  # the rows not yet handed over, however the run ended
        if recorder is not None and buf.rows > recorded:
            _record(recorder, a, recorded, buf.rows, params)
    if fast is not None and hasattr(controller, "last"):
        controller.last = fast.info()   # as after a Python run: the last instant's signals
    wall = time.perf_counter() - started
    if progress is not None and status == "completed":
        progress(duration, duration)
    return Trajectory(**buf.trimmed(), status=status, message=message, details=details, wall_time=wall,
                      controller_backend="native" if fast is not None else "python")


def _store_info(buf: _Buffers, q_ref, phi0, theta_d, heading_error, cross_track, sum_beta,
                phi0_demanded) -> None:
    a, r = buf.a, buf.rows
    a["q_ref"][r], a["phi0"][r], a["theta_d"][r] = q_ref, phi0, theta_d
    a["heading_error"][r], a["cross_track"][r] = heading_error, cross_track
    a["sum_beta"][r], a["phi0_demanded"][r] = sum_beta, phi0_demanded


def _store_native(buf: _Buffers, t: float, fast, faulted: bool) -> None:
    """Append the row of the C controller's last evaluation (state only, if it faulted)."""
    r = buf.rows
    row = buf.table[r]
    row[0] = t
    row[buf.record] = fast.record
    if faulted:  # as a faulted Python controller: the state, and NaN for what it did not compute
        a = buf.a
        a["torques"][r] = a["q_ref"][r] = np.nan
        for name in ("phi0", "theta_d", "heading_error", "cross_track", "phi0_demanded"):
            a[name][r] = np.nan
    buf.rows += 1


def _store_state(buf: _Buffers, t, cm, heading, q, cmv, hr, qd, theta) -> None:
    a, r = buf.a, buf.rows
    a["t"][r], a["cm"][r], a["heading"][r] = t, cm, heading
    a["joint_angles"][r], a["cm_velocity"][r] = q, cmv
    a["heading_rate"][r], a["joint_rates"][r] = hr, qd
    a["link_angles"][r] = theta


def _warned(d: mujoco.MjData) -> str:
    bad = [f"{w.name} ({d.warning[w].number}x)" for w in _WARNINGS if d.warning[w].number > 0]
    return ", ".join(bad)


def _record(recorder, a: dict, lo: int, hi: int, params: SnakeParams) -> None:
    """Hand rows lo..hi-1 to the recorder as one block."""
    theta = a["link_angles"][lo:hi]
    recorder.append_block(
        a["t"][lo:hi], cm=a["cm"][lo:hi], heading=a["heading"][lo:hi], theta_d=a["theta_d"][lo:hi],
        heading_error=a["heading_error"][lo:hi], cross_track=a["cross_track"][lo:hi],
        q=a["joint_angles"][lo:hi], q_ref=a["q_ref"][lo:hi], phi0=a["phi0"][lo:hi],
        torque=a["torques"][lo:hi],
        link_cm=link_positions(a["cm"][lo:hi], theta, params.link_half_length), link_angle=theta)
