"""The obstacle-aided locomotion benchmark (issue 17, point 6): its plan, its per-run numbers, a quick run
end to end on the sweep engine; and the gait-shaped start it uses."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from snake_mj.benchmark import obstacles as bench
from snake_mj.obstacles import capsules_overlap
from snake_mj.scenario import Scenario
from snake_mj.trajectory import SampleTable, Trajectory

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_full_plan_is_the_issue_grid():
    """3 spacings x 2 grounds x 2 peg frictions x the controllers x 20 seeds (built without simulating,
    about 8 s)."""
    runs = bench.plan()
    cells = {tuple(r["cell"]) for r in runs}
    assert len(cells) == 3 * 2 * 2 * len(bench.CONTROLLERS) and len(runs) == len(cells) * 20
    assert {c[0] for c in cells} == {0.25, 0.30, 0.40} and {c[2] for c in cells} == {0.0, 0.3}


def test_starts_are_seeded_clear_and_shared_by_the_controllers():
    runs = bench.plan(quick=True)
    by_layout = {}
    for r in runs:
        sc = Scenario.from_dict(r["values"])
        assert sc.initial_shape == "gait" and np.abs(sc.initial_state().joint_angles).max() > 0.1
        assert not capsules_overlap(sc.params(), sc.initial_state(), sc.obstacles)
        key = (tuple(r["cell"][:3]), r["seed"])
        start = tuple(r["values"][k] for k in ("initial_error_x", "initial_error_y", "initial_heading"))
        assert by_layout.setdefault(key, start) == start
    assert bench.plan(quick=True) == runs      # seeded: the same plan again


def _trajectory(cm, contacts):
    table = SampleTable(10)
    for k, (p, c) in enumerate(zip(cm, contacts)):
        row = table.append()
        row[:] = 0.0
        row[table.offsets["t"][0]] = 0.1 * k
        row[slice(*table.offsets["cm"])] = p
        row[table.offsets["contact_count"][0]] = c
    return Trajectory(table.array(), 10)


def test_run_record_success_and_jam():
    t = np.arange(101) * 0.1                                   # 10 s
    moving = _trajectory(np.column_stack([0.15 * t, 0 * t]), np.zeros(101))
    r = bench.run_record(moving, 10.0)
    assert r["displacement"] == pytest.approx(1.5) and r["success"] and not r["jammed"]
    stuck = _trajectory(np.column_stack([np.minimum(0.05 * t, 0.3), 0 * t]), np.ones(101))
    r = bench.run_record(stuck, 10.0)
    assert not r["success"] and r["jammed"] and r["contact_fraction"] == 1.0
    free_stop = _trajectory(np.column_stack([np.minimum(0.05 * t, 0.3), 0 * t]), np.zeros(101))
    assert not bench.run_record(free_stop, 10.0)["jammed"]    # stopped, but touching nothing


@pytest.mark.slow
def test_quick_suite_end_to_end(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "snake_mj.benchmark", "--suite", "obstacles", "--quick",
                           "--out", str(tmp_path), "--workers", "2"], cwd=ROOT, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "benchmark.json").read_text())
    assert data["suite"] == "obstacles" and data["runs"] == len(bench.plan(quick=True))
    for c in data["cells"]:
        assert 0.0 <= c["success_rate"] <= 1.0 and c["completed"] == c["runs"]
    for name in data["figures"]:
        assert (tmp_path / name).stat().st_size > 1000


def test_gait_shaped_start():
    sc = Scenario(initial_shape="gait", n_links=6)
    S, S_dot, _ = sc.gait(0.0, 5)
    st = sc.initial_state()
    np.testing.assert_array_equal(st.joint_angles, S)
    np.testing.assert_array_equal(st.joint_rates, S_dot)
    assert st.heading == sc.initial_heading and np.array_equal(st.cm_velocity, [0.0, 0.0])
    with pytest.raises(Exception, match="initial_shape"):
        Scenario(initial_shape="coiled")


def test_write_doc_replaces_only_the_results_block(tmp_path):
    data = {"runs": 1, "seeds": 1, "duration": 10.0, "cells": [
        {"spacing": 0.25, "ground": "isotropic", "mu": 0.0, "controller": "pd", "success_rate": 1.0,
         "mean_speed": 0.17, "median_speed": 0.17, "max_speed": 0.17, "jam_rate": 0.0,
         "mean_contact_fraction": 0.9, "mean_contact_force": 5.0}]}
    doc = tmp_path / "o.md"
    doc.write_text(f"before\n{bench.BEGIN}\nold\n{bench.END}\nafter\n")
    bench.write_doc(data, doc)
    text = doc.read_text()
    assert text.startswith("before\n") and text.endswith(f"{bench.END}\nafter\n") and "old" not in text
    assert "| 0.25 | isotropic | 0 | pd | 100% | 0.170 |" in text and "a reduced run" in text
