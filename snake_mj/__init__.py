"""snake-mj: a MuJoCo reference simulator for planar snake-robot path following.

Implements and checks Rezapour, Pettersen, Liljebäck and Gravdahl, "Path Following Control of a Planar
Snake Robot with an Exponentially Stabilizing Joint Control Law".

Public API::

    from snake_mj import SnakeParams, SnakeState, simulate
    traj = simulate(SnakeParams(), controller, duration=10.0, initial=SnakeState.straight(4))

``controller`` is any callable ``(t, state) -> joint torques (N-1,)`` in the paper's convention, or one
of the objects in the ``controllers`` package (e.g. ``controllers.PathFollowingController``).

The names below are imported on first use, so that the pure modules (``snake_mj.params``,
``snake_mj.state``, ``snake_mj.signals``, ...) can be imported, by ``controllers`` among others, without
loading MuJoCo.
"""

import importlib

__all__ = ["ControllerFault", "Dynamics", "Observation", "Obstacles", "ParameterError", "Plant", "SnakeIndex",
           "SnakeParams", "SnakeState", "Simulation", "Trajectory", "build_model", "build_spec",
           "simulate"]
__version__ = "0.1.0"

_WHERE = {"ControllerFault": "faults", "Dynamics": "plant", "Observation": "sim", "Obstacles": "obstacles",
          "ParameterError": "params",
          "Plant": "plant", "SnakeIndex": "model", "SnakeParams": "params", "SnakeState": "state",
          "Simulation": "sim", "Trajectory": "trajectory", "build_model": "model", "build_spec": "model",
          "simulate": "sim"}


if "gymnasium" in __import__("sys").modules:   # Gymnasium is loaded: register snake_mj/PathFollowing-v0
    importlib.import_module("snake_mj.envs")     # (cheap: the environments load on first use)


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'snake_mj' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"snake_mj.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
