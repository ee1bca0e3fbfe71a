"""What the laws benchmark runs: the laws, the paths, the cases, the seeded starts, one scenario per run.

Every run is ``Scenario(**law, **path, **case, **start)`` over the paper's robot, gait and joint law, for
``DURATION`` seconds of simulated time at 1 kHz control. The laws are the stock parts with their default
parameters unless a law sets one (the gains and their reasons are in each part's docstring and
``docs/benchmark.md``).

Seeded starts (``start``): for seed k of a path, ``numpy.random.default_rng((START_SEED, k))`` draws, in
this order, the offset magnitude d ~ U[0.5, 1.5] m, its side s = +-1 (left or right of the path, equally
likely), the heading error h ~ U[-pi/4, pi/4] against the path's direction at p_d(0) and the gait's phase
~ U[0, 2 pi). The snake starts straight and at rest with its CM at p_d(0) + s d n(0) (n the path's left
normal), so every path starts from the same initial cross-track errors (e(0) = s d where p_d(0) is the
closest point, which holds for every path here: the record keeps e(0)), and every law and case of a path
sees the same starts. The draw depends on the seed only, not on the path, the law or the case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from snake_mj.params import ParameterError
from snake_mj.scenario import Scenario

__all__ = ["CASES", "DURATION", "LAWS", "PATHS", "QUICK", "SEEDS", "START_SEED", "SUCCESS_TIME", "Case", "Law",
           "PathCase", "Run", "Start", "first_turn_end", "plan", "start"]

#: simulated time of each run [s]
DURATION = 200.0
#: seeded starts per cell (law x path x case)
SEEDS = 20
#: the first entropy word of every start's generator (the second is the seed)
START_SEED = 20261218
#: a run succeeds when |e| < 5 cm holds from a time at most this on to its end [s]
SUCCESS_TIME = 100.0
#: the look-ahead distance of ``cascaded-theorem`` [m]: twice the body length 2 N l = 1.12 m, above the
#: averaged model's |X / Y| = 1.87 m (``controllers.averaged``) that the source's condition on Delta is
#: stated with
THEOREM_DISTANCE = 2.24


@dataclass(frozen=True)
class Law:
    """A heading law with a guidance law: ``keys`` are scenario keys (``heading``, ``guidance``, their
    dotted parameters); ``title`` one line; ``sources`` where its equations come from."""

    name: str
    title: str
    keys: dict
    sources: str


@dataclass(frozen=True)
class PathCase:
    """A path of the benchmark; ``must_reach``: whether a run counts only once it has passed the end of
    the path's first turn (``first_turn_end``), so that a slow run on the straight first leg of the
    waypoints is not taken for one that followed the corners."""

    name: str
    keys: dict
    must_reach: bool = False


def first_turn_end(path, step: float = 0.01, length: float = 50.0) -> float | None:
    """The arc length from gamma = 0 to the end of the path's first stretch of nonzero curvature
    (sampled every ``step`` of gamma up to ``length``), or None if its curvature is 0 throughout or
    nonzero at gamma = 0."""
    g = np.arange(0.0, length, step)
    turning = np.abs(np.array([float(path.curvature(x)) for x in g])) > 1e-9
    if not turning.any() or turning[0]:
        return None
    first = int(np.argmax(turning))
    after = np.flatnonzero(~turning[first:])
    if not after.size:
        return None
    return float(path.arc_length(0.0, g[first + after[0]]))


@dataclass(frozen=True)
class Case:
    """A disturbance of the plant; ``keys(path)`` the scenario keys for a path (the incline is across it)."""

    name: str
    title: str
    values: dict = field(default_factory=dict)

    def keys(self, scenario: Scenario) -> dict:
        out = dict(self.values)
        if "incline" in out:   # downhill to the right of the path's direction at its start
            tx, ty = scenario.path.tangent(0.0)
            out["incline_direction"] = math.degrees(math.atan2(ty, tx)) - 90.0
        return out


LAWS = (
    Law("lookahead-pd", "look-ahead LOS (57)-(58) + saturated PD on φ0 (the default)",
        {"heading": "pd", "guidance": "lookahead"},
        "the paper's (57)-(58) with γ* + Δ; the PD offset law of this project (README)"),
    Law("ilos-pd", "integral LOS + saturated PD on φ0",
        {"heading": "pd", "guidance": "ilos"},
        "integral LOS of Børhaug, Pavlov, Pettersen, CDC 2008 (as cybergalactic/MSS GNC/ILOSpsi.m), on the "
        "tangent at the closest point of a curved path (this project's use; Lekkas and Fossen's law is course-ilos-pd); "
        "Kelasidi et al., IEEE T-RO 2017 for snake robots"),
    Law("los-pd-ff", "path-tangential LOS + saturated PD on φ0 with the low-passed curvature feed-forward",
        {"heading": "pd-ff", "guidance": "los", "guidance.feedforward": True},
        "baseline: the PD law plus the averaged model's steady-turn offset for θ̇_d (controllers/pdff.py); LOS "
        "as cascaded-ff's"),
    Law("alos-pd", "adaptive LOS + saturated PD on φ0",
        {"heading": "pd", "guidance": "alos"},
        "adaptive LOS of Fossen, IEEE TCST 2023 (as cybergalactic/MSS GNC/ALOSpsi.m), on the tangent at the "
        "closest point; its gain the same linearised loop as ilos-pd's"),
    Law("course-ilos-pd", "Lekkas and Fossen's course-based integral LOS + saturated PD on φ0",
        {"heading": "pd", "guidance": "course-ilos"},
        "Lekkas and Fossen, IEEE TCST 2014 (as cybergalactic/MSS GNC/ILOSchi.m); the course command given to the "
        "heading law; its gain the same linearised loop as ilos-pd's"),
    Law("cascaded", "cascaded: LOS + reference filter + averaged-model heading law, Δ = 0.25 m",
        {"heading": "cascaded", "guidance": "los", "guidance.feedforward": False},
        "Liljebäck, Haugstuen, Pettersen, IEEE TCST 2012 (law as albertomors/snekloc co_model.m); Δ below the "
        "theorem's |X/Y|"),
    Law("cascaded-theorem", "the cascaded law at Δ = 2.24 m, inside its theorem's hypothesis Δ > |X/Y|",
        {"heading": "cascaded", "guidance": "los", "guidance.feedforward": False,
         "guidance.distance": THEOREM_DISTANCE},
        "Liljebäck, Haugstuen, Pettersen, IEEE TCST 2012 (law as albertomors/snekloc co_model.m); Δ = 2 N l "
        "(twice the body length) > |X/Y| = 1.87 m"),
    Law("cascaded-ff", "cascaded heading law + path-tangential LOS with the low-passed curvature feed-forward",
        {"heading": "cascaded", "guidance": "los", "guidance.feedforward": True},
        "LOS of Breivik and Fossen 2004/2005 (closest-point form as MSS GNC/LOSchi.m) with the Serret-Frenet "
        "rate of the path angle, low-passed; the cascaded heading law"),
    Law("cascaded-ilos", "cascaded heading law + integral LOS with the low-passed curvature feed-forward",
        {"heading": "cascaded", "guidance": "ilos", "guidance.feedforward": True},
        "Børhaug et al.'s integral LOS on the path tangent with the low-passed curvature feed-forward; the "
        "cascaded heading law"),
    Law("cascaded-ilos-raw", "as cascaded-ilos with the feed-forward unfiltered (T_r = 0)",
        {"heading": "cascaded", "guidance": "ilos", "guidance.feedforward": True,
         "guidance.rate_time_constant": 0.0},
        "as cascaded-ilos; the feed-forward from the instantaneous CM velocity, not low-passed (the source's "
        "law only ever uses a filtered reference rate)"),
)

PATHS = (
    PathCase("straight", {"path": "straight"}),
    PathCase("slope", {"path": "slope"}),
    PathCase("circle", {"path": "circle"}),
    PathCase("sine", {"path": "sine"}),
    PathCase("waypoints", {"path": "waypoints"}, must_reach=True),
)

CASES = (
    Case("nominal", "nominal: the plant is the controller's model"),
    Case("incline", "5° incline across the path (downhill to the right of its start direction)",
         {"incline": 5.0}),
    Case("friction", "friction mismatch: the plant's c_t, c_n are 1.3 times the model's",
         {"friction_mismatch": 0.3}),
    Case("torque", "joint torque limit 0.4 N m (the steady gait needs about 0.33 N m)",
         {"torque_limit": 0.4}),
    Case("coulomb", "anisotropy ratio c_n/c_t = 10 instead of 20 and Coulomb friction μ_t = 0.05, μ_n = 0.3 on "
         "(plant and controller's model alike)", {"c_n": 10.0, "mu_t": 0.05, "mu_n": 0.3}),
)

#: the quick version (for CI): three laws, two paths, two cases, two seeds, 10 s; its numbers mean nothing
QUICK = {"laws": ("lookahead-pd", "ilos-pd", "cascaded"), "paths": ("straight", "circle"),
         "cases": ("nominal", "incline"), "duration": 10.0, "seeds": 2}


@dataclass(frozen=True)
class Start:
    """A seeded start: the offset magnitude d [m] and side s (+1 left, -1 right of the path), the heading
    error h [rad] against the path's direction at p_d(0), the gait's phase [rad]."""

    seed: int
    offset: float
    side: int
    heading: float
    phase: float

    def keys(self, scenario: Scenario) -> dict:
        """The scenario keys of this start on ``scenario``'s path: the CM at p_d(0) + s d n(0), heading
        chi_p(0) + h, the serpenoid's phase."""
        path = scenario.path
        normal = np.asarray(path.normal(0.0), float)
        tx, ty = np.asarray(path.tangent(0.0), float)
        error = -self.side * self.offset * normal          # p~(0) = p_d(0) - p(0)
        return {"initial_error_x": float(error[0]), "initial_error_y": float(error[1]),
                "initial_heading": math.atan2(ty, tx) + self.heading, "gait.phase": self.phase}


def start(seed: int) -> Start:
    """The seeded start ``seed`` (module docstring)."""
    rng = np.random.default_rng((START_SEED, seed))
    offset = float(rng.uniform(0.5, 1.5))
    side = 1 if rng.random() < 0.5 else -1
    heading = float(rng.uniform(-math.pi / 4, math.pi / 4))
    phase = float(rng.uniform(0.0, 2 * math.pi))
    return Start(seed, offset, side, heading, phase)


@dataclass(frozen=True)
class Run:
    """One run of the benchmark: its id, the law, path and case names, the start, and its scenario."""

    id: str
    law: Law
    path: str
    case: Case
    start: Start
    scenario: Scenario


def plan(quick: bool = False, seeds: int | None = None, duration: float | None = None) -> list[Run]:
    """The runs of the benchmark (or of its quick version), laws x paths x cases x seeds, in a fixed
    order; ``seeds`` and ``duration`` override the defaults (``SEEDS``, ``DURATION`` or ``QUICK``'s)."""
    laws = [law for law in LAWS if not quick or law.name in QUICK["laws"]]
    paths = [p for p in PATHS if not quick or p.name in QUICK["paths"]]
    cases = [c for c in CASES if not quick or c.name in QUICK["cases"]]
    duration = duration if duration is not None else QUICK["duration"] if quick else DURATION
    seeds = seeds if seeds is not None else QUICK["seeds"] if quick else SEEDS
    if not (isinstance(seeds, int) and seeds >= 1):
        raise ParameterError("seeds", seeds, "an integer >= 1")
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError("duration", duration, "a finite number > 0 [s]")
    runs = []
    for path in paths:
        base = Scenario(duration=duration, **path.keys)
        for case in cases:
            for k in range(seeds):
                st = start(k)
                for law in laws:
                    scenario = Scenario(duration=duration, **path.keys, **law.keys, **case.keys(base),
                                        **st.keys(base))
                    runs.append(Run(f"{path.name}-{case.name}-{law.name}-s{k:02d}", law, path.name, case, st,
                                    scenario))
    return runs
