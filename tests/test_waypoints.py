"""The waypoint path: a polyline whose corners are blended by arcs, checked as tests/test_paths.py checks
the stock paths (tangent = derivative, projection = global minimiser, look-ahead = arc length), plus the
switching rule (the arcs) and its C kernel."""

import math

import numpy as np
import pytest

from snake_mj.controllers.waypoints import ARC, LINE, Waypoints
from snake_mj import ParameterError, native
from snake_mj.scenario import Scenario

CASES = [Waypoints(), Waypoints(points=((1.0, -1.0), (3.0, 2.0), (0.0, 4.0), (-2.0, 1.0)), radius=0.6),
         Waypoints(points=((0.0, 0.0), (2.0, 0.0), (4.0, 0.0), (5.0, 1.0)), radius=0.5),   # a straight corner
         Waypoints(points=((0.0, 0.0), (3.0, 4.0)))]


def _ids(paths):
    return [f"{len(p.points)}pts-r{p.radius:g}" for p in paths]


def _span(path):
    return np.linspace(-3.0, path.length + 3.0, 4001)


@pytest.mark.parametrize("path", CASES, ids=_ids(CASES))
def test_tangent_is_the_derivative_of_the_point_and_has_unit_length(path):
    g, h = _span(path), 1e-6
    central = (path.point(g + h) - path.point(g - h)) / (2 * h)
    t = path.tangent(g)
    np.testing.assert_allclose(np.linalg.norm(t, axis=-1), 1.0, atol=1e-15)
    # the tangent is continuous (G1): the one-sided differences at a junction agree with it too
    np.testing.assert_allclose(central, t, atol=1e-6)           # measured 2e-10 (h = 1e-6)


@pytest.mark.parametrize("path", CASES, ids=_ids(CASES))
def test_point_and_tangent_are_continuous_across_pieces(path):
    for s0 in path.pieces[1:, 1]:
        below, above = s0 - 1e-12, s0 + 1e-12
        np.testing.assert_allclose(path.point(below), path.point(above), atol=1e-9)
        np.testing.assert_allclose(path.tangent(below), path.tangent(above), atol=1e-9)


@pytest.mark.parametrize("path", CASES, ids=_ids(CASES))
def test_curvature_is_the_rate_of_the_tangent_angle(path):
    g, h = _span(path)[1:-1], 1e-5
    angle = lambda x: np.unwrap(np.arctan2(path.tangent(x)[:, 1], path.tangent(x)[:, 0]))  # noqa: E731
    rate = (angle(g + h) - angle(g - h)) / (2 * h)
    kappa = path.curvature(g)
    # away from the junctions (where the curvature jumps between 0 and 1/R)
    near = np.min(np.abs(g[:, None] - path.pieces[None, 1:, 1]), axis=1) < 2 * h if len(path.pieces) > 1 \
        else np.zeros(g.size, bool)
    np.testing.assert_allclose(rate[~near], kappa[~near], atol=1e-6)
    arcs = path.pieces[path.pieces[:, 0] == ARC]
    assert set(np.round(np.abs(kappa[~near]), 12)) <= {0.0, round(1 / path.radius, 12)} | set()
    assert len(arcs) == sum(1 for k in range(1, len(path.points) - 1)
                            if not _collinear(path.points[k - 1], path.points[k], path.points[k + 1]))


def _collinear(a, b, c):
    return abs((b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])) < 1e-12


@pytest.mark.parametrize("path", CASES, ids=_ids(CASES))
def test_project_returns_the_global_minimiser(path, rng):
    grid = np.linspace(-15.0, path.length + 15.0, 100001)
    pts = path.point(grid)
    for p in rng.uniform(np.min(path.points, axis=0) - 3, np.max(path.points, axis=0) + 3, size=(60, 2)):
        gamma = path.project(p, gamma_hint=float(rng.uniform(0, path.length)))
        d = np.linalg.norm(p - path.point(gamma))
        d_grid = np.linalg.norm(pts - p, axis=1).min()
        assert d <= d_grid + 1e-12, (p, gamma)
        assert d >= d_grid - 6e-4          # the grid's spacing is below 6e-4 m
        # at the minimiser p - p_d is normal to the path (or p lies beyond no end: the path is unbounded)
        assert abs(np.dot(p - path.point(gamma), path.tangent(gamma))) < 1e-9


@pytest.mark.parametrize("path", CASES, ids=_ids(CASES))
def test_project_of_a_path_point_is_its_gamma_and_the_cross_track_is_signed(path):
    for g in np.linspace(-2.0, path.length + 2.0, 41):
        on = path.point(g)
        assert path.project(on, gamma_hint=g + 0.1) == pytest.approx(g, abs=1e-9)
        left = on + 0.05 * path.normal(g)
        gamma, e = path.cross_track(left, g)
        assert gamma == pytest.approx(g, abs=1e-9) and e == pytest.approx(0.05, abs=1e-12)


@pytest.mark.parametrize("path", CASES, ids=_ids(CASES))
def test_lookahead_moves_the_arc_length(path):
    for g in np.linspace(-1.0, path.length, 9):
        for d in (0.3, 2.0):
            g2 = path.lookahead(g, d)
            assert path.arc_length(g, g2) == pytest.approx(d, abs=1e-12)
            s = np.linspace(g, g2, 20001)
            travelled = np.linalg.norm(np.diff(path.point(s), axis=0), axis=1).sum()
            assert travelled == pytest.approx(d, rel=1e-7)


def test_the_arcs_are_the_documented_fillets():
    """The arc at P_k starts and ends R tan(|beta|/2) from P_k, and passes R (1/cos(beta/2) - 1) from it;
    beyond the ends the path continues along the first and last segments."""
    path = CASES[1]
    pts = np.asarray(path.points)
    for k in range(1, len(pts) - 1):
        u0 = (pts[k] - pts[k - 1]) / np.linalg.norm(pts[k] - pts[k - 1])
        u1 = (pts[k + 1] - pts[k]) / np.linalg.norm(pts[k + 1] - pts[k])
        beta = math.atan2(u0[0] * u1[1] - u0[1] * u1[0], float(u0 @ u1))
        d = path.radius * math.tan(abs(beta) / 2)
        arc = path.pieces[2 * k - 1]
        assert arc[0] == ARC and arc[2] == pytest.approx(path.radius * abs(beta), rel=1e-12)
        np.testing.assert_allclose(path.point(arc[1]), pts[k] - d * u0, atol=1e-12)
        np.testing.assert_allclose(path.point(arc[1] + arc[2]), pts[k] + d * u1, atol=1e-12)
        gamma = path.project(pts[k])
        assert np.linalg.norm(pts[k] - path.point(gamma)) == pytest.approx(
            path.radius * (1 / math.cos(beta / 2) - 1), rel=1e-12)
        assert path.curvature(arc[1] + 0.5 * arc[2]) == pytest.approx(math.copysign(1 / path.radius, beta))
    np.testing.assert_allclose(path.point(-2.0), pts[0] - 2.0 * (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0]))
    end = path.length + 1.5
    np.testing.assert_allclose(path.point(end), pts[-1] + 1.5 * (pts[-1] - pts[-2]) / np.linalg.norm(pts[-1] - pts[-2]),
                               atol=1e-12)
    assert path.pieces[0, 0] == LINE and path.pieces[-1, 0] == LINE


@pytest.mark.parametrize("points,radius,name,words", [
    (((0.0, 0.0),), 1.0, "path.points", "at least two"),
    (((0.0, 0.0), (0.0, 0.0), (1.0, 0.0)), 1.0, "path.points", "coincide"),
    (((0.0, 0.0), (2.0, 0.0), (0.0, 0.0)), 1.0, "path.points", "U-turn"),
    (((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), 2.0, "path.radius", "largest radius that fits all is 1 m"),
    (((0.0, 0.0), (1.0, 0.0)), -1.0, "path.radius", "> 0"),
])
def test_bad_waypoints_are_refused_naming_the_parameter(points, radius, name, words):
    with pytest.raises(ParameterError) as err:
        Waypoints(points=points, radius=radius)
    assert err.value.name == name and words in str(err.value)


def test_a_toml_scenario_names_the_waypoints(tmp_path):
    cfg = tmp_path / "wp.toml"
    cfg.write_text('[path]\nname = "waypoints"\npoints = [[0, 0], [4, 0], [4, 4]]\nradius = 1.0\n')
    s = Scenario.from_toml(cfg)
    assert s.path == Waypoints(points=((0.0, 0.0), (4.0, 0.0), (4.0, 4.0)), radius=1.0)
    assert Scenario.from_dict(s.to_dict()).path == s.path


@pytest.mark.skipif(not native.available(), reason="the C kernel needs the native library")
@pytest.mark.parametrize("path", CASES, ids=_ids(CASES))
def test_the_c_kernel_equals_the_python_geometry(path, rng):
    lib = native._library()
    kid = lib.snake_kernel_id(b"path", b"waypoints")
    p = np.array(path.c_params(), float)

    def c(op, *args):
        inp, out = np.array([*args, 0, 0, 0, 0][:4], float), np.zeros(2)
        assert lib.snake_path_eval(kid, p.ctypes.data, p.size, op, inp.ctypes.data, out.ctypes.data) == 0
        return out

    for g in np.linspace(-3.0, path.length + 3.0, 97):
        np.testing.assert_array_equal(c(1, g), path.point(g))
        np.testing.assert_array_equal(c(3, g), path.tangent(g))
        assert c(4, g)[0] == path.curvature(g)
        assert c(2, g, 0.7)[0] == path.lookahead(g, 0.7)
    lo, hi = np.min(path.points, axis=0) - 3, np.max(path.points, axis=0) + 3
    for xy in rng.uniform(lo, hi, size=(300, 2)):
        hint = float(rng.uniform(0, path.length))
        assert c(0, xy[0], xy[1], 1.0, hint)[0] == path.project(xy, hint)
        assert c(0, xy[0], xy[1], 0.0, 0.0)[0] == path.project(xy)
