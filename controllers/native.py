"""The paper's controller stack evaluated in C: the same decisions as the Python classes, at C speed.

``compile_controller(controller, plant)`` turns a ``PathFollowingController`` or ``GaitController``
built from parts that have a C form into a ``NativeController``: a configuration array read by
``snake_control`` in the native library (``snake_mj/_ccontrol.c``), which evaluates guidance (57)-(58),
the heading law, the gait (28), the joint law (29) and PFL (21) from ``mj_fullM``, ``qfrc_bias`` and the
friction as MuJoCo maps it, in one call per control instant. The parts with a C form:

* controllers: ``PathFollowingController``, ``GaitController``;
* heading laws: ``SaturatedHeadingPD``, ``ZeroOffset`` (the paper's law, with its guard and filters,
  stays in Python: it stops at t = 0 anyway, see the README);
* gait and gains: ``Serpenoid``, ``JointGains``;
* guidance: ``LineOfSight`` with ``Lookahead`` or ``ConstantRate``;
* paths: ``Slope``, ``Straight``, ``Circle`` (``Sine`` needs arc-length quadrature and stays in Python).

Only these exact classes are compiled; a subclass may change behaviour and runs in Python.
``native_support(controller)`` says why a controller has no C form. ``snake_mj.simulate`` uses the C
form by default when there is one (``controller_backend="auto"``), and the tests hold it to the Python
classes: one control instant to 1e-12, closed-loop runs to 1e-9 (``tests/test_native_control.py``).

A ``NativeController`` is as pure as the Python one: it reads the state from MjData, takes M, h and
tau_f from MuJoCo's position and velocity stages (as ``snake_mj.Plant.dynamics`` does), and writes the
torques to ``data.ctrl`` at the motors, which is what the loop does with a Python controller's return
value. It never steps and never logs; its internal signals are in ``record``. The loop evaluates it in
one of two ways (``snake_mj.simulate`` picks):

* a call, ``controller(t)``, between the steps: it runs the position and velocity stages itself;
* inside ``mj_step`` (``in_step``), with the native friction callback installed: the loop arms it for
  control instant k in ``data.userdata`` and the callback evaluates it in the step's first forward
  pass, where MuJoCo has just computed those stages at exactly the state of t_k. The result is the same
  bit for bit (tested); the forward pass is not paid twice.
"""

from __future__ import annotations

import contextlib
import ctypes
import math

import numpy as np

from controllers.gait import JointGains, Serpenoid
from controllers.guidance import ConstantRate, LineOfSight, Lookahead
from controllers.heading import SaturatedHeadingPD, ZeroOffset
from controllers.path_following import ControlInfo, GaitController, PathFollowingController
from snake_mj.state import head_offset_coefficients

__all__ = ["CODE", "CODES", "NativeController", "NoCForm", "TICK", "compile_controller", "native_support"]

# configuration layout, format 1 (the K_* enum of _ccontrol.c)
_FORMAT = 1
_HEADER = ("format n_links root_qx root_qy root_qyaw root_vx root_vy root_vyaw alpha omega delta k_p k_d "
           "heading phi0 heading_k_p heading_k_d phi0_max phi0_demanded_defined guidance gamma_law "
           "lookahead rate gamma0 path path0 path1 path2 path3").split()
_HEADING = {"constant": 0, "pd": 1}
_GUIDANCE = {"none": 0, "los": 1}
_GAMMA = {"lookahead": 0, "rate": 1}
_PATH = {"line": 1, "circle": 2}

#: return codes of snake_control (see _csnake.h)
CODES = {0: "ok", 1: "the state became non-finite", 2: "MuJoCo warned",
         3: "M_uu is not positive definite (linear algebra failed)", 4: "the torques are not finite",
         5: "the native controller is not bound to MuJoCo",
         6: "data.userdata names the controller of another model or data"}
#: data.userdata entries of the in-step protocol (U_* of _csnake.h): armed control instant, return code
TICK, CODE = 3, 4


class _Handle(ctypes.Structure):
    _fields_ = [(name, ctypes.c_void_p) for name in ("m", "d", "cfg", "mem", "out", "work")]


def _path_config(path) -> tuple[str, tuple[float, float, float, float]] | str:
    from snake_mj.paths import Circle, Slope, Straight

    kind = type(path)
    if kind is Slope:
        d = path._direction
        return "line", (0.0, 0.0, float(d[0]), float(d[1]))
    if kind is Straight:
        u = path._unit
        return "line", (float(path.origin[0]), float(path.origin[1]), float(u[0]), float(u[1]))
    if kind is Circle:
        return "circle", (float(path.center[0]), float(path.center[1]), float(path.radius), 0.0)
    return f"the path {kind.__name__} has no C form (Slope, Straight and Circle have)"


def _config(controller) -> dict | str:
    """The header entries for ``controller`` (without the model's indices), or why there are none."""
    kind = type(controller)
    if kind not in (PathFollowingController, GaitController):
        return (f"the controller {kind.__name__} has no C form (PathFollowingController and "
                "GaitController have)")
    if type(controller.gait) is not Serpenoid:
        return f"the gait {type(controller.gait).__name__} has no C form (Serpenoid has)"
    if type(controller.joint_gains) is not JointGains:
        return f"the joint gains {type(controller.joint_gains).__name__} have no C form (JointGains have)"
    g, k = controller.gait, controller.joint_gains
    c = dict.fromkeys(_HEADER, 0.0)
    c.update(format=_FORMAT, alpha=g.alpha, omega=g.omega, delta=g.delta, k_p=k.k_p, k_d=k.k_d)
    if kind is GaitController:
        c.update(heading=_HEADING["constant"], phi0=controller.phi0, guidance=_GUIDANCE["none"])
        return c
    law = controller.heading_law
    if type(law) is SaturatedHeadingPD:
        c.update(heading=_HEADING["pd"], heading_k_p=law.k_p, heading_k_d=law.k_d, phi0_max=law.phi0_max,
                 phi0_demanded_defined=1.0)
    elif type(law) is ZeroOffset:
        c.update(heading=_HEADING["constant"], phi0=0.0)
    else:
        return (f"the heading law {type(law).__name__} has no C form (SaturatedHeadingPD and ZeroOffset "
                "have)")
    guidance = controller.guidance
    if type(guidance) is not LineOfSight:
        return f"the guidance {type(guidance).__name__} has no C form (LineOfSight has)"
    gamma_law = guidance.gamma_law
    if type(gamma_law) is Lookahead:
        c.update(gamma_law=_GAMMA["lookahead"], lookahead=gamma_law.distance)
    elif type(gamma_law) is ConstantRate:
        c.update(gamma_law=_GAMMA["rate"], rate=gamma_law.rate, gamma0=gamma_law.gamma0)
    else:
        return f"the gamma law {type(gamma_law).__name__} has no C form (Lookahead and ConstantRate have)"
    path = _path_config(guidance.path)
    if isinstance(path, str):
        return path
    shape, numbers = path
    c.update(guidance=_GUIDANCE["los"], path=_PATH[shape], path0=numbers[0], path1=numbers[1],
             path2=numbers[2], path3=numbers[3])
    return c


def native_support(controller, plant=None) -> str:
    """"" if ``controller`` (on ``plant``, when given) has a C form that can run here, else why not."""
    from snake_mj import native

    c = _config(controller)
    if isinstance(c, str):
        return c
    if not native.available():
        return f"the native library is unavailable: {native.why_unavailable()}"
    if plant is not None:
        try:
            native.check_model(plant.model)
        except ValueError as exc:
            return f"the model carries no native friction, which the C controller maps for the PFL ({exc})"
    return ""


class NoCForm(ValueError):
    """The controller has no C form that can run here; the message says why (``native_support``)."""


def compile_controller(controller, plant) -> NativeController:
    """The C form of ``controller`` acting on ``plant`` (a ``snake_mj.Plant``); ``NoCForm`` (a ValueError)
    with the reason when there is none (see ``native_support``)."""
    why = native_support(controller, plant)
    if why:
        raise NoCForm(why)
    return NativeController(_config(controller), plant)


class NativeController:
    """One C evaluation of the controller per call; see the module docstring.

    Calling it at time t evaluates the controller on the plant's current MjData, writes the torques to
    ``data.ctrl`` and returns 0, or returns a nonzero code of ``CODES`` (then ``data.ctrl`` is untouched).

    Attributes:
        record: the internal signals of the last call (``snake_mj.native.control_record_fields``), with
            named views ``cm``, ``cm_velocity``, ``torques``, ``q_ref``, ``joint_angles``, ``joint_rates``,
            ``link_angles`` (arrays) and the scalars of ``scalar()``.
    """

    def __init__(self, config: dict, plant):
        from snake_mj import native

        lib = native._library()
        m, d, idx = plant.model, plant.data, plant.idx
        n = plant.params.n_links
        fields = native.control_record_fields(n)
        names = [name for name, _ in fields]
        header = sum(w for _, w in fields[:names.index("torques")])  # the O_* entries before the arrays
        if lib.snake_control_format() != _FORMAT or lib.snake_control_header() != len(_HEADER) or \
                lib.snake_control_record_header() != header or \
                lib.snake_control_record_size(n) != sum(w for _, w in fields):
            raise RuntimeError("the native controller's layout differs from controllers/native.py and "
                               "snake_mj.native.control_record_fields")
        config = dict(config, n_links=n)
        for name, value in zip(("root_qx", "root_qy", "root_qyaw"), idx.root_qpos):
            config[name] = value
        for name, value in zip(("root_vx", "root_vy", "root_vyaw"), idx.root_dof):
            config[name] = value
        self.config = np.concatenate([np.array([config[k] for k in _HEADER], float), idx.joint_qpos,
                                      idx.joint_dof, idx.motors,
                                      head_offset_coefficients(n, plant.params.link_half_length)])
        status = lib.snake_control_check(ctypes.c_void_p(m._address), self.config.ctypes.data,
                                         self.config.size)
        if status != 0:
            entry = (_HEADER + ["arrays"])[min(status - 1, len(_HEADER))]
            raise ValueError(f"the native controller refuses its configuration at {entry!r} "
                             f"(entry {status - 1})")
        self.n_links = n
        self.memory = np.zeros(lib.snake_control_memory())
        self.record = np.full(lib.snake_control_record_size(n), math.nan)
        self._work = np.zeros(lib.snake_control_work_size(m.nv, n))
        self._plant = plant
        self._handle = _Handle(m._address, d._address, self.config.ctypes.data, self.memory.ctypes.data,
                               self.record.ctypes.data, self._work.ctypes.data)
        self._address = ctypes.addressof(self._handle)
        self._fn = lib.snake_control
        self._scalars, c = {}, 0
        for name, width in fields:  # named views of the record
            if name in native.CONTROL_RECORD_SCALARS:
                self._scalars[name] = c
            else:
                setattr(self, name, self.record[c:c + width])
            c += width

    @property
    def runs_in_step(self) -> bool:
        """True if the model has the userdata that lets the controller run inside ``mj_step`` (and this
        controller's address fits a double exactly, as it does on every common platform)."""
        from snake_mj.model import CONTROL_USERDATA

        return self._plant.model.nuserdata >= CONTROL_USERDATA and self._address < 2**53

    @contextlib.contextmanager
    def in_step(self, control_period: float):
        """Within this context the friction callback evaluates this controller inside ``mj_step``.

        Yields ``data.userdata``: write ``k`` at ``TICK`` before the step that follows control instant
        k; after the step, ``CODE`` holds the return code and ``TICK`` is back at -1 (the callback ran)
        and the record holds the signals at t = k * control_period. Needs the native friction callback
        installed (``snake_mj.native.native_friction``). The userdata is zeroed on exit.
        """
        from snake_mj import native
        from snake_mj.model import CONTROL_USERDATA

        if not self.runs_in_step:
            raise ValueError(f"the model has {self._plant.model.nuserdata} userdata entries; running the "
                             f"controller inside mj_step needs {CONTROL_USERDATA} (snake_mj.model.build_spec)")
        ud = self._plant.data.userdata
        lib = native._library()
        ud[:CONTROL_USERDATA] = (lib.snake_control_userdata_magic(), self._address, control_period, -1.0,
                                 0.0)
        try:
            yield ud
        finally:
            ud[:CONTROL_USERDATA] = 0.0

    def reset(self) -> None:
        """Forget the guidance's closest-point hint (as ``LineOfSight.reset``)."""
        self.memory[:] = 0.0
        self.record[:] = math.nan

    def __call__(self, t: float) -> int:
        return self._fn(self._address, t)

    @staticmethod
    def explain(code: int) -> str:
        """What a return code means."""
        return CODES.get(code, f"unknown code {code}")

    def scalar(self, name: str) -> float:
        """One of: phi0, theta_d, heading_error, cross_track, gamma, phi0_demanded, heading, heading_rate."""
        return float(self.record[self._scalars[name]])

    def info(self) -> ControlInfo:
        """The last call's signals as the Python controller's ``last``."""
        s = self.scalar
        return ControlInfo(q_ref=self.q_ref.copy(), phi0=s("phi0"), theta_d=s("theta_d"),
                           heading_error=s("heading_error"), cross_track=s("cross_track"),
                           gamma=s("gamma"), sum_beta=math.nan, phi0_demanded=s("phi0_demanded"))
