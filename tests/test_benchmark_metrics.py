"""The benchmark's steady-state and cost-of-control metrics (``snake_mj.metrics``), each against an oracle
computed here by hand on a synthetic trajectory, and the low-pass of the fed-forward rate
(``controllers.los.filtered_rate``) against the continuous first-order law it discretizes.

Each metric test plants what the earlier metrics got wrong (a start equidistant from two path points,
laws with different theta_d, a demanded torque the limit cut, a saturation in the transient only), so
that a metric computed the old way fails it."""

import math

import numpy as np
import pytest

from snake_mj import signals
from snake_mj.controllers import IntegralLOS, PathTangentialLOS
from snake_mj.controllers.los import filtered_rate
from snake_mj.controllers.paths import Circle, Sine, Straight
from snake_mj.metrics import METRIC_KEYS, run_metrics
from snake_mj.trajectory import Trajectory

N = 4


def _trajectory(t, **columns) -> Trajectory:
    """A Trajectory of N = 4 links with the named signals set (the rest 0)."""
    t = np.asarray(t, float)
    table = np.zeros((t.size, signals.SIGNALS.size(N)))
    off = signals.SIGNALS.offsets(N)
    columns = {"t": t, **columns}
    for name, value in columns.items():
        lo, hi = off[name]
        value = np.asarray(value, float)
        table[:, lo:hi] = value.reshape(t.size, hi - lo)
    return Trajectory(table, N)


def test_the_steady_speed_does_not_depend_on_which_equidistant_point_the_start_projects_to():
    """The sine's start (-3, -2) m is equidistant from gamma = -4.276 and -1.724; the recorded gamma* took
    the far one. The snake then moves along the path at 0.1 m/s of arc length: the steady speed is 0.1,
    the whole-run mean (from the far point) is not."""
    path = Sine()
    t = np.arange(0.0, 200.0, 0.5)
    g_far, g_near = -4.2759, -1.7241
    assert np.linalg.norm(np.subtract(path.point(g_far), (-3, -2))) == pytest.approx(
        np.linalg.norm(np.subtract(path.point(g_near), (-3, -2))), rel=1e-3)
    # from t = 10 s on the CM is on the path at arc length 0.1 (t - 10) beyond g_near
    gammas = [g_far] + [path.lookahead(g_near, 0.1 * max(tk - 10.0, 0.0)) for tk in t[1:]]
    cm = np.array([path.point(g) for g in gammas])
    traj = _trajectory(t, cm=cm, gamma_closest=gammas, heading=np.zeros(t.size))
    m = run_metrics(traj, path)
    assert m["steady_speed"] == pytest.approx(0.1, rel=1e-6)
    assert m["mean_speed"] > 0.105                 # the far start adds the arc from -4.276 to -1.724
    assert m["progress"] == pytest.approx(path.arc_length(g_far, gammas[-1]), rel=1e-12)


def test_the_path_heading_error_is_one_reference_for_laws_with_different_theta_d():
    """On a circle, two runs with the same heading but different theta_d: the error against theta_d
    differs, the error against the path's tangent angle (oracle: the direction of p_d's finite
    difference) is the same."""
    path = Circle(radius=2.0)
    t = np.linspace(0.0, 40.0, 401)
    gamma = 0.05 * t
    cm = np.array([path.point(g) for g in gamma])
    heading = gamma / 2.0 + math.pi / 2 + 0.1 * np.sin(t)       # tangent angle of the ccw circle, +- 0.1
    h = 1e-6
    chi = np.array([math.atan2(*(np.subtract(path.point(g + h), path.point(g - h)))[::-1]) for g in gamma])
    q = t >= 30.0
    oracle = np.abs(np.angle(np.exp(1j * (heading[q] - chi[q])))).mean()
    runs = [run_metrics(_trajectory(t, cm=cm, gamma_closest=gamma, heading=heading,
                                    heading_error=(chi + bias) - heading), path) for bias in (0.0, 0.3)]
    assert runs[0]["last_quarter_mean_abs_heading_error"] != pytest.approx(
        runs[1]["last_quarter_mean_abs_heading_error"], rel=0.1)
    for m in runs:
        assert m["last_quarter_mean_abs_path_heading_error"] == pytest.approx(oracle, rel=1e-6)


def test_phi0_saturation_counts_the_steady_state_only_and_uses_the_demand():
    """phi0_demanded beyond the limit on 7 of the last quarter's 26 samples (and on many transient
    ones, which must not count); the applied phi0 is the clipped demand."""
    t = np.arange(101.0)                      # last quarter: t >= 75, 26 samples
    demanded = np.where(t < 75, 2.0, 0.1)
    demanded[[76, 80, 81, 90, 95, 99, 100]] = [-0.9, 0.8, 1.5, -3.0, 0.79, 0.786, -0.7854]
    phi0_max = 0.7854
    phi0 = np.clip(demanded, -phi0_max, phi0_max)
    m = run_metrics(_trajectory(t, phi0=phi0, phi0_demanded=demanded), None, phi0_max=phi0_max)
    steady = [d for tk, d in zip(t, demanded) if tk >= 75]
    oracle = sum(1 for d in steady if abs(d) > phi0_max) / len(steady)
    assert oracle == pytest.approx(6 / 26)            # -0.7854 is at the limit, not beyond it
    assert m["phi0_saturated_fraction"] == pytest.approx(oracle, abs=1e-15)
    assert run_metrics(_trajectory(t, phi0=phi0, phi0_demanded=demanded), None)["phi0_saturated_fraction"] is None
    # a law that gives no demand (NaN) is never saturated
    nan = run_metrics(_trajectory(t, phi0=phi0, phi0_demanded=np.full(t.size, np.nan)), None, phi0_max=0.1)
    assert nan["phi0_saturated_fraction"] == 0.0


def test_phi0_variation_rate_is_the_total_variation_per_second_of_the_steady_state():
    t = np.arange(0.0, 40.01, 0.01)
    phi0 = np.where(t < 30.0, 5.0 * np.sin(7 * t), 0.2 * np.sign(np.sin(2 * math.pi * 2.0 * t)))
    keep = t >= 30.0
    x, tt = phi0[keep], t[keep]
    oracle = sum(abs(x[k + 1] - x[k]) for k in range(x.size - 1)) / (tt[-1] - tt[0])
    assert oracle > 1.0                                        # two 0.4 rad flips a period of 0.5 s
    m = run_metrics(_trajectory(t, phi0=phi0), None)
    assert m["phi0_variation_rate"] == pytest.approx(oracle, rel=1e-12)


def test_torque_peaks_are_split_into_steady_and_transient_and_use_the_applied_torque():
    """A demanded peak of 5 N m on joint 3 in the steady state that a 0.4 N m limit cut; a transient
    peak of 2 N m on joint 1; joint 2 carries 0.3 N m throughout."""
    t = np.arange(0.0, 100.0, 0.1)
    demanded = np.zeros((t.size, N - 1))
    demanded[:, 1] = 0.3
    demanded[10, 0] = 2.0
    demanded[900, 2] = -5.0
    applied = np.clip(demanded, -0.4, 0.4)
    applied[10, 0] = 2.0                               # as if the limit were off early (the oracle's point)
    m = run_metrics(_trajectory(t, torques=demanded, applied_torques=applied), None)
    q = t >= 75.0
    assert m["steady_max_abs_torque"] == pytest.approx(max(abs(v) for row in applied[q] for v in row))
    assert m["steady_max_abs_torque"] == pytest.approx(0.4)
    assert m["transient_max_abs_torque"] == pytest.approx(2.0)
    assert m["max_abs_torque_demanded"] == pytest.approx(5.0)
    # one joint vs all: the steady peak is joint 3's, not joint 2's 0.3
    only_two = applied.copy()
    only_two[:, 2] = 0.0
    assert run_metrics(_trajectory(t, torques=demanded, applied_torques=only_two), None)[
        "steady_max_abs_torque"] == pytest.approx(0.3)


def test_the_cost_of_transport_is_the_steady_work_over_weight_and_distance():
    """Straight path (gamma = x): the CM moves at 0.1 m/s; joint 1 works at |tau q'| = 0.5 W, joint 2 at
    0.25 W (demanded 1 N m cut to 0.5 N m applied); over the last quarter (50 s) E = 37.5 J, d = 5 m."""
    path = Straight()
    t = np.arange(0.0, 200.01, 0.1)
    x = 0.1 * t
    cm = np.stack([x, np.zeros(t.size)], axis=1)
    tau = np.zeros((t.size, N - 1))
    tau[:, 0], tau[:, 1] = 0.5, -1.0
    applied = tau.copy()
    applied[:, 1] = -0.5
    rates = np.zeros((t.size, N - 1))
    rates[:, 0], rates[:, 1] = 1.0, 0.5
    traj = _trajectory(t, cm=cm, gamma_closest=x, torques=tau, applied_torques=applied, joint_rates=rates)
    weight = 0.4 * 9.81
    m = run_metrics(traj, path, weight=weight)
    q = t >= 150.0
    power, tq = np.abs(applied[q] * rates[q]).sum(axis=1), t[q]
    work = sum(0.5 * (power[k] + power[k + 1]) * (tq[k + 1] - tq[k]) for k in range(tq.size - 1))
    oracle = (0.5 + 0.25) * 50.0 / (weight * 5.0)
    assert work == pytest.approx(37.5, rel=1e-9)
    assert m["cost_of_transport"] == pytest.approx(oracle, rel=1e-9)
    assert run_metrics(traj, path)["cost_of_transport"] is None
    assert m["steady_speed"] == pytest.approx(0.1, rel=1e-9)
    assert set(m) == set(METRIC_KEYS) and list(m) == list(METRIC_KEYS)


def test_the_rate_filter_is_the_sampled_first_order_lag():
    """T_r r_f' + r_f = r, r stepping from 0 to 1 after the first sample: r_f(k h) = 1 - exp(-k h / T_r)
    exactly (the step response of the continuous law), and T_r = 0 passes the rate through."""
    T, h = 0.7, 1e-3
    mem = [0.0, 0.0]
    assert filtered_rate(mem, 0, 0.0, T, h) == 0.0 and mem == [0.0, 1.0]
    for k in range(1, 3001):
        r = filtered_rate(mem, 0, 1.0, T, h)
        assert r == pytest.approx(1.0 - math.exp(-k * h / T), abs=1e-12)
    assert filtered_rate([0.3, 1.0], 0, -2.0, 0.0, h) == -2.0


@pytest.mark.parametrize("law", [PathTangentialLOS(rate_time_constant=0.5),
                                 IntegralLOS(feedforward=True, rate_time_constant=0.5)])
def test_the_guidance_feeds_forward_the_filtered_rate(law):
    """On a circle the closest point's raw rate is v / (r - e); the law gives its low-pass, started at
    the first sample: a rate jumping from 0.05 to 0.1 rad/s reaches 0.1 - 0.05 exp(-t / T_r)."""
    from snake_mj.controllers import GuidanceContext

    path = Circle(radius=2.0)
    mem = law.init(None)
    h = 1e-3

    def ctx(v):
        cm = np.array([2.0, 0.0])
        gamma, e = path.cross_track(cm)
        return GuidanceContext(t=0.0, control_period=h, cm=cm, cm_velocity=np.array([0.0, v]), heading=0.0,
                               heading_rate=0.0, path=path, gamma_closest=gamma, cross_track=e)

    assert law(ctx(0.1), mem).theta_d_dot == pytest.approx(0.05, rel=1e-12)
    for k in range(1, 1001):
        out = law(ctx(0.2), mem)
    assert out.theta_d_dot == pytest.approx(0.1 - 0.05 * math.exp(-1000 * h / 0.5), rel=1e-9)


def test_heading_lag_and_sideslip_split_the_course_angle():
    """The heading trails theta_d by 0.016 rad and the CM's velocity points 0.005 rad left of the heading
    (each with a gait-frequency wiggle of zero mean) near the +-pi seam: the lag is the signed mean, the
    sideslip the angle of the mean velocity in the heading's frame."""
    t = np.arange(0.0, 100.0, 0.01)
    wiggle = 0.2 * np.sin(2 * math.pi * t / 5.0)
    heading = math.pi - 0.004 + wiggle
    theta_d = heading + 0.016
    course = heading + 0.005 + 0.5 * wiggle
    speed = 0.09 * (1.0 + 0.8 * np.sin(2 * math.pi * t / 5.0))      # fastest when swung left
    v = speed[:, None] * np.stack([np.cos(course), np.sin(course)], axis=1)
    err = np.angle(np.exp(1j * (theta_d - heading)))
    traj = _trajectory(t, heading=heading, heading_error=err, cm_velocity=v)
    q = t >= 75.0
    lag = np.mean([-(x) for x in err[q]])
    along = np.mean([a * math.cos(h) + b * math.sin(h) for (a, b), h in zip(v[q], heading[q])])
    across = np.mean([-a * math.sin(h) + b * math.cos(h) for (a, b), h in zip(v[q], heading[q])])
    slip = math.atan2(across, along)
    m = run_metrics(traj, None)
    mean_of_angles = np.mean([math.remainder(math.atan2(b, a) - h, 2 * math.pi) for (a, b), h in zip(v[q], heading[q])])
    assert lag == pytest.approx(-0.016, abs=1e-3) and mean_of_angles == pytest.approx(0.005, abs=1e-3)
    assert slip > 0.03             # the mean motion drifts left: the instantaneous angles' mean hides it
    assert m["last_quarter_mean_heading_lag"] == pytest.approx(lag, abs=1e-12)
    assert m["last_quarter_mean_sideslip"] == pytest.approx(slip, abs=1e-12)
