"""Properties of the path geometry that examples cannot reach (issue 21, point 2), on Hypothesis-drawn
paths of every kind and points anywhere near them. Each property is checked against a computation
written here from ``path.point`` alone (sampling, finite differences, polyline lengths), not against
another method of the same class:

* ``project`` is the *global* closest point: no sampled point of the path (densely, over a window that
  must contain the answer, refined by a bounded scalar minimization) is closer than p_d(gamma*);
* ``curvature`` is the turning rate of the tangent per metre: the central difference of the unwrapped
  tangent angle of p_d divided by the arc speed;
* the arcs of a waypoint path are tangent to their legs: each arc starts on leg k with leg k's direction
  and ends on leg k+1 with leg k+1's direction, at distance R from its centre throughout, and the path
  is continuous with a continuous tangent at every junction;
* ``lookahead(gamma, d)`` lies at arc length d: the length of the fine polyline of p_d between gamma and
  the answer is |d|, on the side of the sign of d.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from scipy.optimize import minimize_scalar  # noqa: E402

from snake_mj.controllers.paths import Circle, Sine, Slope, Straight  # noqa: E402
from snake_mj.controllers.waypoints import ARC, LINE, Waypoints  # noqa: E402
from tests.strategies import waypoint_paths  # noqa: E402

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                    phases=[Phase.explicit, Phase.generate, Phase.shrink],
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def any_path(draw):
    kind = draw(st.sampled_from(["slope", "straight", "circle", "sine", "waypoints"]))
    if kind == "slope":
        return Slope(kappa_1=draw(st.sampled_from([-1, 1])) * draw(st.floats(0.3, 3.0)),
                     kappa_2=draw(st.sampled_from([-1, 1])) * draw(st.floats(0.3, 3.0)))
    if kind == "straight":
        a = draw(st.floats(-math.pi, math.pi))
        return Straight(origin=(draw(st.floats(-2, 2)), draw(st.floats(-2, 2))),
                        direction=(draw(st.floats(0.2, 3.0)) * math.cos(a), draw(st.floats(0.2, 3.0)) * math.sin(a)))
    if kind == "circle":
        return Circle(center=(draw(st.floats(-2, 2)), draw(st.floats(-2, 2))), radius=draw(st.floats(0.3, 5.0)))
    if kind == "sine":
        return Sine(amplitude=draw(st.floats(0.0, 2.0)), wavelength=draw(st.floats(0.8, 8.0)))
    return draw(waypoint_paths())


def _window(path, p):
    """A gamma interval that contains every closest point of p (so that sampling it is a global search)."""
    if isinstance(path, Circle):
        return 0.0, 2 * math.pi * path.radius
    if isinstance(path, Sine):      # |gamma* - p_x| <= |p - p_d(p_x)| <= |p_y| + A
        reach = abs(p[1]) + path.amplitude + 1e-9
        return p[0] - reach, p[0] + reach
    if isinstance(path, Waypoints):
        reach = float(np.linalg.norm(p - np.asarray(path.points[0]))) + 1.0
        return -reach, path.length + float(np.linalg.norm(p - np.asarray(path.points[-1]))) + 1.0
    # a line: |gamma* - gamma0| <= |p - p_d(gamma0)| / speed, for gamma0 = 0
    speed = float(np.hypot(*path.tangent(0.0)))
    reach = float(np.linalg.norm(p - path.point(0.0))) / speed + 1.0
    return -reach, reach


def _brute_distance(path, p, lo, hi, n=4001):
    g = np.linspace(lo, hi, n)
    d = np.hypot(*(path.point(g) - p).T)
    best = float(d.min())
    k = int(d.argmin())
    a, b = g[max(k - 1, 0)], g[min(k + 1, n - 1)]
    res = minimize_scalar(lambda x: float(np.hypot(*(path.point(float(x)) - p))), bounds=(a, b), method="bounded",
                          options={"xatol": 1e-12})
    return min(best, float(res.fun))


@SETTINGS
@given(path=any_path(), x=st.floats(-6, 6), y=st.floats(-6, 6), hint=st.one_of(st.none(), st.floats(-10, 10)))
def test_the_projection_is_the_global_closest_point(path, x, y, hint):
    p = np.array([x, y])
    if isinstance(path, Waypoints):
        p = p + np.asarray(path.points[len(path.points) // 2])
    g = path.project(p, hint)
    got = float(np.hypot(*(path.point(g) - p)))
    lo, hi = _window(path, p)
    assert got <= _brute_distance(path, p, lo, hi) + 1e-9, (g, got)
    # and cross_track is that distance, signed by the left normal
    _, e = path.cross_track(p, hint)
    assert abs(e) == pytest.approx(got, abs=1e-9)


def _turning_rate(path, g, h=1e-5):
    a = [math.atan2(*path.tangent(x)[::-1]) for x in (g - h, g + h)]
    dphi = (a[1] - a[0] + math.pi) % (2 * math.pi) - math.pi
    return dphi / (2 * h) / float(np.hypot(*path.tangent(g)))


@SETTINGS
@given(path=any_path(), u=st.floats(0.0, 1.0))
def test_curvature_is_the_turning_rate_of_the_tangent(path, u):
    if isinstance(path, Waypoints):
        g = -1.0 + u * (path.length + 2.0)
        if np.min(np.abs(path.pieces[:, 1] - g)) < 1e-4:       # a junction: the rate jumps there
            return
    else:
        g = -5.0 + 10.0 * u
    # the central difference of the angle from p_d's own tangent, independently of ``curvature``
    kappa = float(path.curvature(g))
    assert kappa == pytest.approx(_turning_rate(path, g), rel=1e-5, abs=1e-5)


@SETTINGS
@given(path=waypoint_paths())
def test_waypoint_arcs_are_tangent_to_their_legs(path):
    pts = np.asarray(path.points, float)
    legs = np.diff(pts, axis=0)
    units = legs / np.hypot(legs[:, 0], legs[:, 1])[:, None]
    k = 0                                          # the leg a line piece runs on
    for row in path.pieces:
        kind, s0, length = row[0], row[1], row[2]
        if kind == LINE:
            np.testing.assert_allclose(path.tangent(s0 + 0.5 * length), units[k], atol=1e-12)
            k += 1
            continue
        assert kind == ARC
        start, end = path.point(s0), path.point(s0 + length)
        centre, radius = row[3:5], row[7]
        # the arc begins on leg k-1 (from P_{k-1} to P_k) with its direction, ends on leg k with its own
        for q, leg in ((start, k - 1), (end, k)):
            rel = q - pts[leg]
            assert abs(rel[0] * units[leg][1] - rel[1] * units[leg][0]) < 1e-9   # on the leg's line
            assert -1e-9 <= rel @ units[leg] <= np.hypot(*legs[leg]) + 1e-9       # between its ends
        np.testing.assert_allclose(path.tangent(s0), units[k - 1], atol=1e-9)
        np.testing.assert_allclose(path.tangent(s0 + length), units[k], atol=1e-9)
        inside = path.point(s0 + np.linspace(0, length, 7))
        np.testing.assert_allclose(np.hypot(*(inside - centre).T), radius, rtol=1e-12)
        assert radius == path.radius
    # G1 at every junction: the point and the tangent on both sides agree
    for s0 in path.pieces[1:, 1]:
        np.testing.assert_allclose(path.point(s0 - 1e-9), path.point(s0), atol=1e-8)
        np.testing.assert_allclose(path.tangent(np.nextafter(s0, -np.inf)), path.tangent(s0), atol=1e-9)


@SETTINGS
@given(path=any_path(), g=st.floats(-4, 4), d=st.floats(-3, 3).filter(lambda d: abs(d) > 1e-3))
def test_the_lookahead_point_lies_at_the_stated_arc_length(path, g, d):
    g2 = float(path.lookahead(g, d))
    assert (g2 - g) * d > 0                       # ahead for d > 0, behind for d < 0 (gamma increases)
    pts = path.point(np.linspace(g, g2, 20001))
    length = float(np.hypot(*np.diff(pts, axis=0).T).sum())
    assert length == pytest.approx(abs(d), rel=1e-6, abs=1e-9)
    assert path.arc_length(g, g2) == pytest.approx(d, rel=1e-9, abs=1e-9)
