"""Every benchmark metric and target against an oracle written separately here (issue 21, point 4).

``snake_mj.metrics.run_metrics`` and ``snake_mj.benchmark.targets.evaluate_targets`` are recomputed with
plain loops over the samples (no numpy masks, no code of those modules), on Hypothesis-drawn
trajectories and record lists that include what a wrong input would change:

* torques *applied* (clamped to a limit) that differ from the *demanded* ones, on one joint only or on
  several: the energy and max |tau| are of the applied torques, the saturated fraction counts the samples
  at which *any* joint was clamped, max |tau| demanded is of the demanded ones;
* NaN samples (left out of every statistic), a last sample outside the 5 cm band, uneven sample times;
* records where one target's condition holds and the other's does not (``and``, not ``or``), targets with
  a run missing (None), failed runs.

The benchmark's incline case is checked by its physics: its plane tilts downhill to the *right* of the
path's start direction, so a snake lying still on the path slides to negative cross-track error.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from snake_mj.benchmark import suite  # noqa: E402
from snake_mj.benchmark.targets import evaluate_targets  # noqa: E402
from snake_mj.controllers.paths import Slope  # noqa: E402
from snake_mj.metrics import METRIC_KEYS, run_metrics  # noqa: E402

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                    phases=[Phase.explicit, Phase.generate, Phase.shrink],
                    suppress_health_check=[HealthCheck.too_slow])
BAND = 0.05        # the 5 cm of time_to_5cm, as the metrics' docstring states it


# -- the oracle of run_metrics -------------------------------------------------------------------------------
def _finite(x):
    return isinstance(x, float) and math.isfinite(x)


def oracle_metrics(t, e, he, demanded, applied, rates, gamma, cm, unit):
    """The metrics of snake_mj/metrics.py's docstring, by loops. ``applied`` None: no torque limit. Without
    two finite recorded gamma*, the closest points of the first and last CM on the paper's Slope
    (kappa = (-1, 2)): gamma* = (p . d) / |d|^2, d = (1/kappa_1, 1/kappa_2) = (-1, 0.5)."""
    n = len(t)
    tau = demanded if applied is None else applied
    fe = [(t[k], e[k]) for k in range(n) if _finite(e[k])]
    # time_to_5cm: the start of the final run of samples inside the band, if the last one is inside
    t5 = None
    if fe and abs(fe[-1][1]) < BAND:
        k = len(fe) - 1
        while k > 0 and abs(fe[k - 1][1]) < BAND:
            k -= 1
        t5 = fe[k][0]
    start = t[0] + 0.75 * (t[-1] - t[0])
    q_e = [abs(e[k]) for k in range(n) if t[k] >= start and _finite(e[k])]
    q_he = [abs(he[k]) for k in range(n) if t[k] >= start and _finite(he[k])]
    fhe = [x for x in he if _finite(x)]
    # mean speed: gamma* of the first and the last finite sample, the Slope's unit of gamma in metres
    fg = [(t[k], gamma[k]) for k in range(n) if _finite(gamma[k])]
    if len(fg) < 2:
        fg = [(t[k], (-cm[k][0] + 0.5 * cm[k][1]) / 1.25) for k in range(n) if all(_finite(x) for x in cm[k])]
    speed = None
    if len(fg) >= 2 and fg[-1][0] > fg[0][0]:
        speed = (fg[-1][1] - fg[0][1]) * unit / (fg[-1][0] - fg[0][0])
    # energy: trapezoids of sum_i |tau_i q_i'| between consecutive samples where the power is finite
    power = []
    for k in range(n):
        p = sum(abs(tau[k][i] * rates[k][i]) for i in range(len(rates[k])))
        if _finite(p):
            power.append((t[k], p))
    energy = None
    if len(power) >= 2:
        energy = sum(0.5 * (power[k][1] + power[k - 1][1]) * (power[k][0] - power[k - 1][0])
                     for k in range(1, len(power)))
    entries = [abs(x) for row in tau for x in row if _finite(x)]
    entries_d = [abs(x) for row in demanded for x in row if _finite(x)]
    rows = [k for k in range(n) if all(_finite(x) for x in demanded[k]) and all(_finite(x) for x in tau[k])]
    clamped = [any(demanded[k][i] != tau[k][i] for i in range(len(tau[k]))) for k in rows]
    return {
        "time_to_5cm": t5,
        "last_quarter_max_abs_cross_track": max(q_e) if q_e else None,
        "last_quarter_mean_abs_cross_track": sum(q_e) / len(q_e) if q_e else None,
        "last_quarter_mean_abs_heading_error": sum(q_he) / len(q_he) if q_he else None,
        "final_cross_track": fe[-1][1] if fe else None,
        "final_heading_error": fhe[-1] if fhe else None,
        "mean_speed": speed,
        "energy": energy,
        "max_abs_torque": max(entries) if entries else None,
        "max_abs_torque_demanded": max(entries_d) if entries_d else None,
        "torque_saturated_fraction": sum(clamped) / len(clamped) if clamped else None,
    }


maybe_nan = st.one_of(st.floats(-0.3, 0.3), st.just(math.nan))


@st.composite
def trajectories(draw):
    n = draw(st.integers(2, 40))
    j = draw(st.integers(1, 4))
    t0 = draw(st.floats(0.0, 5.0))
    dts = draw(st.lists(st.floats(1e-3, 0.5), min_size=n - 1, max_size=n - 1))
    t = [t0]
    for dt in dts:
        t.append(t[-1] + dt)
    e = draw(st.lists(st.one_of(st.floats(-0.2, 0.2), st.floats(-0.06, 0.06), st.just(math.nan)),
                      min_size=n, max_size=n))
    he = draw(st.lists(maybe_nan, min_size=n, max_size=n))
    demanded = [draw(st.lists(st.one_of(st.floats(-2.0, 2.0), st.just(math.nan)), min_size=j, max_size=j))
                for _ in range(n)]
    rates = [draw(st.lists(st.floats(-3.0, 3.0), min_size=j, max_size=j)) for _ in range(n)]
    gamma = draw(st.lists(st.one_of(st.floats(-5.0, 5.0), st.just(math.nan)), min_size=n, max_size=n))
    cm = [[draw(st.one_of(st.floats(-5.0, 5.0), st.just(math.nan))), draw(st.floats(-5.0, 5.0))] for _ in range(n)]
    limit = draw(st.one_of(st.none(), st.floats(0.1, 2.5)))
    only = draw(st.one_of(st.none(), st.integers(0, j - 1)))      # a limit on one joint only, or on all
    applied = None
    if limit is not None:
        applied = [[(min(max(x, -limit), limit) if (only is None or i == only) and math.isfinite(x) else x)
                    for i, x in enumerate(row)] for row in demanded]
    return t, e, he, demanded, applied, rates, gamma, cm


def _traj(t, e, he, demanded, applied, rates, gamma, cm=None):
    n = len(t)
    traj = SimpleNamespace(t=np.array(t), cross_track=np.array(e), heading_error=np.array(he),
                           torques=np.array(demanded, float), joint_rates=np.array(rates, float),
                           gamma_closest=np.array(gamma), cm=np.zeros((n, 2)) if cm is None else np.array(cm))
    if applied is not None:
        traj.applied_torques = np.array(applied, float)
    return traj


def _agree(got: dict, want: dict):
    assert set(got) == set(METRIC_KEYS) == set(want)
    for key in METRIC_KEYS:
        if want[key] is None:
            assert got[key] is None, key
        else:
            assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key


@SETTINGS
@given(trajectories())
def test_every_metric_equals_its_oracle(sample):
    path = Slope()
    assert (path.kappa_1, path.kappa_2) == (-1.0, 2.0)          # the oracle's projection assumes them
    unit = math.hypot(1 / path.kappa_1, 1 / path.kappa_2)       # one unit of gamma in metres (1.118 m)
    _agree(run_metrics(_traj(*sample), path), oracle_metrics(*sample, unit=unit))


def test_the_metrics_are_of_the_applied_torques_and_any_joint():
    """By hand: joint 1 only is clamped at one of three samples; demanded and applied differ, so does
    everything that must use the applied ones."""
    t = [0.0, 1.0, 2.0]
    demanded = [[0.5, 0.2], [0.5, 3.0], [0.5, -0.1]]
    applied = [[0.5, 0.2], [0.5, 1.0], [0.5, -0.1]]
    rates = [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]
    e = [0.1, 0.01, 0.02]
    m = run_metrics(_traj(t, e, [0.0] * 3, demanded, applied, rates, [0.0, 1.0, 2.0]), Slope())
    assert m["max_abs_torque"] == 1.0 and m["max_abs_torque_demanded"] == 3.0
    assert m["torque_saturated_fraction"] == pytest.approx(1 / 3)            # samples, not joints (1/6)
    # power 0.7, 1.5, 0.6 -> (0.7 + 1.5)/2 + (1.5 + 0.6)/2 = 2.15 (demanded: 0.7, 3.5, 0.6 -> 4.15)
    assert m["energy"] == pytest.approx(2.15)
    assert m["time_to_5cm"] == 1.0
    assert m["mean_speed"] == pytest.approx(math.hypot(1.0, 0.5))             # 2 units of gamma in 2 s


def test_the_metrics_of_a_real_run_with_a_torque_limit_equal_the_oracle():
    """A simulated run whose torque limit clamps (so that applied != demanded), its metrics against the
    oracle on the trajectory's own arrays."""
    from snake_mj.scenario import Scenario

    sc = Scenario(duration=3.0, torque_limit=0.05)
    traj = sc.simulate(sample_every=10)
    applied = np.asarray(traj.applied_torques)
    assert (applied != np.asarray(traj.torques)).any()                       # the limit did clamp
    path = sc.make_path()
    unit = math.hypot(1 / path.kappa_1, 1 / path.kappa_2)
    want = oracle_metrics(list(map(float, traj.t)), list(map(float, traj.cross_track)),
                          list(map(float, traj.heading_error)), np.asarray(traj.torques).tolist(),
                          applied.tolist(), np.asarray(traj.joint_rates).tolist(),
                          list(map(float, traj.gamma_closest)), np.asarray(traj.cm).tolist(), unit)
    _agree(run_metrics(traj, path), want)
    assert 0 < want["torque_saturated_fraction"] <= 1


# -- the oracle of evaluate_targets ------------------------------------------------------------------------
LQ = "last_quarter_mean_abs_cross_track"


def oracle_targets(records, duration):
    """{target: met} by the criteria of targets.py's docstring, as loops."""
    out = {}
    for path in ("circle", "sine"):
        vals = [r[LQ] for r in records if r["path"] == path and r["case"] == "nominal"
                and r["status"] == "completed" and r[LQ] is not None]
        out[path] = None if not vals else min(vals) <= 0.01

    def first(path, case, law):
        for r in records:
            if r["path"] == path and r["case"] == case and r["law"] == law:
                return r
        return None

    ilos, los = first("straight", "incline", "ilos-pd"), first("straight", "incline", "lookahead-pd")
    if ilos is None or los is None or ilos[LQ] is None or los[LQ] is None:
        out["incline"] = None
    else:
        out["incline"] = ilos[LQ] <= 0.005 and los[LQ] >= 0.02
    runs = [first(p, "nominal", "cascaded") for p in ("straight", "slope")]
    if any(r is None for r in runs):
        out["cascaded"] = None
    else:
        out["cascaded"] = all(r["status"] == "completed" and r["time_to_5cm"] is not None
                              and r["time_to_5cm"] < 0.75 * duration and r[LQ] is not None and r[LQ] < 0.01
                              for r in runs)
    return out


@st.composite
def records(draw):
    laws = ["lookahead-pd", "ilos-pd", "cascaded", "los-pd"]
    out = []
    for path in ("circle", "sine", "straight", "slope"):
        for case in ("nominal", "incline"):
            for law in laws:
                if draw(st.integers(0, 9)) == 0:       # some runs missing
                    continue
                out.append({"path": path, "case": case, "law": law,
                            "status": draw(st.sampled_from(["completed"] * 4 + ["diverged"])),
                            LQ: draw(st.one_of(st.none(), st.sampled_from([0.004, 0.005, 0.0051, 0.01, 0.0101,
                                                                           0.019, 0.02, 0.03]),
                                               st.floats(0.0, 0.05))),
                            "time_to_5cm": draw(st.one_of(st.none(), st.floats(0.0, 200.0),
                                                          st.sampled_from([150.0, 149.999])))})
    return out


@SETTINGS
@given(records())
def test_every_target_equals_its_oracle(recs):
    got = evaluate_targets(recs, 200.0)
    want = oracle_targets(recs, 200.0)
    assert {k: v["met"] for k, v in got.items()} == want


@pytest.mark.parametrize("ilos,los,met", [(0.004, 0.03, True), (0.004, 0.01, False), (0.006, 0.03, False),
                                          (0.006, 0.01, False), (0.005, 0.02, True)])
def test_the_incline_target_needs_both_conditions(ilos, los, met):
    recs = [{"path": "straight", "case": "incline", "law": "ilos-pd", "status": "completed", LQ: ilos,
             "time_to_5cm": 1.0},
            {"path": "straight", "case": "incline", "law": "lookahead-pd", "status": "completed", LQ: los,
             "time_to_5cm": 1.0}]
    assert evaluate_targets(recs, 200.0)["incline"]["met"] is met


@pytest.mark.parametrize("path", ["straight", "slope", "circle", "sine", "waypoints"])
def test_the_benchmarks_incline_is_downhill_to_the_right_of_the_path(path):
    """A snake lying still on the path (no gait, no offset) on the benchmark's incline case slides across
    the path to its right (e < 0) and not along it."""
    from snake_mj.scenario import Scenario

    case = next(c for c in suite.CASES if c.name == "incline")
    sc = Scenario.from_dict({"path": path, "heading": "zero", "gait.alpha": 0.0})
    start = sc.path.point(0.0)
    tangent = np.asarray(sc.path.tangent(0.0), float)
    sc = sc.replace(**case.keys(sc), initial_error_x=0.0, initial_error_y=0.0,
                    initial_heading=math.atan2(tangent[1], tangent[0]), duration=1.0)
    traj = sc.simulate(sample_every=100)
    assert traj.status == "completed"
    moved = np.asarray(traj.cm[-1]) - start
    u = tangent / np.linalg.norm(tangent)
    right = np.array([u[1], -u[0]])
    assert moved @ right > 1e-4 and abs(moved @ u) < 0.05 * (moved @ right)
    assert traj.cross_track[-1] < 0


def _cascaded(path, **change):
    r = {"path": path, "case": "nominal", "law": "cascaded", "status": "".join(["comp", "leted"]),  # not interned
         LQ: 0.005, "time_to_5cm": 100.0}
    r.update(change)
    return r


@pytest.mark.parametrize("change,met", [
    ({}, True),
    ({"status": "diverged"}, False), ({"status": "stopped"}, False),       # sorts after "completed" too
    ({"time_to_5cm": 150.0}, False), ({"time_to_5cm": 149.9}, True), ({"time_to_5cm": None}, False),
    ({LQ: 0.01}, False), ({LQ: 0.0099}, True), ({LQ: None}, False)])
def test_the_cascaded_target_needs_every_condition_on_both_paths(change, met):
    """Each condition of the cascaded target flipped on one path (the other passing), by hand: a strict
    time before the last quarter (150 s of 200), a strict 1 cm, a completed run."""
    for path in ("straight", "slope"):
        recs = [_cascaded(path, **change), _cascaded("slope" if path == "straight" else "straight")]
        assert evaluate_targets(recs, 200.0)["cascaded"]["met"] is met, (path, change)
    assert evaluate_targets([_cascaded("straight")], 200.0)["cascaded"]["met"] is None     # slope not run


def test_the_offset_turn_of_a_trace_is_its_turn_rate_and_speed_after_the_skip():
    """A trace turning at 0.02 rad/s on a circle at 0.1 m/s from t = 20 s on (something else before):
    offset_turn gives those two numbers, from the samples after the skip only."""
    from snake_mj.benchmark.targets import offset_turn

    t = np.arange(0.0, 60.0 + 1e-9, 0.01)
    rate, speed, r = 0.02, 0.1, 0.1 / 0.02
    h = np.where(t >= 20.0, 1.0 + rate * (t - 20.0), -5.0 * np.sin(t))
    ang = rate * (t - 20.0)
    cm = np.where((t >= 20.0)[:, None], np.stack([r * np.sin(ang), r * (1 - np.cos(ang))], axis=1),
                  np.stack([np.sin(3 * t), np.cos(t)], axis=1) * 7.0)
    got_rate, got_speed = offset_turn({"t": t, "heading": h, "cm": cm})
    assert got_rate == pytest.approx(rate, rel=1e-9)
    # chords once per second of the arc: 2 r sin(rate / 2) per second (1.7e-5 below the arc's 0.1 m/s)
    assert got_speed == pytest.approx(2 * r * math.sin(rate / 2), rel=1e-9)
    assert got_speed == pytest.approx(speed, rel=2e-5)


def test_the_diagnostic_runs_are_the_stated_ones():
    from snake_mj.benchmark.targets import DIAGNOSTIC_DURATION, DIAGNOSTIC_OFFSETS, SENSITIVITY, diagnostic_runs

    quick, full = diagnostic_runs(True), diagnostic_runs(False)
    offsets = [keys["heading.phi0"] for _, kind, keys in full if kind == "offset"]
    assert offsets == list(DIAGNOSTIC_OFFSETS) and DIAGNOSTIC_DURATION == 60.0
    assert all(keys["duration"] == 60.0 and keys["heading"] == "constant" and keys["path"] == "straight"
               for _, kind, keys in full if kind == "offset")
    assert [k["heading.phi0"] for _, kind, k in quick if kind == "offset"] == [DIAGNOSTIC_OFFSETS[0]]
    assert all(k["duration"] == 10.0 for _, _, k in quick)
    sens = [(k["guidance.distance"], k["heading.k_theta"], k["duration"]) for _, kind, k in full
            if kind == "sensitivity"]
    assert sens == [(d, kk, 200.0) for d, kk in SENSITIVITY] and not any(kind == "sensitivity" for _, kind, _ in quick)
    gait_mean = [k for _, kind, k in full if kind == "gait_mean"]
    assert len(gait_mean) == 1 and gait_mean[0]["heading.cancel_gait_mean"] is True and gait_mean[0]["duration"] == 200.0


def test_the_sensitivity_runs_are_the_benchmark_reports_grid_of_cascaded_ilos():
    """The diagnostic gain runs are the law ``cascaded-ilos`` of the suite (its keys, feed-forward on) on
    the sine for 200 s, with the (Delta, k_theta) rows of the committed report's gains table (the default
    row, 0.25 m and 60, is the suite's own run)."""
    import re
    from pathlib import Path

    from snake_mj.benchmark.targets import diagnostic_runs

    law_keys = next(x for x in suite.LAWS if x.name == "cascaded-ilos").keys
    text = (Path(__file__).resolve().parent.parent / "docs" / "benchmark.md").read_text(encoding="utf-8")
    rows = {(float(d), float(k)) for d, k in re.findall(r"^\| ([\d.]+) \| (\d+)(?: \(default\))? \| ", text, re.M)}
    runs = [k for _, kind, k in diagnostic_runs(False) if kind == "sensitivity"]
    assert {(k["guidance.distance"], k["heading.k_theta"]) for k in runs} | {(0.25, 60.0)} == rows
    for k in runs:
        assert {key: k[key] for key in law_keys} == law_keys and k["path"] == "sine" and k["duration"] == 200.0


def test_the_measured_words_are_in_millimetres():
    recs = [{"path": "circle", "case": "nominal", "law": "x", "status": "completed", LQ: 0.0042, "time_to_5cm": 1.0},
            {"path": "straight", "case": "incline", "law": "ilos-pd", "status": "completed", LQ: 0.003,
             "time_to_5cm": 1.0},
            {"path": "straight", "case": "incline", "law": "lookahead-pd", "status": "completed", LQ: 0.025,
             "time_to_5cm": 1.0}, _cascaded("straight", **{LQ: 0.0071}), _cascaded("slope")]
    got = evaluate_targets(recs, 200.0)
    assert got["circle"]["measured"] == "best: x, 4.2 mm"
    assert got["incline"]["measured"] == "ilos-pd 3 mm, lookahead-pd 25 mm"
    assert "straight: |e| < 5 cm from t = 100 s, mean 7.1 mm" in got["cascaded"]["measured"]


def test_the_offset_turn_skips_the_first_20_s_by_default():
    """A heading that turns faster and faster: the mean rate from t = 20 s on is (h(60) - h(20)) / 40,
    which another skip would change."""
    from snake_mj.benchmark.targets import offset_turn

    t = np.arange(0.0, 60.0 + 1e-9, 0.01)
    h = 0.001 * t * t
    cm = np.stack([0.1 * t, np.zeros_like(t)], axis=1)
    rate, speed = offset_turn({"t": t, "heading": h, "cm": cm})
    assert rate == pytest.approx(0.001 * (60.0**2 - 20.0**2) / 40.0, rel=1e-9)
    assert speed == pytest.approx(0.1, rel=1e-9)
