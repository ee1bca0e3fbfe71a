"""The C form of a controller: its parts' kernels in the native library, run inside ``mj_step``.

``compile_controller(controller, plant)`` turns a ``controllers.PathFollowingController`` (or
``GaitController``) into a ``CController``: a flat configuration read by ``snake_control`` in the
native library (``snake_mj/_ccontrol.c``), which evaluates the whole stack of the Python class, in the
same order: the closest point and the guidance (57)-(58), the gait (28), the heading law, the joint law
(29) and PFL (21) from ``mj_fullM``, ``qfrc_bias`` and the friction as MuJoCo maps it.

Each part (path, guidance, heading law, gait) runs as its C kernel when its class declares one
(``c_kernel``, in that class itself: a subclass that does not redeclare it may behave differently and
is not given its parent's kernel), with the parameters packed in the order the dataclass declares them
(``Part.c_params``). A part without a kernel runs in Python: the C stack calls back into it (a ctypes
callback) once per control period with the inputs of its kind laid out as ``snake_mj.signals``
declares them, and the rest of the stack stays in C. ``backend`` is then "mixed" instead of "native".
With ``strict=True`` (``controller_backend="native"``) every part must have a kernel.

A ``CController`` is as pure as the Python one: it reads the state from MjData, takes M, h and tau_f from
MuJoCo's position and velocity stages (as ``snake_mj.Plant.dynamics`` does), and writes the torques to
``data.ctrl`` at the motors, which is what the loop does with a Python controller's return value. It never
steps and never logs; its signals are in ``record``, one row of the run's sample table
(``snake_mj.signals.SIGNALS``). The loop evaluates it in one of two ways (``snake_mj.sim`` picks):

* a call, ``ccontroller(t)``, between the steps: it runs the position and velocity stages itself;
* inside ``mj_step`` (``in_step``), with the native friction callback installed: the loop arms it for
  control instant k in ``data.userdata`` (which names the controller by a slot, see ``_ccontrol.c``) and
  the callback's stage hook evaluates it in the step's first forward pass, where MuJoCo has just
  computed those stages at exactly the state of t_k. The result is the same bit for bit (tested); the
  forward pass is not paid twice.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import threading

import numpy as np

from snake_mj.controllers.guidance import GuidanceContext
from snake_mj.controllers.heading import HeadingContext
from snake_mj.controllers.path_following import ControlInfo, GaitController, PathFollowingController, model_differs
from snake_mj.controllers.pfl import PFLTerms
from snake_mj import native, signals
from snake_mj.model import CONTROL_USERDATA
from snake_mj.state import head_offset_coefficients

__all__ = ["CODE", "CODES", "CController", "KINDS", "NoCForm", "TICK", "compile_controller", "kernel_of",
           "plan"]

#: the configuration's header (the K_* enum of _ccontrol.c, format 3)
_FORMAT = 3
_HEADER = ("format n_links root_qx root_qy root_qyaw root_vx root_vy root_vyaw k_p k_d control_period "
           "path path_at path_n guidance guidance_at guidance_n guidance_mem heading heading_at heading_n "
           "heading_mem gait gait_at gait_n nominal_friction robot_at arrays_at mem_size size joint joint_at "
           "joint_n").split()
_AT = {name: i for i, name in enumerate(_HEADER)}
_NONE, _HOOK = -1, -2
#: the stack's own memory before the parts' (the closest-point hint)
_STACK_MEMORY = 2
#: the kinds in the order of the configuration
KINDS = ("path", "guidance", "heading", "gait")

#: return codes of snake_control (see _csnake.h)
CODES = {0: "ok", 1: "the state became non-finite", 2: "MuJoCo warned",
         3: "M_uu is not positive definite (linear algebra failed)", 4: "the torques are not finite",
         5: "the native controller is not bound to MuJoCo",
         6: "data.userdata names no controller attached for this model and data (or the handle lacks "
            "a Python part its configuration calls)",
         7: "a part implemented in Python raised"}
HOOK_FAILED = 7
#: data.userdata entries of the in-step protocol (U_* of _csnake.h): armed control instant, return code
TICK, CODE = 3, 4
_MAGIC, _SLOT, _PERIOD = 0, 1, 2

_HookFn = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double))
_PathHookFn = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.POINTER(ctypes.c_double),
                              ctypes.POINTER(ctypes.c_double))


class _Handle(ctypes.Structure):
    _fields_ = [(name, ctypes.c_void_p) for name in ("m", "d", "cfg", "mem", "out", "work")] + \
               [("heading_hook", _HookFn), ("guidance_hook", _HookFn), ("gait_hook", _HookFn),
                ("path_hook", _PathHookFn)]


class NoCForm(ValueError):
    """The controller has no C form that can run here; the message says why."""


def kernel_of(part) -> str | None:
    """The C kernel ``part`` runs as: the ``c_kernel`` its own class declares (not an inherited one)."""
    return type(part).__dict__.get("c_kernel")


def plan(controller, strict: bool = False) -> dict | str:
    """{kind: kernel name, "python" (a call back into the part) or None (no such part)} for ``controller``,
    or why it has no C form (with ``strict``, also when a part has no kernel)."""
    if type(controller) not in (PathFollowingController, GaitController):
        return (f"the controller {type(controller).__name__} has no C form (a PathFollowingController or "
                "GaitController has: its parts run in C, or are called back where they have no kernel)")
    out = {}
    joint = controller.parts.get("joint")
    if joint is not None and kernel_of(joint) is None:
        return (f"the joint law {getattr(joint, 'name', type(joint).__name__)!r} ({type(joint).__name__}) has no "
                "C kernel (a joint law is not called back: the whole controller then runs in Python)")
    for kind, part in controller.parts.items():
        if part is None:
            out[kind] = None
            continue
        kernel = kernel_of(part)
        if kernel is None and strict:
            return (f"the {kind} {getattr(part, 'name', type(part).__name__)!r} "
                    f"({type(part).__name__}) has no C kernel")
        out[kind] = kernel if kernel is not None else "python"
    return out


def native_support(controller, plant=None, strict: bool = False) -> str:
    """"" if ``controller`` (on ``plant``, when given) has a C form that can run here, else why not."""
    p = plan(controller, strict)
    if isinstance(p, str):
        return p
    if not native.available():
        return f"the native library is unavailable: {native.why_unavailable()}"
    lib = native._library()
    for kind, kernel in p.items():
        if kernel not in (None, "python") and lib.snake_kernel_id(kind.encode(), kernel.encode()) < 0:
            return f"the native library has no {kind} kernel {kernel!r} (stale build?)"
    if plant is not None:
        try:
            native.check_model(plant.model)
        except ValueError as exc:
            return f"the model carries no native friction, which the C controller maps for the PFL ({exc})"
    return ""


def compile_controller(controller, plant, strict: bool = False) -> CController:
    """The C form of ``controller`` acting on ``plant`` (a ``snake_mj.Plant``); ``NoCForm`` (a ValueError)
    with the reason when there is none (see ``native_support``)."""
    why = native_support(controller, plant, strict)
    if why:
        raise NoCForm(why)
    return CController(controller, plant)


def _flat(values) -> list[float]:
    out: list[float] = []
    for v in values:
        if isinstance(v, (tuple, list, np.ndarray)):
            out.extend(_flat(v))
        else:
            out.append(float(v))
    return out


def c_params(part, setup) -> list[float]:
    """The numbers a part's kernel reads: ``part.c_params(setup)`` if it defines it, else its declared
    parameters, flattened, in declaration order."""
    method = getattr(part, "c_params", None)
    if method is not None:
        return [float(x) for x in method(setup)]
    return _flat(part.values().values())


def _magic(lib) -> float:
    """SNAKE_USERDATA_MAGIC of the library (asked once)."""
    global _MAGIC_VALUE
    if _MAGIC_VALUE is None:
        _MAGIC_VALUE = lib.snake_control_userdata_magic()
    return _MAGIC_VALUE


_MAGIC_VALUE = None
_slot_lock = threading.Lock()
_slots_in_use: set[int] = set()


def _take_slot() -> int:
    with _slot_lock:
        limit = native._library().snake_control_max_slots()
        for slot in range(limit):
            if slot not in _slots_in_use:
                _slots_in_use.add(slot)
                return slot
    raise RuntimeError(f"all {limit} native controller slots are in use")


def _give_slot(slot: int) -> None:
    with _slot_lock:
        _slots_in_use.discard(slot)


def _views(buffer: np.ndarray, layout, n_links: int, start: int = 0) -> dict[str, np.ndarray | int]:
    """name -> view of ``buffer`` (arrays) or index (one number) for ``layout`` placed at ``start``."""
    out = {}
    for s in layout:
        lo, hi = layout.offsets(n_links)[s.name]
        out[s.name] = start + lo if s.width == "1" else buffer[start + lo:start + hi]
    return out


class CController:
    """One C evaluation of a controller per call; see the module docstring.

    Calling it at time t evaluates the controller on the plant's current MjData, writes the torques to
    ``data.ctrl`` and returns 0, or returns a nonzero code of ``CODES`` (then ``data.ctrl`` is untouched;
    for code 7, ``hook_error`` holds what the Python part raised).

    Attributes:
        record: the signals of the last evaluation, one row of ``snake_mj.signals.SIGNALS``.
        backend: "native" (every part in C) or "mixed" (some parts called back in Python).
        plan: kind -> kernel name, "python" or None.
    """

    def __init__(self, controller, plant, *, any_data: bool = False, record: np.ndarray | None = None):
        """``any_data``: evaluate for any MjData of the plant's model (a batch's), not only the plant's;
        ``record``: where to write the record (a row of a batch's table), by default an array of its own."""
        lib = native._library()
        self._lib = lib
        self.controller = controller
        self.plan = plan(controller)
        m, d, idx, params = plant.model, plant.data, plant.idx, plant.params
        n = params.n_links
        self.n_links = n
        if lib.snake_control_format() != _FORMAT or lib.snake_control_header() != len(_HEADER):
            raise RuntimeError("the native controller's configuration layout differs from snake_mj/ccontrol.py")
        record_size = lib.snake_control_record_size(n)
        work_size = lib.snake_control_work_size(m.nv, n)
        if record_size != signals.SIGNALS.size(n) or work_size < 0:
            raise RuntimeError(f"the native controller refuses N = {n} (record {record_size}, work {work_size})")
        self._plant = plant
        self.backend = "mixed" if "python" in self.plan.values() else "native"
        self._robot = controller.robot if controller.robot is not None else params
        self.setup = controller.setup(0.0, n, params)
        self._nominal = controller.robot is not None and model_differs(controller.robot, params)
        self.memory = np.zeros(0)
        if record is not None and (record.shape != (record_size,) or record.dtype != np.float64
                                   or not record.flags.c_contiguous):
            raise ValueError(f"record: expected a contiguous float64 array of shape ({record_size},)")
        self.record = np.full(record_size, math.nan) if record is None else record
        self._work = np.zeros(work_size)
        self._any_data = any_data
        self._hooks = {}
        self.hook_error: BaseException | None = None
        self._build_config(idx, m)
        self._handle = _Handle(m._address, None if any_data else d._address, self.config.ctypes.data,
                               self.memory.ctypes.data, self.record.ctypes.data, self._work.ctypes.data)
        self._install_hooks()
        self._address = ctypes.addressof(self._handle)
        self._fn = lib.snake_control
        self._slot: int | None = None
        self._sig = signals.SIGNALS.offsets(n)

    # -- configuration ---------------------------------------------------------------------------
    def _build_config(self, idx, model) -> None:
        lib, n = self._lib, self.n_links
        c = dict.fromkeys(_HEADER, 0.0)
        blocks: list[float] = []
        at = len(_HEADER)
        mem = _STACK_MEMORY
        self._kernel_ids = {}
        for i, kind in enumerate(KINDS):
            kernel = self.plan[kind]
            part = self.controller.parts[kind]
            if kernel is None:
                kid, numbers = _NONE, []
            elif kernel == "python":
                kid, numbers = _HOOK, []
            else:
                kid = lib.snake_kernel_id(kind.encode(), kernel.encode())
                numbers = c_params(part, self.setup)
            self._kernel_ids[kind] = kid
            c[kind], c[f"{kind}_at"], c[f"{kind}_n"] = kid, at, len(numbers)
            blocks += numbers
            at += len(numbers)
            if kind in ("guidance", "heading"):
                need = 0
                if kid >= 0:
                    arr = np.asarray(numbers, float)
                    need = lib.snake_kernel_memory(1 if kind == "guidance" else 2, kid, arr.ctypes.data,
                                                   arr.size)
                c[f"{kind}_mem"] = mem
                mem += max(need, 0)
        joint = self.controller.parts["joint"]
        kid = lib.snake_kernel_id(b"joint", kernel_of(joint).encode())
        numbers = c_params(joint, self.setup)
        self._kernel_ids["joint"] = kid
        c["joint"], c["joint_at"], c["joint_n"] = kid, at, len(numbers)
        blocks += numbers
        at += len(numbers)
        robot = [float(getattr(self._robot, s.name)) for s in signals.ROBOT]
        c["robot_at"] = at
        blocks += robot
        at += len(robot)
        c["arrays_at"] = at
        arrays = _flat([idx.joint_qpos, idx.joint_dof, idx.motors,
                        head_offset_coefficients(n, self._plant.params.link_half_length)])
        blocks += arrays
        at += len(arrays)
        c.update(format=_FORMAT, n_links=n, k_p=self.controller.joint_gains.k_p,
                 k_d=self.controller.joint_gains.k_d, control_period=1.0, mem_size=mem, size=at,
                 nominal_friction=1.0 if self._nominal else 0.0)
        for name, value in zip(("root_qx", "root_qy", "root_qyaw"), idx.root_qpos):
            c[name] = value
        for name, value in zip(("root_vx", "root_vy", "root_vyaw"), idx.root_dof):
            c[name] = value
        self.config = np.array([c[k] for k in _HEADER] + blocks, float)
        self._config_at = self.config.ctypes.data
        self._blocks = {kind: (int(c[f"{kind}_at"]), int(c[f"{kind}_n"])) for kind in KINDS}
        self.memory = np.zeros(mem)
        self._check(model)

    def _check(self, model) -> None:
        self._check_config(self.config)

    def set_control_period(self, control_period: float) -> None:
        """Write the control period, and the parameters of the kernels that derive numbers from it
        (``c_params(setup)``, e.g. an exactly discretized filter), into the configuration."""
        self.config[_HEADER.index("control_period")] = control_period
        self.setup = self.controller.setup(control_period, self.n_links, self._plant.params)
        for kind in KINDS:
            part = self.controller.parts[kind]
            if self._kernel_ids[kind] < 0 or getattr(part, "c_params", None) is None:
                continue
            at, count = (int(self.config[_HEADER.index(f"{kind}_{k}")]) for k in ("at", "n"))
            numbers = c_params(part, self.setup)
            if len(numbers) != count:
                raise RuntimeError(f"the {kind} {part.name!r} gives {len(numbers)} numbers for its kernel at "
                                   f"control period {control_period:g} s, {count} before")
            self.config[at:at + count] = numbers
        self._check(self._plant.model)

    # -- the parts in Python -----------------------------------------------------------------------
    def _install_hooks(self) -> None:
        """Build a ctypes callback for each part without a kernel, over views of the work buffer that the
        C stack fills (the same offsets as _ccontrol.c's work layout)."""
        n, nj, nv = self.n_links, self.n_links - 1, self._plant.model.nv
        work = self._work
        hin_at = nv * nv + n + nj + 2 * nv + 2 * n + 3 * nj
        hin_size = signals.HEADING_IN.size(n)
        hout_at = hin_at + hin_size
        gin_at = hout_at + len(signals.HEADING_OUT)
        gout_at = gin_at + signals.GUIDANCE_IN.size(n)
        hin = _views(work, signals.HEADING_IN, n, hin_at)
        hout = _views(work, signals.HEADING_OUT, n, hout_at)
        gin = _views(work, signals.GUIDANCE_IN, n, gin_at)
        gout = _views(work, signals.GUIDANCE_OUT, n, gout_at)
        # the gait's S, S', S'' go where the heading law reads them (consecutive in HEADING_IN)
        s_at = hin_at + signals.HEADING_IN.offsets(n)["S"][0]
        gait_out = work[s_at:s_at + 3 * nj]
        self._hook_views = (hin, hout, gin, gout, gait_out, work)
        self._part_memory = {kind: None for kind in KINDS}
        self._make_hooks()

    def _make_hooks(self) -> None:
        """(Re)build the callback of each part in Python, over the controller's current parts."""
        for kind in KINDS:
            if self.plan[kind] != "python":
                continue
            part = self.controller.parts[kind]
            maker = {"heading": self._heading_hook, "guidance": self._guidance_hook,
                     "gait": self._gait_hook, "path": self._path_hook}[kind]
            fn = maker(part, *self._hook_views)
            self._hooks[kind] = fn
            setattr(self._handle, f"{kind}_hook", fn)

    def _fail(self, exc: BaseException) -> int:
        if self.hook_error is None:
            self.hook_error = exc
        return HOOK_FAILED

    def _heading_hook(self, part, hin, hout, gin, gout, gait_out, work):
        controller = self
        w = work
        i = {k: v for k, v in hin.items() if isinstance(v, int)}
        t_i, dt_i, td_i, tdd_i, tddd_i = i["t"], i["control_period"], i["theta_d"], i["theta_d_dot"], \
            i["theta_d_ddot"]
        h_i, hr_i, he_i, e_i, gc_i, fn_i = i["heading"], i["heading_rate"], i["heading_error"], \
            i["cross_track"], i["gamma_closest"], i["f_n"]
        cm, cmv, q, qd = hin["cm"], hin["cm_velocity"], hin["q"], hin["q_dot"]
        S, Sd, Sdd, beta, schur, offset = hin["S"], hin["S_dot"], hin["S_ddot"], hin["beta"], hin["schur"], \
            hin["offset"]
        nj = self.n_links - 1
        o = [hout[k] for k in ("phi0", "phi0_dot", "phi0_ddot", "phi0_demanded")]
        gains, gait_part = self.controller.joint_gains, self.controller.gait
        new = object.__new__

        def call(inp, out):
            try:
                def pfl():
                    return PFLTerms(schur=schur.reshape(nj, nj).copy(), offset=offset.copy(),
                                    f_n=float(w[fn_i]), beta=beta.copy())
                ctx = new(HeadingContext)
                ctx.__dict__.update(
                    t=float(w[t_i]), control_period=float(w[dt_i]), theta_d=float(w[td_i]),
                    theta_d_dot=float(w[tdd_i]), theta_d_ddot=float(w[tddd_i]), heading=float(w[h_i]),
                    heading_rate=float(w[hr_i]), heading_error=float(w[he_i]), cross_track=float(w[e_i]),
                    gamma_closest=float(w[gc_i]), cm=cm.copy(), cm_velocity=cmv.copy(), q=q.copy(),
                    q_dot=qd.copy(), gait=(S.copy(), Sd.copy(), Sdd.copy()), gait_part=gait_part,
                    joint_gains=gains, robot=controller._robot, pfl=pfl)
                off = part(ctx, controller._part_memory["heading"])
                w[o[0]], w[o[1]], w[o[2]], w[o[3]] = off.phi0, off.phi0_dot, off.phi0_ddot, off.phi0_demanded
                return 0
            except BaseException as exc:  # noqa: BLE001 - handed to the loop, which re-raises it
                return controller._fail(exc)

        return _HookFn(call)

    def _guidance_hook(self, part, hin, hout, gin, gout, gait_out, work):
        controller, w, path = self, work, self.controller.path
        i = {k: v for k, v in gin.items() if isinstance(v, int)}
        cm, cmv = gin["cm"], gin["cm_velocity"]
        o = [gout[k] for k in ("theta_d", "gamma", "theta_d_dot", "theta_d_ddot")]
        new = object.__new__

        def call(inp, out):
            try:
                ctx = new(GuidanceContext)
                ctx.__dict__.update(
                    t=float(w[i["t"]]), control_period=float(w[i["control_period"]]), cm=cm.copy(),
                    cm_velocity=cmv.copy(), heading=float(w[i["heading"]]),
                    heading_rate=float(w[i["heading_rate"]]), path=path,
                    gamma_closest=float(w[i["gamma_closest"]]), cross_track=float(w[i["cross_track"]]))
                g = part(ctx, controller._part_memory["guidance"])
                w[o[0]], w[o[1]], w[o[2]], w[o[3]] = g.theta_d, g.gamma, g.theta_d_dot, g.theta_d_ddot
                return 0
            except BaseException as exc:  # noqa: BLE001
                return controller._fail(exc)

        return _HookFn(call)

    def _gait_hook(self, part, hin, hout, gin, gout, gait_out, work):
        controller, nj = self, self.n_links - 1

        def call(inp, out):
            try:
                S, Sd, Sdd = part(float(inp[0]), nj)
                gait_out[:nj], gait_out[nj:2 * nj], gait_out[2 * nj:] = S, Sd, Sdd
                return 0
            except BaseException as exc:  # noqa: BLE001
                return controller._fail(exc)

        return _HookFn(call)

    def _path_hook(self, part, *unused):
        controller = self

        def call(op, inp, out):
            try:
                if op == 0:      # project
                    out[0] = part.project((inp[0], inp[1]), inp[3] if inp[2] else None)
                elif op == 1:    # point
                    x, y = part.point(inp[0])
                    out[0], out[1] = x, y
                elif op == 2:    # lookahead
                    out[0] = part.lookahead(inp[0], inp[1])
                elif op == 3:    # tangent
                    x, y = part.tangent(inp[0])
                    out[0], out[1] = x, y
                elif op == 4:    # curvature
                    out[0] = part.curvature(inp[0])
                else:            # arc length
                    out[0] = part.arc_length(inp[0], inp[1])
                return 0
            except BaseException as exc:  # noqa: BLE001
                return controller._fail(exc)

        return _PathHookFn(call)

    # -- running ---------------------------------------------------------------------------------------
    def reset(self, control_period: float) -> None:
        """Initial memory (no closest-point hint) and the Python parts' ``init``."""
        self.set_control_period(control_period)
        self._lib.snake_control_reset(self.config.ctypes.data, self.memory.ctypes.data)
        self.record[:] = math.nan
        self.hook_error = None
        for kind in KINDS:
            part = self.controller.parts[kind]
            if self.plan[kind] == "python" and kind in ("guidance", "heading"):
                self._part_memory[kind] = part.init(self.setup)

    def adopt_memory(self, old: CController, fresh: str | None = None) -> None:
        """Continue from ``old`` (the C form before a part was replaced): its closest-point hint, and the
        memory of each stateful part whose kernel and memory size are unchanged, except the kind
        ``fresh``, which starts from its initial memory."""
        self._lib.snake_control_reset(self.config.ctypes.data, self.memory.ctypes.data)
        self.memory[:_STACK_MEMORY] = old.memory[:_STACK_MEMORY]
        for kind in ("guidance", "heading"):
            at = int(self.config[_HEADER.index(f"{kind}_mem")])
            old_at = int(old.config[_HEADER.index(f"{kind}_mem")])
            size = self._memory_size(kind)
            if kind != fresh and self._kernel_ids[kind] == old._kernel_ids[kind] and size == old._memory_size(kind):
                self.memory[at:at + size] = old.memory[old_at:old_at + size]
            if self.plan[kind] == "python":
                self._part_memory[kind] = old._part_memory.get(kind) if kind != fresh else \
                    self.controller.parts[kind].init(self.setup)

    def replace_part(self, kind: str, fresh: bool) -> bool:
        """Take over the controller's new part of ``kind`` in place, if it runs as the same kernel (or is
        called back in Python as before) and every kernel keeps the number of its parameters and of its
        memory: the new part's parameters, and those of every kernel whose numbers derive from the others
        (``c_params(setup)``), are rewritten in the configuration; nothing is rebuilt. ``fresh``: the
        part's memory starts from its initial state (a part of another class), else it is kept. Returns
        False, changing nothing, when the C form must be rebuilt instead (``compile_controller`` and
        ``adopt_memory``); ValueError, changing nothing, when the configuration refuses the new numbers."""
        if kind not in KINDS:   # the joint law: its block is rebuilt
            return False
        parts = self.controller.parts
        part = parts[kind]
        if part is None or (kernel_of(part) or "python") != self.plan[kind]:
            return False
        ids = self._kernel_ids
        todo = [k for k in KINDS if ids[k] >= 0 and (k == kind or getattr(parts[k], "c_params", None) is not None)]
        setup = self.setup
        if kind in ("path", "gait") or any(k != kind or getattr(part, "c_params", None) is not None for k in todo) \
                or (fresh and self.plan[kind] == "python"):
            period = float(self.config[_AT["control_period"]])
            setup = self.controller.setup(period, self.n_links, self._plant.params)
        numbers = {}
        for k in todo:
            values = c_params(parts[k], setup)
            if len(values) != self._blocks[k][1]:
                return False
            numbers[k] = values
        fresh_memory = part.init(setup) if fresh and kind in ("guidance", "heading") and \
            self.plan[kind] == "python" else None
        config, old = self.config, self.config.copy()
        lib = self._lib
        for k, values in numbers.items():
            at, count = self._blocks[k]
            config[at:at + count] = values          # in place: the handle points at this buffer
            if k in ("guidance", "heading"):
                need = lib.snake_kernel_memory(1 if k == "guidance" else 2, ids[k], self._config_at + 8 * at, count)
                if max(need, 0) != self._memory_size(k):
                    config[:] = old
                    return False
        status = lib.snake_control_check(self._plant.model._address, self._config_at, config.size)
        if status != 0:
            config[:] = old
            entry = _HEADER[status - 1] if status <= len(_HEADER) else f"entry {status - 1}"
            raise ValueError(f"the native controller refuses its configuration at {entry!r}")
        self.setup = setup
        if fresh and kind in ("guidance", "heading"):
            if self.plan[kind] == "python":
                self._part_memory[kind] = fresh_memory
            else:
                initial = np.zeros_like(self.memory)
                lib.snake_control_reset(self._config_at, initial.ctypes.data)
                at, size = int(config[_AT[f"{kind}_mem"]]), self._memory_size(kind)
                self.memory[at:at + size] = initial[at:at + size]
        if "python" in self.plan.values():
            self._make_hooks()    # the callbacks read the parts (and the gait) they were made with
        return True

    def _check_config(self, config: np.ndarray) -> None:
        status = self._lib.snake_control_check(ctypes.c_void_p(self._plant.model._address), config.ctypes.data,
                                               config.size)
        if status != 0:
            entry = _HEADER[status - 1] if status <= len(_HEADER) else f"entry {status - 1}"
            raise ValueError(f"the native controller refuses its configuration at {entry!r}")

    def memory_state(self) -> dict:
        """A copy of everything this C form carries from one control instant to the next: the C memory
        (closest-point hint, the kernels' memories), the last record, and the memories of the parts
        called back in Python (deep copies)."""
        import copy

        return {"memory": self.memory.copy(), "record": self.record.copy(),
                "part_memory": {k: copy.deepcopy(v) for k, v in self._part_memory.items() if v is not None}}

    def set_memory_state(self, state: dict) -> None:
        """Continue from ``memory_state()`` (of a C form of the same configuration)."""
        import copy

        if state["memory"].shape != self.memory.shape:
            raise ValueError(f"memory of {state['memory'].size} numbers for a C form with {self.memory.size}")
        self.memory[:] = state["memory"]
        self.record[:] = state["record"]
        for kind, value in state["part_memory"].items():
            self._part_memory[kind] = copy.deepcopy(value)
        self.hook_error = None

    def feed_forward(self) -> tuple:
        """(theta_d', theta_d'', (S, S', S'')) the heading law received at the last evaluation (copies)."""
        hin, w = self._hook_views[0], self._work
        return (float(w[hin["theta_d_dot"]]), float(w[hin["theta_d_ddot"]]),
                (hin["S"].copy(), hin["S_dot"].copy(), hin["S_ddot"].copy()))

    def heading_inputs(self) -> dict:
        """The inputs the heading law received at the last evaluation (``snake_mj.signals.HEADING_IN``
        names; numbers as floats, arrays as copies), read from the work buffer the C stack fills."""
        w = self._work
        return {k: (float(w[v]) if isinstance(v, int) else v.copy()) for k, v in self._hook_views[0].items()}

    def _memory_size(self, kind: str) -> int:
        start = int(self.config[_AT[f"{kind}_mem"]])
        end = int(self.config[_AT["heading_mem"]]) if kind == "guidance" else self.memory.size
        return end - start

    @property
    def runs_in_step(self) -> bool:
        """True if the model has the userdata that lets the controller run inside ``mj_step``."""
        return self._plant.model.nuserdata >= CONTROL_USERDATA

    def attach(self) -> int:
        """Register this controller's handle in a slot of the library (``detach`` frees it)."""
        if self._slot is None:
            self._slot = _take_slot()
            self._lib.snake_control_attach(self._slot, self._address)
        return self._slot

    def detach(self) -> None:
        if self._slot is not None:
            self._lib.snake_control_attach(self._slot, None)
            _give_slot(self._slot)
            self._slot = None

    def arm_values(self, control_period: float) -> tuple[float, float, float, float, float]:
        """The userdata entries (magic, slot, period, tick, code) that attach a data to this controller."""
        return (_magic(self._lib), float(self.attach()), control_period, -1.0, 0.0)

    @contextlib.contextmanager
    def in_step(self, control_period: float, userdata=None):
        """Within this context the friction callback's stage hook evaluates this controller inside
        ``mj_step``.

        Yields ``userdata`` (the plant's ``data.userdata`` by default): write ``k`` at ``TICK`` before the
        step that follows control instant k; after the step, ``CODE`` holds the return code, ``TICK`` is
        back at -1 (the hook ran) and the record holds the signals at t = k * control_period. Needs the
        native friction callback installed (``snake_mj.native.native_friction``). The userdata is zeroed
        and the slot freed on exit.
        """
        if not self.runs_in_step:
            raise ValueError(f"the model has {self._plant.model.nuserdata} userdata entries; running the "
                             f"controller inside mj_step needs {CONTROL_USERDATA} (snake_mj.model.build_spec)")
        ud = self._plant.data.userdata if userdata is None else userdata
        try:
            ud[:CONTROL_USERDATA] = self.arm_values(control_period)
            yield ud
        finally:
            ud[:CONTROL_USERDATA] = 0.0
            self.detach()

    def __call__(self, t: float) -> int:
        return self._fn(self._address, t)

    def take_hook_error(self) -> BaseException | None:
        """What a Python part raised in the last evaluation (and forget it)."""
        err, self.hook_error = self.hook_error, None
        return err

    def __del__(self):
        try:
            self.detach()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    @staticmethod
    def explain(code: int) -> str:
        """What a return code means."""
        return CODES.get(code, f"unknown code {code}")

    def info(self) -> ControlInfo:
        """The last evaluation's signals as the Python controller's ``last``."""
        r, o = self.record, self._sig

        def one(name):
            return float(r[o[name][0]])

        lo, hi = o["q_ref"]
        info = object.__new__(ControlInfo)   # all fields, without the frozen __init__'s per-field setattr
        info.__dict__.update(q_ref=r[lo:hi].copy(), phi0=one("phi0"), theta_d=one("theta_d"),
                             heading_error=one("heading_error"), cross_track=one("cross_track"),
                             gamma=one("gamma"), sum_beta=one("sum_beta"), phi0_demanded=one("phi0_demanded"),
                             gamma_closest=one("gamma_closest"))
        return info
