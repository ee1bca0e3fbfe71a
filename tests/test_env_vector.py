"""The native vector env equals single envs, with Gymnasium 1.x next-step autoreset and per-env seeds."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import snake_mj.envs  # noqa: E402,F401
from snake_mj.envs import ENV_ID, PathFollowingVectorEnv  # noqa: E402
from gymnasium.vector import AutoresetMode  # noqa: E402

B, STEPS, LIMIT = 3, 9, 4
KW = {"scenario": {"path": "straight"}, "randomize": {"phase": (0.0, 0.0)}}


def single_runs(seed, actions, kw=KW):
    """What B single envs (gym.make with the time limit) give, autoreset by hand as NEXT_STEP does."""
    out = []
    for i in range(B):
        env = gym.make(ENV_ID, max_episode_steps=LIMIT, **kw)
        obs, _ = env.reset(seed=seed + i)
        rows, done = [], False
        for a in actions[:, i]:
            if done:
                obs, _ = env.reset()
                rows.append((obs, 0.0, False, False))
                done = False
                continue
            obs, r, term, trunc, _ = env.step(a)
            rows.append((obs, r, term, trunc))
            done = term or trunc
        out.append(rows)
        env.close()
    return out


def test_make_vec_uses_the_native_vector_env_with_next_step_autoreset():
    venv = gym.make_vec(ENV_ID, num_envs=B, vectorization_mode="vector_entry_point", **KW)
    assert isinstance(venv.unwrapped, PathFollowingVectorEnv)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert venv.max_episode_steps == 1000   # the registered limit reaches the vector env
    assert venv.observation_space.shape == (B, venv.single_observation_space.shape[0])
    venv.close()


RANDOMISED = {"scenario": {"path": "circle"}, "randomize": {"friction_scale": (0.7, 1.3), "mass_scale": (0.9, 1.1)},
              "action_mode": "offset+gait"}


@pytest.mark.parametrize("kw", [KW, RANDOMISED], ids=["straight", "randomised-robot-offset+gait"])
def test_each_vector_env_equals_its_single_env_through_truncation_and_autoreset(kw):
    k = 1 if kw is KW else 3
    actions = np.random.default_rng(1).uniform(-1, 1, size=(STEPS, B, k)).astype(np.float32)
    venv = gym.make_vec(ENV_ID, num_envs=B, vectorization_mode="vector_entry_point", max_episode_steps=LIMIT,
                        **kw)
    obs0, _ = venv.reset(seed=10)
    got = []
    for a in actions:
        obs, r, term, trunc, info = venv.step(a)
        got.append((obs, r, term, trunc))
    venv.close()
    want = single_runs(10, actions, kw)
    for k in range(STEPS):
        for i in range(B):
            o, r, te, tr = want[i][k]
            np.testing.assert_array_equal(got[k][0][i], o)
            assert got[k][1][i] == r and got[k][2][i] == te and got[k][3][i] == tr
    # the autoreset step: after the truncation at step LIMIT, reward 0 and fresh flags
    trunc = np.array([g[3] for g in got])
    assert trunc[LIMIT - 1].all() and not trunc[LIMIT].any()
    assert np.all(np.array([g[1] for g in got])[LIMIT] == 0.0)


def test_per_env_seeds_and_a_reset_mask():
    venv = PathFollowingVectorEnv(num_envs=2, **KW)
    a, _ = venv.reset(seed=[5, 5])
    np.testing.assert_array_equal(a[0], a[1])
    b, _ = venv.reset(seed=5)
    np.testing.assert_array_equal(b[0], a[0])
    assert not np.array_equal(b[0], b[1])
    venv.step(np.zeros((2, 1), np.float32))
    before = venv._obs.copy()
    c, _ = venv.reset(seed=[None, 5], options={"reset_mask": np.array([False, True])})
    np.testing.assert_array_equal(c[0], before[0])
    np.testing.assert_array_equal(c[1], a[0])
