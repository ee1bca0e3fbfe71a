"""The one place where the environments touch the simulation: a ``Simulation`` driven by actions.

``Stepper(scenario)`` keeps a ``snake_mj.Simulation`` of the scenario's robot and controller alive, with
the heading law replaced by a held offset (``ConstantOffset``: the action) and, in the ``offset+gait``
mode, the serpenoid's amplitude and frequency set by the action too. The whole 1 kHz stack (guidance,
gait, joint law (29), PFL (21), friction) stays in C underneath (``controller_backend="auto"``); the
environment only sets the parts between ``advance`` calls.

``observe()`` gives the signals a heading law receives at the current instant (a ``HeadingContext``,
without stepping), from which ``controllers.policy.policy_observation`` builds the observation. Where the
simulation offers ``observe()`` itself it is used; otherwise the context is computed here in Python from
the state, the path, the guidance (its Python form, with its own memory) and the gait, which is what the
controller computes at that instant.
"""

from __future__ import annotations

import inspect
import math

import numpy as np

from snake_mj.controllers.gait import Serpenoid
from snake_mj.controllers.guidance import GuidanceContext
from snake_mj.controllers.heading import ConstantOffset, HeadingContext, wrap_angle
from snake_mj.params import ParameterError
from snake_mj.sim import Simulation

__all__ = ["Stepper"]


def _make(cls, **fields):
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


class Stepper:
    """A scenario's simulation, stepped by an agent; see the module docstring.

    Args:
        scenario: a ``snake_mj.scenario.Scenario`` (its heading law is replaced by the action's offset).
        sample_every: rows of the sample table kept (every ``sample_every``-th control instant).
        params: the plant (``SnakeParams``) if it differs from ``scenario.params()`` (randomisation).
    """

    def __init__(self, scenario, *, sample_every: int = 1, params=None):
        self.scenario = scenario.replace(heading="constant")
        self.params = params if params is not None else self.scenario.params()
        controller = self.scenario.make_controller()
        if params is not None:   # the controller's model stays the scenario's nominal robot
            controller.robot = self.scenario.controller_params()
        self.controller = controller
        self.sim = Simulation(self.params, controller, timestep=self.scenario.timestep,
                              control_period=self.scenario.control_period,
                              integrator=self.scenario.integrator, friction=self.scenario.friction,
                              sample_every=sample_every, initial=self.scenario.initial_state())
        self.path = self.scenario.path
        self._native_observe = hasattr(self.sim, "observe")
        reset = inspect.signature(self.sim.reset).parameters
        self._reset_takes_t0 = "t0" in reset
        self._hint = None
        self._guidance_mem = None
        self._t0 = 0.0

    # -- acting ----------------------------------------------------------------------------------------
    def set_offset(self, phi0: float) -> None:
        """The held offset phi0 [rad] from the current control instant on."""
        self.sim.set_part("heading", ConstantOffset(phi0=float(phi0)))

    def set_gait(self, alpha: float, omega: float) -> None:
        """The serpenoid's amplitude [rad] and angular frequency [rad/s] from the current instant on
        (delta kept). S(t) = alpha sin(omega t + (i - 1) delta) is evaluated at the run's time t, so a new
        omega also shifts the gait's phase."""
        gait = self.controller.gait
        if not isinstance(gait, Serpenoid):
            raise ParameterError("action_mode", "offset+gait", f"a scenario with the serpenoid gait (it has "
                                 f"{gait.name!r})")
        self.sim.set_part("gait", Serpenoid(alpha=float(alpha), omega=float(omega), delta=gait.delta))

    # -- running ---------------------------------------------------------------------------------------
    def reset(self, state, t0: float = 0.0) -> None:
        """Start from ``state`` (a ``SnakeState``) at time ``t0`` [s] (the gait's phase omega t0)."""
        if t0 != 0.0 and not self._reset_takes_t0:
            raise ParameterError("phase", t0, "0 (this Simulation cannot start at t0 != 0 yet)")
        if self._reset_takes_t0:
            self.sim.reset(state, t0=t0)
        else:
            self.sim.reset(state)
        self._t0 = t0
        self._hint = None
        guidance = self.controller.guidance
        setup = self.controller.setup(self.sim.control_period, self.params.n_links, self.params)
        self._guidance_mem = guidance.init(setup) if guidance is not None else None

    def advance(self, duration: float) -> str:
        """Step ``duration`` seconds; the run's status ("completed" while it runs on)."""
        self.sim.advance(duration)
        return self.sim.status

    @property
    def status(self) -> str:
        return self.sim.status

    @property
    def t(self) -> float:
        return self.sim.t

    def observe(self) -> HeadingContext:
        """The heading law's context at the current instant (no stepping; ``pfl`` is not available)."""
        if self._native_observe:
            return self.sim.observe()
        plant, controller = self.sim.plant, self.controller
        cm, heading, q, cmv, hr, qd, _ = plant.state_arrays()
        t = self.sim.t
        gamma_c, e = self.path.cross_track(cm, self._hint)
        self._hint = gamma_c
        g = controller.guidance(_make(GuidanceContext, t=t, control_period=self.sim.control_period, cm=cm,
                                      cm_velocity=cmv, heading=heading, heading_rate=hr, path=self.path,
                                      gamma_closest=gamma_c, cross_track=e), self._guidance_mem)
        theta_d = float(g.theta_d)
        return _make(HeadingContext, t=t, control_period=self.sim.control_period, theta_d=theta_d,
                     theta_d_dot=float(g.theta_d_dot), theta_d_ddot=float(g.theta_d_ddot), heading=heading,
                     heading_rate=hr, heading_error=float(wrap_angle(theta_d - heading)), cross_track=float(e),
                     gamma_closest=float(gamma_c), cm=cm, cm_velocity=cmv, q=q, q_dot=qd,
                     gait=controller.gait(t, q.size), gait_part=controller.gait,
                     joint_gains=controller.joint_gains, robot=self.params, pfl=_no_pfl)


def _no_pfl():
    raise RuntimeError("the environment's observation has no PFL terms")


def finite(x: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(x))) and not math.isnan(float(np.sum(x)))
