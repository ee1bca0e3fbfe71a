"""The native library ``snake_mj/_csnake``: link friction (eqs. 10-16) as a MuJoCo control callback, and
the controller stack in C (``snake_mj.ccontrol``), compiled, with no Python in the loop.

``snake_mj/_cfriction.c`` implements exactly ``snake_mj.friction.LinkFriction.apply`` (viscous and
smooth-sign Coulomb friction written into the link rows of ``xfrc_applied``) as an ``mjcb_control``
callback, which MuJoCo calls at every integrator stage (4 times per RK4 step). It reads its parameters
from the model it is called with (the custom numeric ``snake_friction`` that ``build_spec`` writes, see
``snake_mj.model``), so several snake models in one process, or in several threads, each get their own
friction; models without that numeric get no force. MuJoCo's control callback is process-global, so the
callback acts only on the data that opted in (``data.userdata``, entry ``snake_mj.model.FRICTION_USERDATA``;
``native_friction(data)`` does it): a run of another friction mode in another thread, or a model being
compiled meanwhile, gets nothing from it.

Usage::

    from snake_mj import native
    if native.available():
        with native.native_friction(data):
            for _ in range(steps):
                mujoco.mj_step(model, data)
    else:
        print(native.why_unavailable())

The library is compiled when the package is installed (``pip install .``; setup.py, optional: without a C
compiler the install still succeeds and this module reports why it is unavailable). From a source tree,
build it in place with ``python setup.py build_ext --inplace`` (or ``pip install -e .``). When the source
tree shadows an installed snake-mj (e.g. tests run from the repository root), the installed copy of the
library is used. A library is refused unless it was compiled against the MuJoCo headers of the version
running now (struct layouts change between releases) and, where its sources (``_csnake.h``, ``_cgen.h``,
``_cfriction.c``, ``_cparts.c``, ``_ccontrol.c``) are beside this file, from those very sources, and
unless its generated layouts (``_cgen.h``) are those ``snake_mj.signals`` declares now.

The controller (``snake_mj/_ccontrol.c``, used through ``snake_mj.ccontrol``) calls three MuJoCo
functions: ``mj_fwdPosition``, ``mj_fwdVelocity`` and ``mj_fullM`` (it maps forces to joint space with
MuJoCo's point Jacobian from ``cdof``, as ``mj_applyFT`` does). The library does not
link against libmujoco; on loading, this module opens the libmujoco of the installed ``mujoco`` package
(the copy the bindings use: opening it again returns the same one) and hands those functions over as
pointers. Binding them also registers the controller's in-step evaluation as the friction callback's
stage hook: the friction code calls it after writing the friction, and it evaluates a controller only
where the simulation loop armed one (``snake_mj.ccontrol.CController.in_step``); unarmed, that is one
comparison per stage.

The Python per-stage friction (``snake_mj.friction.stage_friction``) goes through the same callback when
this library is available (the data opts into the Python friction instead), so native and Python runs may
share a process and its threads.

The environment variable ``SNAKE_MJ_NATIVE=0`` switches the library off (``available()`` is then False
and ``why_unavailable()`` says so): everything runs in Python, as in an install without a C compiler.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import importlib.machinery
import importlib.metadata
import os
import weakref
from pathlib import Path

import mujoco

from snake_mj import friction as _friction
from snake_mj.model import FRICTION_NUMERIC, FRICTION_NUMERIC_FORMAT, FRICTION_USERDATA, USERDATA, link_name

__all__ = ["ENVIRONMENT_SWITCH", "NativeUnavailable", "available", "disabled_by_environment",
           "why_unavailable", "library_path", "check_model", "friction_mode", "native_friction", "is_active",
           "writer"]

_STEM = "_csnake"
_HERE = Path(__file__).resolve().parent
#: the library's sources in the order setup.py hashes them
_SOURCES = [_HERE / "_csnake.h", _HERE / "_cgen.h", _HERE / "_cfriction.c", _HERE / "_cparts.c",
            _HERE / "_ccontrol.c"]
_BUILD_HINT = ("build it with `pip install .` (or `pip install -e .`), or in place in the source tree "
               "with `python setup.py build_ext --inplace` (needs a C compiler)")

# status codes of snake_friction_check (see _cfriction.c)
_STATUS = {
    1: f"it has no custom numeric {FRICTION_NUMERIC!r} (built by something other than "
       "snake_mj.model.build_spec, or with friction_actuators=True whose velocity actuators already model "
       "the friction)",
    2: f"its {FRICTION_NUMERIC!r} numeric has the wrong size",
    3: f"its {FRICTION_NUMERIC!r} numeric has an unknown format (expected {FRICTION_NUMERIC_FORMAT})",
    4: f"its {FRICTION_NUMERIC!r} numeric names link bodies outside the model",
    5: f"its {FRICTION_NUMERIC!r} numeric has a negative or non-finite coefficient, or v_s <= 0",
}


class NativeUnavailable(RuntimeError):
    """The native friction library cannot be used; the message says why and how to fix it."""


def _candidates() -> list[Path]:
    """Where the library may be: beside this file, then in the installed snake-mj distribution."""
    names = [f"{_STEM}{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES]
    found = [_HERE / n for n in names]
    # every snake-mj distribution on the path: a source tree holding a build's snake_mj.egg-info
    # comes first on sys.path when tests run from it, and lists no compiled file
    for dist in importlib.metadata.distributions(name="snake-mj"):
        for f in dist.files or ():
            if f.parent.name == "snake_mj" and f.name in names:
                path = Path(dist.locate_file(f)).resolve()
                if path not in found:
                    found.append(path)
    return found


def _load_library(path: Path, runtime_version: int | None = None) -> ctypes.CDLL:
    """Load and check the library at ``path``; NativeUnavailable if it must not be used."""
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeUnavailable(f"cannot load {path}: {exc}; {_BUILD_HINT}") from None
    for name, restype, argtypes in (("snake_friction_mj_version", ctypes.c_int, []),
                                    ("snake_friction_format", ctypes.c_int, []),
                                    ("snake_friction_size", ctypes.c_int, []),
                                    ("snake_friction_source_hash", ctypes.c_char_p, []),
                                    ("snake_friction_check", ctypes.c_int, [ctypes.c_void_p]),
                                    ("snake_friction_cb", None, [ctypes.c_void_p, ctypes.c_void_p]),
                                    ("snake_friction_write", None, [ctypes.c_void_p, ctypes.c_void_p]),
                                    ("snake_set_python_friction", None, [ctypes.c_void_p]),
                                    ("snake_userdata_size", ctypes.c_int, []),
                                    ("snake_userdata_friction", ctypes.c_int, []),
                                    ("snake_friction_mode", ctypes.c_double, [ctypes.c_int])):
        _declare(lib, path, name, restype, argtypes, "not a snake-mj library, or an old one")
    built = lib.snake_friction_mj_version()
    running = mujoco.mj_version() if runtime_version is None else runtime_version
    if built != running:
        raise NativeUnavailable(
            f"{path} was compiled against the headers of MuJoCo {_version_string(built)} ({built}) but "
            f"MuJoCo {_version_string(running)} ({running}) is running; the struct layouts may differ, so "
            f"it is refused. Reinstall snake-mj against this MuJoCo (`pip install --force-reinstall "
            f"--no-deps --no-build-isolation .` with this mujoco installed), or {_BUILD_HINT}")
    if lib.snake_userdata_size() != USERDATA or lib.snake_userdata_friction() != FRICTION_USERDATA:
        raise NativeUnavailable(f"{path} lays out {lib.snake_userdata_size()} userdata entries (friction at "
                                f"{lib.snake_userdata_friction()}), snake_mj.model {USERDATA} (friction at "
                                f"{FRICTION_USERDATA}); {_BUILD_HINT}")
    if lib.snake_friction_format() != FRICTION_NUMERIC_FORMAT:
        raise NativeUnavailable(f"{path} reads the {FRICTION_NUMERIC!r} numeric in format "
                                f"{lib.snake_friction_format()}, snake_mj.model writes format "
                                f"{FRICTION_NUMERIC_FORMAT}; {_BUILD_HINT}")
    if any(source.is_file() for source in _SOURCES):
        digest = hashlib.sha256()
        for source in _SOURCES:
            digest.update(source.read_bytes() if source.is_file() else b"")
        have = (lib.snake_friction_source_hash() or b"").decode()
        if have != digest.hexdigest():
            raise NativeUnavailable(f"{path} was not built from {', '.join(map(str, _SOURCES))} as they "
                                    f"are now (stale build); re{_BUILD_HINT}")
    _bind_controller(lib, path)
    return lib


def _libmujoco() -> ctypes.CDLL:
    """The MuJoCo shared library the Python bindings use (loading it again returns the same copy)."""
    folder = Path(mujoco.__file__).resolve().parent
    names = sorted(p for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")
                   for p in folder.glob(pattern))
    for candidate in names:
        try:
            lib = ctypes.CDLL(str(candidate))
        except OSError:
            continue
        lib.mj_version.restype = ctypes.c_int
        if lib.mj_version() == mujoco.mj_version():
            return lib
    raise NativeUnavailable(f"the MuJoCo shared library of the bindings was not found in {folder} (looked "
                            "for libmujoco.so*, libmujoco*.dylib, mujoco.dll with the running version)")


def _bind_controller(lib: ctypes.CDLL, path: Path) -> None:
    """Declare the controller's functions and hand it the MuJoCo functions it calls."""
    p = ctypes.c_void_p
    for name, restype, argtypes in (
            ("snake_control", ctypes.c_int, [p, ctypes.c_double]),
            ("snake_control_bind", ctypes.c_int, [p] * 3),
            ("snake_control_userdata", ctypes.c_int, []),
            ("snake_control_userdata_magic", ctypes.c_double, []),
            ("snake_control_check", ctypes.c_int, [p, p, ctypes.c_longlong]),
            ("snake_control_reset", None, [p, p]),
            ("snake_control_attach", ctypes.c_int, [ctypes.c_int, p]),
            ("snake_control_max_slots", ctypes.c_int, []),
            ("snake_control_format", ctypes.c_int, []),
            ("snake_control_header", ctypes.c_int, []),
            ("snake_control_work_size", ctypes.c_longlong, [ctypes.c_int, ctypes.c_int]),
            ("snake_control_record_size", ctypes.c_longlong, [ctypes.c_int]),
            ("snake_kernel_id", ctypes.c_int, [ctypes.c_char_p, ctypes.c_char_p]),
            ("snake_kernel_memory", ctypes.c_int, [ctypes.c_int, ctypes.c_int, p, ctypes.c_int]),
            ("snake_path_eval", ctypes.c_int, [ctypes.c_int, p, ctypes.c_int, ctypes.c_int, p, p]),
            ("snake_layouts_hash", ctypes.c_char_p, []),
            ("snake_set_stage_hook", None, [p])):
        _declare(lib, path, name, restype, argtypes, "an old build without the native controller")
    from snake_mj import signals

    if (lib.snake_layouts_hash() or b"").decode() != signals.layouts_hash():
        raise NativeUnavailable(f"{path} was built with other signal layouts than snake_mj/signals.py "
                                f"declares now (stale build); re{_BUILD_HINT}")
    from snake_mj.model import CONTROL_USERDATA

    if lib.snake_control_userdata() != CONTROL_USERDATA:
        raise NativeUnavailable(f"{path} arms the controller with {lib.snake_control_userdata()} userdata "
                                f"entries, snake_mj.model reserves {CONTROL_USERDATA}; {_BUILD_HINT}")
    mj = _libmujoco()
    pointers = [ctypes.cast(getattr(mj, name), ctypes.c_void_p)
                for name in ("mj_fwdPosition", "mj_fwdVelocity", "mj_fullM")]
    if lib.snake_control_bind(*pointers) != 0:
        raise NativeUnavailable(f"{path}: binding the MuJoCo functions failed")


def _declare(lib: ctypes.CDLL, path: Path, name: str, restype, argtypes, why_missing: str) -> None:
    """Give ``lib.name`` its ctypes signature; NativeUnavailable if the library lacks it."""
    try:
        fn = getattr(lib, name)
    except AttributeError:
        raise NativeUnavailable(f"{path} lacks {name}(): {why_missing}; {_BUILD_HINT}") from None
    fn.restype, fn.argtypes = restype, argtypes


def _version_string(v: int) -> str:
    return f"{v // 1000000}.{v // 1000 % 1000}.{v % 1000}"


#: the environment variable that can switch the library off (see ``disabled_by_environment``)
ENVIRONMENT_SWITCH = "SNAKE_MJ_NATIVE"


def disabled_by_environment() -> str:
    """Why the environment switches the library off, or "".

    ``SNAKE_MJ_NATIVE=0`` makes ``available()`` False, so that everything runs in Python as in an
    install without a C compiler (the test suite is run this way too). Unset, empty or ``1``: the
    library is used if it loads. Any other value also switches it off, and the reason says so.
    """
    value = os.environ.get(ENVIRONMENT_SWITCH, "")
    if value in ("", "1"):
        return ""
    if value == "0":
        return (f"the native library is switched off by the environment ({ENVIRONMENT_SWITCH}=0); "
                f"unset {ENVIRONMENT_SWITCH} (or set it to 1) to use it")
    return (f"the native library is switched off: {ENVIRONMENT_SWITCH}={value!r} is not one of the accepted "
            f"values, 0 (off) or 1 / unset (use it if it loads)")


@functools.cache
def _load() -> tuple[ctypes.CDLL | None, Path | None, str]:
    """(library, its path, "") or (None, None, why not). Computed once per process."""
    off = disabled_by_environment()
    if off:
        return None, None, off
    reasons = []
    seen = set()
    for path in _candidates():
        if path in seen or not path.is_file():
            continue
        seen.add(path)
        try:
            return _load_library(path), path, ""
        except NativeUnavailable as exc:
            reasons.append(str(exc))
    if reasons:
        return None, None, "; ".join(reasons)
    name = f"{_STEM}{importlib.machinery.EXTENSION_SUFFIXES[0]}"
    return None, None, (f"the native friction library ({name}) is not in {_HERE} nor in an installed "
                        f"snake-mj: {_BUILD_HINT}. An install that could not build it says why in a "
                        "'WARNING (snake-mj)' line (shown by pip install -v)")


def available() -> bool:
    """True if the native friction callback can be used in this process."""
    return _load()[0] is not None


def why_unavailable() -> str:
    """Why ``available()`` is False, and how to fix it ("" when it is available)."""
    return _load()[2]


def library_path() -> Path | None:
    """The library in use (None when unavailable)."""
    return _load()[1]


def _library() -> ctypes.CDLL:
    lib, _, why = _load()
    if lib is None:
        raise NativeUnavailable(why)
    return lib


def check_model(model: mujoco.MjModel) -> None:
    """ValueError unless the callback will apply friction to ``model`` and to the right bodies.

    The C side only checks that the numeric is well formed; this also checks by name that bodies
    first .. first + N - 1 are link_N, ..., link_1 (the invariant of ``snake_mj.model.build_spec``).
    (The callback also needs the model's userdata, by which a data opts in; ``native_friction`` checks
    that.)
    """
    status = _library().snake_friction_check(ctypes.c_void_p(model._address))
    if status != 0:
        raise ValueError(f"the native friction would not act on this model: "
                         f"{_STATUS.get(status, f'status {status}')}")
    data = model.numeric(FRICTION_NUMERIC).data
    n, first = int(data[1]), int(data[2])
    if _names_checked.get(model) == (n, first):   # a compiled model's body names do not change
        return
    names = [model.body(first + k).name for k in range(n)]
    expected = [link_name(n - k) for k in range(n)]
    if names != expected:
        raise ValueError(f"the {FRICTION_NUMERIC!r} numeric says bodies {first}..{first + n - 1} are the "
                         f"links {expected}, but they are {names}")
    _names_checked[model] = (n, first)


#: model -> (N, first body) whose link names check_model has checked
_names_checked: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def writer(model: mujoco.MjModel):
    """A function ``write(data)`` that writes the friction at ``data``'s current stage into its
    ``xfrc_applied`` by one direct call of the C friction (what the callback does at every stage of an
    opted-in data); None when the library is unavailable or would not act on ``model``."""
    if not available():
        return None
    try:
        check_model(model)
    except ValueError:
        return None
    fn = _library().snake_friction_write
    m_address = model._address

    def write(data: mujoco.MjData) -> None:
        fn(m_address, data._address)

    return write


_users = 0  # contexts that need the callback installed (guarded by snake_mj.friction._registry_lock)


def _callback():
    return _library().snake_friction_cb


def _is_ours(cb) -> bool:
    if cb is None or not isinstance(cb, ctypes._CFuncPtr):
        return False
    ours = _callback()
    return cb is ours or ctypes.cast(cb, ctypes.c_void_p).value == ctypes.cast(ours, ctypes.c_void_p).value


def is_active() -> bool:
    """True while the native friction callback is installed as MuJoCo's control callback."""
    return available() and _is_ours(mujoco.get_mjcb_control())


def friction_mode(python: bool = False) -> float:
    """The value of ``userdata[FRICTION_USERDATA]`` that opts a data into the C friction (or, with
    ``python``, into the Python friction registered by ``snake_mj.friction``)."""
    return _library().snake_friction_mode(1 if python else 0)


def _install() -> None:
    """Count one more user of the callback, installing it if needed; RuntimeError if another control
    callback is installed. Call with ``snake_mj.friction._registry_lock`` held."""
    global _users
    current = mujoco.get_mjcb_control()
    if current is not None and not _is_ours(current):
        what = ("the Python per-stage friction (snake_mj.friction.stage_friction)"
                if current is getattr(_friction, "_dispatch", object()) else repr(current))
        raise RuntimeError(f"another mjcb_control callback is installed ({what}); the native friction "
                           "needs it")
    if current is None:
        mujoco.set_mjcb_control(_callback())
    _users += 1


def _uninstall() -> None:
    """Count one user less, removing the callback after the last. With the same lock held."""
    global _users
    _users -= 1
    if _users == 0 and _is_ours(mujoco.get_mjcb_control()):
        mujoco.set_mjcb_control(None)


def _targets(targets) -> list:
    """The userdata rows to opt in: (array, index) per target; ValueError or TypeError for bad ones."""
    rows, datas = [], 0
    for target in targets:
        if isinstance(target, mujoco.MjData):
            check_model(target.model)
            if target.model.nuserdata < USERDATA:
                raise ValueError(f"the native friction would not act on this data: its model has "
                                 f"{target.model.nuserdata} userdata entries, the opt-in needs {USERDATA} "
                                 "(snake_mj.model.build_spec)")
            rows.append(target.userdata)
            datas += 1
        elif isinstance(target, mujoco.MjModel):
            check_model(target)
        elif hasattr(target, "shape") and getattr(target, "ndim", 0) >= 1:  # a batch's userdata (B, n)
            if target.shape[-1] < USERDATA:
                raise ValueError(f"userdata with {target.shape[-1]} entries; the opt-in needs {USERDATA}")
            rows.append(target)
            datas += 1
        else:
            raise TypeError(f"native_friction takes MjData, MjModel or a userdata array, got "
                            f"{type(target).__name__}")
    if not datas:
        raise TypeError("native_friction needs the MjData (or a batch's userdata array) to act on: the "
                        "friction acts only on data that opted in, e.g. native_friction(data)")
    return rows


@contextlib.contextmanager
def native_friction(*targets):
    """Within this context, MuJoCo applies the native friction at every integrator stage of each given
    data.

    Args:
        targets: ``MjData`` (each gets the friction of its own model, which must be a snake model of
            ``snake_mj.model.build_spec``), userdata arrays of a ``mujoco.batch`` (``(B, nuserdata)``,
            every row opts in), and optionally ``MjModel`` (only checked with ``check_model``). At least
            one data or userdata array.

    The callback is process-global, but it acts only on the data opted in here (``userdata`` entry
    ``snake_mj.model.FRICTION_USERDATA``, restored on exit), with that data's model's parameters: runs
    of other friction modes in other threads are not touched. ``mj_resetData`` zeroes the userdata and
    with it the opt-in: reset before entering the context. Contexts may be nested or held by several
    threads at once; the callback is removed when the last one exits.

    Raises:
        NativeUnavailable: the library cannot be used (``why_unavailable()`` says why).
        ValueError: a given model would not get the friction (see ``check_model``).
        TypeError: no data given (a model alone: the friction would act on nothing).
        RuntimeError: another (not snake_mj) control callback is installed.
    """
    _callback()
    rows = _targets(targets)
    on = friction_mode()
    saved = [row[..., FRICTION_USERDATA].copy() for row in rows]
    # the same lock as stage_friction, so that checking and installing are atomic against it too
    with _friction._registry_lock:
        _install()
        for row in rows:
            row[..., FRICTION_USERDATA] = on
    try:
        yield
    finally:
        with _friction._registry_lock:
            for row, old in zip(rows, saved):
                row[..., FRICTION_USERDATA] = old
            _uninstall()
