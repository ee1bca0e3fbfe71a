"""The field's laws, each against its own source's stated property (and the plant where it matters).

* integral LOS (Børhaug et al. 2008): no steady cross-track error under a constant side force;
* curvature feed-forward (path-tangential LOS): the steady error on a circle shrinks;
* the cascaded heading law (Liljebäck et al. 2012): on its averaged model the heading error obeys
  e'' + lambda_1 e' + k_theta e = 0, and on the plant it converges to straight paths;
* the averaged-model constants (controllers.averaged) predict the plant's turn rate and speed.
"""

import json
import math
import types

import numpy as np
import pytest
from scipy.signal import StateSpace, lsim

from snake_mj.controllers import (AdaptiveLOS, CascadedHeading, CourseILOS, GaitController, GuidanceContext,
                                  IntegralLOS, PathTangentialLOS, Serpenoid, averaged_model)
from snake_mj.controllers.cascaded import reference_filter_matrices
from snake_mj.controllers.paths import Circle, Straight
from snake_mj import SnakeParams, SnakeState, native, simulate
from snake_mj.metrics import run_metrics
from snake_mj.scenario import Scenario

#: the plant runs take about 2 s in C and a minute in Python (the twin tests hold the two forms equal)
BACKENDS = ["auto", pytest.param("python", marks=pytest.mark.slow)]


def _ctx(path, cm, velocity, t=0.0, dt=1e-3):
    gamma, e = path.cross_track(np.asarray(cm, float))
    return GuidanceContext(t=t, control_period=dt, cm=np.asarray(cm, float), cm_velocity=np.asarray(velocity, float),
                           heading=0.0, heading_rate=0.0, path=path, gamma_closest=gamma, cross_track=e)


def _unicycle(guidance, drift: float, speed: float = 0.09, duration: float = 400.0, dt: float = 0.05):
    """A point moving at ``speed`` along theta_d exactly, pushed sideways (-y) at ``drift`` m/s, on the x
    axis from 1 m to its left (the law sees the previous step's velocity); returns the cross-track error
    at the end and its largest value over the last quarter."""
    path = Straight()
    mem = guidance.init(None)
    p = np.array([0.0, 1.0])
    es = []
    v = np.array([speed, 0.0])          # the previous step's velocity (course-ILOS integrates at |p'|)
    for k in range(int(duration / dt)):
        ctx = _ctx(path, p, v, k * dt, dt)
        theta = guidance(ctx, mem).theta_d
        v = speed * np.array([math.cos(theta), math.sin(theta)]) + [0.0, -drift]
        p = p + dt * v
        es.append(ctx.cross_track)
    es = np.asarray(es)
    return es[-1], np.abs(es[3 * len(es) // 4:]).max()


def test_ilos_removes_the_steady_offset_of_a_constant_side_force_where_los_keeps_it():
    """Kinematic check of the source's claim: with perfect heading tracking and a constant side drift
    v_d, LOS settles at e = -Delta v_d / sqrt(U^2 - v_d^2) (it must crab by asin(v_d / U)), ILOS at e = 0."""
    drift, speed = 0.005, 0.09
    e_los, _ = _unicycle(PathTangentialLOS(feedforward=False), drift, speed)
    crab = math.asin(drift / speed)
    assert e_los == pytest.approx(-0.25 * math.tan(crab), rel=1e-3)      # 14 mm downhill, to 1e-6
    e_ilos, worst = _unicycle(IntegralLOS(), drift, speed)
    assert abs(e_ilos) < 1e-4 and worst < 1e-3                          # measured 3e-6, 1.5e-4 m


@pytest.mark.parametrize("law", [AdaptiveLOS(), CourseILOS()])
def test_alos_and_course_ilos_remove_the_steady_offset_of_a_constant_side_force(law):
    """The same kinematic check as ILOS's: with perfect heading tracking and a constant side drift, the
    adaptive and the course-based integral laws settle at e = 0 where LOS keeps Delta tan(crab)."""
    e_end, worst = _unicycle(law, 0.005, 0.09)
    assert abs(e_end) < 1e-4 and worst < 1e-3


def test_alos_is_the_discrete_law_of_alospsi():
    """theta_d = chi_p - beta_hat - atan(e / Delta), beta_hat += h gamma Delta e / sqrt(Delta^2 + e^2)."""
    law = AdaptiveLOS(distance=0.4, gamma=0.5)
    path = Straight(direction=(1.0, 1.0))
    mem = [0.1, 0.0, 0.0]
    ctx = _ctx(path, (1.0, 0.3), (0.0, 0.0), dt=2e-3)
    out = law(ctx, mem)
    e = ctx.cross_track
    assert e == pytest.approx((0.3 - 1.0) / math.sqrt(2), abs=1e-15)     # left of the line y = x: e < 0 here
    assert out.theta_d == pytest.approx(math.pi / 4 - 0.1 - math.atan(e / 0.4), abs=1e-15)
    assert mem[0] == pytest.approx(0.1 + 2e-3 * 0.5 * 0.4 * e / math.sqrt(0.16 + e * e), abs=1e-15)
    assert math.isnan(out.theta_d_dot)


def test_course_ilos_is_the_discrete_law_of_iloschi():
    """chi_d = chi_p - atan((e + kappa y_int) / Delta), y_int += h U e / sqrt(Delta^2 + (e + kappa y_int)^2),
    U the CM's speed: unlike Børhaug et al.'s, the integrator runs at the speed and stops when the CM does."""
    law = CourseILOS(distance=0.4, kappa=0.3)
    path = Straight(direction=(1.0, 1.0))
    for velocity in ((0.06, 0.08), (0.0, 0.0)):
        mem = [0.2, 0.0, 0.0]
        ctx = _ctx(path, (1.0, 0.3), velocity, dt=2e-3)
        out = law(ctx, mem)
        e, z = ctx.cross_track, ctx.cross_track + 0.3 * 0.2
        assert out.theta_d == pytest.approx(math.pi / 4 - math.atan(z / 0.4), abs=1e-15)
        u = math.hypot(*velocity)
        assert mem[0] == pytest.approx(0.2 + 2e-3 * u * e / math.sqrt(0.16 + z * z), abs=1e-15)


def test_ilos_integrator_is_the_discrete_law_of_ilospsi():
    """theta_d = chi_p - atan((e + sigma e_int)/Delta) and e_int += h Delta e / (Delta^2 + (e + sigma e_int)^2)."""
    law = IntegralLOS(distance=0.4, sigma=0.03)
    path = Straight(direction=(1.0, 1.0))
    mem = [0.2, 0.0, 0.0]              # e_int, the rate filter (unused without feedforward)
    ctx = _ctx(path, (1.0, 0.3), (0.0, 0.0), dt=2e-3)
    out = law(ctx, mem)
    e = ctx.cross_track
    z = e + 0.03 * 0.2
    assert out.theta_d == pytest.approx(math.pi / 4 - math.atan(z / 0.4), abs=1e-15)
    assert mem[0] == pytest.approx(0.2 + 2e-3 * 0.4 * e / (0.16 + z * z), abs=1e-15)
    assert math.isnan(out.theta_d_dot)


def test_the_feedforward_is_the_rate_of_the_path_angle_at_the_closest_point():
    """On a circle of radius r, a CM at r - e from the centre moving tangentially at v has its closest
    point moving at s' = v r / (r - e): theta_d' = s' / r = v / (r - e)."""
    path = Circle(radius=2.0)
    for e, v in ((0.0, 0.09), (0.3, 0.09), (-0.4, 0.05)):
        angle = 0.7
        cm = (2.0 - e) * np.array([math.cos(angle), math.sin(angle)])
        velocity = v * np.array([-math.sin(angle), math.cos(angle)])
        law = PathTangentialLOS()
        out = law(_ctx(path, cm, velocity), law.init(None))     # the first sample starts the rate's low-pass
        assert out.theta_d_dot == pytest.approx(v / (2.0 - e), rel=1e-12)
        assert math.isnan(PathTangentialLOS(feedforward=False)(_ctx(path, cm, velocity), [0.0, 0.0]).theta_d_dot)


def test_the_reference_filter_is_the_exact_discretization_of_the_third_order_filter():
    omega, zeta, dt = 1.3, 0.8, 0.05
    phi, gamma = reference_filter_matrices(omega, zeta, dt)
    a = 2 * zeta + 1
    A = np.array([[0, 1, 0], [0, 0, 1], [-omega**3, -a * omega**2, -a * omega]])
    t = np.arange(200) * dt
    u = np.sign(np.sin(0.4 * t))          # piecewise constant, held over each step
    _, _, x = lsim(StateSpace(A, [[0], [0], [omega**3]], np.eye(3), np.zeros((3, 1))), u, t, interp=False)
    xs = np.zeros(3)
    for k in range(len(t)):
        np.testing.assert_allclose(xs, x[k], atol=1e-10)
        xs = phi @ xs + gamma * u[k]
    # unit DC gain: a constant input is reached with zero derivatives
    assert np.allclose(np.linalg.solve(np.eye(3) - phi, gamma), [1.0, 0.0, 0.0], atol=1e-12)


def test_on_its_averaged_model_the_cascaded_law_gives_the_designed_heading_error_dynamics():
    """theta'' = -lambda_1 theta' - lambda_2 v phi0 with the law's phi0 (constant v, no saturation): the
    heading error to a constant theta_d decays at the slow root of s^2 + lambda_1 s + k_theta."""
    law = CascadedHeading(lambda_1=4.0, lambda_2=10.0, k_theta=3.0, speed_time_constant=0.0, phi0_max=10.0)
    dt, v = 1e-3, 0.1
    setup = types.SimpleNamespace(robot=None, gait=None, control_period=dt)
    mem = law.init(setup)
    theta, rate = 0.0, 0.0
    gait = (np.zeros(3), np.zeros(3), np.zeros(3))
    errors = []
    for k in range(int(6.0 / dt)):
        ctx = types.SimpleNamespace(theta_d=0.5, theta_d_dot=0.0, theta_d_ddot=0.0, heading=theta,
                                    cm_velocity=np.array([v * math.cos(theta), v * math.sin(theta)]), gait=gait)
        phi0 = law(ctx, mem).phi0
        acc = -4.0 * rate - 10.0 * v * phi0
        theta, rate = theta + dt * rate, rate + dt * acc
        errors.append(0.5 - theta)
    slow = max(np.roots([1.0, 4.0, 3.0]).real)          # -1
    errors = np.asarray(errors)
    ratio = errors[5000] / errors[3000]                  # 2 s apart, long after the fast root (-3) died
    assert ratio == pytest.approx(math.exp(2.0 * slow), rel=2e-3)     # Euler at 1 ms: measured 3e-4


def test_the_averaged_model_predicts_the_plants_turn_rate_and_speed():
    """The gait with a constant offset on the plant (MuJoCo) turns at turn_gain v_bar phi0 and moves at
    v_bar (measured over 8 gait periods: within 4 % and 1 % for the paper's robot)."""
    params = SnakeParams()
    model = averaged_model(params, Serpenoid())
    assert model.speed == pytest.approx(0.0943, abs=1e-4) and model.lambda_1 > 0 and model.lambda_2 > 0
    for phi0, tol in ((0.1, 0.03), (-0.2, 0.06)):        # measured 1.3 % and 3.8 %
        traj = simulate(params, GaitController(phi0=phi0), 60.0, SnakeState.straight(4), sample_every=100)
        keep = traj.t >= 20.0
        t, h = traj.t[keep], traj.heading[keep]
        rate = (h[-1] - h[0]) / (t[-1] - t[0])
        assert rate == pytest.approx(model.turn_gain * model.speed * phi0, rel=tol)
        pts = traj.cm[keep][::10]
        speed = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() / (t[-1] - t[0])
        assert speed == pytest.approx(model.speed, rel=0.02)                      # measured 0.3 %, 0.9 %


def _skip_without_c(backend):
    if backend == "auto" and not native.available():
        pytest.skip("no native library")


@pytest.mark.parametrize("backend", BACKENDS)
def test_ilos_holds_the_path_on_an_incline_where_lookahead_los_keeps_an_offset(backend):
    """The snake starts on a straight path with a 5 deg incline across it (downhill to the right): the
    look-ahead LOS settles about 3 cm downhill, ILOS returns to the path (the gait's own wiggle, ~3 mm,
    is what is left)."""
    _skip_without_c(backend)
    base = dict(path="straight", incline=5.0, incline_direction=-90.0, initial_error_x=0.0, initial_error_y=0.0,
                duration=120.0)
    runs = {g: Scenario(guidance=g, **base).simulate(controller_backend=backend, sample_every=20)
            for g in ("lookahead", "ilos")}
    late = {g: np.abs(tr.cross_track[tr.t >= 90.0]) for g, tr in runs.items()}
    assert late["lookahead"].mean() > 0.02                 # measured 0.029 m
    assert late["ilos"].mean() < 0.006                     # measured 0.0029 m (signed mean 4e-7 m)
    assert np.mean(runs["lookahead"].cross_track[runs["lookahead"].t >= 90.0]) < 0   # downhill, to the right


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_curvature_feedforward_shrinks_the_steady_error_on_a_circle(backend):
    _skip_without_c(backend)
    base = dict(path="circle", heading="cascaded", guidance="los", initial_error_x=0.0, initial_error_y=0.0,
                duration=80.0)
    errors = {}
    for ff in (False, True):
        tr = Scenario(**base, **{"guidance.feedforward": ff}).simulate(controller_backend=backend, sample_every=20)
        errors[ff] = np.abs(tr.cross_track[tr.t >= 60.0]).mean()
    assert errors[True] < 0.2 * errors[False]              # measured 5.6 mm against 110 mm


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_cascaded_law_converges_to_a_straight_path(backend):
    """From the paper's initial error (3.6 m off the slope path): within 5 cm from some time on, and
    within a few mm at the end (the gait's wiggle)."""
    _skip_without_c(backend)
    s = Scenario(heading="cascaded", guidance="los", **{"guidance.feedforward": False}, duration=100.0)
    traj = s.simulate(controller_backend=backend, sample_every=20)
    m = run_metrics(traj, s.path)
    assert traj.completed and m["time_to_5cm"] is not None and m["time_to_5cm"] < 60.0   # measured 32.9 s
    assert m["last_quarter_mean_abs_cross_track"] < 0.006                               # measured 2.6 mm
    assert m["mean_speed"] > 0.05


def test_the_laws_are_selectable_from_the_command_line_toml_and_api(tmp_path):
    """--guidance ilos, --gamma-law (the earlier name), --heading-law cascaded with its parameters, a TOML
    [heading] table, and the API give the same parts; the summary JSON carries the benchmark's metrics."""
    from snake_mj.benchmark.runner import RECORD_KEYS
    from snake_mj.metrics import METRIC_KEYS
    from snake_mj.run import main

    summary = tmp_path / "s.json"
    assert main(["--path", "waypoints", "--guidance", "ilos", "--guidance.sigma", "0.03", "--heading-law",
                 "cascaded", "--heading.k_theta", "40", "--duration", "1", "--no-save", "--quiet",
                 "--summary-json", str(summary)]) == 0
    s = json.loads(summary.read_text())
    assert s["scenario"]["guidance"] == {"law": "ilos", "distance": 0.25, "sigma": 0.03, "feedforward": False,
                                          "rate_time_constant": 1.0}
    assert s["scenario"]["heading"]["law"] == "cascaded" and s["scenario"]["heading"]["k_theta"] == 40.0
    assert s["controller_backend"] == "native" if native.available() else True
    assert set(METRIC_KEYS) <= set(s) and set(METRIC_KEYS) <= set(RECORD_KEYS)
    assert main(["--gamma-law", "los", "--duration", "0.5", "--no-save", "--quiet", "--summary-json",
                 str(summary)]) == 0
    assert json.loads(summary.read_text())["scenario"]["guidance"]["law"] == "los"
    cfg = tmp_path / "c.toml"
    cfg.write_text('[heading]\nlaw = "cascaded"\nk_theta = 40.0\n[guidance]\nlaw = "ilos"\nsigma = 0.03\n'
                   '[path]\nname = "waypoints"\n')
    toml = Scenario.from_toml(cfg)
    api = Scenario(path="waypoints", heading=CascadedHeading(k_theta=40.0), guidance=IntegralLOS(sigma=0.03))
    assert toml.heading == api.heading and toml.guidance == api.guidance and toml.path == api.path
    assert Scenario().guidance.name == "lookahead" and Scenario().heading.name == "pd"     # the defaults


def test_the_gaits_phase_shifts_the_wave_in_python_and_in_c():
    """S_i(t) with phase = S_i(t + phase / omega) without; the C kernel gives the same run as Python."""
    from snake_mj.controllers import Serpenoid

    g0, g1 = Serpenoid(), Serpenoid(phase=1.3)
    for t in (0.0, 0.7, 3.1):
        for a, b in zip(g1(t, 3), g0(t + 1.3 / g0.omega, 3)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    if not native.available():
        pytest.skip("no native library")
    s = Scenario(path="circle", heading="cascaded", guidance="ilos", duration=1.0,
                 **{"gait.phase": 1.3, "guidance.feedforward": True})
    fast, plain = (s.simulate(controller_backend=b, sample_every=10) for b in ("auto", "python"))
    assert fast.controller_backend == "native"
    np.testing.assert_allclose(fast.joint_angles, plain.joint_angles, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.q_ref, plain.q_ref, rtol=0, atol=1e-9)
    assert np.abs(fast.q_ref[0] - Scenario(path="circle", duration=0.01).simulate().q_ref[0]).max() > 0.1


def test_the_feedforward_pd_adds_the_averaged_models_steady_turn_offset():
    """c_ff = 1 / (|g| v_bar) = lambda_1 / (lambda_2 v_bar); on the averaged model, the offset c_ff theta_d'
    alone turns the snake at theta_d' (g v_bar phi0 = theta_d'), and the sum is saturated as the PD's."""
    from snake_mj.controllers import FeedforwardPD

    params = SnakeParams()
    setup = types.SimpleNamespace(robot=params, gait=Serpenoid(), control_period=1e-3)
    model = averaged_model(params, Serpenoid())
    law = FeedforwardPD(k_p=0.7, k_d=0.2)
    mem = law.init(setup)
    c = mem[0]
    assert c == pytest.approx(model.lambda_1 / (model.lambda_2 * model.speed), rel=1e-12)
    assert c == pytest.approx(2.565, abs=1e-3)
    ctx = types.SimpleNamespace(heading_error=0.0, heading_rate=0.0, theta_d_dot=0.05)
    out = law(ctx, mem)
    assert model.turn_gain * model.speed * out.phi0 == pytest.approx(0.05, rel=1e-12)
    ctx = types.SimpleNamespace(heading_error=0.3, heading_rate=-0.1, theta_d_dot=0.3)
    want = 0.7 * 0.3 + 0.2 * 0.1 + c * 0.3                  # 1.0 rad: beyond pi/4
    out = law(ctx, mem)
    assert out.phi0_demanded == pytest.approx(-want, rel=1e-12) and out.phi0 == pytest.approx(-math.pi / 4)
    ctx = types.SimpleNamespace(heading_error=0.1, heading_rate=0.0, theta_d_dot=math.nan)   # no feed-forward
    assert law(ctx, mem).phi0 == pytest.approx(-0.07, rel=1e-12)
    assert law.c_params(setup) == [0.7, 0.2, math.pi / 4, c]
