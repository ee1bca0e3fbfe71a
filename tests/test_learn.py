"""``python -m snake_mj.learn`` and its export (the [rl] extra: skipped without torch and stable-baselines3)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

try:
    import gymnasium  # noqa: F401
    import stable_baselines3 as sb3
    import torch
except ImportError:   # the tests are marked rl: deselected by default, and skipped only where selected
    torch = sb3 = None

# the [rl] extra: left out of the default run (marker rl); skipped without torch and stable-baselines3
pytestmark = [pytest.mark.rl, pytest.mark.skipif(torch is None, reason="needs the rl extra (torch, "
                                                 "stable-baselines3): pip install '.[rl]'")]

from snake_mj.controllers.policy import load_policy, observation_size  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_exported_policy_equals_sb3s_deterministic_action(tmp_path):
    """The numpy export of a PPO MlpPolicy with VecNormalize's observation statistics gives SB3's
    ``predict(deterministic=True)`` to 1e-6 (the torch policy runs in float32)."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import snake_mj.envs  # noqa: F401
    from snake_mj.learn import export_policy

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("snake_mj/PathFollowing-v0")]), clip_obs=3.0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"net_arch": [32, 32], "activation_fn": torch.nn.Tanh})
    rng = np.random.default_rng(0)
    n = observation_size(4)
    venv.obs_rms.mean = rng.normal(0, 1, n)   # statistics off their initial values
    venv.obs_rms.var = rng.uniform(0.5, 2.0, n)
    with torch.no_grad():   # weights off their initial values; the output reaches past the bounds (the clip)
        for p in model.policy.parameters():
            p.copy_(torch.as_tensor(rng.normal(0, 0.3, size=tuple(p.shape)), dtype=p.dtype))
    export_policy(model, venv, tmp_path / "policy.npz", n_links=4, phi0_max=np.pi / 4, period=0.05)
    policy = load_policy(tmp_path / "policy.npz")
    raw = rng.normal(0, 2, size=(200, observation_size(4)))
    want, _ = model.predict(venv.normalize_obs(raw), deterministic=True)
    got = np.array([policy.action(x) for x in raw])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    assert np.any(np.abs(want) == 1.0) and np.any(np.abs(want) < 1.0)
    assert policy.obs_clip == 3.0 and not np.allclose(policy.obs_mean, 0.0)


@pytest.mark.slow   # two trainings in fresh processes: ~40 s
def test_the_learn_command_on_a_tiny_budget_writes_everything_and_is_seeded(tmp_path):
    def run(out):
        cmd = [sys.executable, "-m", "snake_mj.learn", "--out", str(out), "--seed", "3", "--timesteps", "256",
               "--num-envs", "2", "--n-steps", "64", "--batch-size", "64", "--episode-steps", "40",
               "--eval-duration", "1", "--eval-paths", "straight", "--quiet"]
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert r.returncode == 0, r.stderr
        return load_policy(out / "policy.npz")

    a = run(tmp_path / "a")
    for name in ("policy.npz", "curve.csv", "settings.json", "evaluation.json"):
        assert (tmp_path / "a" / name).is_file(), name
    rows = list(csv.DictReader(open(tmp_path / "a" / "curve.csv")))
    assert [int(r["timesteps"]) for r in rows] == [128, 256]
    assert any(int(r["episodes"]) > 0 for r in rows)   # 40-step episodes end within the budget
    settings = json.loads((tmp_path / "a" / "settings.json").read_text())
    assert settings["seed"] == 3 and "--seed 3" in settings["command"]
    assert settings["versions"]["torch"] == torch.__version__
    ev = json.loads((tmp_path / "a" / "evaluation.json").read_text())
    assert ev["runs"]["straight"]["status"] == "completed"
    b = run(tmp_path / "b")
    for wa, wb in zip(a.weights, b.weights):
        np.testing.assert_array_equal(wa, wb)   # same seed, same policy


def test_the_sb3_adapter_of_the_vector_env_equals_sb3s_dummy_vec_env_of_single_envs():
    """Same-step autoreset (SB3's convention) on the next-step vector env: observations, rewards, dones,
    terminal observations and truncation flags as DummyVecEnv gives them over single envs."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    import snake_mj.envs  # noqa: F401
    from snake_mj.learn import sb3_vec_env

    kw = {"scenario": {"path": "straight"}, "max_episode_steps": 3}
    a = sb3_vec_env(gym.make_vec("snake_mj/PathFollowing-v0", num_envs=2, vectorization_mode="vector_entry_point",
                                 **kw))
    b = DummyVecEnv([lambda: gym.make("snake_mj/PathFollowing-v0", **kw) for _ in range(2)])
    a.seed(4)
    b.seed(4)
    np.testing.assert_array_equal(a.reset(), b.reset())
    actions = np.random.default_rng(2).uniform(-1, 1, size=(7, 2, 1)).astype(np.float32)
    dones = []
    for act in actions:
        oa, ra, da, ia = a.step(act)
        ob, rb, db, ib = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)
        dones.append(db.copy())
        for x, y in zip(ia, ib):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            assert x["cross_track"] == y["cross_track"]
            if "terminal_observation" in y:
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
    assert [d.all() for d in dones] == [False, False, True, False, False, True, False]   # the 3-step limit
    a.close()
    b.close()
