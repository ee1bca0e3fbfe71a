"""Gymnasium environments of the snake (an application over ``snake_mj.Simulation``; see docs/learning.md).

``snake_mj/PathFollowing-v0`` (``PathFollowingEnv``, with its native vector env
``PathFollowingVectorEnv`` as the ``vector_entry_point``) is registered

* by ``import snake_mj.envs`` (cheap: it imports Gymnasium only; the classes load on first use);
* by ``import snake_mj`` when Gymnasium is already imported (``import gymnasium; import snake_mj``);
* by ``gymnasium.make("snake_mj.envs:snake_mj/PathFollowing-v0")`` with no import at all (Gymnasium 1.x's
  "module:id" form). Gymnasium 1.x loads no plugin entry points, so none is declared.
"""

from __future__ import annotations

import importlib

import gymnasium

__all__ = ["ACTION_MODES", "ENV_ID", "MAX_EPISODE_STEPS", "PathFollowingEnv", "PathFollowingVectorEnv",
           "Randomization", "RewardWeights", "make_scenario", "register"]

ENV_ID = "snake_mj/PathFollowing-v0"
#: the registered episode length: 1000 actions, 50 s at the default 20 Hz
MAX_EPISODE_STEPS = 1000

_WHERE = {"ACTION_MODES": "path_following", "PathFollowingEnv": "path_following", "Randomization": "path_following",
          "RewardWeights": "path_following", "make_scenario": "path_following", "PathFollowingVectorEnv": "vector"}


def register() -> None:
    """Register ``snake_mj/PathFollowing-v0`` with Gymnasium (done on import; again is a no-op)."""
    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(id=ENV_ID, entry_point="snake_mj.envs.path_following:PathFollowingEnv",
                       vector_entry_point="snake_mj.envs.vector:PathFollowingVectorEnv",
                       max_episode_steps=MAX_EPISODE_STEPS)


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'snake_mj.envs' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"snake_mj.envs.{module}"), name)
    globals()[name] = value
    return value


register()
