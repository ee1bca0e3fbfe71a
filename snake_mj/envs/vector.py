"""``PathFollowingVectorEnv``: B snakes as one Gymnasium vector environment (the ``vector_entry_point``).

``gymnasium.make_vec("snake_mj/PathFollowing-v0", num_envs=B, vectorization_mode="vector_entry_point",
**kwargs)`` builds it; ``kwargs`` are ``PathFollowingEnv``'s, and each sub-environment is exactly a
``PathFollowingEnv`` with them (same spaces, reward, reset draws from its own ``np_random``): env i seeded
with s + i gives what a single env seeded with s + i gives for the same actions (tested).

Autoreset follows Gymnasium 1.x's default, ``AutoresetMode.NEXT_STEP``: the step after an env i ended
(terminated, or truncated after ``max_episode_steps`` actions) resets it, ignores its action, and returns
its first observation with reward 0 and terminated = truncated = False. ``reset(seed=s)`` seeds env i
with s + i (or a list of seeds); ``reset(options=...)`` passes the options to every env, and
``options={"reset_mask": mask}`` resets only the envs of the mask.

The snakes are one ``snake_mj.batch.SimulationBatch`` (``envs.stepper.StepperGroup``): every action
period they advance together on ``nthread`` MuJoCo batch threads, each snake's 1 kHz stack in C inside its
step, each equal bit for bit to its own ``Simulation``; Python runs once per action and snake (set the
offset, observe, reward). An env that autoresets is advanced with the others and then reset, so its
episode starts exactly as a single env's does. Without the native library the snakes are B
``Simulation`` on the Python backend, advanced one after another (same results, no threads).
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from snake_mj.params import ParameterError

from .path_following import PathFollowingEnv
from .stepper import StepperGroup

__all__ = ["PathFollowingVectorEnv"]


class PathFollowingVectorEnv(VectorEnv):
    """B ``PathFollowingEnv`` in lockstep with next-step autoreset; see the module docstring.

    Args:
        num_envs: B >= 1.
        max_episode_steps: truncate an episode after this many actions (None: never; ``make_vec``
            passes the registered 1000).
        nthread: threads of the batch (default 2; 0: all CPUs).
        **kwargs: the arguments of ``PathFollowingEnv`` (one scenario for all, e.g. a dict).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None, nthread: int = 2, **kwargs):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ParameterError("num_envs", num_envs, "an integer >= 1")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or
                                              not isinstance(max_episode_steps, (int, np.integer)) or
                                              max_episode_steps < 1):
            raise ParameterError("max_episode_steps", max_episode_steps, "an integer >= 1 or None")
        if kwargs.get("render_mode") is not None:
            raise ParameterError("render_mode", kwargs["render_mode"], "None for the vector env (render a "
                                 "single PathFollowingEnv)")
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.envs = [PathFollowingEnv(**kwargs) for _ in range(self.num_envs)]
        self.group = StepperGroup([env.scenario for env in self.envs], nthread=nthread,
                                  sample_every=self.envs[0].hold)
        for env, stepper in zip(self.envs, self.group.steppers):
            env._stepper = stepper
        first = self.envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, self.num_envs)
        self.action_space = batch_space(first.action_space, self.num_envs)
        self.observation_structure = first.observation_structure
        self._obs = np.zeros(self.observation_space.shape, dtype=np.float64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._steps = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self, *, seed=None, options: dict | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds, got {len(seeds)}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},) with "
                                 "at least one True")
        infos: dict = {}
        for i in np.flatnonzero(mask):
            self._obs[i], info = self.envs[i].reset(seed=seeds[i], options=options or None)
            infos = self._add_info(infos, info, i)
            self._autoreset[i] = False
            self._steps[i] = 0
        return self._obs.copy(), infos

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"expected actions of shape {self.action_space.shape}, got {actions.shape}")
        B = self.num_envs
        rewards = np.zeros(B, dtype=np.float64)
        terminated = np.zeros(B, dtype=bool)
        truncated = np.zeros(B, dtype=bool)
        infos: dict = {}
        stepping = [(i, *env._act(actions[i])) for i, env in enumerate(self.envs) if not self._autoreset[i]]
        self.group.advance(self.envs[0].dt)
        for i in np.flatnonzero(self._autoreset):   # after the advance: the episode starts as a single env's
            self._obs[i], info = self.envs[i].reset()
            self._steps[i] = 0
            infos = self._add_info(infos, info, i)
        for i, a, values in stepping:
            obs, rewards[i], terminated[i], _, info = self.envs[i]._outcome(a, values, self.envs[i]._stepper.status)
            self._obs[i] = obs
            self._steps[i] += 1
            # as gymnasium's TimeLimit on a single env: truncated once the count is reached
            truncated[i] = self.max_episode_steps is not None and self._steps[i] >= self.max_episode_steps
            infos = self._add_info(infos, info, i)
        self._autoreset = terminated | truncated
        return self._obs.copy(), rewards, terminated, truncated, infos

    def close_extras(self, **kwargs) -> None:
        for env in self.envs:
            env.close()
        self.group.close()
