"""Every C kernel against its Python form on random inputs that visit every branch and flag (issue 21,
point 2).

The twin tests of ``tests/test_ccontrol.py`` compare the forms on a few fixed configurations and the
states their short runs happen to reach. Here Hypothesis draws the configuration (every stock heading law,
guidance and path with its flags: feed-forward on/off, the gait's mean cancelled or not, the speed's
low-pass on/off, the averaged-model constants computed or given) and a
*sequence* of states, so that the kernels' memories (the integral LOS's e_int, the cascaded law's filter,
unwrapped theta_d and low-passed speed,) evolve over several
control periods, and it aims the states at the branches a short run does not reach:

* the +-pi seam of the heading: the path's tangent, theta_d and the heading on either side of it;
* the cascaded law above its speed threshold (the CM moving fast along its heading) and below it;
* the pieces of the waypoint path: CM positions on the normals at the junctions of lines and arcs.

Both forms are evaluated at the very same state (``Plant.set_state``), one instant after another; every
recorded signal must agree to 1e-12 (relative to its size), as in test_ccontrol. An angle may differ by
exactly 2 pi only where it lies on the seam itself (|angle| within 1e-9 of pi), where either
representative is right.

The path kernels are also evaluated alone (``snake_path_eval``) on random arguments, at and next to the
junctions of the waypoint pieces (a strict or non-strict comparison there picks the other piece).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, reject, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from snake_mj import ParameterError, Plant, SnakeParams, SnakeState, build_model, native  # noqa: E402
from snake_mj.controllers import (CascadedHeading, ConstantOffset, ConstantRate, IntegralLOS,  # noqa: E402
                                  Lookahead, PathFollowingController, PathTangentialLOS,
                                  SaturatedHeadingPD, Serpenoid, ZeroOffset)
from snake_mj.controllers.paths import Circle, Sine, Slope, Straight  # noqa: E402
from snake_mj.controllers.waypoints import ARC, Waypoints  # noqa: E402

pytestmark = pytest.mark.skipif(not native.available(), reason="the C kernels need the native library")

from snake_mj import ccontrol as cc  # noqa: E402
from tests.strategies import seam_angle, waypoint_paths  # noqa: E402
from tests.test_ccontrol import RECORDED, _field, _python_instant  # noqa: E402

#: recorded angles [rad] that may sit on the +-pi seam
ANGLES = {"theta_d", "heading_error", "heading", "link_angles"}
PERIOD = 1e-3
#: no "explain" phase (it traces every line and made one failing example take minutes); shrinking kept
PHASES = [Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink]
SETTINGS = settings(max_examples=50, deadline=None, derandomize=True, database=None, phases=PHASES, report_multiple_bugs=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

_PLANTS: dict = {}


def _plant(n: int) -> Plant:
    if n not in _PLANTS:
        params = SnakeParams(n_links=n)
        _PLANTS[n] = (params, build_model(params))
    params, model = _PLANTS[n]
    return Plant(params, model)


@st.composite
def paths(draw):
    kind = draw(st.sampled_from(["straight-seam", "slope", "circle", "sine", "waypoints", "none"]))
    if kind == "straight-seam":           # travelled towards -x: its tangent angle is +-pi
        a = draw(seam_angle)
        return Straight(origin=(draw(st.floats(-2, 2)), draw(st.floats(-2, 2))), direction=(math.cos(a), math.sin(a)))
    if kind == "slope":
        k1 = draw(st.sampled_from([-1.0, 1.0, -2.0, 0.5])) * draw(st.floats(0.5, 2.0))
        return Slope(kappa_1=k1, kappa_2=draw(st.sampled_from([-1.0, 1.0])) * draw(st.floats(0.5, 3.0)))
    if kind == "circle":
        return Circle(center=(draw(st.floats(-1, 1)), draw(st.floats(-1, 1))), radius=draw(st.floats(0.5, 4.0)))
    if kind == "sine":
        return Sine(amplitude=draw(st.floats(0.0, 1.5)), wavelength=draw(st.floats(1.0, 6.0)))
    if kind == "waypoints":
        return draw(waypoint_paths())
    return None


@st.composite
def headings(draw):
    kind = draw(st.sampled_from(["pd", "zero", "constant", "cascaded"]))   # the paper's law has no kernel
    if kind == "pd":
        return SaturatedHeadingPD(k_p=draw(st.floats(0.1, 5.0)), k_d=draw(st.floats(0.0, 2.0)),
                                  phi0_max=draw(st.floats(0.05, 1.5)))
    if kind == "zero":
        return ZeroOffset()
    if kind == "constant":
        return ConstantOffset(phi0=draw(st.floats(-0.5, 0.5)))
    given_constants = draw(st.booleans())
    return CascadedHeading(k_theta=draw(st.floats(1.0, 100.0)), v_min=draw(st.floats(0.001, 0.2)),
                           speed_time_constant=draw(st.sampled_from([0.0, 0.01, 5.0])),
                           phi0_max=draw(st.floats(0.05, 1.5)), cancel_gait_mean=draw(st.booleans()),
                           lambda_1=draw(st.floats(1.0, 100.0)) if given_constants else 0.0,
                           lambda_2=draw(st.floats(1.0, 500.0)) if given_constants else 0.0,
                           omega_f=draw(st.floats(0.2, 5.0)))


@st.composite
def guidances(draw):
    kind = draw(st.sampled_from(["lookahead", "rate", "los", "ilos"]))
    if kind == "lookahead":
        return Lookahead(distance=draw(st.floats(0.05, 2.0)))
    if kind == "rate":
        return ConstantRate(rate=draw(st.floats(-0.5, 0.5)), gamma0=draw(st.floats(-3.0, 3.0)))
    if kind == "los":
        return PathTangentialLOS(distance=draw(st.floats(0.05, 2.0)), feedforward=draw(st.booleans()))
    return IntegralLOS(distance=draw(st.floats(0.05, 2.0)), sigma=draw(st.floats(0.005, 2.0)),
                       feedforward=draw(st.booleans()))


@st.composite
def cm_near(draw, path):
    """A CM near the path: on the normal of a random point, or of a junction of two waypoint pieces
    (exactly on it, or a rounding either side)."""
    if path is None:
        return np.array([draw(st.floats(-5, 5)), draw(st.floats(-5, 5))])
    if isinstance(path, Waypoints) and draw(st.booleans()):
        starts = path.pieces[:, 1]
        g = float(starts[draw(st.integers(0, len(starts) - 1))])
        g += draw(st.sampled_from([0.0, 1e-12, -1e-12, 1e-6, -1e-6]))
    elif isinstance(path, Waypoints):
        g = draw(st.floats(-2.0, path.length + 2.0))
    else:
        g = draw(st.floats(-6.0, 6.0))
    offset = draw(st.one_of(st.floats(-1.0, 1.0), st.sampled_from([0.0, 1e-9, -1e-9])))
    return path.point(g) + offset * path.normal(g)


@st.composite
def states(draw, path, n):
    """A state whose heading may sit on the seam and whose CM may move fast along its heading (above any
    speed threshold) or hardly at all."""
    heading = draw(seam_angle)
    speed = draw(st.one_of(st.floats(0.0, 0.001), st.floats(0.05, 0.5), st.floats(-0.3, 0.3)))
    side = draw(st.floats(-0.1, 0.1))
    cmv = speed * np.array([math.cos(heading), math.sin(heading)]) + side * np.array([-math.sin(heading),
                                                                                         math.cos(heading)])
    q = np.array(draw(st.lists(st.floats(-0.9, 0.9), min_size=n - 1, max_size=n - 1)))
    qd = np.array(draw(st.lists(st.floats(-2.0, 2.0), min_size=n - 1, max_size=n - 1)))
    return SnakeState(cm=draw(cm_near(path)), heading=heading, joint_angles=q, cm_velocity=cmv,
                      heading_rate=draw(st.floats(-1.0, 1.0)), joint_rates=qd)


def _same(key, got, want, scale):
    got, want = np.atleast_1d(np.asarray(got, float)), np.atleast_1d(np.asarray(want, float))
    assert got.shape == want.shape, key
    both_nan = np.isnan(got) & np.isnan(want)
    diff = np.where(both_nan, 0.0, got - want)
    if key in ANGLES:       # on the seam itself either representative is right
        on_seam = np.abs(np.abs(want) - math.pi) < 1e-9
        diff = np.where(on_seam, np.remainder(diff + math.pi, 2 * math.pi) - math.pi, diff)
    size = np.abs(np.nan_to_num(want)).max(initial=1.0)
    tol = 1e-12 * (scale if key == "torques" else max(1.0, size))
    assert np.all(np.abs(diff) <= tol) and not np.any(np.isnan(got) != np.isnan(want)), (key, got, want)


def _compare_over(make, path, n, sequence, t0):
    params = SnakeParams(n_links=n)
    plant = _plant(n)
    ctl, twin = make(), make()
    try:
        ctl.reset(PERIOD, params)
    except ParameterError as exc:     # e.g. an averaged model without forward speed: refused by both forms
        with pytest.raises(ParameterError):
            cc.compile_controller(twin, plant, strict=True).reset(PERIOD)
        reject()
        raise AssertionError("unreachable") from exc
    twin.reset(PERIOD, params)
    fast = cc.compile_controller(twin, plant, strict=True)
    fast.reset(PERIOD)
    assert fast.backend == "native"
    for k, state in enumerate(sequence):
        plant.set_state(state)
        t = t0 + k * PERIOD
        want = _python_instant(ctl, plant, t)
        code = fast(t)
        if not np.isfinite(want["torques"]).all():      # e.g. the pd law without a path: theta~ is NaN
            assert code == 4, cc.CODES.get(code)          # "the torques are not finite": the run stops alike
            return
        assert code == 0, (cc.CODES.get(code), fast.take_hook_error())
        tau_c = plant.data.ctrl[plant.idx.motors].copy()
        scale = max(1.0, np.abs(want["torques"]).max())
        _same("torques", tau_c, want["torques"], scale)
        for key in RECORDED:
            _same(key, _field(fast.record, n, key), want[key], scale)


@SETTINGS
@given(data=st.data())
def test_every_kernel_equals_its_python_form_over_random_sequences(data):
    path = data.draw(paths(), "path")
    heading = data.draw(headings(), "heading")
    guidance = data.draw(guidances(), "guidance") if path is not None else None
    n = data.draw(st.sampled_from([3, 4, 6]), "n")
    # a gait that moves the snake forward (else the cascaded law's averaged model is refused)
    gait = Serpenoid(alpha=data.draw(st.floats(0.2, 0.8)), omega=data.draw(st.floats(0.5, 3.0)),
                     delta=data.draw(st.floats(0.3, 1.5)))
    steps = data.draw(st.integers(1, 6), "steps")
    first = data.draw(states(path, n), "state")
    sequence = [first]
    for _ in range(steps - 1):            # the next instants: the same motion, a little further, or a jump
        if data.draw(st.booleans()):
            s = sequence[-1]
            sequence.append(SnakeState(cm=s.cm + PERIOD * s.cm_velocity, heading=s.heading + PERIOD * s.heading_rate,
                                       joint_angles=s.joint_angles, cm_velocity=s.cm_velocity,
                                       heading_rate=s.heading_rate, joint_rates=s.joint_rates))
        else:
            sequence.append(data.draw(states(path, n)))
    t0 = data.draw(st.floats(0.0, 100.0), "t0")
    kwargs = {} if guidance is None else {"guidance": guidance}

    def make():
        return PathFollowingController(path, heading, gait=gait, **kwargs)

    _compare_over(make, path, n, sequence, t0)


def test_the_cascaded_feedback_above_its_speed_threshold_with_integral_los_across_the_seam():
    """The case the twin runs never reach, by hand: a path towards -x (tangent angle pi), the CM left of
    it and moving fast along a heading just across the seam (-pi + 0.01), the cascaded law's feedback on
    (v_t > v_min from the first instant: no low-pass), the integral LOS's e_int growing over 20 periods.
    The forms agree, and the case does what it is meant to: the feedback is not saturated to zero and
    e_int has moved theta_d."""
    path = Straight(origin=(0.0, 0.0), direction=(-1.0, 0.0))
    n = 4
    seq = []
    for k in range(20):
        seq.append(SnakeState(cm=(-0.05 * k, 0.3), heading=-math.pi + 0.01, joint_angles=[0.2, -0.1, 0.05],
                              cm_velocity=(-0.2, -0.002), heading_rate=0.1, joint_rates=[0.3, 0.0, -0.3]))

    def make():
        return PathFollowingController(path, CascadedHeading(speed_time_constant=0.0, v_min=0.02),
                                       guidance=IntegralLOS(sigma=1.0, distance=0.5))

    _compare_over(make, path, n, seq, 3.0)
    params = SnakeParams(n_links=n)
    plant, ctl = _plant(n), make()
    ctl.reset(PERIOD, params)
    first = last = None
    for k, s in enumerate(seq):
        plant.set_state(s)
        v = _python_instant(ctl, plant, 3.0 + k * PERIOD)
        first = v if first is None else first
        last = v
    assert first["phi0_demanded"] != 0.0 and math.isfinite(first["phi0_demanded"])
    # e > 0 (left of a path towards -x is y < 0: here the CM is to the right, e < 0): e_int moves theta_d
    assert last["cross_track"] == pytest.approx(-0.3)
    assert abs(float(np.asarray(last["theta_d"])) - float(np.asarray(first["theta_d"]))) > 1e-4


# -- the path kernels alone ---------------------------------------------------------------------------------
_OPS = {"project": 0, "point": 1, "lookahead": 2, "tangent": 3, "curvature": 4, "arc_length": 5}


def _c_path(path):
    lib = native._library()
    kid = lib.snake_kernel_id(b"path", path.name.encode())
    assert kid >= 0
    p = np.array(cc.c_params(path, None), float)

    def c(op, *args):
        inp, out = np.array([*args, 0, 0, 0, 0][:4], float), np.zeros(2)
        assert lib.snake_path_eval(kid, p.ctypes.data, p.size, _OPS[op], inp.ctypes.data, out.ctypes.data) == 0
        return out

    return c


@settings(max_examples=100, deadline=None, derandomize=True, database=None, phases=PHASES, report_multiple_bugs=False,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_path_kernel_equals_the_python_geometry(data):
    path = data.draw(paths().filter(lambda p: p is not None), "path")
    c = _c_path(path)
    if isinstance(path, Waypoints) and data.draw(st.booleans()):
        g = float(path.pieces[data.draw(st.integers(0, len(path.pieces) - 1)), 1])
        g += data.draw(st.sampled_from([0.0, 5e-324, -5e-324, 1e-15, -1e-15, 1e-9, -1e-9]))
        g = float(np.nextafter(g, data.draw(st.sampled_from([-np.inf, np.inf])))) if data.draw(st.booleans()) else g
    else:
        g = data.draw(st.floats(-8.0, 8.0 + (path.length if isinstance(path, Waypoints) else 0.0)), "gamma")
    np.testing.assert_allclose(c("point", g), path.point(g), rtol=0, atol=1e-12 * max(1.0, abs(g)))
    np.testing.assert_allclose(c("tangent", g), path.tangent(g), rtol=0, atol=1e-12)
    assert c("curvature", g)[0] == pytest.approx(float(path.curvature(g)), rel=1e-12, abs=1e-12)
    d = data.draw(st.floats(-2.0, 2.0), "distance")
    assert c("lookahead", g, d)[0] == pytest.approx(float(path.lookahead(g, d)), rel=1e-11, abs=1e-11)
    g2 = data.draw(st.floats(-8.0, 8.0), "gamma_end")
    assert c("arc_length", g, g2)[0] == pytest.approx(path.arc_length(g, g2), rel=1e-11, abs=1e-11)
    p = data.draw(cm_near(path), "p")
    hint = data.draw(st.one_of(st.none(), st.floats(-10.0, 10.0)), "hint")
    got = c("project", p[0], p[1], 0.0 if hint is None else 1.0, 0.0 if hint is None else hint)[0]
    want = path.project(p, hint)
    if got != pytest.approx(want, rel=1e-9, abs=1e-9):
        # two closest points: both forms must at least be equally close (a tie broken by rounding)
        dist = [float(np.hypot(*(path.point(x) - p))) for x in (got, want)]
        assert dist[0] == pytest.approx(dist[1], rel=1e-9, abs=1e-12), (got, want, dist)


def test_the_waypoint_strategy_reaches_arcs_and_the_seam():
    """The strategies above are only as good as what they reach: arcs turning both ways and legs across
    the seam occur among the waypoint paths drawn."""
    from hypothesis import find

    quick = settings(max_examples=300, phases=[Phase.generate], database=None, deadline=None)
    find(waypoint_paths(), lambda w: {-1.0, 1.0} <= set(w.pieces[w.pieces[:, 0] == ARC, 5].tolist()),
         settings=quick)
    find(waypoint_paths(), lambda w: any(abs(math.atan2(r[6], r[5])) > math.pi - 0.05
                                         for r in w.pieces if r[0] != ARC), settings=quick)


@settings(max_examples=60, deadline=None, derandomize=True, database=None, phases=PHASES)
@given(amplitude=st.floats(0.1, 1.5), wavelength=st.floats(1.0, 6.0), g=st.floats(-8.0, 8.0),
       g2=st.floats(-8.0, 8.0), d=st.floats(-3.0, 3.0))
def test_the_sine_kernels_arc_length_and_lookahead_equal_python(amplitude, wavelength, g, g2, d):
    """The sine's arc length in C (Carlson's R_F and R_D) and in Python (scipy's ellipeinc) on curved
    sines only: the path strategy above shrinks towards A = 0, where both are b - a and R_D is never
    reached (a generated mutant of R_D's last term survived it)."""
    path = Sine(amplitude=amplitude, wavelength=wavelength)
    c = _c_path(path)
    assert c("arc_length", g, g2)[0] == pytest.approx(path.arc_length(g, g2), rel=1e-11, abs=1e-11)
    assert c("lookahead", g, d)[0] == pytest.approx(float(path.lookahead(g, d)), rel=1e-11, abs=1e-11)
