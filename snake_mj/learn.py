"""Train a heading policy with PPO on the path-following environment: ``python -m snake_mj.learn``.

``python -m snake_mj.learn --out DIR [--seed S] [--timesteps T] [--num-envs B] [--scenario FILE]``
trains stable-baselines3's PPO (CPU torch, one torch thread) on ``snake_mj/PathFollowing-v0`` in the
``offset`` action mode (phi0 at 20 Hz), vectorised over B envs (the native vector env on one
``SimulationBatch``, through an SB3 ``VecEnv`` adapter), with SB3's normalisation of the
observation and the reward, seeded by S (the envs are seeded S, S + 1, ...; SB3 and torch by S), and
writes into DIR:

* ``policy.npz``: the trained policy as plain numpy weights with its input normalisation
  (``controllers.policy``'s format; ``--heading-law policy --heading.file DIR/policy.npz`` runs it);
* ``curve.csv`` and ``curve.png``: the learning curve (per rollout: environment steps, wall time, the
  mean return and length of the episodes finished in the last 100, their mean final |e|);
* ``settings.json``: the command, the arguments, the PPO hyperparameters, the versions, the wall time;
* ``evaluation.json``: the trained policy run as the ``policy`` part from the benchmark's start
  (``snake_mj.benchmark.suite``: the CM at p_d(0) - (3, 2) m, heading 0) on each of ``--eval-paths`` for
  ``--eval-duration`` seconds, with the benchmark's metrics (``snake_mj.metrics``), including the
  paths it was not trained on.

Needs the ``[rl]`` extra (gymnasium, stable-baselines3, torch); nothing else in snake-mj imports torch.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from snake_mj import command

__all__ = ["DEFAULTS", "export_policy", "main", "train"]

#: the defaults of the command (PPO's hyperparameters are SB3's where not listed)
DEFAULTS = {
    "timesteps": 500_000,     # ~12 min: 40,960 steps took 58 s on the quiet 2-core machine (docs/learning.md)
    "num_envs": 8,
    "n_steps": 256,           # per env and rollout: 2048 steps per update
    "batch_size": 256,
    "n_epochs": 10,
    "learning_rate": 3e-4,
    "gamma": 0.995,           # 20 Hz: a horizon of about 200 actions, 10 s
    "gae_lambda": 0.95,
    "net_arch": [64, 64],
    "episode_steps": 1000,    # 50 s episodes in training (the registered limit)
    "start_distance": [0.0, 4.0],   # covers the benchmark's start, 3.6 m from p_d(0)
    "eval_duration": 200.0,   # the benchmark's
    "eval_paths": ["straight", "slope", "circle", "sine"],
}


def _require():
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise command.Failure(f"python -m snake_mj.learn needs the [rl] extra (pip install 'snake-mj[rl]'): "
                              f"{exc}") from None


def export_policy(model, vecnormalize, path, *, n_links: int, phi0_max: float, period: float,
                  settings: dict | None = None) -> None:
    """Write an SB3 PPO ``MlpPolicy`` (and the observation statistics of its ``VecNormalize``, if any) as
    ``controllers.policy``'s numpy file: the actor's layers (``mlp_extractor.policy_net``, then
    ``action_net``) and (obs - mean) / sqrt(var + eps) clipped to +-clip_obs."""
    import torch

    from snake_mj.controllers.policy import save_policy

    policy = model.policy
    layers = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    acts = {type(m).__name__ for m in policy.mlp_extractor.policy_net if not isinstance(m, torch.nn.Linear)}
    activation = {"Tanh": "tanh", "ReLU": "relu"}.get(acts.pop() if len(acts) == 1 else "", None)
    if activation is None and layers:
        raise ValueError(f"unsupported activations {acts}: tanh or relu")
    layers.append(policy.action_net)
    weights = [lin.weight.detach().cpu().double().numpy() for lin in layers]
    biases = [lin.bias.detach().cpu().double().numpy() for lin in layers]
    mean = std = None
    clip = math.inf
    if vecnormalize is not None and vecnormalize.norm_obs:
        rms = vecnormalize.obs_rms
        mean = np.asarray(rms.mean, float)
        std = np.sqrt(np.asarray(rms.var, float) + vecnormalize.epsilon)
        clip = float(vecnormalize.clip_obs)
    save_policy(path, weights, biases, activation=activation or "tanh", obs_mean=mean, obs_std=std,
                obs_clip=clip, n_links=n_links, action_mode="offset", phi0_max=phi0_max, period=period,
                settings=settings)


def sb3_vec_env(venv):
    """An SB3 ``VecEnv`` over a Gymnasium vector env with next-step autoreset (``PathFollowingVectorEnv``):
    SB3's own convention, an ended env reset in the same step (its last observation in
    ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]``), by a ``reset_mask`` reset of the
    ended envs (so the vector env does not autoreset them again)."""
    from stable_baselines3.common.vec_env import VecEnv

    class GymnasiumVectorEnv(VecEnv):
        def __init__(self, v):
            self.v = v
            super().__init__(v.num_envs, v.single_observation_space, v.single_action_space)

        def reset(self):
            seeds = list(self._seeds) if any(s is not None for s in self._seeds) else None
            obs, _ = self.v.reset(seed=seeds)
            self._reset_seeds()
            self._reset_options()
            return obs

        def step_async(self, actions) -> None:
            self._actions = np.asarray(actions).reshape(self.v.action_space.shape)

        def step_wait(self):
            obs, rewards, term, trunc, infos = self.v.step(self._actions)
            done = term | trunc
            keys = [k for k, v in infos.items() if not k.startswith("_") and not isinstance(v, dict)]
            out = [{k: infos[k][i] for k in keys if infos[f"_{k}"][i]} for i in range(self.num_envs)]
            for i in range(self.num_envs):
                out[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                if done[i]:
                    out[i]["terminal_observation"] = obs[i].copy()
            if done.any():
                fresh, _ = self.v.reset(options={"reset_mask": done})
                obs[done] = fresh[done]
            return obs, rewards.astype(np.float32), done, out

        def close(self) -> None:
            self.v.close()

        def _which(self, indices):
            return [self.v.envs[i] for i in self._get_indices(indices)]

        def get_attr(self, attr_name, indices=None):
            return [getattr(e, attr_name) for e in self._which(indices)]

        def set_attr(self, attr_name, value, indices=None) -> None:
            for e in self._which(indices):
                setattr(e, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [getattr(e, method_name)(*args, **kwargs) for e in self._which(indices)]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._which(indices)]

    return GymnasiumVectorEnv(venv)


PROG = "python -m snake_mj.learn"


def _parser() -> argparse.ArgumentParser:
    p = command.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, metavar="DIR", help="directory for policy.npz, the curve, settings")
    p.add_argument("--seed", type=int, default=0, help="seed of the envs, SB3 and torch (default 0)")
    p.add_argument("--timesteps", type=int, default=DEFAULTS["timesteps"],
                   help=f"environment steps to train (default {DEFAULTS['timesteps']})")
    p.add_argument("--num-envs", type=int, default=DEFAULTS["num_envs"],
                   help=f"envs stepped together (default {DEFAULTS['num_envs']})")
    p.add_argument("--n-steps", type=int, default=DEFAULTS["n_steps"], help="steps per env and rollout")
    p.add_argument("--batch-size", type=int, default=DEFAULTS["batch_size"])
    p.add_argument("--episode-steps", type=int, default=DEFAULTS["episode_steps"],
                   help=f"actions per training episode (default {DEFAULTS['episode_steps']}, 50 s at 20 Hz)")
    p.add_argument("--vec", choices=("batch", "dummy"), default="batch",
                   help="batch (default): the native vector env on one SimulationBatch (2 C threads); dummy: "
                        "SB3's DummyVecEnv of single envs")
    p.add_argument("--scenario", metavar="FILE", help="TOML scenario of the env (default: the paper's, slope path)")
    p.add_argument("--eval-duration", type=float, default=DEFAULTS["eval_duration"],
                   help="simulated seconds of each evaluation run (0: no evaluation)")
    p.add_argument("--eval-paths", default=",".join(DEFAULTS["eval_paths"]),
                   help="comma-separated paths of the evaluation from the benchmark's start")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _curve_png(rows: list[dict], out: Path) -> str | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "matplotlib is not installed: no curve.png"
    x = [r["timesteps"] for r in rows]
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    axes[0].plot(x, [r["ep_return_mean"] for r in rows])
    axes[0].set_ylabel("mean episode return")
    axes[1].plot(x, [r["ep_final_abs_e_mean"] for r in rows])
    axes[1].set_ylabel("mean final |e| [m]")
    axes[1].set_xlabel("environment steps")
    axes[0].set_title("PPO on snake_mj/PathFollowing-v0 (last 100 episodes)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return None


def evaluate(policy_file: Path, paths: list[str], duration: float, base: dict | None = None) -> dict:
    """The policy as the ``policy`` heading law from the benchmark's start on each path: metrics."""
    from snake_mj.metrics import run_metrics
    from snake_mj.scenario import Scenario

    out = {}
    for name in paths:
        sc = Scenario.from_dict({**(base or {}), "path": name, "heading": {"law": "policy", "file": str(policy_file)},
                                 "duration": duration})
        traj = sc.simulate(sample_every=50)
        out[name] = {"status": traj.status, **run_metrics(traj, sc.path)}
    return out


def train(args) -> dict:
    """Train, export and write everything into ``args.out``; returns the settings written."""
    _require()
    import gymnasium
    import stable_baselines3
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

    import snake_mj
    from snake_mj.envs import ENV_ID, make_scenario
    from snake_mj.progress import CountBar

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    scenario = make_scenario(args.scenario) if args.scenario else make_scenario(None)
    env_kwargs = {"scenario": scenario.to_dict(), "randomize": {"start_distance": DEFAULTS["start_distance"]}}

    if args.vec == "batch":   # one SimulationBatch on 2 C threads
        venv = sb3_vec_env(gymnasium.make_vec(ENV_ID, num_envs=args.num_envs, vectorization_mode="vector_entry_point",
                                              max_episode_steps=args.episode_steps, **env_kwargs))
    else:
        venv = DummyVecEnv([lambda: gymnasium.make(ENV_ID, max_episode_steps=args.episode_steps, **env_kwargs)
                            for _ in range(args.num_envs)])
    venv.seed(args.seed)
    venv = VecNormalize(VecMonitor(venv, info_keywords=("cross_track",)), norm_obs=True, norm_reward=True,
                        clip_obs=10.0, gamma=DEFAULTS["gamma"])
    hyper = {"n_steps": args.n_steps, "batch_size": args.batch_size, "n_epochs": DEFAULTS["n_epochs"],
             "learning_rate": DEFAULTS["learning_rate"], "gamma": DEFAULTS["gamma"],
             "gae_lambda": DEFAULTS["gae_lambda"],
             "policy_kwargs": {"net_arch": DEFAULTS["net_arch"], "activation_fn": "Tanh"}}
    model = PPO("MlpPolicy", venv, seed=args.seed, device="cpu", verbose=0,
                **{**hyper, "policy_kwargs": {"net_arch": DEFAULTS["net_arch"], "activation_fn": torch.nn.Tanh}})
    rows: list[dict] = []
    started = time.perf_counter()
    bar = CountBar(enabled=not args.quiet and sys.stderr.isatty(), label="training", unit="steps")

    class Curve(BaseCallback):
        def _on_step(self) -> bool:
            bar(self.num_timesteps, args.timesteps)
            return True

        def _on_rollout_end(self) -> None:
            eps = list(self.model.ep_info_buffer)
            rows.append({"timesteps": self.num_timesteps, "wall_s": time.perf_counter() - started,
                         "episodes": len(eps),
                         "ep_return_mean": float(np.mean([e["r"] for e in eps])) if eps else math.nan,
                         "ep_length_mean": float(np.mean([e["l"] for e in eps])) if eps else math.nan,
                         "ep_final_abs_e_mean": float(np.mean([abs(e["cross_track"]) for e in eps]))
                         if eps else math.nan})

    model.learn(total_timesteps=args.timesteps, callback=Curve(), progress_bar=False)
    bar.close()
    wall = time.perf_counter() - started
    inner = venv.venv.venv   # VecNormalize(VecMonitor(...))
    env0 = inner.v.envs[0] if args.vec == "batch" else inner.envs[0].unwrapped
    settings = {
        "command": "python -m snake_mj.learn " + " ".join(shlex.quote(a) for a in args.argv),
        "seed": args.seed, "timesteps": args.timesteps, "num_envs": args.num_envs,
        "episode_steps": args.episode_steps, "vec": args.vec, "algorithm": "PPO", "hyperparameters": hyper,
        "env": {"id": ENV_ID, "action_mode": "offset", "control_rate": env0.control_rate,
                "phi0_max": env0.phi0_max, **env_kwargs},
        "versions": {"snake_mj": snake_mj.__version__, "stable_baselines3": stable_baselines3.__version__,
                     "torch": torch.__version__, "gymnasium": gymnasium.__version__,
                     "numpy": np.__version__, "python": platform.python_version()},
        "wall_time_s": wall,
    }
    export_policy(model, venv, out / "policy.npz", n_links=scenario.n_links, phi0_max=env0.phi0_max,
                  period=env0.dt, settings=settings)
    with open(out / "curve.csv", "w", newline="") as fh:
        fields = ["timesteps", "wall_s", "episodes", "ep_return_mean", "ep_length_mean", "ep_final_abs_e_mean"]
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    note = _curve_png(rows, out / "curve.png")
    if note:
        settings["note"] = note
    command.write_atomic(out / "settings.json", json.dumps(settings, indent=2) + "\n")
    model.save(out / "sb3_model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    if args.eval_duration > 0:
        paths = [p for p in args.eval_paths.split(",") if p]
        base = _plant_keys(scenario)
        command.write_atomic(out / "evaluation.json", json.dumps(
            {"start": "the benchmark's: p(0) = p_d(0) - (3, 2) m, straight, at rest, heading 0",
             "duration": args.eval_duration,
             "runs": evaluate(out / "policy.npz", paths, args.eval_duration, base)}, indent=2) + "\n")
    venv.close()
    return settings


def _plant_keys(scenario) -> dict:
    """The robot, friction and disturbances of the training scenario (not its parts or duration)."""
    from snake_mj.scenario import PART_FIELDS

    return {k: v for k, v in scenario.to_dict().items() if k not in PART_FIELDS and k != "duration"}


def _body(argv, signals) -> int:
    from snake_mj.params import check_int

    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    args.argv = argv
    for name in ("timesteps", "num_envs", "n_steps", "batch_size", "episode_steps"):
        check_int(f"--{name.replace('_', '-')}", getattr(args, name), 1)
    command.check_output_dir(args.out, "--out")     # before any training: exit 2, nothing written
    _require()
    settings = train(args)
    if not args.quiet:
        command.say(f"trained {args.timesteps} steps in {settings['wall_time_s']:.0f} s; wrote {args.out}/policy.npz, "
                    "curve.csv, curve.png, settings.json" + (", evaluation.json" if args.eval_duration > 0 else ""))
    return command.EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """The command under the commands' contract (``snake_mj.command``, docs/reliability.md): exit 2 for bad
    input before anything is written, 130/143 on SIGINT/SIGTERM (an interrupted training writes no policy:
    the same command trains again), no child process left."""
    return command.Command(PROG, "the training's outputs").main(_body, argv)


if __name__ == "__main__":
    sys.exit(main())
