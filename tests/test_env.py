"""The Gymnasium environment keeps Gymnasium's contract and says what it does (docs/learning.md)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import snake_mj.envs  # noqa: E402  (registers the env)
from snake_mj.controllers.policy import observation_size, policy_observation  # noqa: E402
from snake_mj.envs import ENV_ID, MAX_EPISODE_STEPS, PathFollowingEnv  # noqa: E402
from snake_mj.params import ParameterError  # noqa: E402
from snake_mj.scenario import Scenario  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def rollout(env, seed, actions, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [obs]
    rewards, infos = [], []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            break
    return np.array(out), np.array(rewards), infos


# the observation is unbounded by design (a cross-track error, rates: docs/learning.md), which the checker
# only warns about
@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is")
def test_the_registered_env_passes_gymnasiums_checker():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == MAX_EPISODE_STEPS
    assert isinstance(env.unwrapped, PathFollowingEnv)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_same_seed_and_actions_give_identical_observations_and_rewards():
    actions = np.random.default_rng(0).uniform(-1, 1, size=(30, 1)).astype(np.float32)
    a = rollout(PathFollowingEnv(), 7, actions)
    b = rollout(PathFollowingEnv(), 7, actions)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    c = rollout(PathFollowingEnv(), 8, actions)
    assert not np.array_equal(a[0][0], c[0][0])   # another seed, another start


def test_every_reward_term_is_in_info_and_they_sum_to_the_reward():
    env = PathFollowingEnv()
    env.reset(seed=1)
    for a in (0.5, -0.3, 1.0):
        _, r, _, _, info = env.step(np.array([a], np.float32))
        terms = {k: v for k, v in info.items() if k.startswith("reward_")}
        assert set(terms) == {"reward_progress", "reward_cross_track", "reward_heading", "reward_action",
                              "reward_termination"}
        assert r == pytest.approx(sum(terms.values()), abs=1e-12)
        assert info["reward_cross_track"] == pytest.approx(-abs(info["cross_track"]))
        assert info["reward_action"] == pytest.approx(-0.01 * a * a, rel=1e-6)
        assert info["phi0"] == pytest.approx(a * math.pi / 4, rel=1e-6)


def test_the_observation_is_the_heading_laws_context_of_the_current_instant():
    env = PathFollowingEnv()
    obs, _ = env.reset(seed=2)
    assert obs.shape == (observation_size(4),) == env.observation_space.shape
    s = env.observation_structure
    ctx = env._stepper.observe()
    np.testing.assert_array_equal(obs, policy_observation(ctx))
    assert obs[s["cross_track"]][0] == pytest.approx(ctx.cross_track)
    np.testing.assert_allclose(obs[s["heading_error"]], [math.sin(ctx.heading_error), math.cos(ctx.heading_error)])
    np.testing.assert_array_equal(obs[s["joint_angles"]], ctx.q)
    assert sum(sl.stop - sl.start for sl in s.values()) == obs.size


def test_reset_options_override_each_draw_and_the_draws_come_from_np_random():
    env = PathFollowingEnv(scenario={"path": "straight"})
    _, info = env.reset(seed=3, options={"start_distance": 1.5, "start_direction": math.pi / 2, "heading": 0.2})
    state = env._stepper.sim.state
    p0 = np.asarray(env.scenario.path.point(0.0))
    np.testing.assert_allclose(state.cm - p0, [0.0, 1.5], atol=1e-12)
    assert state.heading == pytest.approx(float(env.scenario.path.tangent_angle(0.0)) + 0.2)
    assert info["start"]["start_distance"] == 1.5
    # the remaining draws are unchanged by the overrides (every draw is taken, in order)
    _, plain = env.reset(seed=3)
    for key in ("phase", "friction_scale", "mass_scale"):
        assert plain["start"][key] == info["start"][key]
    _, again = env.reset(seed=3)
    assert again["start"] == plain["start"]
    _, bench = env.reset(seed=3, options={"scenario_start": True})
    np.testing.assert_allclose(env._stepper.sim.state.cm, env.scenario.initial_state().cm)


def test_friction_and_mass_randomisation_change_the_plant_and_the_mass_of_the_model():
    env = PathFollowingEnv(randomize={"friction_scale": (0.5, 1.5), "mass_scale": (0.8, 1.2)})
    _, info = env.reset(seed=4)
    fs, ms = info["start"]["friction_scale"], info["start"]["mass_scale"]
    assert 0.5 <= fs <= 1.5 and fs != 1.0 and 0.8 <= ms <= 1.2
    p = env._stepper.sim.params
    assert p.c_n == pytest.approx(20.0 * fs) and p.link_mass == pytest.approx(0.1 * ms)
    model = env._stepper.controller.robot
    assert model.c_n == 20.0 and model.link_mass == pytest.approx(0.1 * ms)
    env.reset(seed=5, options={"friction_scale": 1.0, "mass_scale": 1.0})
    assert env._stepper.sim.params == env.scenario.params()


def test_leaving_the_corridor_terminates_and_a_time_limit_truncates():
    env = PathFollowingEnv(scenario={"path": "straight"}, corridor=1.0)
    across = float(env.scenario.path.tangent_angle(0.0)) + math.pi / 2
    env.reset(seed=0, options={"start_distance": 1.2, "start_direction": across})
    _, r, term, trunc, info = env.step(np.zeros(1, np.float32))
    assert term and not trunc and info["reward_termination"] == -10.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, np.float32))
    short = gym.make(ENV_ID, max_episode_steps=3)
    short.reset(seed=0, options={"start_distance": 0.0})
    flags = [short.step(np.zeros(1, np.float32))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_the_offset_and_gait_mode_maps_the_action_onto_the_documented_bounds():
    env = PathFollowingEnv(action_mode="offset+gait")
    assert env.action_space.shape == (3,)
    env.reset(seed=0)
    lo = env.action_values([-1, -1, -1])
    hi = env.action_values([1, 1, 1])
    assert (lo["alpha"], lo["omega"]) == pytest.approx((math.pi / 12, math.pi / 5))
    assert (hi["alpha"], hi["omega"]) == pytest.approx((math.pi / 4, 4 * math.pi / 5))
    env.step(np.array([0.0, 1.0, -1.0], np.float32))
    gait = env._stepper.controller.gait
    assert (gait.alpha, gait.omega) == pytest.approx((math.pi / 4, math.pi / 5))


@pytest.mark.parametrize("kwargs,name", [
    ({"action_mode": "gait"}, "action_mode"),
    ({"control_rate": 0.0}, "control_rate"),
    ({"control_rate": 300.0}, "control_rate"),
    ({"reward_weights": {"speed": 1.0}}, "reward_weights.speed"),
    ({"randomize": {"start_distance": (2.0, 1.0)}}, "randomize.start_distance"),
    ({"corridor": -1.0}, "corridor"),
    ({"scenario": 3}, "scenario"),
    ({"render_mode": "human"}, "render_mode"),
])
def test_bad_arguments_are_parameter_errors_naming_the_field(kwargs, name):
    with pytest.raises(ParameterError) as err:
        PathFollowingEnv(**kwargs)
    assert err.value.name == name


def test_an_unknown_reset_option_is_refused():
    env = PathFollowingEnv()
    with pytest.raises(ParameterError) as err:
        env.reset(seed=0, options={"start": 1.0})
    assert err.value.name == "options.start"


def test_the_env_builds_in_a_fresh_process_from_a_plain_dict_without_importing_snake_mj():
    code = textwrap.dedent("""
        import gymnasium as gym, numpy as np
        env = gym.make("snake_mj.envs:snake_mj/PathFollowing-v0",
                       scenario={"path": {"name": "circle", "radius": 4.0}, "n_links": 5})
        obs, _ = env.reset(seed=0)
        obs, r, term, trunc, info = env.step(np.zeros(1, np.float32))
        print(obs.size, info["status"])
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [str(observation_size(5)), "completed"]


def test_a_scenario_from_a_toml_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('n_links = 6\n[path]\nname = "straight"\n')
    env = PathFollowingEnv(scenario=str(f))
    assert env.scenario.n_links == 6 and env.scenario.path.name == "straight"
    assert env.reset(seed=0)[0].shape == (observation_size(6),)
    assert isinstance(PathFollowingEnv(scenario=Scenario(n_links=3)).scenario, Scenario)


def test_rerun_rendering_writes_one_readable_recording_per_episode(tmp_path):
    from snake_mj import rrd

    env = PathFollowingEnv(render_mode="rerun", render_dir=tmp_path)
    for seed in (0, 1):
        _, info = env.reset(seed=seed)
        for _ in range(4):
            env.step(np.zeros(1, np.float32))
    t_end = env._stepper.t
    assert t_end == pytest.approx(info["t"] + 0.2)
    env.close()
    files = sorted(p.name for p in tmp_path.glob("*.rrd"))
    assert files == ["episode_0000.rrd", "episode_0001.rrd"]
    sig = rrd.read_signals(tmp_path / "episode_0001.rrd")
    assert sig["t"].size >= 19 and sig["t"][-1] == pytest.approx(t_end) and sig["t"][0] < info["t"] + 0.01


def test_rgb_array_renders_with_egl_or_says_what_is_missing():
    code = textwrap.dedent("""
        import numpy as np
        from snake_mj.envs import PathFollowingEnv
        env = PathFollowingEnv(render_mode="rgb_array", width=64, height=48)
        env.reset(seed=0)
        try:
            img = env.render()
        except RuntimeError as exc:
            print("error", "MUJOCO_GL" in str(exc))
        else:
            print("image", img.shape, img.dtype, int(img.std() > 0))
    """)
    for gl in ("egl", None):   # None: glfw without a display
        env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
        if gl is not None:
            env["MUJOCO_GL"] = gl
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120,
                             env=env)
        if gl == "egl" and "error" in out.stdout:
            continue   # no EGL on this machine: the clear error is what is asserted below
        assert out.returncode == 0, out.stderr
        if gl == "egl":
            assert out.stdout.split() == ["image", "(48,", "64,", "3)", "uint8", "1"]
        else:
            assert out.stdout.split() == ["error", "True"], out.stdout + out.stderr


@pytest.mark.slow   # 800 actions: ~3 s with the C stack, ~90 s without it
def test_the_pd_law_fed_through_the_action_follows_the_path_and_outscores_no_steering():
    """The action's sign and scale are the heading law's: phi0 = -sat(0.6 theta~) (the default pd law,
    as a policy of the observation) brings the snake onto the path; phi0 = 0 does not."""
    def episode(policy):
        env = PathFollowingEnv(scenario={"path": "straight"})
        obs, _ = env.reset(seed=0, options={"start_distance": 1.0, "start_direction": math.pi / 2 + 0.785,
                                            "heading": 0.5, "phase": 0.0})
        total = 0.0
        for _ in range(400):   # 20 s
            obs, r, term, trunc, info = env.step(np.array([policy(obs)], np.float32))
            total += r
            assert not term
        return total, abs(info["cross_track"])

    s = PathFollowingEnv().observation_structure["heading_error"]
    pd = episode(lambda o: -np.clip(0.6 * math.atan2(o[s][0], o[s][1]) / (math.pi / 4), -1, 1))
    zero = episode(lambda o: 0.0)
    assert pd[1] < 0.1 < zero[1]
    assert pd[0] > zero[0]


def test_the_env_is_registered_by_import_snake_mj_after_gymnasium_and_snake_mj_envs_is_cheap():
    code = textwrap.dedent("""
        import sys
        import snake_mj
        assert "gymnasium" not in sys.modules          # import snake_mj does not pull Gymnasium in
        import gymnasium as gym
        import snake_mj.envs
        assert "mujoco" not in sys.modules             # registering loads no simulator
        env = gym.make("snake_mj/PathFollowing-v0")
        print(type(env.unwrapped).__name__)
    """)
    after = textwrap.dedent("""
        import gymnasium as gym
        import snake_mj
        print(gym.spec("snake_mj/PathFollowing-v0").max_episode_steps)
    """)
    for src, want in ((code, "PathFollowingEnv"), (after, str(MAX_EPISODE_STEPS))):
        out = subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert out.returncode == 0, out.stderr
        assert out.stdout.split() == [want]


def test_a_run_that_stops_terminates_the_episode_with_the_last_finite_observation(monkeypatch):
    env = PathFollowingEnv()
    obs, _ = env.reset(seed=0)
    obs1, *_ = env.step(np.zeros(1, np.float32))
    monkeypatch.setattr(env._stepper, "advance", lambda duration: "diverged")
    obs2, r, term, trunc, info = env.step(np.zeros(1, np.float32))
    assert term and not trunc and info["status"] == "diverged"
    np.testing.assert_array_equal(obs2, obs1)
    assert info["reward_termination"] == -10.0 and r == pytest.approx(-10.0)


def test_reset_restores_the_parts_the_actions_changed():
    """An episode starts from the scenario's gait and a zero offset whatever the last one set: the same
    seed gives the same first observation after an offset+gait episode as in a fresh env."""
    env = PathFollowingEnv(action_mode="offset+gait")
    first, _ = env.reset(seed=9)
    for _ in range(3):
        env.step(np.array([1.0, 1.0, 1.0], np.float32))
    assert env._stepper.controller.gait.omega != env.scenario.gait.omega
    again, _ = env.reset(seed=9)
    np.testing.assert_array_equal(again, first)
    assert env._stepper.controller.gait == env.scenario.gait
    assert env._stepper.controller.heading_law.phi0 == 0.0
