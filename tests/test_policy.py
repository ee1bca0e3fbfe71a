"""The learned heading law ``policy`` is a part like any other and equals its source policy."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from snake_mj.controllers import make_part, registered
from snake_mj.controllers.policy import MLPPolicy, PolicyHeading, load_policy, observation_size, save_policy
from snake_mj.params import ParameterError
from snake_mj.scenario import Scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
N = 4


def random_policy(path, seed=0, hidden=(16, 16), n_links=N, period=0.05, **kw):
    rng = np.random.default_rng(seed)
    sizes = [observation_size(n_links), *hidden, 1]
    weights = [rng.normal(0, 1 / math.sqrt(a), size=(b, a)) for a, b in zip(sizes, sizes[1:])]
    biases = [rng.normal(0, 0.1, size=b) for b in sizes[1:]]
    save_policy(path, weights, biases, n_links=n_links, phi0_max=math.pi / 4, period=period, **kw)
    return weights, biases


def test_the_policy_is_registered_and_its_file_round_trips(tmp_path):
    assert "policy" in registered("heading")
    f = tmp_path / "policy.npz"
    w, b = random_policy(f, obs_mean=np.full(observation_size(N), 0.1), obs_std=np.full(observation_size(N), 2.0),
                         obs_clip=5.0, settings={"seed": 3})
    p = load_policy(f)
    assert isinstance(p, MLPPolicy) and p.settings == {"seed": 3} and p.period == 0.05
    x = np.random.default_rng(1).normal(size=observation_size(N))
    h = np.clip((x - 0.1) / 2.0, -5, 5)
    for i, (wi, bi) in enumerate(zip(w, b)):
        h = wi @ h + bi
        if i < len(w) - 1:
            h = np.tanh(h)
    np.testing.assert_allclose(p.mean(x), h, rtol=0, atol=1e-15)
    assert make_part("heading", "policy", file=str(f)).file == str(f)


@pytest.mark.parametrize("mutate,why", [
    (lambda d: d.pop("W1"), "missing layer"),
    (lambda d: d.update(format=2), "format"),
    (lambda d: d.update(action_mode="offset+gait"), "action mode"),
    (lambda d: d.update(W0=np.zeros((16, 3))), "do not chain"),
])
def test_a_bad_policy_file_is_a_parameter_error_naming_heading_file(tmp_path, mutate, why):
    f = tmp_path / "p.npz"
    random_policy(f)
    with np.load(f) as z:
        d = {k: z[k] for k in z.files}
    mutate(d)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **d)
    with pytest.raises(ParameterError, match=why) as err:
        PolicyHeading(file=str(bad))
    assert err.value.name == "heading.file"
    with pytest.raises(ParameterError) as err:
        PolicyHeading(file=str(tmp_path / "missing.npz"))
    assert err.value.name == "heading.file"


def test_a_policy_for_another_n_is_refused_when_the_run_starts(tmp_path):
    f = tmp_path / "p.npz"
    random_policy(f, n_links=5)
    with pytest.raises(ParameterError, match="N = 4"):
        Scenario(heading={"law": "policy", "file": str(f)}, duration=0.1).simulate()


def test_the_part_in_a_run_equals_the_env_driven_by_the_same_policy(tmp_path):
    """The policy part, run from a scenario in C (mixed: the part called back in Python), follows the same
    trajectory as the env stepped with the policy's deterministic actions from the same start."""
    gymnasium = pytest.importorskip("gymnasium")  # noqa: F841
    from snake_mj.envs import PathFollowingEnv

    f = tmp_path / "policy.npz"
    random_policy(f, seed=4)
    policy = load_policy(f)
    env = PathFollowingEnv()
    obs, first = env.reset(seed=0, options={"start_distance": 0.5, "heading": 0.3, "phase": 1.0})
    start = env._stepper.sim.state
    cms, phis = [env._stepper.sim.state.cm.copy()], []
    for _ in range(20):
        a = policy.action(obs)
        obs, _, term, _, info = env.step(a.astype(np.float32))
        assert not term
        phis.append(info["phi0"])
        cms.append(env._stepper.sim.state.cm.copy())
    sc = Scenario(heading={"law": "policy", "file": str(f)}, duration=1.0)
    from snake_mj.sim import Simulation

    sim = Simulation(sc.params(), sc.make_controller(), timestep=sc.timestep, control_period=sc.control_period)
    sim.reset(start, phase=1.0)
    assert sim.t == first["t"] > 0   # the same gait phase
    sim.advance(1.0)
    traj = sim.finish()
    from snake_mj import native

    assert traj.status == "completed" and traj.controller_backend == ("mixed" if native.available() else "python")
    # the env's sim keeps one row per action; this one every control instant from its start
    rows = np.arange(0, 1001, 50)
    np.testing.assert_allclose(traj.cm[rows], np.array(cms), rtol=0, atol=1e-9)
    # the env's offset is float32-rounded by the action space; the part's is the network's in float64
    np.testing.assert_allclose(traj.signal("phi0")[rows[:-1]], phis, rtol=0, atol=1e-6)


def test_the_part_holds_its_offset_over_the_policys_period(tmp_path):
    f = tmp_path / "policy.npz"
    random_policy(f, seed=2, period=0.01)
    traj = Scenario(heading={"law": "policy", "file": str(f)}, duration=0.05).simulate()
    phi0 = traj.signal("phi0")
    held = phi0[:50].reshape(5, 10)
    assert np.all(held == held[:, :1]) and len(set(held[:, 0].tolist())) > 1


def test_the_policy_runs_from_the_command_line(tmp_path):
    f = tmp_path / "policy.npz"
    random_policy(f, seed=1)
    out = subprocess.run([sys.executable, "-m", "snake_mj.run", "--heading-law", "policy", "--heading.file", str(f),
                          "--duration", "0.5", "--no-save", "--quiet", "--summary-json", str(tmp_path / "s.json")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    import json

    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["status"] == "completed"


def test_the_policy_runs_from_a_toml_scenario(tmp_path):
    f = tmp_path / "policy.npz"
    random_policy(f, seed=5)
    toml = tmp_path / "run.toml"
    toml.write_text(f'duration = 0.2\n[heading]\nlaw = "policy"\nfile = "{f}"\n[path]\nname = "circle"\n')
    sc = Scenario.from_toml(toml)
    assert sc.heading.name == "policy" and sc.heading.file == str(f)
    traj = sc.simulate()
    assert traj.status == "completed" and np.isfinite(traj.signal("phi0")).all()


@pytest.mark.slow   # a Dask LocalCluster in a fresh process: ~10 s
def test_the_policy_runs_in_a_sweep(tmp_path):
    f = tmp_path / "policy.npz"
    random_policy(f, seed=6)
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'[sweep]\nchunk_size = 2\n[base]\nduration = 0.5\nheading = {{law = "policy", file = "{f}"}}\n'
                    '[grid]\npath = ["straight", "circle"]\n')
    out = subprocess.run([sys.executable, "-m", "snake_mj.sweep", str(spec), "--out", str(tmp_path / "out"),
                          "--workers", "1"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    from snake_mj.sweep import read_runs

    table = read_runs(tmp_path / "out")
    assert table.column("path").to_pylist() == ["straight", "circle"]
    assert table.column("status").to_pylist() == ["completed", "completed"]


def test_a_run_with_the_policy_restores_from_a_snapshot_bit_for_bit(tmp_path):
    """The part's memory (held offset, count to the next evaluation) travels in the snapshot."""
    import pickle

    f = tmp_path / "policy.npz"
    random_policy(f, seed=7, period=0.03)
    sim = Scenario(heading={"law": "policy", "file": str(f)}, duration=1.0).simulation()
    sim.advance(0.125)   # between two evaluations of the policy
    snap = pickle.loads(pickle.dumps(sim.snapshot()))
    a = sim.advance(0.2)
    sim.restore(snap)
    b = sim.advance(0.2)
    np.testing.assert_array_equal(a.cm, b.cm)
    np.testing.assert_array_equal(a.signal("phi0"), b.signal("phi0"))
