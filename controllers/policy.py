"""A learned heading law: a trained policy (a small MLP in plain numpy) as the part ``policy``.

The policy sees what a heading law sees. ``policy_observation(ctx)`` builds its input from a
``HeadingContext`` (or any object with the same attributes); the Gymnasium environment
(``snake_mj.envs``) builds its observation with this one function from the same signals at the same
instant, so a policy trained there runs here unchanged:

==================  =======  =====================================================================
name                size     value (path-relative; ``OBSERVATION_SCALES`` divides each)
==================  =======  =====================================================================
cross_track         1        e [m] (eq. 56's cross-track error; > 0 left of the path), / 1 m
heading_error       2        sin theta~, cos theta~ (theta~ = wrap(theta_d - theta_bar))
heading_rate        1        theta_bar' [rad/s], / 1 rad/s
velocity            2        p' in the frame of theta_d: along, across [m/s], / 0.1 m/s
joint_angles        N-1      q [rad], / 1 rad
joint_rates         N-1      q' [rad/s], / 1 rad/s
gait                2(N-1)   S(t) [rad] and S'(t) [rad/s] of the gait (eq. 28 without phi0), / 1
==================  =======  =====================================================================

``PolicyHeading`` (``--heading-law policy --heading.file DIR/policy.npz``) loads the file written by
``python -m snake_mj.learn`` (format below), evaluates the network every ``period`` seconds of the
policy (the control interval it was trained at, stored in the file) and holds its offset in between,
exactly as the environment holds an action: phi0 = phi0_max * clip(mu(obs), -1, 1), phi0' = phi0'' = 0
(a piecewise-constant offset, as ``ConstantOffset`` gives the joint law (29)). ``mu`` is the network's
deterministic action (the mean of a Gaussian policy). No torch at run time.

The file (``numpy.savez``): ``format`` (1), ``activation`` ("tanh" or "relu"), ``n_layers`` L,
``W0, b0, ..., W{L-1}, b{L-1}`` (W_i of shape (out, in): y = W x + b, the activation between layers,
none after the last), ``obs_mean``, ``obs_std`` (the input is (obs - mean) / std, clipped to
+-``obs_clip``; mean 0, std 1, clip inf when the policy was trained without normalisation),
``n_links``, ``action_mode`` ("offset": one output), ``phi0_max`` [rad], ``period`` [s], and free-form
``settings`` (JSON text: how it was trained).
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass

import numpy as np

from .heading import HeadingLaw, Offset
from .parts import param, register
from snake_mj.params import ParameterError

__all__ = ["ACTIVATIONS", "OBSERVATION_SCALES", "MLPPolicy", "PolicyHeading", "load_policy",
           "observation_size", "observation_structure", "policy_observation", "save_policy"]

#: the divisor of each group of the observation (its typical magnitude, so that inputs are O(1))
OBSERVATION_SCALES = {"cross_track": 1.0, "heading_error": 1.0, "heading_rate": 1.0, "velocity": 0.1,
                      "joint_angles": 1.0, "joint_rates": 1.0, "gait": 1.0}
#: the scales in the order of the groups (the observation's hot path reads this tuple)
_SCALES = tuple(OBSERVATION_SCALES.values())
FORMAT = 1
ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}


def observation_structure(n_links: int) -> dict[str, slice]:
    """Name -> slice of each group of the observation for N = ``n_links`` (see the module docstring)."""
    nj = int(n_links) - 1
    if nj < 1:
        raise ParameterError("n_links", n_links, "an integer >= 2")
    sizes = {"cross_track": 1, "heading_error": 2, "heading_rate": 1, "velocity": 2, "joint_angles": nj,
             "joint_rates": nj, "gait": 2 * nj}
    out, at = {}, 0
    for name, size in sizes.items():
        out[name] = slice(at, at + size)
        at += size
    return out


def observation_size(n_links: int) -> int:
    """Length of the observation for N = ``n_links``: 6 + 4 (N - 1)."""
    return 6 + 4 * (int(n_links) - 1)


def policy_observation(ctx) -> np.ndarray:
    """The policy's input (float64, ``observation_size(N)``) from a ``HeadingContext`` ``ctx``.

    Reads ``cross_track``, ``heading_error``, ``heading_rate``, ``theta_d``, ``cm_velocity``, ``q``,
    ``q_dot`` and ``gait`` (S, S', S''). Needs a path: without one (NaN theta_d) the values are NaN.
    """
    sc = _SCALES
    nj = len(ctx.q)
    out = np.empty(6 + 4 * nj)
    c, s = math.cos(ctx.theta_d), math.sin(ctx.theta_d)
    v = ctx.cm_velocity
    vx, vy = float(v[0]), float(v[1])
    he = ctx.heading_error   # sin and cos need no wrapping
    out[0] = ctx.cross_track / sc[0]
    out[1], out[2] = math.sin(he), math.cos(he)
    out[3] = ctx.heading_rate / sc[2]
    out[4], out[5] = (c * vx + s * vy) / sc[3], (-s * vx + c * vy) / sc[3]
    out[6:6 + nj] = ctx.q
    out[6 + nj:6 + 2 * nj] = ctx.q_dot
    out[6 + 2 * nj:6 + 3 * nj] = ctx.gait[0]
    out[6 + 3 * nj:] = ctx.gait[1]
    if sc[4] != 1.0 or sc[5] != 1.0 or sc[6] != 1.0:
        out[6:6 + nj] /= sc[4]
        out[6 + nj:6 + 2 * nj] /= sc[5]
        out[6 + 2 * nj:] /= sc[6]
    return out


@dataclass(frozen=True, eq=False)
class MLPPolicy:
    """A trained policy as plain arrays; ``action(obs)`` is its deterministic action in [-1, 1]^k.

    Attributes: weights, biases (lists of arrays, W_i of shape (out, in)), activation name, obs_mean,
    obs_std, obs_clip (input normalisation), n_links, action_mode, phi0_max [rad], period [s],
    settings (dict).
    """

    weights: tuple
    biases: tuple
    activation: str
    obs_mean: np.ndarray
    obs_std: np.ndarray
    obs_clip: float
    n_links: int
    action_mode: str
    phi0_max: float
    period: float
    settings: dict

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """The network's output mu(obs) (before clipping to the action bounds)."""
        x = np.clip((np.asarray(obs, float) - self.obs_mean) / self.obs_std, -self.obs_clip, self.obs_clip)
        act = ACTIVATIONS[self.activation]
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = w @ x + b
            if i < last:
                x = act(x)
        return x

    def action(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action, clip(mu(obs), -1, 1) (what SB3's ``predict(deterministic=True)``
        returns for a Box action space of [-1, 1])."""
        return np.clip(self.mean(obs), -1.0, 1.0)


def save_policy(path, weights, biases, *, activation: str = "tanh", obs_mean=None, obs_std=None,
                obs_clip: float = math.inf, n_links: int, action_mode: str = "offset",
                phi0_max: float, period: float, settings: dict | None = None) -> None:
    """Write a policy file (the format of the module docstring); ``load_policy`` reads it back."""
    if activation not in ACTIVATIONS:
        raise ParameterError("activation", activation, "one of " + ", ".join(ACTIVATIONS))
    if len(weights) != len(biases) or not weights:
        raise ParameterError("weights", len(weights), f"as many weight matrices as biases ({len(biases)}), >= 1")
    n_in = observation_size(n_links)
    arrays = {}
    for i, (w, b) in enumerate(zip(weights, biases)):
        arrays[f"W{i}"], arrays[f"b{i}"] = np.asarray(w, float), np.asarray(b, float)
    mean = np.zeros(n_in) if obs_mean is None else np.asarray(obs_mean, float)
    std = np.ones(n_in) if obs_std is None else np.asarray(obs_std, float)
    np.savez(path, format=FORMAT, activation=activation, n_layers=len(weights), obs_mean=mean, obs_std=std,
             obs_clip=float(obs_clip), n_links=int(n_links), action_mode=action_mode,
             phi0_max=float(phi0_max), period=float(period), settings=json.dumps(settings or {}), **arrays)
    _load_cached.cache_clear()


def load_policy(path) -> MLPPolicy:
    """Read and check a policy file; ParameterError naming ``heading.file`` if it cannot be used."""
    path = os.fspath(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ParameterError("heading.file", path, f"a policy file written by python -m snake_mj.learn "
                             f"({exc.strerror})") from None
    return _load_cached(path, st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, mtime_ns: int, size: int) -> MLPPolicy:
    def bad(why: str):
        return ParameterError("heading.file", path, f"a policy file written by python -m snake_mj.learn ({why})")

    try:
        with np.load(path, allow_pickle=False) as z:
            f = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise bad(f"not a numpy .npz file: {exc}") from None
    need = {"format", "activation", "n_layers", "obs_mean", "obs_std", "obs_clip", "n_links", "action_mode",
            "phi0_max", "period"}
    missing = sorted(need - set(f))
    if missing:
        raise bad("missing " + ", ".join(missing))
    if int(f["format"]) != FORMAT:
        raise bad(f"format {int(f['format'])}, this version reads {FORMAT}")
    activation = str(f["activation"])
    if activation not in ACTIVATIONS:
        raise bad(f"activation {activation!r}")
    n_layers, n_links = int(f["n_layers"]), int(f["n_links"])
    try:
        weights = tuple(np.asarray(f[f"W{i}"], float) for i in range(n_layers))
        biases = tuple(np.asarray(f[f"b{i}"], float) for i in range(n_layers))
    except KeyError as exc:
        raise bad(f"missing layer {exc}") from None
    width = observation_size(n_links)
    for i, (w, b) in enumerate(zip(weights, biases)):
        if w.ndim != 2 or b.shape != (w.shape[0],) or w.shape[1] != width:
            raise bad(f"layer {i}: W {w.shape}, b {b.shape} do not chain from an input of {width}")
        width = w.shape[0]
    mode = str(f["action_mode"])
    if mode != "offset" or width != 1:
        raise bad(f"action mode {mode!r} with {width} outputs; the heading law runs 'offset' policies "
                  "(one output, phi0)")
    std = np.asarray(f["obs_std"], float)
    if f["obs_mean"].shape != (observation_size(n_links),) or std.shape != f["obs_mean"].shape or \
            not np.all(std > 0):
        raise bad("obs_mean/obs_std of the wrong shape, or std <= 0")
    period = float(f["period"])
    if not (math.isfinite(period) and period > 0):
        raise bad(f"period {period}")
    settings = json.loads(str(f["settings"])) if "settings" in f else {}
    return MLPPolicy(weights=weights, biases=biases, activation=activation, obs_mean=np.asarray(f["obs_mean"],
                     float), obs_std=std, obs_clip=float(f["obs_clip"]), n_links=n_links, action_mode=mode,
                     phi0_max=float(f["phi0_max"]), period=period, settings=settings)


class _PolicyMemory:
    """The held offset and the control instants until the next evaluation."""

    __slots__ = ("policy", "hold", "count", "phi0", "demanded")

    def __init__(self, policy: MLPPolicy, hold: int):
        self.policy, self.hold, self.count = policy, hold, 0
        self.phi0 = self.demanded = 0.0


@register
@dataclass(frozen=True)
class PolicyHeading(HeadingLaw):
    """phi0 from a trained policy (``python -m snake_mj.learn``), held over the policy's period."""

    file: str = param("", "-", "policy file (DIR/policy.npz) written by python -m snake_mj.learn")

    name = "policy"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.file:
            load_policy(self.file)   # a bad file is an error when the part is made

    def init(self, setup) -> _PolicyMemory:
        if not self.file:
            raise ParameterError("heading.file", self.file, "a policy file (DIR/policy.npz) written by "
                                 "python -m snake_mj.learn")
        policy = load_policy(self.file)
        if setup.n_links is not None and setup.n_links != policy.n_links:
            raise ParameterError("heading.file", self.file, f"a policy for N = {setup.n_links} links (this one "
                                 f"was trained for N = {policy.n_links})")
        ratio = policy.period / setup.control_period
        hold = int(round(ratio))
        if hold < 1 or abs(ratio - hold) > 1e-9 * ratio:
            raise ParameterError("heading.file", self.file, f"a policy whose period ({policy.period:g} s) is a "
                                 f"whole multiple of the control period ({setup.control_period:g} s)")
        return _PolicyMemory(policy, hold)

    def __call__(self, ctx, mem: _PolicyMemory) -> Offset:
        if mem.count % mem.hold == 0:
            mu = mem.policy.mean(policy_observation(ctx))
            mem.demanded = float(mu[0]) * mem.policy.phi0_max
            mem.phi0 = float(np.clip(mu[0], -1.0, 1.0)) * mem.policy.phi0_max
        mem.count += 1
        return Offset(mem.phi0, phi0_demanded=mem.demanded)
