"""scripts/bench.py runs end to end, writes the numbers it promises, and renders docs/performance.md from them.

One run of ``bench.py --smoke`` (every section at tiny sizes, seconds). Only the structure of the JSON and
that the measurements are positive and finite are checked: the project forbids timing assertions in
tests, so no number is compared with a limit here (the PASS/FAIL of the targets is the script's output,
not a test).
"""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from snake_mj import native

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "bench.py"

pytestmark = pytest.mark.skipif(not native.available(), reason="the bench needs the native library")


def _positive(value, where: str) -> None:
    assert isinstance(value, int | float) and not isinstance(value, bool), f"{where}: {value!r}"
    assert math.isfinite(value) and value > 0, f"{where}: {value!r}"


def _nonnegative(value, where: str) -> None:
    assert isinstance(value, int | float) and math.isfinite(value) and value >= 0, f"{where}: {value!r}"


def _spread(s: dict, where: str) -> None:
    """A {"best", "median", "all"} of positive timings, best the smallest."""
    assert s["all"], where
    for x in s["all"] + [s["best"], s["median"]]:
        _positive(x, where)
    assert s["best"] == min(s["all"]) and s["best"] <= s["median"] <= max(s["all"]), where


def _single_run_timing(v: dict, where: str, chunks: int) -> None:
    """The timings of a single run: whole runs, the chunk-best (at most the best whole run), CPU, ratios."""
    _spread(v["us_per_control_step"], where)
    assert v["rounds"] == len(v["us_per_control_step"]["all"]) and v["chunks"] == chunks, where
    for field in ("us_per_control_step_chunk_best", "cpu_us_per_control_step_chunk_best", "real_time_factor",
                  "ratio_to_bare", "bare_us", "cpu_ratio_to_bare", "cpu_bare_us", "seconds_per_simulated_s"):
        _positive(v[field], f"{where} {field}")
    assert v["us_per_control_step_chunk_best"] <= v["us_per_control_step"]["best"] * (1 + 1e-12), where
    assert math.isclose(v["real_time_factor"] * v["us_per_control_step_chunk_best"], 1e3, rel_tol=1e-9), where
    assert math.isclose(v["ratio_to_bare"] * v["bare_us"], v["us_per_control_step_chunk_best"], rel_tol=1e-9)
    assert len(v["chunk_us_per_control_step"]) == chunks, where
    for x in v["chunk_us_per_control_step"]:
        _positive(x, f"{where} chunk")


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bench")
    out, doc = tmp / "bench.json", tmp / "performance.md"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--smoke", "--json", str(out), "--doc", str(doc)],
                          check=False, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text()), proc.stdout, out, doc


def test_header(bench):
    r, stdout, _, _ = bench
    assert r["level"] == "smoke" and r["native_available"] and r["skipped_sections"] == []
    for when in ("start", "bare", "closed_loop", "paths", "batch", "sweep", "accuracy", "profile", "today",
                 "bare again", "end"):
        assert len(r["loadavg"][when]) == 3, when
        for x in r["loadavg"][when]:
            _nonnegative(x, f"loadavg {when}")
    assert "load average" in stdout
    today = r["today_committed"]
    if "unavailable" not in today:  # the committed JSON of the commit before issue 11, read from git
        for key in ("us_per_control_step", "real_time_factor", "ratio_to_bare", "bare_us"):
            _positive(today[key], f"today {key}")


def test_bare_stepping(bench):
    a = bench[0]["bare"]
    assert set(a) == {"snake4.xml", "snake4.xml C loop", "snake4.xml C friction", "snake4.xml C friction C loop",
                      "N=32", "N=32 C friction", "Coulomb C friction"}
    for k, v in a.items():
        assert v["integrator"] == "mjINT_RK4" and v["timestep"] == 1e-3, k
        assert v["passes"] == 2, k  # measured at the start and at the end
        _spread(v["us_per_step"], f"bare {k}")
        _spread(v["cpu_us_per_step"], f"bare {k} CPU")
        _positive(v["ratio_to_bare"], f"bare {k} ratio")
        _positive(v["cpu_ratio_to_bare"], f"bare {k} CPU ratio")
    assert a["snake4.xml"]["ratio_to_bare"] == 1.0 and a["snake4.xml"]["cpu_ratio_to_bare"] == 1.0


def test_single_runs(bench):
    c = bench[0]["closed_loop"]
    backends = {"stock rec": "native", "stock": "native", "mixed user PD rec": "mixed", "mixed plugin rec": "mixed",
                "python rec": "python", "python short": "python", "N=32 rec": "native", "500 pegs rec": "native"}
    assert set(c["rows"]) == set(backends)
    assert set(c["obstacle_ratio"]) == {"us_per_control_step_chunk_best", "cpu_us_per_control_step_chunk_best"}
    _positive(c["obstacle_ratio"]["cpu_us_per_control_step_chunk_best"], "obstacle ratio")
    for k, v in c["rows"].items():
        assert v["status"] == "completed" and v["statuses"] == ["completed"], k
        assert v["controller_backend"] == backends[k], k
        assert v["recording"] == k.endswith(" rec") and v["sample_every"] == (10 if v["recording"] else 1), k
        assert v["bare_model"] == ("N=32" if k == "N=32 rec" else "snake4.xml"), k
        _single_run_timing(v, f"closed {k}", c["chunks"])
        if v["recording"]:
            _positive(v["rrd_bytes"], f"closed {k} rrd_bytes")
    for k, v in c["agreement"].items():
        assert v["samples"] > 0, k
        for field in ("cm_m", "heading_rad", "torque_nm"):
            _nonnegative(v[field], f"agreement {k} {field}")


def test_paths(bench):
    p = bench[0]["paths"]
    forms = {"C": "native", "path in Python": "mixed", "Python": "python"}
    assert set(p["rows"]) == {f"{path} {form}" for path in ("slope", "straight", "circle", "sine") for form in forms}
    for k, v in p["rows"].items():
        assert v["status"] == "completed" and v["controller_backend"] == forms[v["form"]], k
        _single_run_timing(v, f"path {k}", p["chunks"])
        _positive(v["ratio_to_straight"], f"path {k} ratio_to_straight")
        _positive(v["cpu_ratio_to_straight"], f"path {k} cpu_ratio_to_straight")
    assert {v["ratio_to_straight"] for k, v in p["rows"].items() if k.startswith("straight ")} == {1.0}
    assert len(p["agreement"]) == 8
    for k, v in p["agreement"].items():
        _nonnegative(v["cm_m"], k)
        _nonnegative(v["heading_rad"], k)


def test_batch(bench):
    b = bench[0]["batch"]
    B, top = b["n_sim"], max(b["threads"])
    assert b["threads"] == [1, top]
    expected = {f"B={B} {nt} thr {what}" for nt in b["threads"]
                for what in ("bare step(nstep=1)", "bare step(nstep=100)", "slope record_every=10")}
    expected |= {f"B={B} {top} thr {what}" for what in ("slope record_every=1", "bare step(nstep=1) Coulomb",
                                                         "sine Coulomb record_every=10",
                                                         "circle Coulomb record_every=10")}
    assert set(b["rows"]) == expected
    for k, v in b["rows"].items():
        _spread(v["us_per_snake_step"], f"batch {k}")
        _positive(v["steps_per_s"], f"batch {k}")
        if v["kind"] == "closed loop":
            assert v["statuses"] == ["completed"] and v["controller_backend"] == ["native"], k
            _positive(v["ratio_to_bare_batch"], f"batch {k} ratio")


def test_sweep(bench):
    s = bench[0]["sweep"]
    if "skipped" in s:  # snake_mj.sweep is being rewritten; the bench says why it skipped the row
        assert isinstance(s["skipped"], str) and s["skipped"]
        return
    assert s["processes"] == 2 and s["statuses"] == ["completed", "completed"]
    for x in s["per_process_steps_per_s"] + [s["steps_per_s"], s["steps_per_s_end_to_end"], s["sweep_wall_s"],
                                             s["ratio_to_bare_batch"]]:
        _positive(x, "sweep")


def test_accuracy(bench):
    d = bench[0]["accuracy"]
    assert {"open loop N=4 auto", "open loop N=4 held", "closed loop N=4 C", "closed loop N=4 Python",
            "closed loop N=4 mixed (user PD in Python)"} <= set(d["rows"])
    for k, v in d["rows"].items():
        _nonnegative(v["cm_error_m"], f"accuracy {k} cm")
        _nonnegative(v["heading_error_rad"], f"accuracy {k} heading")


def test_profile(bench):
    e = bench[0]["profile"]
    assert set(e["cprofile"]) == {"C", "mixed user PD", "Python", "sine path in Python"}
    for name, p in e["cprofile"].items():
        _positive(p["us_per_control_step_under_cprofile"], name)
        _positive(p["us_per_control_step_unprofiled"], name)
        for key in ("top_by_tottime", "top_by_cumtime"):
            assert p[key], (name, key)
            for row in p[key]:
                _nonnegative(row["tottime_us_per_control_step"], row["function"])
                _nonnegative(row["cumtime_us_per_control_step"], row["function"])
    calls = " ".join(p["top_by_tottime"][0]["function"] for p in e["cprofile"].values())
    assert "mj_step" in calls or "sim.py" in calls or "controllers/" in calls  # names of the code, not garbage
    for k, v in e["isolated_us"].items():
        _positive(v, f"isolated {k}")
    assert any("armed inside" in k for k in e["isolated_us"])


def test_today_in_the_same_rounds(bench):
    t = bench[0]["today"]
    if "skipped" in t:  # no git history of the commit (e.g. a shallow clone): the bench says why
        assert isinstance(t["skipped"], str) and t["skipped"]
        return
    assert set(t["rows"]) == {"python", "C"}
    for k, v in t["rows"].items():
        for name, backend in (("today", "python" if k == "python" else "native"),
                              ("now", "python" if k == "python" else "native")):
            _spread(v[name]["us_per_control_step"], f"today {k} {name}")
            assert v[name]["statuses"] == ["completed"] and v[name]["controller_backend"] == backend, (k, name)
        _positive(v["ratio"], f"today {k} ratio")
    assert set(t["isolated_us"]) == {"today", "now"}
    assert set(t["isolated_us"]["today"]) == set(t["isolated_us"]["now"]) and len(t["isolated_us"]["now"]) == 4
    for name, calls in t["isolated_us"].items():
        for k, x in calls.items():
            _positive(x, f"today isolated {name} {k}")


def test_targets(bench):
    targets = bench[0]["targets"]
    ids = [t["id"] for t in targets]
    assert len(ids) == len(set(ids))
    assert {"stock real time", "stock bare", "mixed real time", "mixed bare", "batch", "batch scaling",
            "N=32"} <= set(ids)
    assert {f"path {p} {f}" for p in ("slope", "circle", "sine") for f in ("C", "path in Python", "Python")} \
        <= set(ids)
    if "unavailable" not in bench[0]["today_committed"]:
        assert {"python ratio", "python us"} <= set(ids)
    if "skipped" not in bench[0]["today"]:
        assert {"python vs today", "stock vs today"} <= set(ids)
    for t in targets:
        assert isinstance(t["pass"], bool) and t["sense"] in (">=", "<=")
        assert t["pass"] == (t["measured"] >= t["limit"] if t["sense"] == ">=" else t["measured"] <= t["limit"])
        _positive(t["measured"], t["target"])
        _positive(t["limit"], t["target"])
        if "measured_cpu" in t:  # the CPU-time cross-check of a single run's target
            _positive(t["measured_cpu"], t["target"])
            assert t["pass_cpu"] == (t["measured_cpu"] >= t["limit"] if t["sense"] == ">="
                                     else t["measured_cpu"] <= t["limit"])
    assert all("measured_cpu" in t for t in targets if not t["id"].startswith("batch") and "vs today" not in t["id"])
    assert ("PASS" in bench[1]) or ("FAIL" in bench[1])


def test_doc_is_rendered_from_the_json(bench, tmp_path):
    r, _, out, doc = bench
    text = doc.read_text()
    if "skipped" not in r["today"]:
        assert "**Today's code in the same rounds.**" in text
    for heading in ("# Performance", "## The targets", "## The reference: bare stepping", "## Single runs",
                    "## Where the time goes", "## Every stock path", "## The batch", "## Accuracy"):
        assert heading in text, heading
    assert not re.search(r"\bNone\b|\bnan\b", text)
    for t in r["targets"]:
        assert t["target"] in text
    again = tmp_path / "again.md"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--render", str(out), "--doc", str(again)], check=False,
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert again.read_text() == text



def _render():
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from benchlib import render
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    return render


def test_rendering_keeps_the_sections_other_benchmarks_own(bench, tmp_path):
    render = _render()
    doc = tmp_path / "performance.md"
    doc.write_text("# Performance\n\nold numbers\n\n## Sweeps\n\nthe sweep bench's own text\n")
    render.write(doc, bench[0])
    assert doc.read_text() == render.page(bench[0]) + "\n## Sweeps\n\nthe sweep bench's own text\n"

