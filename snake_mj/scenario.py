"""Scenarios: every number of a run in one frozen dataclass, defaulting to the paper's Sec. 8.

``Scenario()`` is the paper's scenario: N = 4, m = 0.1 kg, l = 0.14 m, J = 0.0016 kg m^2, c_t = 1,
c_n = 20, gait alpha = pi/6, omega = 2 pi/5, delta = 2 pi/9, joint gains k_p = 500, k_d = 200, heading
gains k_theta_p = 50, k_theta_d = 20, epsilon = 0.1, filter omega_n = 0.08, zeta = 0.07, the slope path
kappa_1 = -1, kappa_2 = 2, an initial CM error (p~_x, p~_y)(0) = (3, 2) m from p_d(0), control at 1 kHz.
The snake starts straight and at rest with heading 0 (the paper does not state its initial shape).

The default heading law is ``"pd"`` (``SaturatedHeadingPD``), because the paper's law as written stops at
its first singularity (see README); ``heading_law = "paper"`` selects it.

A scenario can be read from a TOML file whose keys are the field names (``Scenario.from_toml``); unknown
keys are errors.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from controllers.gait import JointGains, Serpenoid
from controllers.guidance import ConstantRate, Lookahead
from controllers.heading import PaperHeadingLaw, SaturatedHeadingPD, ZeroOffset
from controllers.path_following import PathFollowingController
from snake_mj.params import (ParameterError, SnakeParams, check_finite, check_nonnegative,
                             check_positive)
from snake_mj.paths import PATHS, make_path
from snake_mj.sim import FRICTION_MODES, check_period
from snake_mj.state import SnakeState

__all__ = ["Scenario", "HEADING_LAW_NAMES", "GAMMA_LAWS"]

HEADING_LAW_NAMES = ("pd", "paper", "zero")
GAMMA_LAWS = ("lookahead", "rate")


@dataclass(frozen=True)
class Scenario:
    """A complete run. Units: SI (m, kg, s, rad)."""

    # path and guidance (Sec. 7-8)
    path: str = "slope"
    kappa_1: float = -1.0            # slope path p_xd = gamma / kappa_1 [-]
    kappa_2: float = 2.0             # slope path p_yd = gamma / kappa_2 [-]
    gamma_law: str = "lookahead"     # "lookahead" or "rate"
    lookahead: float = 0.5           # look-ahead distance Delta [m]
    gamma_rate: float = 0.1          # d gamma / dt for gamma_law = "rate" [path units / s]
    initial_error_x: float = 3.0     # p~_x(0) = p_xd(0) - p_x(0) [m]
    initial_error_y: float = 2.0     # p~_y(0) [m]
    initial_heading: float = 0.0     # theta_bar(0) [rad]
    # robot (Sec. 2, 8)
    n_links: int = 4
    link_mass: float = 0.1           # [kg]
    link_half_length: float = 0.14   # [m]
    link_inertia: float = 0.0016     # [kg m^2]
    c_t: float = 1.0                 # [N s / m]
    c_n: float = 20.0                # [N s / m]
    mu_t: float = 0.0                # [-]
    mu_n: float = 0.0                # [-]
    # gait and joint law (eqs. 28-29)
    alpha: float = math.pi / 6       # [rad]
    omega: float = 2 * math.pi / 5   # [rad / s]
    delta: float = 2 * math.pi / 9   # [rad]
    k_p: float = 500.0               # [1 / s^2]
    k_d: float = 200.0               # [1 / s]
    # heading law
    heading_law: str = "pd"          # "pd", "paper" or "zero"
    k_theta_p: float = 50.0          # eq. (34) [1 / s^2]
    k_theta_d: float = 20.0          # eq. (34) [1 / s]
    epsilon: float = 0.1             # eq. (40) [-]
    filter_omega_n: float = 0.08     # eq. (37) [rad / s]
    filter_zeta: float = 0.07        # eq. (37) [-]
    phi0_bound: float = math.pi / 2  # paper law: stop (or clip) beyond |phi0| > bound [rad]
    sum_beta_min: float = 1e-6       # paper law: stop (or floor) where |sum beta| < this [-]
    regularize: bool = False         # paper law: clip instead of stopping (not the paper's law)
    pd_k_p: float = 0.6              # "pd" law gain [rad / rad]
    pd_k_d: float = 0.0              # "pd" law derivative gain [s]
    phi0_max: float = math.pi / 4    # "pd" law saturation [rad]
    # simulation
    duration: float = 200.0          # [s]
    timestep: float = 1e-3           # physics timestep [s]
    control_period: float = 1e-3     # controller period [s] (1 kHz)
    integrator: str = "rk4"
    friction: str = "auto"           # "auto", "native", "stage", "held", "actuators" (snake_mj.sim)

    def __post_init__(self) -> None:
        choices = {"path": tuple(PATHS), "gamma_law": GAMMA_LAWS, "heading_law": HEADING_LAW_NAMES,
                   "friction": FRICTION_MODES, "integrator": ("rk4", "euler", "implicit", "implicitfast")}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ParameterError(name, getattr(self, name), f"one of {', '.join(allowed)}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "float":
                check_finite(f.name, value)
            elif f.type == "bool" and not isinstance(value, bool):
                raise ParameterError(f.name, value, "true or false")
        for name in ("duration", "timestep", "control_period", "lookahead", "filter_omega_n",
                     "k_theta_p", "k_theta_d", "pd_k_p", "phi0_max", "phi0_bound", "sum_beta_min"):
            check_positive(name, getattr(self, name))
        for name in ("epsilon", "filter_zeta", "pd_k_d"):
            check_nonnegative(name, getattr(self, name))
        check_period(self.control_period, self.timestep, "control_period", "timestep")
        check_period(self.duration, self.control_period, "duration", "control period")
        self.params()  # validates the robot
        self.gait(), self.joint_gains()
        make_path(self.path, **self._path_kwargs())

    # -- construction --------------------------------------------------------------------------------
    def params(self) -> SnakeParams:
        return SnakeParams(n_links=self.n_links, link_mass=self.link_mass,
                           link_half_length=self.link_half_length, link_inertia=self.link_inertia,
                           c_t=self.c_t, c_n=self.c_n, mu_t=self.mu_t, mu_n=self.mu_n)

    def _path_kwargs(self) -> dict:
        return {"kappa_1": self.kappa_1, "kappa_2": self.kappa_2} if self.path == "slope" else {}

    def make_path(self):
        return make_path(self.path, **self._path_kwargs())

    def gait(self) -> Serpenoid:
        return Serpenoid(alpha=self.alpha, omega=self.omega, delta=self.delta)

    def joint_gains(self) -> JointGains:
        return JointGains(k_p=self.k_p, k_d=self.k_d)

    def make_heading_law(self):
        if self.heading_law == "paper":
            return PaperHeadingLaw(k_theta_p=self.k_theta_p, k_theta_d=self.k_theta_d,
                                   epsilon=self.epsilon, omega_n=self.filter_omega_n,
                                   zeta=self.filter_zeta, phi0_bound=self.phi0_bound,
                                   sum_beta_min=self.sum_beta_min, regularize=self.regularize)
        if self.heading_law == "pd":
            return SaturatedHeadingPD(k_p=self.pd_k_p, k_d=self.pd_k_d, phi0_max=self.phi0_max)
        return ZeroOffset()

    def make_controller(self) -> PathFollowingController:
        gamma_law = (Lookahead(self.lookahead) if self.gamma_law == "lookahead"
                     else ConstantRate(self.gamma_rate, 0.0))
        return PathFollowingController(self.make_path(), self.make_heading_law(), gait=self.gait(),
                                       joint_gains=self.joint_gains(), gamma_law=gamma_law)

    def initial_state(self) -> SnakeState:
        """Straight and at rest, with p(0) = p_d(0) - (p~_x(0), p~_y(0))."""
        start = np.asarray(self.make_path().point(0.0), float)
        cm = start - np.array([self.initial_error_x, self.initial_error_y])
        return SnakeState.straight(self.n_links, cm=cm, heading=self.initial_heading)

    def simulate(self, **kwargs):
        """Run this scenario (kwargs go to ``snake_mj.simulate``, e.g. recorder, progress)."""
        from snake_mj.sim import simulate

        return simulate(self.params(), self.make_controller(), self.duration, self.initial_state(),
                        self.timestep, control_period=self.control_period,
                        integrator=self.integrator, friction=self.friction, **kwargs)

    # -- I/O -------------------------------------------------------------------------------------------
    def replace(self, **changes) -> Scenario:
        _check_keys(changes)
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict, base: Scenario | None = None) -> Scenario:
        _check_keys(values)
        base = base if base is not None else cls()
        coerced = {}
        for f in fields(cls):
            if f.name in values:
                coerced[f.name] = _coerce(f.name, f.type, values[f.name])
        return replace(base, **coerced)

    @classmethod
    def from_toml(cls, path) -> Scenario:
        """Read a TOML scenario: top-level keys are field names. Errors name the file and the key."""
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except OSError as exc:
            raise ParameterError("config", str(path), f"a readable TOML file ({exc.strerror})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError("config", str(path), f"valid TOML ({exc})") from None
        return cls.from_dict(data)


def _check_keys(values: dict) -> None:
    names = {f.name for f in fields(Scenario)}
    for key in values:
        if key not in names:
            raise ParameterError(str(key), values[key], "a known scenario key: " + ", ".join(sorted(names)))


def _coerce(name: str, type_name: str, value):
    if type_name == "float":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(name, value, "a number")
        return float(value)
    if type_name == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(name, value, "an integer")
        return value
    if type_name == "bool":
        if not isinstance(value, bool):
            raise ParameterError(name, value, "true or false")
        return value
    if not isinstance(value, str):
        raise ParameterError(name, value, "a string")
    return value
