"""Every benchmark metric and target against an oracle written separately here (issue 21, point 4).

``snake_mj.metrics.run_metrics`` is recomputed with plain loops over the samples (no numpy masks, no code
of that module), on Hypothesis-drawn trajectories that include what a wrong input would change:

* torques *applied* (clamped to a limit) that differ from the *demanded* ones, on one joint only or on
  several: the energy and max |tau| are of the applied torques, the saturated fraction counts the samples
  at which *any* joint was clamped, max |tau| demanded is of the demanded ones;
* NaN samples (left out of every statistic), a last sample outside the 5 cm band, uneven sample times;
* the steady-state metrics (last quarter against the transient, phi0's demanded offset against its
  limit, the CM velocity in the heading's frame, the cost of transport with a weight).

``snake_mj.benchmark.targets.evaluate_targets`` works on cells (``cells.cells``: the seeded runs of one
law, path and case summed up). Its oracle reads the drawn *run records* directly (medians, "qualifies":
phi0 saturated < 1 % in every run, "succeeds": completed within 100 s) and is compared with the targets of
the cells that cells.py builds from the same records, verdicts and words; hand-made cells (the structure
of cells.py's) pin the edges: ``and`` not ``or``, the phi0 share of every run (not its median, not the
torque's), the best *qualifying* law, strict and non-strict thresholds, missing cells (None), the quick
version (None).

The benchmark's incline case is checked by its physics: its plane tilts downhill to the *right* of the
path's start direction, so a snake lying still on the path slides to negative cross-track error.
"""

from __future__ import annotations

import math
import re
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from snake_mj.benchmark import suite  # noqa: E402
from snake_mj.benchmark.cells import STAT_KEYS, cells  # noqa: E402
from snake_mj.benchmark.targets import TARGETS, evaluate_targets  # noqa: E402
from snake_mj.controllers.paths import Slope  # noqa: E402
from snake_mj.metrics import METRIC_KEYS, run_metrics  # noqa: E402

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                    phases=[Phase.explicit, Phase.generate, Phase.shrink],
                    suppress_health_check=[HealthCheck.too_slow])
BAND = 0.05        # the 5 cm of time_to_5cm, as the metrics' docstring states it


# -- the oracle of run_metrics -------------------------------------------------------------------------------
def _finite(x):
    return isinstance(x, float) and math.isfinite(x)


def _mean(xs):
    return sum(xs) / len(xs) if xs else None


def _trapezoid(t, tau, rates, keep):
    """sum_i |tau_i q_i'| integrated by trapezoids between consecutive samples k in ``keep`` where the
    power is finite (None with fewer than two)."""
    power = []
    for k in keep:
        p = sum(abs(tau[k][i] * rates[k][i]) for i in range(len(rates[k])))
        if _finite(p):
            power.append((t[k], p))
    if len(power) < 2:
        return None
    return sum(0.5 * (power[k][1] + power[k - 1][1]) * (power[k][0] - power[k - 1][0]) for k in range(1, len(power)))


def oracle_metrics(d, unit, phi0_max=None, weight=None):
    """The metrics of snake_mj/metrics.py's docstring, by loops over the samples of ``d`` (the arrays of
    ``trajectories``; ``applied`` None: no torque limit). Without two finite recorded gamma*, the closest
    points of the CM on the paper's Slope (kappa = (-1, 2)): gamma* = (p . d) / |d|^2,
    d = (1/kappa_1, 1/kappa_2) = (-1, 0.5), whose tangent angle chi_p is atan2(0.5, -1) everywhere."""
    t, e, he, demanded, rates, gamma, cm = (d[k] for k in ("t", "e", "he", "demanded", "rates", "gamma", "cm"))
    heading, vel, phi0, phi0_d = (d[k] for k in ("heading", "cm_velocity", "phi0", "phi0_demanded"))
    n = len(t)
    tau = demanded if d["applied"] is None else d["applied"]
    fe = [(t[k], e[k]) for k in range(n) if _finite(e[k])]
    # time_to_5cm: the start of the final run of samples inside the band, if the last one is inside
    t5 = None
    if fe and abs(fe[-1][1]) < BAND:
        k = len(fe) - 1
        while k > 0 and abs(fe[k - 1][1]) < BAND:
            k -= 1
        t5 = fe[k][0]
    start = t[0] + 0.75 * (t[-1] - t[0])
    quarter = [k for k in range(n) if t[k] >= start]
    before = [k for k in range(n) if t[k] < start]
    q_e = [abs(e[k]) for k in quarter if _finite(e[k])]
    q_he = [abs(he[k]) for k in quarter if _finite(he[k])]
    fhe = [x for x in he if _finite(x)]
    # gamma*: the recorded one with two finite samples, else the Slope's projection of every finite CM
    g = list(gamma)
    if sum(_finite(x) for x in g) < 2:
        g = [(-cm[k][0] + 0.5 * cm[k][1]) / 1.25 if all(_finite(x) for x in cm[k]) else math.nan for k in range(n)]
    fg = [(t[k], g[k]) for k in range(n) if _finite(g[k])]
    qg = [(t[k], g[k]) for k in quarter if _finite(g[k])]
    speed = progress = steady = None
    if len(fg) >= 2:
        progress = (fg[-1][1] - fg[0][1]) * unit
        if fg[-1][0] > fg[0][0]:
            speed = progress / (fg[-1][0] - fg[0][0])
    if len(qg) >= 2 and qg[-1][0] > qg[0][0]:
        steady = (qg[-1][1] - qg[0][1]) * unit / (qg[-1][0] - qg[0][0])
    entries = [abs(x) for row in tau for x in row if _finite(x)]
    entries_d = [abs(x) for row in demanded for x in row if _finite(x)]
    rows = [k for k in range(n) if all(_finite(x) for x in demanded[k]) and all(_finite(x) for x in tau[k])]
    clamped = [any(demanded[k][i] != tau[k][i] for i in range(len(tau[k]))) for k in rows]
    steady_tau = [abs(x) for k in quarter for x in tau[k] if _finite(x)]
    transient_tau = [abs(x) for k in before for x in tau[k] if _finite(x)]
    # sideslip: the mean CM velocity in the heading's frame over the last quarter
    sv = [(vel[k][0] * math.cos(heading[k]) + vel[k][1] * math.sin(heading[k]),
           -vel[k][0] * math.sin(heading[k]) + vel[k][1] * math.cos(heading[k]))
          for k in quarter if _finite(vel[k][0]) and _finite(vel[k][1]) and _finite(heading[k])]
    sideslip = None
    if sv:
        along, across = _mean([a for a, _ in sv]), _mean([c for _, c in sv])
        sideslip = math.atan2(across, along) if along or across else None
    fp = [(t[k], phi0[k]) for k in quarter if _finite(phi0[k])]
    variation = None
    if len(fp) >= 2 and fp[-1][0] > fp[0][0]:
        variation = sum(abs(fp[k][1] - fp[k - 1][1]) for k in range(1, len(fp))) / (fp[-1][0] - fp[0][0])
    saturated = None
    if phi0_max is not None and quarter:
        saturated = sum(_finite(phi0_d[k]) and abs(phi0_d[k]) > phi0_max for k in quarter) / len(quarter)
    chi = math.atan2(0.5, -1.0)
    path_he = _mean([abs(math.remainder(heading[k] - chi, 2 * math.pi)) for k in quarter
                     if _finite(g[k]) and _finite(heading[k])])
    cot = None
    if weight is not None and len(qg) >= 2 and (qg[-1][1] - qg[0][1]) * unit > 0:
        work = _trapezoid(t, tau, rates, quarter)
        cot = None if work is None else work / (weight * (qg[-1][1] - qg[0][1]) * unit)
    return {
        "time_to_5cm": t5,
        "last_quarter_max_abs_cross_track": max(q_e) if q_e else None,
        "last_quarter_mean_abs_cross_track": _mean(q_e),
        "last_quarter_mean_abs_heading_error": _mean(q_he),
        "final_cross_track": fe[-1][1] if fe else None,
        "final_heading_error": fhe[-1] if fhe else None,
        "mean_speed": speed,
        "energy": _trapezoid(t, tau, rates, range(n)),
        "max_abs_torque": max(entries) if entries else None,
        "max_abs_torque_demanded": max(entries_d) if entries_d else None,
        "torque_saturated_fraction": sum(clamped) / len(clamped) if clamped else None,
        "steady_speed": steady,
        "progress": progress,
        "last_quarter_mean_abs_path_heading_error": path_he,
        "steady_max_abs_torque": max(steady_tau) if steady_tau else None,
        "transient_max_abs_torque": max(transient_tau) if transient_tau else None,
        "phi0_saturated_fraction": saturated,
        "phi0_variation_rate": variation,
        "cost_of_transport": cot,
        "last_quarter_mean_heading_lag": _mean([-he[k] for k in quarter if _finite(he[k])]),
        "last_quarter_mean_sideslip": sideslip,
    }


maybe_nan = st.one_of(st.floats(-0.3, 0.3), st.just(math.nan))


@st.composite
def trajectories(draw):
    n = draw(st.integers(2, 40))
    j = draw(st.integers(1, 4))

    def each(strategy, size=None):
        return draw(st.lists(strategy, min_size=size or n, max_size=size or n))

    t0 = draw(st.floats(0.0, 5.0))
    t = [t0]
    for dt in each(st.floats(1e-3, 0.5), n - 1):
        t.append(t[-1] + dt)
    e = each(st.one_of(st.floats(-0.2, 0.2), st.floats(-0.06, 0.06), st.just(math.nan)))
    demanded = [each(st.one_of(st.floats(-2.0, 2.0), st.just(math.nan)), j) for _ in range(n)]
    limit = draw(st.one_of(st.none(), st.floats(0.1, 2.5)))
    only = draw(st.one_of(st.none(), st.integers(0, j - 1)))      # a limit on one joint only, or on all
    applied = None
    if limit is not None:
        applied = [[(min(max(x, -limit), limit) if (only is None or i == only) and math.isfinite(x) else x)
                    for i, x in enumerate(row)] for row in demanded]
    phi0 = each(st.one_of(st.floats(-1.0, 1.0), st.just(math.nan)))
    return {
        "t": t, "e": e, "he": each(maybe_nan), "demanded": demanded, "applied": applied,
        "rates": [each(st.floats(-3.0, 3.0), j) for _ in range(n)],
        "gamma": each(st.one_of(st.floats(-5.0, 5.0), st.just(math.nan))),
        "cm": [[draw(st.one_of(st.floats(-5.0, 5.0), st.just(math.nan))), draw(st.floats(-5.0, 5.0))]
               for _ in range(n)],
        "heading": each(st.one_of(st.floats(-7.0, 7.0), st.just(math.nan))),
        "cm_velocity": [[draw(st.one_of(st.floats(-0.3, 0.3), st.just(math.nan))), draw(st.floats(-0.3, 0.3))]
                        for _ in range(n)],
        "phi0": phi0,
        # the demanded offset: the applied one, or beyond it (where the law's limit clamped it), or NaN
        "phi0_demanded": [draw(st.one_of(st.just(x), st.floats(-2.0, 2.0), st.just(math.nan))) for x in phi0],
    }


def _traj(d):
    traj = SimpleNamespace(t=np.array(d["t"]), cross_track=np.array(d["e"]), heading_error=np.array(d["he"]),
                           torques=np.array(d["demanded"], float), joint_rates=np.array(d["rates"], float),
                           gamma_closest=np.array(d["gamma"]), cm=np.array(d["cm"], float),
                           heading=np.array(d["heading"]), cm_velocity=np.array(d["cm_velocity"], float),
                           phi0=np.array(d["phi0"]), phi0_demanded=np.array(d["phi0_demanded"]))
    if d["applied"] is not None:
        traj.applied_torques = np.array(d["applied"], float)
    return traj


def _agree(got: dict, want: dict):
    assert set(got) == set(METRIC_KEYS) == set(want)
    for key in METRIC_KEYS:
        if want[key] is None:
            assert got[key] is None, key
        else:
            assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key


@SETTINGS
@given(trajectories(), st.one_of(st.none(), st.floats(0.1, 1.0)), st.one_of(st.none(), st.floats(1.0, 50.0)))
def test_every_metric_equals_its_oracle(sample, phi0_max, weight):
    path = Slope()
    assert (path.kappa_1, path.kappa_2) == (-1.0, 2.0)          # the oracle's projection assumes them
    unit = math.hypot(1 / path.kappa_1, 1 / path.kappa_2)       # one unit of gamma in metres (1.118 m)
    _agree(run_metrics(_traj(sample), path, phi0_max=phi0_max, weight=weight),
           oracle_metrics(sample, unit, phi0_max, weight))


def _hand(t, e, demanded, applied, rates, gamma):
    n = len(t)
    return {"t": t, "e": e, "he": [0.0] * n, "demanded": demanded, "applied": applied, "rates": rates,
            "gamma": gamma, "cm": [[0.0, 0.0]] * n, "heading": [0.0] * n, "cm_velocity": [[0.1, 0.0]] * n,
            "phi0": [0.0] * n, "phi0_demanded": [0.0] * n}


def test_the_metrics_are_of_the_applied_torques_and_any_joint():
    """By hand: joint 1 only is clamped at one of three samples; demanded and applied differ, so does
    everything that must use the applied ones."""
    t = [0.0, 1.0, 2.0]
    demanded = [[0.5, 0.2], [0.5, 3.0], [0.5, -0.1]]
    applied = [[0.5, 0.2], [0.5, 1.0], [0.5, -0.1]]
    rates = [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]
    e = [0.1, 0.01, 0.02]
    m = run_metrics(_traj(_hand(t, e, demanded, applied, rates, [0.0, 1.0, 2.0])), Slope())
    assert m["max_abs_torque"] == 1.0 and m["max_abs_torque_demanded"] == 3.0
    assert m["torque_saturated_fraction"] == pytest.approx(1 / 3)            # samples, not joints (1/6)
    # power 0.7, 1.5, 0.6 -> (0.7 + 1.5)/2 + (1.5 + 0.6)/2 = 2.15 (demanded: 0.7, 3.5, 0.6 -> 4.15)
    assert m["energy"] == pytest.approx(2.15)
    assert m["time_to_5cm"] == 1.0
    assert m["mean_speed"] == pytest.approx(math.hypot(1.0, 0.5))             # 2 units of gamma in 2 s
    # the last quarter is t >= 1.5: the last sample only; the transient the first two
    assert m["steady_max_abs_torque"] == 0.5 and m["transient_max_abs_torque"] == 1.0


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
    arrays = {"t": traj.t, "e": traj.cross_track, "he": traj.heading_error, "demanded": traj.torques,
              "applied": applied, "rates": traj.joint_rates, "gamma": traj.gamma_closest, "cm": traj.cm,
              "heading": traj.heading, "cm_velocity": traj.cm_velocity, "phi0": traj.phi0,
              "phi0_demanded": traj.phi0_demanded}
    want = oracle_metrics({k: np.asarray(v, float).tolist() for k, v in arrays.items()}, unit,
                          phi0_max=0.3, weight=10.0)
    _agree(run_metrics(traj, path, phi0_max=0.3, weight=10.0), want)
    assert 0 < want["torque_saturated_fraction"] <= 1


# -- the oracle of evaluate_targets ------------------------------------------------------------------------
LQ = "last_quarter_mean_abs_cross_track"
SAT = "phi0_saturated_fraction"
TARGET_NAMES = ("circle", "sine", "incline", "cascaded")


def _groups(records):
    out = {}
    for r in records:
        out.setdefault((r["law"], r["path"], r["case"]), []).append(r)
    return out


def _median_of(runs):
    """The median of the runs' finite last-quarter mean |e| (the middle one, or the mean of the two)."""
    v = sorted(r[LQ] for r in runs if r.get(LQ) is not None and math.isfinite(r[LQ]))
    if not v:
        return None
    m = len(v) // 2
    return v[m] if len(v) % 2 else (v[m - 1] + v[m]) / 2


def _qualifies(runs):
    """phi0 saturated less than 1 % of the steady state in every run (a run without the number does not)."""
    return all(r.get(SAT) is not None and r[SAT] < 0.01 for r in runs)


def _succeeds(r):
    """Completed, and |e| < 5 cm from t <= 100 s (suite.SUCCESS_TIME) on."""
    return r["status"] == "completed" and r["time_to_5cm"] is not None and r["time_to_5cm"] <= 100.0


def oracle_targets(records):
    """{target: (met, facts)} by the criteria of targets.py's docstring, from the run records by loops
    (nothing of cells.py or targets.py). ``facts``: what the measured words must name."""
    g = _groups(records)
    out = {}
    for path in ("circle", "sine"):
        laws = {law: runs for (law, p, c), runs in g.items() if p == path and c == "nominal"}
        if not laws:
            out[path] = (None, {})
            continue
        medians = {law: _median_of(runs) for law, runs in laws.items() if _median_of(runs) is not None}
        good = {law: m for law, m in medians.items() if _qualifies(laws[law])}
        facts = {"medians": medians, "qualifies": {law: _qualifies(laws[law]) for law in medians}}
        if good:
            best = min(good.values())
            facts["best"] = ({law for law, m in good.items() if m == best}, best)
        if medians:
            low = min(medians.values())
            facts["lowest"] = {law for law, m in medians.items() if m == low}
        out[path] = (bool(good) and min(good.values()) <= 0.01, facts)
    ilos, los = g.get(("ilos-pd", "straight", "incline")), g.get(("lookahead-pd", "straight", "incline"))
    if ilos is None or los is None:
        out["incline"] = (None, {})
    else:
        mi, ml = _median_of(ilos), _median_of(los)
        out["incline"] = (mi is not None and ml is not None and mi <= 0.005 and _qualifies(ilos) and ml >= 0.02,
                          {"ilos-pd": mi, "lookahead-pd": ml})
    theorem = {p: g.get(("cascaded-theorem", p, "nominal")) for p in ("straight", "slope")}
    facts = {p: (sum(map(_succeeds, runs)) / len(runs), _median_of(runs)) for p, runs in theorem.items()
             if runs is not None}
    if any(runs is None for runs in theorem.values()):
        out["cascaded"] = (None, facts)
    else:
        out["cascaded"] = (all(all(map(_succeeds, runs)) and _median_of(runs) is not None and _median_of(runs) < 0.01
                               and _qualifies(runs) for runs in theorem.values()), facts)
    return out


_MM = r"(—|[0-9.e+-]+ mm)"


def _mm_of(word):
    return None if word == "—" else float(word[:-3]) / 1000


def _close(word, value):
    """A measured number in mm, 3 significant digits, is ``value`` [m] (None: —)."""
    got = _mm_of(word)
    return value is None if got is None else value is not None and got == pytest.approx(value, rel=5e-3, abs=1e-9)


def check_words(got, want):
    """The measured words name what the oracle found: the best qualifying law and its median in mm (or
    that none qualifies), the lower median of a law that does not qualify, the incline's two medians,
    the cascaded law's share of successful runs and median per path."""
    for path in ("circle", "sine"):
        words, (met, facts) = got[path]["measured"], want[path]
        if met is None:
            assert words == "not run"
            continue
        assert {law: v["median"] for law, v in got[path]["values"].items()} == pytest.approx(facts["medians"])
        assert {law: v["saturation_ok"] for law, v in got[path]["values"].items()} == facts["qualifies"]
        if "best" in facts:
            m = re.match(r"best qualifying: (\S+), median " + _MM, words)
            assert m and m[1] in facts["best"][0] and _close(m[2], facts["best"][1]), words
        else:
            assert words.startswith("no law qualifies"), words
        lowest = facts.get("lowest", set())
        if lowest and not any(facts["qualifies"][law] for law in lowest):
            m = re.search(r"(\S+) keeps " + _MM + r" but does not qualify "
                          r"\(φ0 saturat(ed up to .* of the steady state|ion n/a)\)", words)
            assert m and m[1] in lowest and _close(m[2], facts["medians"][m[1]]), words
        elif lowest and all(facts["qualifies"][law] for law in lowest):
            assert "does not qualify" not in words, words
    met, facts = want["incline"]
    words = got["incline"]["measured"]
    if met is None:
        assert words == "not run"
    else:
        m = re.fullmatch(r"ilos-pd median " + _MM + r" \((φ0 saturated up to .* of the steady state|φ0 saturation "
                         r"n/a)\), lookahead-pd median " + _MM, words)
        assert m and _close(m[1], facts["ilos-pd"]) and _close(m[3], facts["lookahead-pd"]), words
    met, facts = want["cascaded"]
    words = got["cascaded"]["measured"]
    if not facts:
        assert words == "not run"
    for path, (share, median) in facts.items():
        m = re.search(path + r": (\d+) % of runs succeed, median t\(\|e\| < 5 cm\) (—|\S+ s), median " + _MM, words)
        assert m and abs(int(m[1]) - 100 * share) <= 0.5 and _close(m[3], median), words


dyadic = st.integers(0, 200).map(lambda k: k / 4096)       # medians of two of them are exact in floats


@st.composite
def run_records(draw):
    """Seeded run records of laws x paths x cases, as the runner writes them (the keys cells.py reads),
    some cells missing, medians of 1 to 4 runs around each threshold, the phi0 saturation share around 1 %
    per run (and the torque's, another axis, drawn independently of it)."""
    laws = ["lookahead-pd", "ilos-pd", "cascaded", "cascaded-theorem", "los-pd"]
    out = []
    for path in ("circle", "sine", "straight", "slope"):
        for case in ("nominal", "incline"):
            for law in laws:
                if draw(st.integers(0, 6)) == 0:
                    continue
                for seed in range(draw(st.integers(1, 4))):
                    out.append({
                        "law": law, "path": path, "case": case, "seed": seed,
                        "status": draw(st.sampled_from(["completed"] * 6 + ["diverged", "stopped"])),
                        "time_to_5cm": draw(st.one_of(st.none(), st.floats(0.0, 200.0),
                                                      st.sampled_from([100.0, 100.0001, 99.999]))),
                        LQ: draw(st.one_of(st.none(), dyadic, st.sampled_from([0.005, 0.01, 0.02]))),
                        SAT: draw(st.sampled_from([None, 0.0, 0.004, 0.0099, 0.01, 0.02, 0.3])),
                        "torque_saturated_fraction": draw(st.sampled_from([None, 0.0, 0.02, 0.5])),
                        "initial_cross_track": draw(st.floats(-1.5, 1.5)), "progress": 10.0,
                    })
    return out


@SETTINGS
@given(run_records())
def test_every_target_equals_its_oracle(recs):
    """The cells built by cells.py from drawn records, the targets of those cells against the oracle of
    the records; the quick version of the same cells judges nothing and says so."""
    table = cells(recs, suite.SUCCESS_TIME)
    got = evaluate_targets(table)
    want = oracle_targets(recs)
    assert set(got) == set(TARGET_NAMES)
    assert {k: v["met"] for k, v in got.items()} == {k: v[0] for k, v in want.items()}
    check_words(got, want)
    quick = evaluate_targets(table, quick=True)
    for k in TARGET_NAMES:
        assert quick[k]["met"] is None
        assert quick[k]["measured"] == "not judged (quick version: the numbers mean nothing): " + got[k]["measured"]
        assert quick[k]["criterion"] == got[k]["criterion"]


# hand-made cells, with the structure cells.py gives them
def hand_cell(law, path, case, median, saturation_ok=True, success_rate=1.0, sat_max=None, t5=30.0, runs=20):
    def stat(v):
        return {"median": v, "q25": v, "q75": v, "max": v, "n": 0 if v is None else runs}

    st_ = {k: stat(None) for k in STAT_KEYS}
    st_[LQ] = stat(median)
    st_["time_to_5cm"] = stat(t5)
    st_[SAT] = stat(sat_max if sat_max is not None else (0.0 if saturation_ok else 0.02))
    return {"law": law, "path": path, "case": case, "runs": runs, "completed": runs, "success_rate": success_rate,
            "reached": 1.0, "saturation_ok": saturation_ok, "initial_cross_track": stat(1.0), "stats": st_}


def test_a_hand_cell_has_the_structure_of_cells():
    rec = {"law": "x", "path": "circle", "case": "nominal", "status": "completed", "time_to_5cm": 3.0, LQ: 0.004,
           SAT: 0.0, "initial_cross_track": 1.0}
    built = cells([rec], suite.SUCCESS_TIME)[0]
    mine = hand_cell("x", "circle", "nominal", 0.004)
    assert set(built) == set(mine) and set(built["stats"]) == set(mine["stats"])
    assert all(set(built["stats"][k]) == set(mine["stats"][k]) for k in built["stats"])


def _met(table, target):
    return evaluate_targets(table)[target]["met"]


@pytest.mark.parametrize("path", ["circle", "sine"])
@pytest.mark.parametrize("cells_,met", [
    ([("a", 0.01, True)], True), ([("a", 0.0101, True)], False),                    # <= 1 cm
    ([("a", 0.004, False), ("b", 0.012, True)], False),                               # the best does not qualify
    ([("a", 0.004, False), ("b", 0.009, True)], True),
    ([("a", 0.004, False)], False),                                                   # none qualifies
    ([("a", 0.02, True), ("b", 0.009, True)], True),                                  # the best, not the first
    ([("a", None, True)], False),                                                     # ran, no median
])
def test_the_path_targets_take_the_best_qualifying_law(path, cells_, met):
    table = [hand_cell(law, path, "nominal", m, ok) for law, m, ok in cells_]
    table += [hand_cell("z", path, "incline", 0.001), hand_cell("z", "straight" if path == "circle" else "circle",
                                                                "nominal", 0.001)]   # other cells: ignored
    assert _met(table, path) is met
    other = "sine" if path == "circle" else "circle"
    assert evaluate_targets([c for c in table if c["path"] != other])[other]["met"] is None


def test_a_path_target_names_the_law_that_does_not_qualify():
    table = [hand_cell("calm", "sine", "nominal", 0.009), hand_cell("fast", "sine", "nominal", 0.004, False)]
    got = evaluate_targets(table)["sine"]
    assert got["met"] is True
    assert got["measured"] == ("best qualifying: calm, median 9 mm; fast keeps 4 mm but does not qualify "
                               "(φ0 saturated up to 2 % of the steady state)")
    assert got["values"] == {"calm": {"median": 0.009, "saturation_ok": True},
                             "fast": {"median": 0.004, "saturation_ok": False}}


@pytest.mark.parametrize("sats,ok", [
    ([0.0, 0.0, 0.02], False),       # median share 0, one run 2 %: every run must stay below 1 %
    ([0.0099, 0.0, 0.0], True), ([0.01, 0.0, 0.0], False),      # strictly below 1 %
    ([None, 0.0, 0.0], False),       # a run without the number does not qualify
])
def test_qualifying_is_phi0_saturation_below_1_percent_in_every_run(sats, ok):
    """Through cells.py from records: the phi0 share of every run counts, not its median and not the
    torque's share (0.5 in every run here, which must not matter)."""
    recs = [{"law": "a", "path": "circle", "case": "nominal", "status": "completed", "time_to_5cm": 3.0, LQ: 0.004,
             SAT: s, "torque_saturated_fraction": 0.5, "initial_cross_track": 1.0} for s in sats]
    table = cells(recs, suite.SUCCESS_TIME)
    assert table[0]["saturation_ok"] is ok
    assert _met(table, "circle") is ok


@pytest.mark.parametrize("ilos,ilos_ok,los,los_ok,met", [
    (0.004, True, 0.03, True, True), (0.004, True, 0.01, True, False), (0.006, True, 0.03, True, False),
    (0.006, True, 0.01, True, False), (0.005, True, 0.02, True, True),
    (0.004, False, 0.03, True, False),                  # ilos-pd must qualify
    (0.004, True, 0.03, False, True),                   # lookahead-pd need not
    (None, True, 0.03, True, False), (0.004, True, None, True, False),       # ran, no median
])
def test_the_incline_target_needs_both_conditions(ilos, ilos_ok, los, los_ok, met):
    table = [hand_cell("ilos-pd", "straight", "incline", ilos, ilos_ok),
             hand_cell("lookahead-pd", "straight", "incline", los, los_ok),
             hand_cell("ilos-pd", "straight", "nominal", 0.5), hand_cell("lookahead-pd", "slope", "incline", 0.001)]
    assert _met(table, "incline") is met
    assert _met(table[:1] + table[2:], "incline") is None and _met(table[1:], "incline") is None


def _theorem(path, **change):
    kw = {"median": 0.005, "success_rate": 1.0, "saturation_ok": True}
    kw.update(change)
    return hand_cell("cascaded-theorem", path, "nominal", **kw)


@pytest.mark.parametrize("change,met", [
    ({}, True), ({"success_rate": 0.95}, False), ({"median": 0.01}, False), ({"median": 0.0099}, True),
    ({"saturation_ok": False}, False), ({"median": None, "success_rate": 0.0}, False)])
def test_the_cascaded_target_needs_every_condition_on_both_paths(change, met):
    """Each condition of the cascaded target flipped on one path (the other passing), by hand: every run
    succeeds, a strict 1 cm, it qualifies; the law outside the hypothesis (``cascaded``) and other cases
    do not count."""
    for path in ("straight", "slope"):
        other = "slope" if path == "straight" else "straight"
        distractors = [hand_cell("cascaded", p, "nominal", 0.5, False, 0.0) for p in ("straight", "slope")]
        distractors += [hand_cell("cascaded-theorem", p, "incline", 0.5, False, 0.0) for p in ("straight", "slope")]
        assert _met([_theorem(path, **change), _theorem(other)] + distractors, "cascaded") is met, (path, change)
    assert _met([_theorem("straight")], "cascaded") is None                         # slope not run
    assert _met([_theorem("straight", success_rate=0.0)], "cascaded") is None       # ... whatever straight did
    assert _met([hand_cell("cascaded", p, "nominal", 0.001) for p in ("straight", "slope")], "cascaded") is None


@pytest.mark.parametrize("status,t5,ok", [("completed", 100.0, True), ("completed", 100.0001, False),
                                          ("completed", None, False), ("diverged", 10.0, False),
                                          ("stopped", 10.0, False)])
def test_a_cascaded_run_succeeds_when_completed_within_100_s(status, t5, ok):
    """Through cells.py from records: one of three runs on the slope changed."""
    def rec(path, seed, **change):
        r = {"law": "cascaded-theorem", "path": path, "case": "nominal", "seed": seed,
             "status": "".join(["comp", "leted"]), "time_to_5cm": 30.0, LQ: 0.004, SAT: 0.0,   # not interned
             "initial_cross_track": 1.0}
        r.update(change)
        return r
    recs = [rec(p, k) for p in ("straight", "slope") for k in range(3)]
    recs[3].update(status=status, time_to_5cm=t5)
    assert _met(cells(recs, suite.SUCCESS_TIME), "cascaded") is ok


def test_the_measured_words_are_in_millimetres():
    table = [hand_cell("x", "circle", "nominal", 0.0042),
             hand_cell("ilos-pd", "straight", "incline", 0.003),
             hand_cell("lookahead-pd", "straight", "incline", 0.025),
             hand_cell("cascaded-theorem", "straight", "nominal", 0.0071),
             hand_cell("cascaded", "straight", "nominal", 0.04, success_rate=0.5),
             hand_cell("cascaded-theorem", "slope", "nominal", 0.005, t5=None)]
    got = evaluate_targets(table)
    assert got["circle"]["measured"] == "best qualifying: x, median 4.2 mm"
    assert got["incline"]["measured"] == ("ilos-pd median 3 mm (φ0 saturated up to 0 % of the steady state), "
                                          "lookahead-pd median 25 mm")
    assert got["cascaded"]["measured"] == (
        "straight: 100 % of runs succeed, median t(|e| < 5 cm) 30 s, median 7.1 mm (cascaded at Δ = 0.25 m, "
        "outside the hypothesis: 50 %, median 40 mm); slope: 100 % of runs succeed, median t(|e| < 5 cm) —, "
        "median 5 mm")
    assert got["sine"] == {"criterion": TARGETS["sine"], "measured": "not run", "values": {}, "met": None}


def test_nothing_run_is_not_judged():
    got = evaluate_targets([])
    assert {k: (v["met"], v["measured"]) for k, v in got.items()} == {k: (None, "not run") for k in TARGET_NAMES}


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
    plain = [k for _, kind, k in full if kind == "plain"]
    assert len(plain) == 1 and plain[0]["heading.cancel_gait_mean"] is False and plain[0]["duration"] == 200.0
    assert {k: v for k, v in plain[0].items() if k != "heading.cancel_gait_mean"} == \
        {k: v for k, v in gait_mean[0].items() if k != "heading.cancel_gait_mean"}     # the one difference
    assert all(len({i for i, _, _ in runs}) == len(runs) for runs in (quick, full))    # the ids name one run


def test_the_sensitivity_runs_are_a_grid_of_cascaded_ilos_around_its_defaults():
    """The diagnostic gain runs are the law ``cascaded-ilos`` of the suite (its keys, feed-forward on) on
    the sine for 200 s from the paper's start (no start keys), each (Delta, k_theta) of SENSITIVITY once,
    which take effect in the scenario, the parts' defaults (the report's "defaults were chosen") among
    them."""
    from snake_mj.benchmark.targets import SENSITIVITY, diagnostic_runs
    from snake_mj.scenario import Scenario

    law_keys = next(x for x in suite.LAWS if x.name == "cascaded-ilos").keys
    runs = [k for _, kind, k in diagnostic_runs(False) if kind == "sensitivity"]
    assert [(k["guidance.distance"], k["heading.k_theta"]) for k in runs] == list(SENSITIVITY)
    assert len(set(SENSITIVITY)) == len(SENSITIVITY)
    default = Scenario.from_dict(dict(law_keys))
    assert (default.guidance.distance, default.heading.k_theta) in SENSITIVITY
    for k in runs:
        assert {key: k[key] for key in law_keys} == law_keys and k["path"] == "sine" and k["duration"] == 200.0
        assert not any(key.startswith("initial_") or key == "gait.phase" for key in k)
        sc = Scenario.from_dict(k)
        assert (sc.guidance.distance, sc.heading.k_theta) == (k["guidance.distance"], k["heading.k_theta"])
        assert type(sc.guidance) is type(default.guidance) and type(sc.heading) is type(default.heading)
        assert sc.guidance.feedforward is True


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
