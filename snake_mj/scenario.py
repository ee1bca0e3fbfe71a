"""Scenarios: every number of a run in one frozen dataclass, defaulting to the paper's Sec. 8.

``Scenario()`` is the paper's scenario: N = 4, m = 0.1 kg, l = 0.14 m, J = 0.0016 kg m^2, c_t = 1,
c_n = 20, the serpenoid gait alpha = pi/6, omega = 2 pi/5, delta = 2 pi/9, joint gains k_p = 500,
k_d = 200, the slope path kappa_1 = -1, kappa_2 = 2, an initial CM error (p~_x, p~_y)(0) = (3, 2) m from
p_d(0), control at 1 kHz. The snake starts straight and at rest with heading 0 (the paper does not state
its initial shape).

A scenario nests the controller's five parts (``controllers.parts``): ``path``, ``guidance``,
``heading``, ``gait`` and ``joint`` (the joint law: ``"pfl"``, the paper's (29) with PFL (21), whose
gains are the top-level ``k_p``, ``k_d``; or ``"pd"``, a compliant servo with its own gains), each a
registered part with its parameters. The default heading law is ``"pd"``
(``SaturatedHeadingPD``), because the paper's law as written stops at its first singularity (see the
README); ``heading = "paper"`` selects it. Any registered part, a plugin's included, is selected the same
way, by name, with its parameters.

Keys (of ``from_dict``, a TOML file, ``replace``, the keywords of ``Scenario(...)``):

* the top-level fields below (robot, the plant's disturbances, joint law, initial condition, simulation);
  the disturbances (``incline`` and ``incline_direction`` in degrees, ``friction_mismatch``,
  ``torque_limit``) change the plant only: ``params()`` is the plant, ``controller_params()`` the
  controller's model of it (the nominal robot on flat ground);
* a part by name: ``heading = "paper"``, or a table ``[heading] law = "paper"`` (``[joint] law = "pd"``;
  ``name`` works too, and
  is what paths and gaits use: ``[path] name = "circle"``) with its parameters beside it;
* a part's parameter as a dotted key: ``"heading.k_p" = 0.8`` (the parameters of the selected part; a
  new selection starts from the new part's defaults);
* the earlier flat names, which keep working: ``heading_law``, ``gamma_law``, ``kappa_1``, ``kappa_2``,
  ``lookahead``, ``gamma_rate``, ``alpha``, ``omega``, ``delta``, ``pd_k_p``, ``pd_k_d``, ``phi0_max``,
  ``k_theta_p``, ``k_theta_d``, ``epsilon``, ``filter_omega_n``, ``filter_zeta``, ``phi0_bound``,
  ``sum_beta_min``, ``regularize``. Each names a parameter of one stock part (``ALIASES``); given for
  another selected part it is ignored with a warning. Read as attributes they give the value of the
  part they belong to: the selected one's if it is that part, else that part's default;
* ``plugins = ["module", "file.py", ...]``: modules or Python files to import first (they register parts);
  in a TOML file, a file's path is relative to the TOML file.
* ``obstacles``: the pegs, fields, walls and channels of ``snake_mj.obstacles`` (none by default), as a
  table (TOML ``[obstacles] pegs = [[x, y, r], ...]``, ``walls = [[x0, y0, x1, y1, thickness], ...]``,
  ``[[obstacles.lattices]] kind = "hex"  spacing = 0.25 ...``, ``[obstacles.contact] mu = 0.3``), an
  ``Obstacles``, or dotted keys (``"obstacles.pegs"``, ``"obstacles.contact.mu"``; the CLI's
  ``--obstacles.pegs`` ...) that change one entry of the table the earlier layers built. A layout that
  overlaps the initial body is refused. ``to_dict`` has the key only when there are obstacles.

Several sources (defaults, a config file, command-line flags) are merged first and validated once
(``Scenario.from_layers``); an error names the source of the value it is about.
"""

from __future__ import annotations

import math
import os
import tomllib
import warnings
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import Any

import numpy as np

from snake_mj.controllers.gait import Gait, JointGains, Serpenoid
from snake_mj.controllers.guidance import Guidance, Lookahead
from snake_mj.controllers.heading import HeadingLaw, SaturatedHeadingPD
from snake_mj.controllers.joint import JointLaw, PFLJointLaw
from snake_mj.controllers.parts import (KINDS, Part, load_plugins, lookup, make_part, parameters,
                                       plugin_is_file)
from snake_mj.controllers.path_following import PathFollowingController
from snake_mj.controllers.paths import Path, Slope
from snake_mj import limits
from snake_mj.obstacles import Obstacles, check_start
from snake_mj.params import ParameterError, SnakeParams, check_finite, check_positive
from snake_mj.sim import FRICTION_MODES, check_period
from snake_mj.state import SnakeState

__all__ = ["ALIASES", "INTEGRATORS", "Layer", "PART_FIELDS", "Scenario"]

INTEGRATORS = ("rk4", "euler", "implicit", "implicitfast")
#: the initial body shapes (``Scenario.initial_shape``)
INITIAL_SHAPES = ("straight", "gait")
#: the fields that hold parts, and the base class of each
PART_FIELDS = {"path": Path, "guidance": Guidance, "heading": HeadingLaw, "gait": Gait, "joint": JointLaw}
#: the keys that select a part inside its table
_SELECTORS = ("law", "name")

#: earlier flat key -> (kind, parameter or None for the selection, the part it belongs to)
ALIASES: dict[str, tuple[str, str | None, str | None]] = {
    "heading_law": ("heading", None, None),
    "joint_law": ("joint", None, None),
    "gamma_law": ("guidance", None, None),
    "kappa_1": ("path", "kappa_1", "slope"),
    "kappa_2": ("path", "kappa_2", "slope"),
    "lookahead": ("guidance", "distance", "lookahead"),
    "gamma_rate": ("guidance", "rate", "rate"),
    "alpha": ("gait", "alpha", "serpenoid"),
    "omega": ("gait", "omega", "serpenoid"),
    "delta": ("gait", "delta", "serpenoid"),
    "pd_k_p": ("heading", "k_p", "pd"),
    "pd_k_d": ("heading", "k_d", "pd"),
    "phi0_max": ("heading", "phi0_max", "pd"),
    "k_theta_p": ("heading", "k_theta_p", "paper"),
    "k_theta_d": ("heading", "k_theta_d", "paper"),
    "epsilon": ("heading", "epsilon", "paper"),
    "filter_omega_n": ("heading", "omega_n", "paper"),
    "filter_zeta": ("heading", "zeta", "paper"),
    "phi0_bound": ("heading", "phi0_bound", "paper"),
    "sum_beta_min": ("heading", "sum_beta_min", "paper"),
    "regularize": ("heading", "regularize", "paper"),
}


@dataclass(frozen=True)
class Layer:
    """One source of scenario values: ``values`` (a mapping as in a TOML file) and where they came from,
    ``origin(key) -> str`` (e.g. "flag --c-n", "config run.toml key c_n")."""

    values: dict
    origin: Any = None

    def where(self, key: str) -> str:
        return self.origin(key) if self.origin is not None else f"key {key}"


@dataclass(frozen=True, init=False)
class Scenario:
    """A complete run. Units: SI (m, kg, s, rad). See the module docstring for the keys."""

    # the controller's parts (Secs. 5-7)
    path: Path = field(default_factory=Slope)
    guidance: Guidance = field(default_factory=Lookahead)
    heading: HeadingLaw = field(default_factory=SaturatedHeadingPD)
    gait: Gait = field(default_factory=Serpenoid)
    joint: JointLaw = field(default_factory=PFLJointLaw)   # the joint law: "pfl" (eqs. 29, 21) or "pd"
    # initial condition (Sec. 8)
    initial_error_x: float = 3.0     # p~_x(0) = p_xd(0) - p_x(0) [m]
    initial_error_y: float = 2.0     # p~_y(0) [m]
    initial_heading: float = 0.0     # theta_bar(0) [rad]
    initial_shape: str = "straight"  # "straight" (at rest) or "gait": q(0) = S(0), q'(0) = S'(0) (eq. 28)
    # robot (Sec. 2, 8)
    n_links: int = 4
    link_mass: float = 0.1           # [kg]
    link_half_length: float = 0.14   # [m]
    link_inertia: float = 0.0016     # [kg m^2]
    c_t: float = 1.0                 # [N s / m]
    c_n: float = 20.0                # [N s / m]
    mu_t: float = 0.0                # [-]
    mu_n: float = 0.0                # [-]
    # disturbances of the plant (not in the paper); the controller's model stays the nominal robot above
    incline: float = 0.0             # ground incline [deg], in [0, 90)
    incline_direction: float = 0.0   # downhill direction, from +x counter-clockwise [deg]
    friction_mismatch: float = 0.0   # the plant's c_t, c_n are (1 + this) times the model's [-], > -1
    torque_limit: float = 0.0        # |tau_i| <= this at the plant's joints [N m]; 0: no limit
    # joint law (eq. 29)
    k_p: float = 500.0               # [1 / s^2]
    k_d: float = 200.0               # [1 / s]
    # simulation
    duration: float = 200.0          # [s]
    timestep: float = 1e-3           # physics timestep [s]
    control_period: float = 1e-3     # controller period [s] (1 kHz)
    integrator: str = "rk4"
    friction: str = "auto"           # "auto", "native", "stage", "held", "actuators" (snake_mj.sim)
    plugins: tuple = ()              # modules imported first (they register parts)
    # the plant's surroundings (not in the paper): pegs, walls (snake_mj.obstacles); none by default
    obstacles: Obstacles = field(default_factory=Obstacles)

    def __init__(self, **values):
        """Keywords: the fields, a part by name (``heading="paper"``) or dotted parameters
        (``**{"heading.k_p": 0.8}``), and the earlier flat names (see the module docstring)."""
        self._fill([Layer(values, lambda key: f"argument {key}")])

    def _fill(self, layers: list[Layer]) -> None:
        resolved = _resolve(layers)
        for f in fields(self):
            object.__setattr__(self, f.name, resolved[f.name])
        try:
            self.__post_init__()
        except ParameterError as exc:
            raise _located(exc, resolved["_origins"]) from None
        if self.c_t >= self.c_n and self.mu_t >= self.mu_n:
            origins = resolved["_origins"]
            where = ", ".join(f"{k} from {origins.get(k, 'the default')}" for k in ("c_t", "c_n"))
            warnings.warn(f"c_t = {self.c_t:g} >= c_n = {self.c_n:g} ({where}), and mu_t >= mu_n: the ground "
                          "does not resist sideways motion more than motion along the links, so the snake "
                          "cannot propel itself forward (eqs. 10-13)", UserWarning, stacklevel=4)

    def __post_init__(self) -> None:
        choices = {"friction": FRICTION_MODES, "integrator": INTEGRATORS, "initial_shape": INITIAL_SHAPES}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ParameterError(name, getattr(self, name), f"one of {', '.join(allowed)}")
        for name in ("duration", "timestep", "control_period"):
            check_positive(name, getattr(self, name))
        for name in ("initial_error_x", "initial_error_y", "initial_heading", "incline_direction"):
            check_finite(name, getattr(self, name))
        if not 0.0 <= self.incline < 90.0:
            raise ParameterError("incline", self.incline, "an angle in [0, 90) [deg]")
        if not (math.isfinite(self.friction_mismatch) and self.friction_mismatch > -1.0):
            raise ParameterError("friction_mismatch", self.friction_mismatch, "a finite number > -1")
        if not (math.isfinite(self.torque_limit) and self.torque_limit >= 0.0):
            raise ParameterError("torque_limit", self.torque_limit, "a finite number >= 0 [N m] (0: no limit)")
        limits.check_timestep(self.timestep)
        limits.check_control_period(self.control_period)
        for name, of, other in (("control_period", "timestep", "timestep"),
                                ("duration", "control period", "control_period")):
            try:
                check_period(getattr(self, name), getattr(self, other), name, of)
            except ParameterError as exc:
                raise ParameterError(exc.name, exc.value, exc.accepted, related=(other,)) from None
        limits.check_steps(self.duration, self.timestep)
        if self.friction == "actuators" and (self.mu_t > 0.0 or self.mu_n > 0.0):
            # velocity actuators are viscous only (snake_mj.sim): refused here, not when the run starts
            raise ParameterError("friction", self.friction, "'auto', 'native', 'stage' or 'held' when Coulomb "
                                 "friction is on (the actuators are viscous only)", related=("mu_t", "mu_n"))
        self.params()  # validates the robot
        self.joint_gains()
        if self.obstacles:
            check_start(self.params(), self.initial_state(), self.obstacles)

    # -- construction --------------------------------------------------------------------------------
    def params(self) -> SnakeParams:
        """The plant: the robot with the disturbances (incline, friction mismatch, torque limit)."""
        f = 1.0 + self.friction_mismatch
        return SnakeParams(n_links=self.n_links, link_mass=self.link_mass,
                           link_half_length=self.link_half_length, link_inertia=self.link_inertia,
                           c_t=self.c_t * f if self.friction_mismatch else self.c_t,
                           c_n=self.c_n * f if self.friction_mismatch else self.c_n, mu_t=self.mu_t,
                           mu_n=self.mu_n, incline=math.radians(self.incline),
                           incline_direction=math.radians(self.incline_direction),
                           torque_limit=self.torque_limit)

    def controller_params(self) -> SnakeParams:
        """The controller's model of the robot: the nominal robot, on flat ground, without the plant's
        disturbances (its PFL and its laws' model constants use this, ``PathFollowingController(robot=)``)."""
        return SnakeParams(n_links=self.n_links, link_mass=self.link_mass,
                           link_half_length=self.link_half_length, link_inertia=self.link_inertia,
                           c_t=self.c_t, c_n=self.c_n, mu_t=self.mu_t, mu_n=self.mu_n)

    def make_path(self) -> Path:
        return self.path

    def joint_gains(self) -> JointGains:
        return JointGains(k_p=self.k_p, k_d=self.k_d)

    def make_heading_law(self) -> HeadingLaw:
        return self.heading

    def parts(self) -> dict[str, Part]:
        return {kind: getattr(self, kind) for kind in KINDS}

    def make_controller(self) -> PathFollowingController:
        """The controller, with the nominal model ``controller_params()`` where the plant differs from it."""
        nominal = self.controller_params()
        return PathFollowingController(self.path, self.heading, gait=self.gait, joint_gains=self.joint_gains(),
                                       guidance=self.guidance, joint_law=self.joint,
                                       robot=nominal if nominal != self.params() else None)

    def path_polyline(self, n: int = 2000) -> np.ndarray:
        """(n, 2) points of the path covering the start and what the snake can reach in ``duration``
        (about 0.2 m/s), for drawing (the recording's path, figures)."""
        from snake_mj.saving import path_polyline

        path = self.path
        return path_polyline(path, np.asarray(path.point(0.0)) - [self.initial_error_x, self.initial_error_y],
                             self.duration, n)

    def initial_state(self) -> SnakeState:
        """p(0) = p_d(0) - (p~_x(0), p~_y(0)), heading ``initial_heading``; straight and at rest, or with
        ``initial_shape = "gait"`` in the gait's shape and moving with it: q(0) = S(0), q'(0) = S'(0)
        (eq. 28 without the offset; the CM and the heading at rest)."""
        start = np.asarray(self.path.point(0.0), float)
        cm = start - np.array([self.initial_error_x, self.initial_error_y])
        if self.initial_shape == "gait":
            S, S_dot, _ = self.gait(0.0, self.n_links - 1)
            return SnakeState(cm=cm, heading=self.initial_heading, joint_angles=np.asarray(S, float),
                              joint_rates=np.asarray(S_dot, float))
        return SnakeState.straight(self.n_links, cm=cm, heading=self.initial_heading)

    def simulation(self, **kwargs):
        """A ``snake_mj.Simulation`` of this scenario at its start: its robot, controller, timestep, control
        period, integrator, friction and ``initial_state()``. kwargs go to ``Simulation`` (e.g.
        ``controller_backend``, ``sample_every``, ``recorder``, ``initial``); the scenario's own settings
        are changed on the scenario (``replace``), not here (TypeError)."""
        from snake_mj.sim import Simulation

        own = sorted(set(kwargs) & {"timestep", "control_period", "integrator", "friction"})
        if own:
            raise TypeError(f"simulation(): {', '.join(own)} belong to the scenario; use "
                            f"scenario.replace({own[0]}=...).simulation()")
        opts = dict(timestep=self.timestep, control_period=self.control_period, integrator=self.integrator,
                    friction=self.friction, initial=self.initial_state())
        opts.update(kwargs)
        return Simulation(self.params(), self.make_controller(), **opts)

    def simulate(self, save=None, **kwargs):
        """Run this scenario (kwargs go to ``snake_mj.simulate``, e.g. recorder, progress, sample_every).
        ``save``: a path; the run is also written there as a ``.rrd`` recording, as the command line writes
        it (``snake_mj.recording.Recorder.for_scenario``: the scenario's parameters, the log, the status;
        ``snake_mj.saving``), replacing a file there; not together with ``recorder``."""
        from snake_mj.sim import simulate

        if save is not None:
            if kwargs.get("recorder") is not None:
                raise TypeError("Scenario.simulate: give save= or recorder=, not both")
            from pathlib import PurePath

            from snake_mj.recording import Recorder
            from snake_mj.saving import recorded_run

            rec = Recorder.for_scenario(self, save=save, geometry_every=4, recording_name=PurePath(save).stem)
            return recorded_run(rec, lambda r: self.simulate(**kwargs, recorder=r))

        return simulate(self.params(), self.make_controller(), self.duration, self.initial_state(),
                        self.timestep, control_period=self.control_period,
                        integrator=self.integrator, friction=self.friction,
                        obstacles=self.obstacles if self.obstacles else None, **kwargs)

    # -- I/O -------------------------------------------------------------------------------------------
    def replace(self, **changes) -> Scenario:
        """A copy with some keys changed (any key of the module docstring)."""
        return self.from_dict(changes, base=self)

    def to_dict(self) -> dict:
        """Plain values, parts as tables ``{"law" or "name": ..., parameters}``; ``from_dict`` reads it."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in PART_FIELDS:
                key = "law" if f.name in ("heading", "guidance", "joint") else "name"
                out[f.name] = {key: value.name, **value.values()}
            elif f.name == "plugins":
                out[f.name] = list(value)
            elif f.name == "obstacles":
                if value:
                    out[f.name] = value.to_dict()
            else:
                out[f.name] = value
        return out

    def flat(self) -> dict:
        """One level of dotted keys (``"heading.k_p"``), the parts' names under their kind (``"heading"``),
        e.g. for a table of runs; ``from_dict`` reads it too."""
        out = {}
        for key, value in self.to_dict().items():
            if key in PART_FIELDS:
                out[key] = getattr(self, key).name
                for name, v in getattr(self, key).values().items():
                    out[f"{key}.{name}"] = v
            elif key == "obstacles":
                for name, v in value.items():
                    out[f"obstacles.{name}"] = v
            else:
                out[key] = value
        return out

    @classmethod
    def from_dict(cls, values: dict, base: Scenario | None = None) -> Scenario:
        """A scenario from ``values`` (the keys of the module docstring) over ``base`` (default: the
        paper's)."""
        layers = [Layer(base.to_dict(), lambda key: f"the base scenario's {key}")] if base is not None else []
        return cls.from_layers(layers + [Layer(values, lambda key: f"key {key}")])

    @classmethod
    def from_layers(cls, layers: list[Layer]) -> Scenario:
        """Merge the layers (later ones override earlier ones), then validate once; a ParameterError names
        the source of the value it is about."""
        obj = object.__new__(cls)
        obj._fill(layers)
        return obj

    @classmethod
    def read_toml(cls, path) -> dict:
        """The mapping of a TOML scenario file; ParameterError naming the file if it cannot be read."""
        try:
            with open(path, "rb") as fh:
                values = tomllib.load(fh)
        except OSError as exc:
            raise ParameterError("config", str(path), f"a readable TOML file ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise ParameterError("config", str(path), f"a UTF-8 TOML file ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError("config", str(path), f"valid TOML ({exc})") from None
        plugins = values.get("plugins")
        if isinstance(plugins, list):   # a plugin's file path is relative to the file that names it
            here = os.path.dirname(os.path.abspath(path))
            values["plugins"] = [os.path.normpath(os.path.join(here, p)) if isinstance(p, str) and
                                 plugin_is_file(p) and not os.path.isabs(p) else p for p in plugins]
        return values

    @classmethod
    def from_toml(cls, path) -> Scenario:
        """Read a TOML scenario (the keys of the module docstring). Errors name the file and the key."""
        return cls.from_layers([Layer(cls.read_toml(path), lambda key: f"config {path} key {key}")])

    # -- the earlier flat names, read ---------------------------------------------------------------
    def __getattr__(self, name: str):
        alias = ALIASES.get(name)
        if alias is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        kind, parameter, owner = alias
        part = object.__getattribute__(self, kind)
        if parameter is None:
            return part.name
        if part.name == owner:
            return getattr(part, parameter)
        return getattr(lookup(kind, owner)(), parameter)


_TOP = {f.name: f for f in fields(Scenario) if f.name not in PART_FIELDS}
_DEFAULTS = {f.name: (f.default_factory() if f.default_factory is not MISSING else f.default)
             for f in fields(Scenario)}


def _located(exc: ParameterError, origins: dict) -> ParameterError:
    """``exc`` with where its value came from (a layer's origin, or the default) in the message and as
    ``exc.origin`` (e.g. "key alpha"), and where the values it was checked against came from
    (``exc.related``)."""
    def where(name):
        if name in origins:
            return origins[name]
        if name.startswith("obstacles.") and "obstacles" in origins:  # a field inside the table
            return origins["obstacles"]
        return "the default" if name in _TOP or name.partition(".")[0] in PART_FIELDS else None

    own = where(exc.name)
    if own is None:
        return exc
    others = [f"{name} = {_DEFAULTS.get(name)!r} from the default" if where(name) == "the default" else
              f"{name} from {where(name)}" for name in exc.related if where(name) is not None]
    text = f"the value comes from {own}" + "".join(f"; {o}" for o in others)
    located = ParameterError(exc.name, exc.value, f"{exc.accepted} ({text})", exc.related)
    located.origin = own
    return located


def _coerce(name: str, value):
    f = _TOP[name]
    kind = f.type
    if kind == "float":
        if isinstance(value, bool) or isinstance(value, str):
            raise ParameterError(name, value, "a number")
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ParameterError(name, value, "a number") from None
    if kind == "int":
        if isinstance(value, bool) or isinstance(value, str):
            raise ParameterError(name, value, "an integer")
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ParameterError(name, value, "an integer") from None
        if not math.isfinite(x) or x != int(x):
            raise ParameterError(name, value, "an integer")
        return int(x)
    if kind == "str":
        if not isinstance(value, str):
            raise ParameterError(name, value, "a string")
        return value
    if kind == "Obstacles":
        return Obstacles.from_dict(value)
    if kind == "tuple":  # plugins
        if isinstance(value, str) or not all(isinstance(v, str) for v in value):
            raise ParameterError(name, value, "a list of module names")
        return tuple(value)
    raise AssertionError(kind)


def _entries(layer: Layer):
    """(kind or field, parameter or None, value, owner, origin) of every key of a layer, part tables and
    dotted keys unpacked; selections of a part come before its parameters."""
    values = layer.values
    if not isinstance(values, dict):
        raise ParameterError("scenario", values, "a mapping of keys to values")
    selections, rest = [], []
    for key, value in values.items():
        if not isinstance(key, str):
            raise ParameterError(str(key), value, "a string key")
        where = layer.where(key)
        if key in PART_FIELDS:
            if isinstance(value, dict):
                names = [value[s] for s in _SELECTORS if s in value]
                if len(names) > 1:
                    raise ParameterError(f"{key}.law", names, f"one selector ('law' or 'name') ({where})")
                if names:
                    selections.append((key, None, names[0], None, where))
                for sub, v in value.items():
                    if sub not in _SELECTORS:
                        rest.append((key, sub, v, None, layer.where(f"{key}.{sub}")))
            elif isinstance(value, Part):
                if not isinstance(value, PART_FIELDS[key]):
                    raise ParameterError(key, value, f"a {key} part ({where})")
                selections.append((key, None, value, None, where))
            else:
                selections.append((key, None, value, None, where))
        elif key == "obstacles" or key.startswith("obstacles."):
            rest.append((key, None, value, None, where))
        elif "." in key:
            kind, _, sub = key.partition(".")
            if kind not in PART_FIELDS:
                raise ParameterError(key, value, "a known scenario key: " + ", ".join(_known()))
            if sub in _SELECTORS:
                selections.append((kind, None, value, None, where))
            else:
                rest.append((kind, sub, value, None, where))
        elif key in ALIASES:
            kind, parameter, owner = ALIASES[key]
            (selections if parameter is None else rest).append((kind, parameter, value, owner, where))
        elif key in _TOP:
            rest.append((key, None, value, None, where))
        else:
            raise ParameterError(key, value, "a known scenario key: " + ", ".join(_known()))
    return selections + rest


def _merge_obstacles(table: dict | None, key: str, value, where: str) -> dict:
    """The [obstacles] table after ``key`` = ``value`` ("obstacles": the whole table; "obstacles.a" or
    "obstacles.a.b": one entry of it)."""
    if key == "obstacles":
        if isinstance(value, Obstacles):
            return value.to_dict()
        if not isinstance(value, dict):
            raise ParameterError("obstacles", value, f"a table of obstacles ({where})")
        return dict(value)
    out = dict(table or {})
    path = key.split(".")[1:]
    if len(path) == 1:
        out[path[0]] = value
    elif len(path) == 2:
        sub = out.get(path[0], {})
        if not isinstance(sub, dict):
            raise ParameterError(".".join(["obstacles"] + path[:1]), sub, f"a table ({where})")
        out[path[0]] = {**sub, path[1]: value}
    else:
        raise ParameterError(key, value, f"obstacles.<key> or obstacles.<table>.<key> ({where})")
    return out


def _known() -> list[str]:
    return sorted(list(_TOP) + list(PART_FIELDS) + list(ALIASES) + [f"{k}.<parameter>" for k in PART_FIELDS])


def _resolve(layers: list[Layer]) -> dict:
    """Merge layers into the field values of a Scenario (parts built, each value validated once)."""
    # plugins first: they may register the parts the layers name
    plugins: tuple = ()
    for layer in layers:
        if isinstance(layer.values, dict) and "plugins" in layer.values:
            plugins = _coerce("plugins", layer.values["plugins"])
    load_plugins(plugins)
    selection = {kind: (part.name if isinstance(part, Part) else part, part, -1, "default")
                 for kind, part in ((k, _DEFAULTS[k]) for k in PART_FIELDS)}
    params: dict[str, list] = {kind: [] for kind in PART_FIELDS}
    top: dict[str, tuple[Any, str]] = {}
    obstacles: dict | None = None   # the [obstacles] table, merged over the layers
    for i, layer in enumerate(layers):
        for kind, parameter, value, owner, where in _entries(layer):
            if kind in PART_FIELDS and parameter is None:
                if isinstance(value, Part):
                    selection[kind] = (value.name, value, i, where)
                else:
                    if not isinstance(value, str):
                        raise ParameterError(kind, value, f"the name of a registered {kind} ({where})")
                    selection[kind] = (value, None, i, where)
            elif kind in PART_FIELDS:
                target = owner if owner is not None else selection[kind][0]
                params[kind].append((target, parameter, value, i, where, owner is not None))
            elif kind == "obstacles" or kind.startswith("obstacles."):
                obstacles = _merge_obstacles(obstacles, kind, value, where)
                top["obstacles"] = (obstacles, where)
            else:
                top[kind] = (value, where)
    out: dict[str, Any] = {}
    origins: dict[str, str] = {}
    for kind in PART_FIELDS:
        name, given, at, where = selection[kind]
        if given is not None:
            cls = type(given)
        else:
            try:
                cls = lookup(kind, name)
            except ParameterError as exc:
                raise _located(exc, {kind: where}) from None
        accepted = {spec.name for spec in parameters(cls)}
        values = {}
        # the parameters that apply: those of this part (an instance given keeps its own values against
        # earlier layers); the others were for a part that a later layer replaced, or are mistakes
        for target, parameter, value, i, key_where, alias in params[kind]:
            if target != name or parameter not in accepted:
                if i < at:
                    continue
                if alias and target != name:
                    warnings.warn(f"{key_where}: {parameter} is a parameter of the {kind} {target!r}, which is "
                                  f"not the one selected ({name!r}): ignored", UserWarning, stacklevel=4)
                    continue
                raise _located(ParameterError(f"{kind}.{parameter}", value, f"a parameter of the {kind} "
                                              f"{name!r}: " + (", ".join(sorted(accepted)) or "it has none")),
                               {f"{kind}.{parameter}": key_where}) from None
            if given is not None and i < at:
                continue
            values[parameter] = value
            origins[f"{kind}.{parameter}"] = key_where
        try:
            out[kind] = (replace(given, **values) if values else given) if given is not None \
                else make_part(kind, name, **values)
        except ParameterError as exc:
            raise _located(exc, origins) from None
    for name, f in _TOP.items():
        if name in top:
            value, where = top[name]
            origins[name] = where
            try:
                out[name] = _coerce(name, value)
            except ParameterError as exc:
                raise _located(exc, origins) from None
        else:
            out[name] = _DEFAULTS[name]
    out["_origins"] = origins
    return out
