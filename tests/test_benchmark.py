"""The laws benchmark: its quick version end to end, its records checked by value against the recordings,
and the committed report held to the committed benchmark.json."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from snake_mj import native, rrd
from snake_mj.benchmark import report, suite
from snake_mj.benchmark.__main__ import main
from snake_mj.metrics import CROSS_TRACK_BAND

ROOT = Path(__file__).resolve().parent.parent
#: the keys issue 8 asks of every record
ISSUE_KEYS = {"heading_law", "guidance", "path", "case", "status", "time_to_5cm",
              "last_quarter_max_abs_cross_track", "last_quarter_mean_abs_cross_track",
              "last_quarter_mean_abs_heading_error", "mean_speed", "energy", "max_abs_torque"}

pytestmark = pytest.mark.skipif(not native.available(), reason="the benchmark runs the C form")


def _records(out):
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "records.parquet").to_pylist()
    # Parquet keeps floats; the runner's ints (seed, side) come back as floats
    return rows


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert main(["--out", str(out), "--quick", "--doc", str(out / "report.md"), "--workers", "2",
                 "--quiet"]) == 0
    return out, json.loads((out / "benchmark.json").read_text())


def test_the_quick_benchmark_writes_a_record_per_run_with_the_issues_keys(quick):
    out, data = quick
    runs = suite.plan(quick=True)
    records = _records(out)
    assert [r["id"] for r in records] == [r.id for r in runs]
    for rec, run in zip(records, runs):
        assert ISSUE_KEYS <= set(rec)
        assert rec["heading_law"] == run.scenario.heading.name and rec["guidance"] == run.scenario.guidance.name
        assert rec["path"] == run.path and rec["case"] == run.case.name and rec["status"] == "completed"
        assert rec["controller_backend"] == "native"
        assert rec["seed"] == run.start.seed and rec["start_offset"] == run.start.offset
        # the start is on the path's normal at p_d(0): e(0) = side * offset
        assert rec["initial_cross_track"] == pytest.approx(run.start.side * run.start.offset, abs=1e-9)
        assert (out / rec["recording"]).is_file()
    for name in ("straight", "circle", "straight-incline"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _last_quarter(t, x):
    return x[t >= t[0] + 0.75 * (t[-1] - t[0])]


def test_the_records_are_the_metrics_of_the_recorded_runs(quick):
    """Recomputed from each .rrd, independently of snake_mj.metrics: the last-quarter |e| statistics, the
    time after which |e| < 5 cm holds, the max torque; and for the straight path (gamma = x) the speed."""
    out, data = quick
    for rec in _records(out):
        t, e = rrd.read_series(out / rec["recording"], "signals/cross_track")
        e = e[:, 0]
        lq = np.abs(_last_quarter(t, e))
        assert rec["last_quarter_mean_abs_cross_track"] == pytest.approx(lq.mean(), rel=1e-12, abs=1e-15)
        assert rec["last_quarter_max_abs_cross_track"] == pytest.approx(lq.max(), rel=1e-12)
        outside = np.flatnonzero(np.abs(e) >= CROSS_TRACK_BAND)
        t5 = None if abs(e[-1]) >= CROSS_TRACK_BAND else (t[0] if outside.size == 0 else t[outside[-1] + 1])
        assert rec["time_to_5cm"] == (None if t5 is None else pytest.approx(t5, abs=1e-9))
        _, tau = rrd.read_series(out / rec["recording"], "signals/torque")   # demanded = applied here
        assert rec["max_abs_torque"] == pytest.approx(np.abs(tau).max(), rel=1e-12)
        assert rec["steady_max_abs_torque"] == pytest.approx(np.abs(_last_quarter(t, tau)).max(), rel=1e-12)
        _, heading = rrd.read_series(out / rec["recording"], "signals/heading")
        he = np.abs(np.angle(np.exp(1j * (heading[:, 1] - heading[:, 0]))))
        assert rec["last_quarter_mean_abs_heading_error"] == pytest.approx(_last_quarter(t, he).mean(), rel=1e-9)
        if rec["path"] == "straight":
            _, cm = rrd.read_series(out / rec["recording"], "signals/cm")
            assert rec["mean_speed"] == pytest.approx((cm[-1, 0] - cm[0, 0]) / (t[-1] - t[0]), rel=1e-9)
            q = t >= t[0] + 0.75 * (t[-1] - t[0])
            tq, xq = t[q], cm[q, 0]
            assert rec["steady_speed"] == pytest.approx((xq[-1] - xq[0]) / (tq[-1] - tq[0]), rel=1e-9)
            # the path's tangent angle is 0: the common heading reference is theta_bar itself
            hq = np.abs(np.angle(np.exp(1j * heading[q, 0])))
            assert rec["last_quarter_mean_abs_path_heading_error"] == pytest.approx(hq.mean(), rel=1e-9)


def test_the_cells_are_the_statistics_of_the_records(quick):
    """Median, quartiles and success rate of each cell recomputed from the Parquet rows."""
    out, data = quick
    records = _records(out)
    lq = "last_quarter_mean_abs_cross_track"
    for cell in data["cells"]:
        rows = [r for r in records if (r["law"], r["path"], r["case"]) == (cell["law"], cell["path"], cell["case"])]
        assert cell["runs"] == len(rows) == suite.QUICK["seeds"]
        v = sorted(r[lq] for r in rows)
        assert cell["stats"][lq]["median"] == pytest.approx(0.5 * (v[0] + v[1]), rel=1e-12)
        ok = [r["status"] == "completed" and r["time_to_5cm"] is not None and r["time_to_5cm"] <= suite.SUCCESS_TIME
              for r in rows]
        assert cell["success_rate"] == pytest.approx(sum(ok) / len(ok))
        sat = max(r["phi0_saturated_fraction"] for r in rows)
        assert cell["stats"]["phi0_saturated_fraction"]["max"] == sat and cell["saturation_ok"] == (sat < 0.01)


def test_the_report_is_regenerated_from_the_records(quick, tmp_path):
    """rerender recomputes the cells from records.parquet: the same report; a record changed in the
    Parquet table changes the cell's median in the report."""
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    out, data = quick
    copy = tmp_path / "bench"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("runs"))
    again = report.rerender(copy, copy / "again.md")
    assert (copy / "again.md").read_text() == (out / "report.md").read_text()
    assert again["cells"] == data["cells"]
    table = pq.read_table(copy / "records.parquet").to_pylist()
    i = next(k for k, r in enumerate(table) if r["path"] == "circle" and r["law"] == "cascaded")
    table[i]["last_quarter_mean_abs_cross_track"] = 123.0
    pq.write_table(pa.Table.from_pylist(table), copy / "records.parquet")
    changed = report.rerender(copy, copy / "again.md")
    cell = next(c for c in changed["cells"] if c["path"] == "circle" and c["law"] == "cascaded"
                and c["case"] == table[i]["case"])
    assert cell["stats"]["last_quarter_mean_abs_cross_track"]["max"] == 123.0


def test_the_quick_version_judges_no_target(quick):
    out, data = quick
    assert all(t["met"] is None for t in data["targets"].values())
    text = (out / "report.md").read_text()
    assert "**met**" not in text and "**not met**" not in text and "not judged (quick version)" in text
    assert "## What the measurements say" not in text


def test_the_report_has_a_table_per_path_with_the_best_marked(quick):
    out, data = quick
    text = (out / "report.md").read_text()
    assert text == report.render(data, ".")
    for path in ("straight", "circle"):
        assert f"### {path}" in text and f"]({'.'}/{path}.png)" in text
    rows = [line for line in text.splitlines() if line.startswith("| nominal | `")]
    assert len(rows) == 2 * len(suite.QUICK["laws"])
    # the quick version bolds nothing (its numbers rank nothing); a full one bolds the best qualifying law
    assert not any("**" in row for row in rows)
    full = dict(data, quick=False, reduced=True)
    full_rows = [line for line in report.render(full, ".").splitlines() if line.startswith("| nominal | `")]
    group = [c for c in data["cells"] if c["path"] == "straight" and c["case"] == "nominal" and c["saturation_ok"]]
    best = min(group, key=lambda c: c["stats"]["last_quarter_mean_abs_cross_track"]["median"])
    row = next(line for line in full_rows[:len(suite.QUICK["laws"])] if f"`{best['law']}`" in line)
    assert f"**{report._num(best['stats']['last_quarter_mean_abs_cross_track']['median'], 1000)} [" in row


def test_a_law_that_saturates_phi0_is_not_the_best_and_does_not_meet_a_target():
    """A cell with the smallest error but phi0 saturated 2 % of the steady state in one run: the target
    takes the next law, and the table does not bold it."""
    from snake_mj.benchmark.cells import cells
    from snake_mj.benchmark.targets import evaluate_targets

    def rec(law, e, sat, seed):
        return {"law": law, "path": "sine", "case": "nominal", "status": "completed", "time_to_5cm": 30.0,
                "last_quarter_mean_abs_cross_track": e, "phi0_saturated_fraction": sat, "initial_cross_track": 1.0,
                "progress": 10.0}
    records = [rec("fast", 0.005, 0.02 if s == 0 else 0.0, s) for s in range(3)]
    records += [rec("calm", 0.012, 0.0, s) for s in range(3)]
    table = cells(records, 100.0)
    t = evaluate_targets(table)["sine"]
    assert t["met"] is False and "best qualifying: calm" in t["measured"] and "fast keeps 5 mm" in t["measured"]
    lines = report._table(table, {"nominal": ""}, quick=False)
    assert "**12 [12–12]**" in next(x for x in lines if "`calm`" in x)
    assert "**" not in next(x for x in lines if "`fast`" in x) and "‡" in next(x for x in lines if "`fast`" in x)


def test_a_waypoint_run_that_never_passes_the_first_turn_does_not_succeed():
    """The torque-limited run of the old benchmark stayed on the first straight leg (3.5 m in 200 s) and
    scored as the straight path: converged on a straight line is not following the waypoints."""
    from snake_mj.benchmark.cells import cells
    from snake_mj.scenario import Scenario

    reach = suite.first_turn_end(Scenario(path="waypoints").path)
    assert 4.0 < reach < 5.0                     # the first corner at (4, 0), blended by a 1.5 m arc: 4.68 m
    base = {"law": "slow", "path": "waypoints", "case": "torque", "status": "completed", "time_to_5cm": 40.0,
            "last_quarter_mean_abs_cross_track": 0.003, "phi0_saturated_fraction": 0.0, "initial_cross_track": 1.0}
    table = cells([dict(base, progress=3.5), dict(base, progress=reach + 0.1)], 100.0, {"waypoints": reach})
    assert table[0]["success_rate"] == 0.5 and table[0]["reached"] == 0.5
    assert "†" in report._table(table, {"torque": ""}, quick=False)[2]


def test_the_seeded_starts_are_the_same_for_every_law_and_case_and_on_the_paths_normal():
    runs = suite.plan(seeds=3, duration=10.0)
    by_path = {}
    for r in runs:
        by_path.setdefault((r.path, r.start.seed), set()).add((r.scenario.initial_error_x, r.scenario.initial_error_y,
                                                                r.scenario.initial_heading, r.start.phase))
    assert all(len(v) == 1 for v in by_path.values())
    for r in runs[:: len(suite.LAWS)]:
        cm = r.scenario.initial_state().cm
        gamma, e = r.scenario.path.cross_track(cm)
        assert gamma == pytest.approx(0.0, abs=1e-9) and e == pytest.approx(r.start.side * r.start.offset, abs=1e-9)
    draws = [suite.start(k) for k in range(200)]
    assert all(0.5 <= d.offset <= 1.5 and abs(d.heading) <= math.pi / 4 and 0 <= d.phase < 2 * math.pi for d in draws)
    assert 70 < sum(d.side > 0 for d in draws) < 130 and suite.start(7) == suite.start(7)


def test_the_committed_report_is_the_committed_benchmark_rendered():
    doc, data = ROOT / "docs" / "benchmark.md", ROOT / "docs" / "benchmark" / "benchmark.json"
    if not data.exists():
        pytest.skip("no committed benchmark (python -m snake_mj.benchmark --out docs/benchmark --doc "
                    "docs/benchmark.md)")
    results = json.loads(data.read_text())
    if results.get("format") != 2:
        pytest.skip("the committed benchmark is of the earlier layout (format 1): regenerate it with "
                    "python -m snake_mj.benchmark --out docs/benchmark --doc docs/benchmark.md")
    assert not results["quick"]
    assert doc.read_text() == report.render(results, "benchmark")
    for path in results["paths"]:
        assert (ROOT / "docs" / "benchmark" / f"{path}.png").is_file()


@pytest.mark.slow
def test_the_runs_go_through_the_sweep_engines_local_pool_with_the_same_records(tmp_path):
    """Two short runs on the sweep engine's local pool give the records the benchmark's own pool gives."""
    from snake_mj.benchmark import runner
    from snake_mj.benchmark.dispatch import run_on_engine

    runs = [r for r in suite.plan(quick=True, seeds=1, duration=0.5) if r.path == "circle"][:2]
    tasks = [runner.task(r.id, r.law.name, r.path, r.case.name, r.scenario, tmp_path, False, r.start) for r in runs]
    seen = []
    got = run_on_engine(tasks, "local", 2, lambda done, total, res: seen.append((done, total)))
    want = [runner.run_one(t) for t in tasks]
    assert sorted(seen) == [(1, 2), (2, 2)]
    for a, b in zip(got, want):
        a, b = dict(a["record"]), dict(b["record"])
        a.pop("wall_time"), b.pop("wall_time")
        assert a == b
