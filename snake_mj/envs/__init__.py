"""Gymnasium environments of the snake (an application over ``snake_mj.Simulation``; see docs/learning.md).

``import snake_mj.envs`` registers ``snake_mj/PathFollowing-v0`` (``PathFollowingEnv``, with its native
vector env ``PathFollowingVectorEnv`` as the ``vector_entry_point``). Without the import,
``gymnasium.make("snake_mj.envs:snake_mj/PathFollowing-v0")`` imports this module first (Gymnasium
1.x's "module:id" form; Gymnasium 1.x loads no plugin entry points, so none is declared).
"""

from __future__ import annotations

import gymnasium

from .path_following import ACTION_MODES, PathFollowingEnv, Randomization, RewardWeights, make_scenario
from .vector import PathFollowingVectorEnv

__all__ = ["ACTION_MODES", "ENV_ID", "MAX_EPISODE_STEPS", "PathFollowingEnv", "PathFollowingVectorEnv",
           "Randomization", "RewardWeights", "make_scenario", "register"]

ENV_ID = "snake_mj/PathFollowing-v0"
#: the registered episode length: 1000 actions, 50 s at the default 20 Hz
MAX_EPISODE_STEPS = 1000


def register() -> None:
    """Register ``snake_mj/PathFollowing-v0`` with Gymnasium (done on import; again is a no-op)."""
    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(id=ENV_ID, entry_point="snake_mj.envs.path_following:PathFollowingEnv",
                       vector_entry_point="snake_mj.envs.vector:PathFollowingVectorEnv",
                       max_episode_steps=MAX_EPISODE_STEPS)


register()
