"""Sweep details a researcher meets every day (issue 20): a finished sweep resumed starts nothing, the
summary's rate is the bar's, the dry run lists an axis in the spec's order."""

import re
import time

import pytest

from snake_mj.sweep import driver, parse_spec, run_sweep
from snake_mj.sweep.__main__ import main as sweep_main

from .test_sweep_waves import InlineEngine

SPEC = """
[base]
duration = 0.2
friction = "actuators"
[grid]
c_n = [10.0, 20.0]
"""


def test_resuming_a_finished_sweep_starts_no_engine(tmp_path, monkeypatch):
    made = []
    monkeypatch.setattr(driver, "make_engine", lambda *a, **k: made.append(a) or InlineEngine())
    first = run_sweep(parse_spec(SPEC), tmp_path / "out", engine="local")
    assert first.ran == 2 and len(made) == 1
    again = run_sweep(parse_spec(SPEC), tmp_path / "out", engine="local")
    assert again.ran == 0 and again.done == 2 and len(made) == 1         # no second engine
    assert again.text().splitlines()[1] == "  this session: nothing to run (all 2 were done before; no engine started)"


def test_the_summary_rate_leaves_out_the_engine_start_as_the_bar_does(tmp_path, monkeypatch):
    def slow_engine(*args, **kwargs):
        time.sleep(0.5)           # an engine that takes its time to start (a Dask cluster: ~11 s)
        return InlineEngine()

    monkeypatch.setattr(driver, "make_engine", slow_engine)
    summary = run_sweep(parse_spec(SPEC), tmp_path / "out", engine="local")
    assert summary.startup >= 0.5 and summary.wall > summary.startup
    line = summary.text().splitlines()[1]
    seconds, rate = map(float, re.search(r"2 runs in ([\d.]+) s \(([\d.e+-]+) runs/s\)", line).groups())
    assert rate == pytest.approx(2 / (summary.wall - summary.startup), rel=0.05)
    assert "starting it" in line and seconds < summary.wall


def test_the_dry_run_lists_an_axis_in_the_specs_order(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('[base]\nduration = 0.2\n[grid]\nheading_law = ["zero", "pd", "cascaded"]\n'
                    'c_n = [20.0, 5.0, 10.0]\n')
    assert sweep_main([str(spec), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "'zero', 'pd', 'cascaded'" in out and "20.0, 5.0, 10.0" in out


def test_the_example_sweeps_warning_is_a_note_not_a_raw_warning(recwarn, capsys):
    from pathlib import Path

    from snake_mj.sweep import load_spec

    path = Path(__file__).resolve().parent.parent / "examples" / "sweeps" / "speed_alpha_friction.toml"
    spec = load_spec(path)
    assert not [w for w in recwarn if issubclass(w.category, UserWarning)]
    (note,) = spec.notes                      # c_n = c_t = 1: the snake cannot move (a point of the map)
    assert note.startswith("8 of 72 runs (the first: alpha = 0.1, c_n = 1.0): c_t = 1 >= c_n = 1")
    assert sweep_main([str(path), "--out", "unused", "--dry-run"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("python -m snake_mj.sweep: note: 8 of 72 runs")


def _speed_map():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / "speed_map.py"
    spec = importlib.util.spec_from_file_location("speed_map_workday", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_speed_map_scale_is_never_negative():
    import numpy as np

    sm = _speed_map()
    # the slope path: the snake's mean progress is negative where the model's speed is smallest
    sim = np.array([[-0.01, 0.02], [0.03, 0.04]])
    model = np.array([[0.1, 0.2], [0.3, 0.4]])
    scale, i, j = sm.model_scale(sim, model)
    assert scale > 0 and (i, j) == (0, 1) and scale == pytest.approx(0.1)
    assert sm.model_scale(-np.abs(sim), model) is None
    assert sm.model_scale(sim, np.zeros_like(model)) is None


def test_a_text_axis_keeps_the_rows_order_and_its_labels():
    sm = _speed_map()
    rows = [{"h": "zero", "c": 1.0, "status": "completed", "v": 1.0},
            {"h": "pd", "c": 1.0, "status": "completed", "v": 2.0}]
    xs, ys, g = sm.grid(rows, "h", "c", lambda r: r["v"])
    assert xs == ["zero", "pd"] and ys == [1.0] and g.tolist() == [[1.0, 2.0]]
    assert [sm.label(v) for v in ("pd", 0.123456, 20.0, 3)] == ["pd", "0.123", "20", "3"]


@pytest.mark.slow
def test_the_speed_map_draws_a_text_axis_in_the_specs_order(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    monkeypatch.setattr(driver, "make_engine", lambda *a, **k: InlineEngine())
    spec = parse_spec('[base]\nduration = 0.5\nfriction = "actuators"\n[grid]\n'
                      'heading_law = ["zero", "pd"]\nc_n = [10.0, 20.0]\n')
    out = tmp_path / "out"
    run_sweep(spec, out, engine="local")
    png = tmp_path / "map.png"
    r = subprocess.run([sys.executable, str(root / "scripts" / "speed_map.py"), str(out), str(png)],
                       capture_output=True, text=True, timeout=300, cwd=root)
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000
