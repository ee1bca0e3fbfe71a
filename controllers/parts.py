"""The parts a controller is made of, and the one registry that names them.

A path-following controller (``controllers.PathFollowingController``) is five exchangeable parts:

==========  ===========================================================  =============================
kind        what it decides                                              stock parts
==========  ===========================================================  =============================
path        the desired path p_d(gamma) (eq. 56): pure geometry          slope, straight, circle, sine,
                                                                          waypoints
guidance    the desired heading theta_d from the CM and the path          lookahead, rate, los, ilos
            (eqs. 57-58 and the laws that replace them)
heading     the joint offset phi0 that steers theta_bar to theta_d        pd, paper, zero, constant,
            (eqs. 32-40 and the laws that replace them)                   cascaded
gait        the body wave S_i(t) of the joint reference (eq. 28)          serpenoid
joint       the torques that make the joints follow q_ref: the paper's    pfl, pd
            joint law (29) through PFL (21), or a compliant servo
==========  ===========================================================  =============================

A part is a frozen dataclass that subclasses the kind's base class (``controllers.paths.Path``,
``controllers.guidance.Guidance``, ``controllers.heading.HeadingLaw``, ``controllers.gait.Gait``,
``controllers.joint.JointLaw``), with

* ``name``: the name it is selected by (``--heading-law pd``, ``[heading] law = "pd"``);
* typed parameters declared with :func:`param`: a default, a unit and a valid range. The range is
  checked when the part is made: a bad value is a ``ParameterError`` naming ``kind.parameter``;
* its Python implementation (the protocol of its kind), which is the reference;
* optionally ``c_kernel``: the name of a C kernel in the native library that computes exactly the same
  (``snake_mj/_cparts.c``; the plant side compiles a controller into its C form, see
  ``snake_mj.ccontrol``, and tests hold each kernel to its Python form). The kernel reads the
  parameters in the order the dataclass declares them. A part without a kernel still runs with the
  others in C: the C stack calls back into its Python implementation once per control period.

:func:`register` adds a part class to the registry. The command line, the TOML scenario and the API
then know it by name, with its parameters, without any other change::

    from dataclasses import dataclass
    from . import HeadingLaw, Offset, param, register

    @register
    @dataclass(frozen=True)
    class Proportional(HeadingLaw):
        '''phi0 = -k theta~ (no saturation).'''
        name = "proportional"
        k: float = param(0.5, "rad/rad", "gain on the heading error", gt=0.0)

        def __call__(self, ctx, mem=None):
            return Offset(-self.k * ctx.heading_error)

    # python -m snake_mj.run --plugin mymodule --heading-law proportional --heading.k 0.8

A module of parts is loaded with ``--plugin MODULE`` on the command line, ``plugins = ["MODULE"]`` in a
TOML scenario, :func:`load_plugins`, or an installed distribution's entry point in the group
``snake_mj.parts`` (loaded the first time the registry is asked for a name).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import importlib.metadata
import importlib.util
import math
import os
import sys
import typing
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar

from snake_mj.params import ParameterError

__all__ = ["ENTRY_POINT_GROUP", "KINDS", "Param", "Part", "load_plugins", "lookup", "make_part", "param",
           "parameters", "plugin_is_file", "register", "registered", "registry_view"]

#: the kinds of parts, with what each decides
KINDS = MappingProxyType({
    "path": "the desired path p_d(gamma) (eq. 56)",
    "guidance": "the desired heading theta_d (eqs. 57-58)",
    "heading": "the joint offset phi0 that steers the heading (eqs. 32-40)",
    "gait": "the body wave S(t) of the joint reference (eq. 28)",
    "joint": "the joint torques that track q_ref (eqs. 29 and 21, or a compliant servo)",
})

#: entry-point group of installed distributions that provide parts
ENTRY_POINT_GROUP = "snake_mj.parts"

_META = "snake_mj.param"


@dataclass(frozen=True)
class Param:
    """What is known of one parameter of a part: unit, meaning, valid range, source.

    Attributes:
        unit: SI unit ("-" if none), e.g. "rad", "m", "1/s^2".
        doc: one line: what it is.
        ge, gt, le, lt: bounds (>=, >, <=, <); None where unbounded.
        eq: where it comes from, e.g. "eq. (34)" or "Sec. 8".
    """

    unit: str = "-"
    doc: str = ""
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    eq: str = ""

    def accepted(self, kind: str) -> str:
        """The accepted range in words."""
        parts = []
        if self.gt is not None:
            parts.append(f"> {self.gt:g}")
        if self.ge is not None:
            parts.append(f">= {self.ge:g}")
        if self.lt is not None:
            parts.append(f"< {self.lt:g}")
        if self.le is not None:
            parts.append(f"<= {self.le:g}")
        return f"{kind} {' and '.join(parts)}" if parts else kind

    def range_text(self) -> str:
        lo = f"[{self.ge:g}" if self.ge is not None else (f"({self.gt:g}" if self.gt is not None else "(-inf")
        hi = f"{self.le:g}]" if self.le is not None else (f"{self.lt:g})" if self.lt is not None else "inf)")
        return f"{lo}, {hi}"


def param(default: Any, unit: str = "-", doc: str = "", *, ge: float | None = None, gt: float | None = None,
          le: float | None = None, lt: float | None = None, eq: str = "") -> Any:
    """Declare a parameter of a part (a dataclass field with its unit, meaning and valid range).

    The field's annotation gives its type: ``float``, ``int``, ``bool``, ``tuple[float, float]`` (a
    point or a direction) or ``tuple[tuple[float, float], ...]`` (a list of points).
    """
    info = Param(unit=unit, doc=doc, ge=ge, gt=gt, le=le, lt=lt, eq=eq)
    if isinstance(default, (list, tuple)):
        default = _freeze(default)
        return dataclasses.field(default=default, metadata={_META: info})
    return dataclasses.field(default=default, metadata={_META: info})


def _freeze(value):
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    return value


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of a part class: its name, type (one of the ``_CONVERTERS``), default and ``Param``."""

    name: str
    type: str
    default: Any
    info: Param


def _type_name(hint) -> str:
    if hint is float:
        return "float"
    if hint is int:
        return "int"
    if hint is bool:
        return "bool"
    if hint is str:
        return "str"
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is tuple:
        if args == (float, float):
            return "vector"
        if len(args) == 2 and args[1] is Ellipsis and typing.get_args(args[0]) == (float, float):
            return "points"
        if len(args) == 2 and args[1] is Ellipsis and args[0] is float:
            return "floats"
    raise TypeError(f"unsupported parameter type {hint!r}: float, int, bool, str, tuple[float, float], "
                    "tuple[float, ...] or tuple[tuple[float, float], ...]")


@functools.cache
def parameters(cls) -> tuple[ParamSpec, ...]:
    """The declared parameters of a part class, in declaration order (the C kernel's order)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        info = f.metadata.get(_META)
        if info is None:
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        out.append(ParamSpec(f.name, _type_name(hints[f.name]), default, info))
    return tuple(out)


def _number(qualified: str, value, info: Param, integer: bool) -> float | int:
    if isinstance(value, bool) or isinstance(value, str):
        raise ParameterError(qualified, value, info.accepted("an integer" if integer else "a finite number"))
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(qualified, value, info.accepted("an integer" if integer else "a finite number")) \
            from None
    if not math.isfinite(x) or (integer and x != int(x)):
        raise ParameterError(qualified, value, info.accepted("an integer" if integer else "a finite number"))
    if ((info.gt is not None and not x > info.gt) or (info.ge is not None and not x >= info.ge)
            or (info.lt is not None and not x < info.lt) or (info.le is not None and not x <= info.le)):
        raise ParameterError(qualified, value, info.accepted("an integer" if integer else "a finite number"))
    return int(x) if integer else x


def _convert(qualified: str, spec: ParamSpec, value):
    """``value`` converted to the parameter's type and checked against its range."""
    kind, info = spec.type, spec.info
    if kind == "float":
        return _number(qualified, value, info, False)
    if kind == "int":
        return _number(qualified, value, info, True)
    if kind == "bool":
        if not isinstance(value, bool) and not (hasattr(value, "dtype") and value.dtype == bool):
            raise ParameterError(qualified, value, "true or false")
        return bool(value)
    if kind == "str":
        if not isinstance(value, str):
            raise ParameterError(qualified, value, "a string")
        return value
    if kind == "vector":
        try:
            items = list(value)
        except TypeError:
            items = None
        if items is None or len(items) != 2:
            raise ParameterError(qualified, value, "a pair of finite numbers (x, y)")
        return tuple(_number(qualified, v, Param(), False) for v in items)
    if kind == "floats":
        try:
            items = list(value)
        except TypeError:
            raise ParameterError(qualified, value, "a list of finite numbers") from None
        return tuple(_number(qualified, v, info, False) for v in items)
    # points
    try:
        items = [list(p) for p in value]
    except TypeError:
        raise ParameterError(qualified, value, "a list of points [[x, y], ...]") from None
    if any(len(p) != 2 for p in items):
        raise ParameterError(qualified, value, "a list of points [[x, y], ...]")
    return tuple((_number(qualified, x, Param(), False), _number(qualified, y, Param(), False))
                 for x, y in items)


class Part:
    """Base of every part; see the module docstring. Subclasses are frozen dataclasses.

    Class attributes:
        kind: one of ``KINDS`` (set by the kind's base class).
        name: the registry name.
        c_kernel: name of the C kernel that implements the part, or None.
    """

    kind: ClassVar[str] = ""
    name: ClassVar[str] = ""
    c_kernel: ClassVar[str | None] = None

    def __post_init__(self) -> None:
        for spec in parameters(type(self)):
            value = getattr(self, spec.name)
            object.__setattr__(self, spec.name, _convert(self.qualified(spec.name), spec, value))

    @classmethod
    def qualified(cls, parameter: str) -> str:
        """``kind.parameter``, how errors, flags and TOML keys name a parameter."""
        return f"{cls.kind}.{parameter}"

    def values(self) -> dict[str, Any]:
        """The parameters and their values, in declaration order (tuples as lists)."""
        def plain(v):
            return [plain(x) for x in v] if isinstance(v, tuple) else v
        return {spec.name: plain(getattr(self, spec.name)) for spec in parameters(type(self))}

    def describe(self) -> str:
        """``name(k=v, ...)``."""
        args = ", ".join(f"{k}={v!r}" for k, v in self.values().items())
        return f"{self.name}({args})"


_REGISTRY: dict[str, dict[str, type]] = {kind: {} for kind in KINDS}
_entry_points_loaded = False


def register(cls=None, *, replace: bool = False):
    """Add a part class to the registry (usable as a decorator: ``@register``).

    The class must be a dataclass subclassing the base class of its kind, with a non-empty ``name``.
    Registering the same class again does nothing, and a class of the same module and name (a cell run
    again in a notebook, a module reloaded) replaces it; another class under a taken name raises
    ValueError unless ``replace=True``.
    """
    def add(c):
        if not (isinstance(c, type) and issubclass(c, Part) and dataclasses.is_dataclass(c)):
            raise TypeError(f"{c!r} is not a part: expected a dataclass subclassing a part base class "
                            "(Path, Guidance, HeadingLaw, Gait or JointLaw)")
        if c.kind not in KINDS:
            raise TypeError(f"{c.__name__}.kind = {c.kind!r}; expected one of {', '.join(KINDS)}")
        if not isinstance(c.name, str) or not c.name or not c.name.replace("_", "").replace("-", "").isalnum():
            raise TypeError(f"{c.__name__}.name = {c.name!r}; expected a non-empty name of letters, digits, "
                            "'-' and '_'")
        if not c.__dataclass_params__.frozen:
            raise TypeError(f"{c.__name__} must be a frozen dataclass (@dataclass(frozen=True))")
        parameters(c)  # the parameter types must be supported
        table = _REGISTRY[c.kind]
        old = table.get(c.name)
        redefined = old is not None and (old.__module__, old.__qualname__) == (c.__module__, c.__qualname__)
        if old is not None and old is not c and not replace and not redefined:
            raise ValueError(f"a {c.kind} named {c.name!r} is already registered ({old.__module__}."
                             f"{old.__qualname__}); pass replace=True to replace it")
        table[c.name] = c
        return c

    return add if cls is None else add(cls)


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            ep.load()
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not break the stock parts
            warnings.warn(f"snake-mj plugin {ep.name!r} ({ep.value}) failed to load: {exc}", RuntimeWarning,
                          stacklevel=3)


def _ensure_stock() -> None:
    # the stock parts register themselves when their modules are imported
    from . import cascaded, gait, guidance, heading, joint, los, paths, policy, waypoints  # noqa: F401


def registry_view(kind: str) -> MappingProxyType:
    """A live read-only view of the registered parts of ``kind`` (without loading plugins)."""
    return MappingProxyType(_REGISTRY[kind])


def registered(kind: str) -> MappingProxyType:
    """Name -> class of the registered parts of ``kind`` (a read-only view, in registration order)."""
    if kind not in KINDS:
        raise ParameterError("kind", kind, f"one of {', '.join(KINDS)}")
    _ensure_stock()
    _load_entry_points()
    return MappingProxyType(_REGISTRY[kind])


def lookup(kind: str, name: str) -> type:
    """The registered part class of ``kind`` named ``name``; ParameterError naming the kind otherwise."""
    table = registered(kind)
    cls = table.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ParameterError(kind, name, "one of " + ", ".join(table))
    return cls


def make_part(kind: str, name: str, **values) -> Part:
    """A part by kind and name with some parameters set (the others at their defaults)."""
    cls = lookup(kind, name)
    accepted = {spec.name for spec in parameters(cls)}
    for key, value in values.items():
        if key not in accepted:
            raise ParameterError(f"{kind}.{key}", value, f"a parameter of the {kind} {name!r}: "
                                 + (", ".join(sorted(accepted)) or "it has none"))
    return cls(**values)


def load_plugins(modules: Iterable[str]) -> list[str]:
    """Import each plugin (which registers its parts): a module name (``mypkg.parts``) or the path of a
    Python file (``examples/plugin_heading.py``, relative to the working directory; loaded once per
    file, as the module ``snake_mj_plugin_<stem>``). ParameterError naming the one that fails."""
    loaded = []
    for module in modules:
        try:
            if plugin_is_file(module):
                _load_file(module)
            else:
                importlib.import_module(module)
        except Exception as exc:  # noqa: BLE001 - reported with the module's name
            what = "a Python file that registers parts" if plugin_is_file(module) else \
                "an importable module (or a .py file) that registers parts"
            raise ParameterError("plugin", module, f"{what} ({type(exc).__name__}: {exc})") from None
        loaded.append(module)
    return loaded


def plugin_is_file(plugin: str) -> bool:
    """Whether a plugin is named by a file path (``*.py`` or a path with a separator), not a module."""
    return plugin.endswith(".py") or "/" in plugin or os.sep in plugin


_FILES: dict[str, object] = {}


def _load_file(plugin: str) -> None:
    path = os.path.realpath(plugin)
    if path in _FILES:
        return
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such file: {path}")
    stem = os.path.splitext(os.path.basename(path))[0]
    name = "snake_mj_plugin_" + "".join(c if c.isalnum() else "_" for c in stem)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module   # dataclasses look the module up while the class is made
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    _FILES[path] = module
