"""The one place where the environments touch the simulation: a snake driven by actions.

A stepper keeps a scenario's robot and controller alive, with the heading law replaced by a held offset
(``ConstantOffset``: the action) and, in the ``offset+gait`` mode, the serpenoid's amplitude and
frequency set by the action too. The whole 1 kHz stack (guidance, gait, joint law (29), PFL (21),
friction) stays in C underneath; the environment only sets parts between advances. Two backends with
one interface:

* ``Stepper``: a ``snake_mj.Simulation`` (the single environment);
* ``BatchStepper``: snake i of a ``snake_mj.batch.SimulationBatch`` shared by a ``StepperGroup`` (the
  vector environment: all snakes advance together on MuJoCo's batch threads, each equal bit for bit to
  its own ``Simulation``).

``observe()`` is ``Simulation.observe()`` (or the batch's): the signals a heading law receives at the
current instant (an ``Instant`` with ``HeadingContext``'s fields), without stepping; from it
``controllers.policy.policy_observation`` builds the observation. ``reset(state, phase, scenario)``
starts a new episode, on another scenario (a randomised robot) where given.
"""

from __future__ import annotations

from snake_mj.controllers.gait import Serpenoid
from snake_mj.controllers.heading import ConstantOffset
from snake_mj.instant import Instant
from snake_mj.params import ParameterError

__all__ = ["BatchStepper", "Stepper", "StepperGroup", "acting"]


def acting(scenario):
    """The scenario the stepper runs: ``scenario`` with the heading law a held offset."""
    return scenario.replace(heading="constant")


def _gait(current, alpha: float, omega: float) -> Serpenoid:
    if not isinstance(current, Serpenoid):
        raise ParameterError("action_mode", "offset+gait", f"a scenario with the serpenoid gait (it has "
                             f"{current.name!r})")
    return Serpenoid(alpha=float(alpha), omega=float(omega), delta=current.delta)


def _initial_parts(scenario, controller):
    """(kind, part) of the acted-on parts (heading, gait) where the controller's differ from the scenario's."""
    return [(kind, getattr(scenario, kind)) for kind, now in (("heading", controller.heading_law),
                                                              ("gait", controller.gait))
            if now != getattr(scenario, kind)]


class Stepper:
    """A scenario's ``Simulation``, stepped by an agent; see the module docstring.

    Args:
        scenario: a ``snake_mj.scenario.Scenario`` (its heading law is replaced by the action's offset).
        sample_every: rows of the sample table kept (every ``sample_every``-th control instant).
    """

    def __init__(self, scenario, *, sample_every: int = 1):
        self._sample_every = sample_every
        self._build(scenario)

    def _build(self, scenario) -> None:
        self.base = scenario
        self.scenario = acting(scenario)
        self.sim = self.scenario.simulation(sample_every=self._sample_every)
        self.controller = self.sim.controller
        self.path = self.scenario.path

    # -- acting ----------------------------------------------------------------------------------------
    def set_offset(self, phi0: float) -> None:
        """The held offset phi0 [rad] from the current control instant on."""
        self.sim.set_part("heading", ConstantOffset(phi0=float(phi0)))

    def set_gait(self, alpha: float, omega: float) -> None:
        """The serpenoid's amplitude [rad] and angular frequency [rad/s] from the current instant on
        (delta kept). S(t) = alpha sin(omega t + (i - 1) delta) is evaluated at the run's time t, so a new
        omega also shifts the gait's phase."""
        self.sim.set_part("gait", _gait(self.controller.gait, alpha, omega))

    # -- running ---------------------------------------------------------------------------------------
    def reset(self, state, phase: float | None = None, scenario=None) -> None:
        """Start from ``state`` (a ``SnakeState``) at t = 0, or at the gait phase ``phase`` [rad]
        (``Simulation.reset``); on ``scenario`` (rebuilt only if it differs from the current one)."""
        if scenario is not None and scenario != self.base:
            recorder = self.sim.recorder
            self._build(scenario)
            self.sim.recorder = recorder
        else:   # the parts the actions changed back to the scenario's (the gait's omega sets the phase)
            for kind, part in _initial_parts(self.scenario, self.controller):
                self.sim.set_part(kind, part)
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


class StepperGroup:
    """B snakes in one ``SimulationBatch`` (``nthread`` C threads); ``steppers[i]`` drives snake i.

    Without the native library (``snake_mj.native``; the batch runs the controllers in C) the snakes are
    B ``Stepper`` (each a ``Simulation`` on the Python backend) advanced one after another: the same
    results as single envs, without the threads (``backend`` says which)."""

    def __init__(self, scenarios, *, nthread: int = 0, sample_every: int = 1):
        from snake_mj import native

        self.bases = list(scenarios)
        self._instants: list | None = None
        if native.available():
            from snake_mj.batch import SimulationBatch

            self.backend = "batch"
            self.batch = SimulationBatch([acting(s) for s in self.bases], nthread=nthread)
            self.steppers = [BatchStepper(self, i) for i in range(len(self.bases))]
        else:
            self.backend = "simulations"
            self.batch = None
            self.steppers = [Stepper(s, sample_every=sample_every) for s in self.bases]

    def advance(self, duration: float) -> None:
        """Every running snake ``duration`` seconds further (no samples kept)."""
        self._instants = None
        if self.batch is None:
            for st in self.steppers:
                if st.status == "completed":
                    st.advance(duration)
            return
        self.batch.advance(duration, record_every=0)

    def instant(self, i: int) -> Instant:
        if self._instants is None:
            self._instants = self.batch.observe()
        return self._instants[i]

    def changed(self) -> None:
        self._instants = None

    def close(self) -> None:
        if self.batch is not None:
            self.batch.close()


class BatchStepper:
    """Snake i of a ``StepperGroup``, with ``Stepper``'s interface (``advance`` goes through the group:
    the vector env advances all snakes at once)."""

    def __init__(self, group: StepperGroup, i: int):
        self.group, self.i = group, i
        self.base = group.bases[i]
        self.path = acting(self.base).path

    @property
    def controller(self):
        return self.group.batch.controllers[self.i]

    def set_offset(self, phi0: float) -> None:
        self.group.batch.set_part(self.i, "heading", ConstantOffset(phi0=float(phi0)))
        self.group.changed()

    def set_gait(self, alpha: float, omega: float) -> None:
        self.group.batch.set_part(self.i, "gait", _gait(self.controller.gait, alpha, omega))
        self.group.changed()

    def reset(self, state, phase: float | None = None, scenario=None) -> None:
        if scenario is not None and scenario != self.base:
            self.base = scenario
            self.path = acting(scenario).path
            self.group.batch.reset(self.i, state, phase=phase, scenario=acting(scenario))
        else:
            for kind, part in _initial_parts(acting(self.base), self.controller):
                self.group.batch.set_part(self.i, kind, part)
            self.group.batch.reset(self.i, state, phase=phase)
        self.group.changed()

    def advance(self, duration: float) -> str:
        raise RuntimeError("a batch snake advances with its group (StepperGroup.advance)")

    @property
    def status(self) -> str:
        return self.group.batch.status[self.i]

    @property
    def t(self) -> float:
        return float(self.group.batch.t[self.i])

    def observe(self) -> Instant:
        return self.group.instant(self.i)
