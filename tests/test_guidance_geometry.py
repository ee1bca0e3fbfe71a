"""Guidance (57)-(58) on every path and every backend, from the geometry alone.

At recorded instants the path's closest point to the CM, the target a look-ahead Delta of arc length
further on (or gamma0 + rate t), the heading theta_d = atan2(p_d(gamma) - p) and the cross-track error
(e > 0 to the left of the direction of travel) are recomputed here by brute force: a dense search of
p_d(gamma) for the closest point and a fine polyline for the arc length. Nothing of ``snake_mj.paths``
is used but ``point`` (the definition of p_d, eq. 56), so a bug in the projection, the look-ahead or
the sign convention, in Python, in C or in the batch, fails here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from snake_mj.scenario import Scenario
from snake_mj.controllers import ConstantRate, Lookahead
from snake_mj.controllers.paths import Circle, Sine
from tests.backends import Case, case_params, in_python, run

MIXED = ("mixed", "python", "batch")
CASES = [
    Case("slope-lookahead", Scenario(duration=2.0)),
    Case("slope-lookahead-1.3", Scenario(lookahead=1.3, initial_error_x=-1.0, initial_error_y=1.5,
                                         initial_heading=2.0, duration=2.0)),
    Case("straight-lookahead", Scenario(path="straight", initial_error_y=-1.0, duration=2.0)),
    Case("circle-lookahead", Scenario(path="circle", duration=2.0)),
    Case("circle-inside", Scenario(path="circle", initial_error_x=1.0, initial_error_y=0.5, duration=2.0)),
    Case("sine-lookahead", Scenario(path="sine", initial_error_x=2.5, initial_error_y=0.3, duration=2.0)),
    Case("slope-rate", Scenario(gamma_law="rate", gamma_rate=0.3, duration=2.0)),
    Case("straight-rate", Scenario(path="straight", gamma_law="rate", gamma_rate=-0.2, duration=2.0)),
    Case("circle-rate", Scenario(path="circle", gamma_law="rate", gamma_rate=0.4, duration=2.0)),
    # the guidance, or the path, called back in Python from the C controller
    Case("slope-lookahead-mixed", Scenario(guidance=in_python(Lookahead()), duration=2.0), MIXED),
    Case("straight-rate-mixed", Scenario(path="straight", guidance=in_python(ConstantRate(rate=-0.2)),
                                         duration=2.0), MIXED),
    Case("circle-mixed", Scenario(path=in_python(Circle()), duration=2.0), MIXED),
    Case("sine-mixed", Scenario(path=in_python(Sine()), initial_error_x=2.5, initial_error_y=0.3,
                                duration=2.0), MIXED),
]


# --------------------------------------------------------------------------------- brute-force geometry

H = 1e-6   # central differences of p_d [path units]


def tangent(path, gamma: float) -> np.ndarray:
    """dp_d/dgamma by central differences of p_d (error ~1e-10 relative); gamma scalar or (k,)."""
    return (path.point(np.asarray(gamma) + H) - path.point(np.asarray(gamma) - H)) / (2 * H)


def closest(path, p, window: float = 12.0) -> float:
    """gamma* of the nearest point p_d(gamma*) to p: the best of a dense grid of gamma in [g0 - window,
    g0 + window] (g0: the CM's x for the sine, whose gamma is x, else 0), then the root of
    (p_d(gamma) - p) . p_d'(gamma) next to it. Asserts that no other local minimum is as near."""
    g0 = p[0] if path.name == "sine" else 0.0
    grid = np.linspace(g0 - window, g0 + window, 24001)
    pts = path.point(grid)
    d = np.linalg.norm(pts - p, axis=1)
    i = int(np.argmin(d))
    others = d[np.linalg.norm(pts - pts[i], axis=1) > 0.2]    # points of the path 0.2 m away from it
    assert others.size == 0 or others.min() > d[i] + 1e-3, "two nearest points: choose another state"
    slope = lambda g: float((path.point(g) - p) @ tangent(path, g))  # noqa: E731
    return brentq(slope, grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)], xtol=1e-15, rtol=1e-15)


NODES, WEIGHTS = np.polynomial.legendre.leggauss(64)


def advance(path, gamma: float, distance: float) -> float:
    """The gamma ``distance`` of arc length beyond ``gamma``: the root of int |p_d'| = distance, the
    integral by 64-point Gauss-Legendre (the paths are smooth over a look-ahead)."""
    def arc(g):
        x = gamma + (g - gamma) * (NODES + 1) / 2
        speed = np.linalg.norm(tangent(path, x), axis=-1)
        return (g - gamma) / 2 * WEIGHTS @ speed - distance

    hi = gamma + distance / np.linalg.norm(tangent(path, gamma))
    while arc(hi) < 0:
        hi += distance
    return brentq(arc, gamma, hi, xtol=1e-14, rtol=1e-15)


def cross_track(path, p, gamma: float) -> float:
    """Signed distance to p_d(gamma*): positive when p is to the left of the direction of travel."""
    t, r = tangent(path, gamma), p - path.point(gamma)
    return math.copysign(float(np.linalg.norm(r)), t[0] * r[1] - t[1] * r[0])


def target_gamma(sc: Scenario, path, t: float, gamma_closest: float) -> float:
    """The gamma law: closest point + Delta of arc length, or gamma0 + rate t."""
    law = sc.guidance
    if law.name == "lookahead":
        return advance(path, gamma_closest, law.distance)
    assert law.name == "rate"
    return law.gamma0 + law.rate * t


def rows(r):
    return sorted(set(range(0, r.t.size, 100)) | {r.t.size - 1})


# --------------------------------------------------------------------------------- the checks

@pytest.mark.parametrize("case,backend", case_params(CASES))
def test_theta_d_points_at_the_target(case, backend):
    """theta_d = atan2(p_yd(gamma) - p_y, p_xd(gamma) - p_x) (eqs. 57-58) with gamma from the gamma law
    (closest point + Delta of arc length, or gamma0 + rate t); and the recorded gamma names that point."""
    r, sc = run(case, backend), case.scenario
    assert r.status == "completed"
    path = sc.make_path()
    worst_theta = worst_gamma = 0.0
    for k in rows(r):
        p = r.cm[k]
        gamma = target_gamma(sc, path, r.t[k], closest(path, p))
        d = path.point(gamma) - p
        miss = math.remainder(r.theta_d[k] - math.atan2(d[1], d[0]), 2 * math.pi)
        worst_theta = max(worst_theta, abs(miss))
        # gamma names the target point (on the circle, gamma and gamma + 2 pi r name the same one)
        worst_gamma = max(worst_gamma, float(np.linalg.norm(path.point(r.gamma[k]) - path.point(gamma))))
    # measured, every backend: theta_d 4.1e-10 rad (circle), 5.7e-11 (straight), 1.3e-11 (slope, sine),
    # 0 (the rate law); the target point 4.0e-10 m (circle). Most of it is the rounding of the central
    # differences
    assert worst_theta < 1e-8 and worst_gamma < 1e-8


@pytest.mark.parametrize("case,backend", case_params(CASES))
def test_cross_track_is_the_signed_distance_to_the_path(case, backend):
    """e = +-|p - p_d(gamma*)| at the closest point gamma*, positive to the left of the direction of travel."""
    r, sc = run(case, backend), case.scenario
    path = sc.make_path()
    worst = max(abs(r.cross_track[k] - cross_track(path, r.cm[k], closest(path, r.cm[k]))) for k in rows(r))
    assert worst < 1e-14          # measured 4.4e-16 m on every backend


#: the cross-track error at t = 0, by hand: p(0) = p_d(0) - (p~_x(0), p~_y(0))
START = {
    # slope: p = (-3, -2), travel along (-1, 1/2), left normal (-1/2, -1) / |.|: (1.5 + 2) / sqrt(1.25)
    "slope-lookahead": 3.5 / math.sqrt(1.25),
    # the x axis travelled toward +x, p = (-3, 1): one metre to the left
    "straight-lookahead": 1.0,
    # counter-clockwise circle of radius 2 about 0, p = (2, 0) - (3, 2) = (-1, -2): outside, to the right
    "circle-lookahead": 2.0 - math.sqrt(5.0),
    # p = (2, 0) - (1, 0.5) = (1, -0.5): inside, to the left
    "circle-inside": 2.0 - math.sqrt(1.25),
}


@pytest.mark.parametrize("case,backend", case_params([c for c in CASES if c.id in START]))
def test_cross_track_sign_at_the_start(case, backend):
    """The sign convention by hand: e > 0 to the left of the direction of travel, on each path."""
    r = run(case, backend)
    assert r.cross_track[0] == pytest.approx(START[case.id], abs=1e-14)    # measured 4.4e-16 m
