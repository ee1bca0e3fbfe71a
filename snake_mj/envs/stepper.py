"""The one place where the environments touch the simulation: a ``Simulation`` driven by actions.

``Stepper(scenario)`` keeps a ``snake_mj.Simulation`` of the scenario's robot and controller alive, with
the heading law replaced by a held offset (``ConstantOffset``: the action) and, in the ``offset+gait``
mode, the serpenoid's amplitude and frequency set by the action too. The whole 1 kHz stack (guidance,
gait, joint law (29), PFL (21), friction) stays in C underneath (``controller_backend="auto"``); the
environment only sets the parts between ``advance`` calls.

``observe()`` is ``Simulation.observe()``: the signals a heading law receives at the current instant
(an ``Instant`` with ``HeadingContext``'s fields), without stepping; from it
``controllers.policy.policy_observation`` builds the observation.
"""

from __future__ import annotations

from snake_mj.controllers.gait import Serpenoid
from snake_mj.controllers.heading import ConstantOffset
from snake_mj.instant import Instant
from snake_mj.params import ParameterError
from snake_mj.sim import Simulation

__all__ = ["Stepper"]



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
    def reset(self, state, phase: float | None = None) -> None:
        """Start from ``state`` (a ``SnakeState``) at t = 0, or at the gait phase ``phase`` [rad]
        (``Simulation.reset``)."""
        self.sim.reset(state, phase=phase)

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

    def observe(self) -> Instant:
        """The heading law's inputs at the current instant, without stepping (``Simulation.observe``)."""
        return self.sim.observe()
