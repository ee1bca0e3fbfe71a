"""scripts/bench.py runs end to end and writes the numbers it promises.

One run of ``bench.py --smoke`` (every section at tiny sizes, a few seconds). Only the structure of the JSON
and that the measurements are positive and finite are checked: the project forbids timing assertions in
tests, so no number is compared with a limit here (the PASS/FAIL of the targets is the script's output,
not a test).
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from snake_mj import native

ROOT = Path(__file__).resolve().parent.parent
LINKS = (4, 32)  # the smoke sizes of bench.py


def _positive(value, where: str) -> None:
    assert isinstance(value, int | float) and not isinstance(value, bool), f"{where}: {value!r}"
    assert math.isfinite(value) and value > 0, f"{where}: {value!r}"


def _nonnegative(value, where: str) -> None:
    assert isinstance(value, int | float) and math.isfinite(value) and value >= 0, f"{where}: {value!r}"


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench.py"), "--smoke", "--json", str(out)],
                          check=False, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text()), proc.stdout


def test_header(bench):
    r, stdout = bench
    assert r["level"] == "smoke"
    assert r["default_friction_mode"] == ("native" if native.available() else "stage")
    for when in ("start", "a", "b", "c", "d", "e", "end"):
        assert len(r["loadavg"][when]) == 3
        for x in r["loadavg"][when]:
            _nonnegative(x, f"loadavg {when}")
    assert "load average" in stdout


def test_bare_stepping(bench):
    a = bench[0]["a_bare_mj_step"]
    keys = {"snake4.xml"} | {f"N={n}{s}" for n in LINKS for s in ("", " Python friction", " actuators")}
    if native.available():
        keys |= {"snake4.xml C friction"} | {f"N={n} C friction" for n in LINKS}
    assert set(a) == keys
    for k, v in a.items():
        assert v["integrator"] == "mjINT_RK4" and v["timestep"] == 1e-3, k
        _positive(v["python_loop_us"], f"a {k} python_loop_us")
        if v["friction"] == "Python callback":
            assert v["c_loop_us"] is None  # the batch refuses Python callbacks
        else:
            _positive(v["c_loop_us"], f"a {k} c_loop_us")


def test_closed_loop(bench):
    r = bench[0]
    b, default = r["b_closed_loop"], r["default_friction_mode"]
    modes = ("native", "stage", "actuators") if native.available() else ("stage", "actuators")
    backends = {m: ("native", "python") if native.available() and m != "actuators" else ("python",)
                for m in modes}
    keys = {f"N={n} {m} {be}{rec}" for n in LINKS for m in modes for be in backends[m]
            for rec in ("", " rec")}
    default_backend = "native" if native.available() else "python"
    keys |= {f"N=4 {default} {default_backend} rec sample_every=1", "N=4 stage python rec sample_every=1"}
    keys |= {f"N={n} {default} {default_backend}{rec} whole scenario" for n in (4, 32) for rec in ("", " rec")}
    assert set(b) == keys
    for k, v in b.items():
        assert v["status"] == "completed", k
        assert v["controller_backend"] == k.split()[2], k
        assert v["sample_every"] == (10 if " rec" in k and "sample_every=1" not in k else 1), k
        assert v["bare_model"] == ("snake4.xml" if v["n_links"] == 4 else f"N={v['n_links']}")
        for field in ("us_per_control_step", "real_time_factor", "bare_us", "ratio_to_bare", "physics_us",
                      "loop_us_per_control_step"):
            _positive(v[field], f"b {k} {field}")
        assert math.isclose(v["real_time_factor"] * v["us_per_control_step"], 1e3, rel_tol=1e-9)
        if v["recording"]:
            _positive(v["rrd_bytes"], f"b {k} rrd_bytes")
            _nonnegative(v["recorder_close_s"], f"b {k} recorder_close_s")


def test_batch(bench):
    c = bench[0]["c_batch"]
    B, threads = c["n_sim"], c["threads"]
    assert 1 in threads
    for nt in threads:
        for what in ("closed loop, record_every=1", "closed loop, record_every=10",
                     "bare Batch step() per period", f"bare single-thread mj_step x {nt}"):
            assert f"B={B} {nt} thr: {what}" in c["rows"]
    for b in c["scan"]:
        assert f"B={b} {max(threads)} thr: closed loop, record_every=10" in c["rows"]
    if native.available():
        check = c["c_friction_in_batch"]
        _nonnegative(check["max_abs_difference_with_callback"], "c_friction_in_batch with")
        _positive(check["max_abs_difference_without_friction"], "c_friction_in_batch without")
    procs = c["single_path_processes"]
    assert procs["processes"] == max(threads) and procs["statuses"] == ["completed"] * max(threads)
    for rate in procs["per_process_steps_per_s"] + [procs["steps_per_s"], procs["ratio_to_bare_batch"],
                                                    procs["steps_per_s_end_to_end"], procs["sweep_wall_s"]]:
        _positive(rate, "c single_path_processes")
    for k, v in c["rows"].items():
        for field in ("steps_per_s", "us_per_snake_step"):
            _positive(v[field], f"c {k} {field}")
        if v["ratio_to_bare_batch"] is not None:
            _positive(v["ratio_to_bare_batch"], f"c {k} ratio_to_bare_batch")


def test_accuracy(bench):
    d = bench[0]["d_accuracy"]
    assert {"open loop N=4 auto", "open loop N=4 held",
            "closed loop (paper scenario) N=4 auto"} <= set(d["rows"])
    for k, v in d["rows"].items():
        _nonnegative(v["cm_error_m"], f"d {k} cm_error_m")
        _nonnegative(v["heading_error_rad"], f"d {k} heading_error_rad")


def test_profile(bench):
    e = bench[0]["e_profile"]
    top = e["cprofile"]["top_by_tottime"]
    assert top and all(set(row) >= {"function", "tottime_us_per_control_step"} for row in top)
    for row in top:
        _nonnegative(row["tottime_us_per_control_step"], row["function"])
    _positive(e["unprofiled_us_per_control_step"], "e unprofiled")
    loop = e[f"in-loop {e['default_mode']}"]
    assert not loop["not_wrapped"], loop["not_wrapped"]  # the tree still names the code's functions
    calls = {row["call"] for row in loop["rows"]}
    assert {"controller(t, obs)", "Plant.state_arrays", "mj_step", "pfl_terms"} <= calls
    for row in loop["rows"]:
        _positive(row["us_per_control_step"], row["call"])
    for k, v in e["isolated_us"].items():
        _positive(v, f"e isolated {k}")


def test_targets(bench):
    targets = bench[0]["targets"]
    assert len(targets) == 6
    for t in targets:
        assert isinstance(t["pass"], bool)
        _positive(t["measured"], t["target"])
        _positive(t["limit"], t["target"])
