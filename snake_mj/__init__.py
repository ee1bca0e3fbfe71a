"""snake-mj: a MuJoCo reference simulator for planar snake-robot path following.

Implements and checks Rezapour, Pettersen, Liljebäck and Gravdahl, "Path Following Control of a Planar
Snake Robot with an Exponentially Stabilizing Joint Control Law".

Public API::

    from snake_mj import SnakeParams, SnakeState, simulate
    traj = simulate(SnakeParams(), controller, duration=10.0, initial=SnakeState.straight(4))

``controller`` is any callable ``(t, state) -> joint torques (N-1,)`` in the paper's convention, or one
of the objects in the ``controllers`` package (e.g. ``controllers.PathFollowingController``).
"""

from snake_mj.faults import ControllerFault
from snake_mj.model import SnakeIndex, build_model, build_spec
from snake_mj.params import ParameterError, SnakeParams
from snake_mj.plant import Dynamics, Plant
from snake_mj.sim import Observation, Trajectory, simulate
from snake_mj.state import SnakeState

__all__ = ["ControllerFault", "Dynamics", "Observation", "ParameterError", "Plant", "SnakeIndex",
           "SnakeParams", "SnakeState", "Trajectory", "build_model", "build_spec", "simulate"]
__version__ = "0.1.0"
