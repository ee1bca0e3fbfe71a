"""``PathFollowingEnv``: path following of the planar snake as a Gymnasium environment.

An application over ``snake_mj.Simulation`` (through ``snake_mj.envs.stepper``), beside the command
line: the agent chooses the joint offset phi0 of eq. (28) (and, in the ``offset+gait`` mode, the gait's
amplitude and frequency) every 1/``control_rate`` seconds; underneath, the scenario's 1 kHz stack
(guidance, gait, joint law (29), PFL (21), friction (10)-(16)) runs in C as in any run. The full
description (spaces, reward, episode, reset options, vector env) is ``docs/learning.md``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields
from pathlib import Path as FsPath

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from snake_mj.controllers.policy import observation_size, observation_structure, policy_observation
from snake_mj.params import ParameterError
from snake_mj.scenario import Scenario
from snake_mj.state import SnakeState

from .stepper import Stepper

__all__ = ["ACTION_MODES", "Randomization", "RewardWeights", "PathFollowingEnv", "make_scenario"]

ACTION_MODES = ("offset", "offset+gait")
#: reset options (each overrides one random draw; see ``Randomization``), and ``scenario_start``
RESET_OPTIONS = ("start_distance", "start_direction", "heading", "phase", "friction_scale", "mass_scale",
                 "scenario_start")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward's terms (per environment step; see ``docs/learning.md``).

    r = progress * ds - cross_track * |e| - heading * |theta~| - action * |a|^2 - termination * [terminated]

    ds [m]: arc length gained along the path by the CM's closest point during the step; e [m], theta~
    [rad]: after the step; a: the action in [-1, 1]^k.
    """

    progress: float = 10.0       # [1/m]
    cross_track: float = 1.0     # [1/m]
    heading: float = 0.5         # [1/rad]
    action: float = 0.01         # [-]
    termination: float = 10.0    # [-], once, when the episode is terminated (not truncated)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"reward_weights.{f.name}", v, "a finite number")
            object.__setattr__(self, f.name, float(v))


@dataclass(frozen=True)
class Randomization:
    """Ranges (lo, hi) of the draws at each reset, all from ``env.np_random`` (uniform).

    The CM starts at p_d(0) + d (cos psi, sin psi), d in ``start_distance`` [m], psi in
    ``start_direction`` [rad]; the snake starts straight and at rest with heading theta_bar(0) = the
    path's tangent angle at p_d(0) + ``heading`` [rad]; the gait starts at the phase ``phase`` [rad]
    (``Simulation.reset(phase=)``: the control instant nearest to phase / omega); the plant's c_t, c_n are
    scaled by ``friction_scale`` (a friction mismatch: the controller's model keeps the nominal friction)
    and the robot's link mass by ``mass_scale`` (the controller's model too). A range (x, x) is no draw.
    """

    start_distance: tuple = (0.0, 2.0)
    start_direction: tuple = (-math.pi, math.pi)
    heading: tuple = (-math.pi / 2, math.pi / 2)
    phase: tuple = (0.0, 2 * math.pi)
    friction_scale: tuple = (1.0, 1.0)
    mass_scale: tuple = (1.0, 1.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            try:
                lo, hi = (float(x) for x in v)
            except (TypeError, ValueError):
                raise ParameterError(f"randomize.{f.name}", v, "a pair (lo, hi) of finite numbers") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ParameterError(f"randomize.{f.name}", v, "a pair (lo, hi) of finite numbers, lo <= hi")
            if f.name in ("start_distance", "phase") and lo < 0:
                raise ParameterError(f"randomize.{f.name}", v, "a range of numbers >= 0")
            if f.name in ("friction_scale", "mass_scale") and lo <= 0:
                raise ParameterError(f"randomize.{f.name}", v, "a range of numbers > 0")
            object.__setattr__(self, f.name, (lo, hi))


def make_scenario(scenario) -> Scenario:
    """A ``Scenario`` from a Scenario, a dict of scenario keys, or the path of a TOML file (None: the
    paper's)."""
    if scenario is None:
        return Scenario()
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, dict):
        return Scenario.from_dict(scenario)
    if isinstance(scenario, (str, os.PathLike)):
        return Scenario.from_toml(scenario)
    raise ParameterError("scenario", type(scenario).__name__, "a Scenario, a dict of scenario keys or a TOML path")


def _weights(value) -> RewardWeights:
    if value is None:
        return RewardWeights()
    if isinstance(value, RewardWeights):
        return value
    if isinstance(value, dict):
        known = {f.name for f in fields(RewardWeights)}
        for k in value:
            if k not in known:
                raise ParameterError(f"reward_weights.{k}", value[k], "one of " + ", ".join(sorted(known)))
        return RewardWeights(**value)
    raise ParameterError("reward_weights", value, "a dict of weights or a RewardWeights")


def _randomization(value) -> Randomization:
    if value is None:
        return Randomization()
    if isinstance(value, Randomization):
        return value
    if isinstance(value, dict):
        known = {f.name for f in fields(Randomization)}
        for k in value:
            if k not in known:
                raise ParameterError(f"randomize.{k}", value[k], "one of " + ", ".join(sorted(known)))
        return Randomization(**value)
    raise ParameterError("randomize", value, "a dict of ranges or a Randomization")


def _check_range(name: str, value, positive: bool = True) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "a pair (lo, hi) of finite numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) or (positive and lo <= 0):
        raise ParameterError(name, value, "a pair lo < hi of finite numbers" + (" > 0" if positive else ""))
    return lo, hi


class PathFollowingEnv(gym.Env):
    """The snake follows the scenario's path; the agent steers it through the joint offset phi0.

    Args:
        scenario: a ``Scenario``, a dict of scenario keys (what a worker process receives), or a TOML
            path; default the paper's (slope path, Sec. 8 robot and gait). Its heading law is replaced
            by the action; its path, guidance, gait, robot, friction, disturbances stay.
        control_rate: actions per second [Hz] (default 20); 1/control_rate must be a whole number of the
            scenario's control periods (1 ms: the stack runs at 1 kHz underneath).
        action_mode: ``"offset"``: a in [-1, 1], phi0 = a phi0_max. ``"offset+gait"``: a in [-1, 1]^3,
            phi0 = a_0 phi0_max, alpha and omega mapped affinely from a_1, a_2 onto ``alpha_range`` and
            ``omega_range`` (the scenario's gait must be the serpenoid).
        phi0_max: the offset at |a| = 1 [rad] (default pi/4, the pd law's saturation).
        alpha_range: gait amplitude [rad] at a_1 = -1, +1 (default (pi/12, pi/4)).
        omega_range: gait angular frequency [rad/s] at a_2 = -1, +1 (default (pi/5, 4 pi/5)).
        reward_weights: a dict or ``RewardWeights``.
        randomize: a dict or ``Randomization`` of the reset's ranges.
        corridor: |e| beyond this [m] terminates the episode (default 5).
        render_mode: None, ``"rerun"`` (one ``.rrd`` per episode in ``render_dir``, written by the
            project's recorder: viewer-readable as the CLI's) or ``"rgb_array"`` (``mujoco.Renderer``: a
            top view 2.5 m above the CM with 4 m of the path as a yellow line; needs a GL backend, e.g.
            ``MUJOCO_GL=egl``).
        render_dir: where the ``rerun`` mode writes ``episode_0000.rrd``, ... (default ``runs/env``).
        width, height: the ``rgb_array`` image size [px].

    Observation: ``Box(6 + 4 (N - 1),)`` float64, ``controllers.policy.policy_observation`` of the
    heading law's context at the current instant; ``observation_structure`` names its slices.
    ``info``: each reward term as ``reward_<term>``, and ``t``, ``cross_track``, ``heading_error``,
    ``phi0``, ``progress``, ``status``.
    """

    metadata = {"render_modes": ["rerun", "rgb_array"], "render_fps": 20}

    def __init__(self, scenario=None, *, control_rate: float = 20.0, action_mode: str = "offset",
                 phi0_max: float = math.pi / 4, alpha_range=(math.pi / 12, math.pi / 4),
                 omega_range=(math.pi / 5, 4 * math.pi / 5), reward_weights=None, randomize=None,
                 corridor: float = 5.0, render_mode: str | None = None, render_dir="runs/env",
                 width: int = 640, height: int = 480):
        self.scenario = make_scenario(scenario)
        if action_mode not in ACTION_MODES:
            raise ParameterError("action_mode", action_mode, "one of " + ", ".join(ACTION_MODES))
        self.action_mode = action_mode
        if isinstance(control_rate, bool) or not isinstance(control_rate, (int, float)) or \
                not (math.isfinite(control_rate) and control_rate > 0):
            raise ParameterError("control_rate", control_rate, "a finite number > 0 [Hz]")
        self.control_rate = float(control_rate)
        self.dt = 1.0 / self.control_rate
        periods = self.dt / self.scenario.control_period
        self.hold = int(round(periods))
        if self.hold < 1 or abs(periods - self.hold) > 1e-9 * periods:
            raise ParameterError("control_rate", control_rate, f"a rate whose period is a whole multiple of the "
                                 f"scenario's control period ({self.scenario.control_period:g} s)")
        self.dt = self.hold * self.scenario.control_period
        if not (isinstance(phi0_max, (int, float)) and math.isfinite(phi0_max) and 0 < phi0_max <= math.pi):
            raise ParameterError("phi0_max", phi0_max, "a number in (0, pi] [rad]")
        self.phi0_max = float(phi0_max)
        self.alpha_range = _check_range("alpha_range", alpha_range)
        self.omega_range = _check_range("omega_range", omega_range)
        self.reward_weights = _weights(reward_weights)
        self.randomize = _randomization(randomize)
        if not (isinstance(corridor, (int, float)) and math.isfinite(corridor) and corridor > 0):
            raise ParameterError("corridor", corridor, "a finite number > 0 [m]")
        self.corridor = float(corridor)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ParameterError("render_mode", render_mode, "None, " + ", ".join(self.metadata["render_modes"]))
        self.render_mode = render_mode
        self.render_dir = FsPath(render_dir)
        self.width, self.height = int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": self.control_rate}

        n = self.scenario.n_links
        self.observation_structure = observation_structure(n)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(observation_size(n),), dtype=np.float64)
        k = 1 if action_mode == "offset" else 3
        self.action_space = spaces.Box(-1.0, 1.0, shape=(k,), dtype=np.float32)
        # rows kept: one per action (ten per second of simulated time more in the rerun mode, 100 Hz)
        every = self.hold if render_mode != "rerun" else max(1, int(round(0.01 / self.scenario.control_period)))
        self._every = every
        self._stepper = Stepper(self.scenario, sample_every=every)
        self._episode_key, self._episode_sc = None, None
        self._recorder = None
        self._renderer = None
        self._episode = -1
        self._obs = None
        self._ctx = None
        self._done = False

    # -- the action ------------------------------------------------------------------------------------
    def _clipped(self, action) -> np.ndarray:
        """The action as float64, clipped to [-1, 1]; ValueError for another shape."""
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != self.action_space.shape:
            raise ValueError(f"expected an action of shape {self.action_space.shape}, got {np.shape(action)}")
        return np.minimum(np.maximum(a, -1.0), 1.0)

    def action_values(self, action) -> dict[str, float]:
        """What an action sets: phi0 [rad], and alpha [rad], omega [rad/s] in the offset+gait mode."""
        a = self._clipped(action)
        out = {"phi0": float(a[0]) * self.phi0_max}
        if self.action_mode == "offset+gait":
            (a0, a1), (w0, w1) = self.alpha_range, self.omega_range
            out["alpha"] = a0 + (float(a[1]) + 1.0) * 0.5 * (a1 - a0)
            out["omega"] = w0 + (float(a[2]) + 1.0) * 0.5 * (w1 - w0)
        return out

    # -- reset -----------------------------------------------------------------------------------------
    def _draw(self, name: str, options: dict):
        lo, hi = getattr(self.randomize, name)
        drawn = lo if lo == hi else float(self.np_random.uniform(lo, hi))
        if name in options:
            v = options[name]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or \
                    not math.isfinite(float(v)):
                raise ParameterError(f"options.{name}", v, "a finite number")
            return float(v)
        return drawn

    def episode_scenario(self, friction_scale: float = 1.0, mass_scale: float = 1.0) -> Scenario:
        """The scenario of an episode: the env's, with the plant's c_t, c_n scaled by ``friction_scale``
        (as a friction mismatch: the controller's model keeps the nominal friction) and the link mass by
        ``mass_scale`` (the robot's: the controller's model has it too)."""
        if friction_scale == 1.0 and mass_scale == 1.0:
            return self.scenario
        sc = self.scenario
        key = (friction_scale, mass_scale)
        if self._episode_key != key:
            self._episode_key = key
            self._episode_sc = sc.replace(friction_mismatch=(1.0 + sc.friction_mismatch) * friction_scale - 1.0,
                                          link_mass=sc.link_mass * mass_scale)
        return self._episode_sc

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        for key in options:
            if key not in RESET_OPTIONS:
                raise ParameterError(f"options.{key}", options[key], "one of " + ", ".join(RESET_OPTIONS))
        sc = self.scenario
        # every draw is taken, in this order, whatever is overridden (a seed gives the same stream)
        draws = {name: self._draw(name, options) for name in
                 ("start_distance", "start_direction", "heading", "phase", "friction_scale", "mass_scale")}
        episode = self.episode_scenario(draws["friction_scale"], draws["mass_scale"])
        path = episode.path
        if options.get("scenario_start"):
            state = sc.initial_state()
        else:
            start = np.asarray(path.point(0.0), float)
            d, psi = draws["start_distance"], draws["start_direction"]
            cm = start + d * np.array([math.cos(psi), math.sin(psi)])
            heading = float(path.tangent_angle(0.0)) + draws["heading"]
            state = SnakeState.straight(sc.n_links, cm=cm, heading=heading)
        self._close_episode()
        self._stepper.reset(state, phase=draws["phase"] if draws["phase"] else None, scenario=episode)
        self._episode += 1
        if self.render_mode == "rerun":
            self._open_recorder()
        self._ctx = self._stepper.observe()
        self._obs = policy_observation(self._ctx)
        self._gamma = self._ctx.gamma_closest
        self._done = False
        info = {"t": self._stepper.t, "cross_track": self._ctx.cross_track,
                "heading_error": self._ctx.heading_error, "status": self._stepper.status,
                "start": {k: draws[k] for k in draws}}
        return self._obs.copy(), info

    # -- step ------------------------------------------------------------------------------------------
    def step(self, action):
        a, values = self._act(action)
        return self._outcome(a, values, self._stepper.advance(self.dt))

    def _act(self, action):
        """Check the episode and set the action's parts (before the stepper advances)."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode terminated; call reset()")
        a = self._clipped(action)
        values = self.action_values(a)
        self._stepper.set_offset(values["phi0"])
        if self.action_mode == "offset+gait":
            self._stepper.set_gait(values["alpha"], values["omega"])
        return a, values

    def _outcome(self, a, values, status: str):
        """Observation, reward, terminated, truncated, info after the stepper advanced one action."""
        st, w = self._stepper, self.reward_weights
        terms = {"progress": 0.0, "cross_track": 0.0, "heading": 0.0,
                 "action": -w.action * float(a @ a), "termination": 0.0}
        terminated = status != "completed"
        ds = 0.0
        if not terminated:
            ctx = st.observe()
            obs = policy_observation(ctx)
            if not np.all(np.isfinite(obs)):
                terminated = True
            else:
                ds = float(st.path.arc_length(self._gamma, ctx.gamma_closest))
                self._gamma = ctx.gamma_closest
                terms["progress"] = w.progress * ds
                terms["cross_track"] = -w.cross_track * abs(ctx.cross_track)
                terms["heading"] = -w.heading * abs(ctx.heading_error)
                self._ctx, self._obs = ctx, obs
                terminated = abs(ctx.cross_track) > self.corridor
        if terminated:
            terms["termination"] = -w.termination
            self._done = True
        reward = float(sum(terms.values()))
        info = {f"reward_{k}": v for k, v in terms.items()}
        info.update(t=st.t, cross_track=self._ctx.cross_track, heading_error=self._ctx.heading_error,
                    progress=ds, status=status, **values)
        if terminated and self._recorder is not None:
            self._close_episode()
        return self._obs.copy(), reward, terminated, False, info

    # -- rendering -------------------------------------------------------------------------------------
    def _open_recorder(self) -> None:
        from snake_mj.recording import Recorder

        self.render_dir.mkdir(parents=True, exist_ok=True)
        save = self.render_dir / f"episode_{self._episode:04d}.rrd"
        self._recorder = Recorder.for_scenario(self.scenario, save=save, geometry_every=4,
                                               recording_name=f"episode {self._episode}")
        self._stepper.sim.recorder = self._recorder
        self.recording_path = save

    def _close_episode(self) -> None:
        rec, self._recorder = self._recorder, None
        if rec is None:
            return
        sim = self._stepper.sim
        try:
            sim.finish() if sim.status == "completed" else None
            rec.log_outcome(sim.trajectory)
        finally:
            sim.recorder = None
            rec.close()

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: give render_mode='rerun' or 'rgb_array'")
            return None
        if self.render_mode == "rerun":
            return None   # the recorder streams the episode as it runs
        return self._render_rgb()

    def _render_rgb(self) -> np.ndarray:
        import mujoco

        sim = self._stepper.sim
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(sim.plant.model, self.height, self.width)
            except Exception as exc:  # noqa: BLE001 - no GL context: say what to do
                raise RuntimeError(f"render_mode='rgb_array' needs an OpenGL backend for mujoco.Renderer "
                                   f"({type(exc).__name__}: {exc}); set MUJOCO_GL=egl or osmesa with that "
                                   "library installed, or use render_mode='rerun'") from None
        m, d = sim.plant.model, sim.plant.data
        mujoco.mj_forward(m, d)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        ctx = self._ctx
        cm = ctx.cm if ctx is not None else np.zeros(2)
        cam.lookat[:] = (cm[0], cm[1], 0.0)
        cam.distance = 2.5
        cam.elevation = -90.0
        cam.azimuth = 90.0
        self._renderer.update_scene(d, camera=cam)
        if ctx is not None:   # the path near the snake, as a line
            path = self._stepper.path
            g = ctx.gamma_closest
            pts = path.polyline(path.lookahead(g, -2.0), path.lookahead(g, 2.0), 40)
            scene = self._renderer.scene
            for a, b in zip(pts[:-1], pts[1:]):
                if scene.ngeom >= scene.maxgeom:
                    break
                geom = scene.geoms[scene.ngeom]
                mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.zeros(9),
                                    np.array([0.9, 0.9, 0.2, 1.0], np.float32))
                mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, 3.0, np.array([a[0], a[1], 0.0]),
                                     np.array([b[0], b[1], 0.0]))
                scene.ngeom += 1
        return self._renderer.render()

    def close(self) -> None:
        self._close_episode()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
