"""Each kind of recording the project writes, opened in the real Rerun viewer (issue 12 point 4).

The screenshot tool (``rrd-screenshot RUN.rrd OUT.png [WAIT_S]``: the Rerun 0.41 web viewer of this
environment's ``rerun`` in headless Chromium, WebGL on SwiftShader, 1600 x 1000) opens a file; a test
fails if the viewer reports a crash (the tool exits 1) or shows an empty view: the colours of the
signals' series must be in the plots, the snake in the 3D views. NaN gaps are checked to be drawn as
gaps. Marked ``viewer`` (and ``slow``); skipped where Chromium or the tool is missing. The tool is found
at ``$SNAKE_MJ_RRD_SCREENSHOT``, on PATH, or at ``/work/shared/tools/rrd-screenshot``.
"""

from __future__ import annotations

import importlib.util
import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from snake_mj import rrd
from snake_mj.recording import CROSS_TRACK, Recorder, scenario_blueprint
from snake_mj.run import main
from snake_mj.scenario import Scenario
from snake_mj.signals import SIGNALS

ROOT = Path(__file__).resolve().parents[1]
TOOL = (os.environ.get("SNAKE_MJ_RRD_SCREENSHOT") or shutil.which("rrd-screenshot")
        or "/work/shared/tools/rrd-screenshot")
WAIT_S = 10          # the viewer has drawn a 20 s run after about 8 s here

pytestmark = [
    pytest.mark.viewer, pytest.mark.slow,
    pytest.mark.skipif(not (Path(TOOL).is_file() and os.access(TOOL, os.X_OK)), reason="no rrd-screenshot tool"),
    pytest.mark.skipif(shutil.which("chromium") is None, reason="no Chromium"),
    pytest.mark.skipif(importlib.util.find_spec("PIL") is None, reason="no Pillow (the plot extra) to read PNGs"),
]

# series colours (snake_mj.recording.recorder): θ̄ green, e and Σβ purple, q_1 blue
GREEN, PURPLE, BLUE = (44, 160, 44), (148, 103, 189), (31, 119, 180)


def screenshot(path: Path, tmp_path: Path, wait_s: float = WAIT_S) -> np.ndarray:
    """The viewer's picture of ``path`` (H, W, 3); fails if the viewer crashed."""
    from PIL import Image

    png = tmp_path / (path.stem + ".png")
    env = dict(os.environ, PATH=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    r = subprocess.run([TOOL, str(path), str(png), str(wait_s)], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0 and png.is_file(), f"the viewer failed on {path.name}: {r.stdout}{r.stderr}"
    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def pixels(img: np.ndarray, rgb, tol: int = 12) -> int:
    return int((np.abs(img - np.array(rgb)).max(axis=2) <= tol).sum())


def snake_pixels(img: np.ndarray) -> int:
    """Blue-ish pixels of the capsules in the two 3D views (the left top of the default layout); an empty
    layout has none there (measured 0), a stopped run's straight snake about 700."""
    region = img[60:530, 0:680]
    r, b = region[..., 0], region[..., 2]
    return int(((b - r > 30) & (b > 150) & (b < 250)).sum())


def drawn(img: np.ndarray, *colours, at_least: int = 300) -> str:
    """"" if each series colour is drawn (measured 1100-2000 pixels for a 20 s run) and so is the snake,
    else what is missing."""
    missing = [f"colour {c}: {pixels(img, c)} pixels" for c in colours if pixels(img, c) < at_least]
    if snake_pixels(img) < 200:
        missing.append(f"the snake: {snake_pixels(img)} pixels")
    return "; ".join(missing)


def look(path: Path, tmp_path: Path, check) -> None:
    """``check(img)`` ("" or what is wrong) holds for the viewer's picture of ``path``; a slow start (the
    machine is shared) gets a second, longer look (45 s) before the view counts as wrong."""
    wrong = check(screenshot(path, tmp_path))
    if wrong:
        wrong = check(screenshot(path, tmp_path, max(3 * WAIT_S, 45)))
    assert not wrong, f"{path.name}: {wrong}"


def assert_drawn(path: Path, tmp_path: Path, *colours) -> None:
    """The viewer draws ``path``: the series colours and the snake (else: an empty view)."""
    look(path, tmp_path, lambda img: drawn(img, *colours))


def test_a_completed_run(tmp_path):
    out = tmp_path / "slope.rrd"
    assert main(["--duration", "20", "--save", str(out), "--quiet"]) == 0
    assert_drawn(out, tmp_path, GREEN, PURPLE, BLUE)


def test_a_run_stopped_at_t0(tmp_path):
    out = tmp_path / "paper.rrd"
    assert main(["--heading-law", "paper", "--save", str(out), "--quiet"]) == 3
    assert_drawn(out, tmp_path)                   # one sample: the snake, and no lines to draw


def test_a_diverged_run(tmp_path):
    cfg = tmp_path / "div.toml"
    cfg.write_text("k_p = 1e7\nk_d = 1e4\nduration = 5.0\n")
    out = tmp_path / "diverged.rrd"
    assert main(["--config", str(cfg), "--save", str(out), "--quiet", "--record-rate", "1000"]) == 3
    assert_drawn(out, tmp_path, PURPLE)


def test_a_joint_law_run_with_undefined_signals(tmp_path):
    """The reproduction's ``gait`` run: θ_d, θ̃, e are NaN throughout (GaitController)."""
    from snake_mj.controllers.path_following import GaitController
    from snake_mj.sim import simulate

    sc = Scenario(duration=5.0)
    out = tmp_path / "gait.rrd"
    with Recorder.for_scenario(sc, save=out) as rec:
        traj = simulate(sc.params(), GaitController(sc.gait, sc.joint_gains(), phi0=0.0), sc.duration,
                        sc.initial_state(), recorder=rec, sample_every=1)
        rec.log_outcome(traj)
    assert np.isnan(traj.theta_d).all()
    assert_drawn(out, tmp_path, BLUE)


def test_a_recording_recovered_after_the_writer_was_killed(tmp_path):
    target = tmp_path / "killed.rrd"
    script = textwrap.dedent(f"""
        import os
        from snake_mj.recording import Recorder
        from snake_mj.scenario import Scenario
        sc = Scenario(duration=20.0)
        rec = Recorder.for_scenario(sc, save={str(target)!r}, geometry_every=4)
        sc.simulate(recorder=rec, sample_every=10)
        rec.flush()
        os._exit(0)                      # as if killed: no footer, no rename
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=300)
    assert not target.exists()
    rrd.recover(target)
    assert_drawn(target, tmp_path, GREEN, PURPLE)


def test_runs_of_a_sweep_in_one_file_side_by_side(tmp_path):
    """Two runs with one application id and one blueprint, merged into one file (`rerun rrd merge`), as
    ``rerun a.rrd b.rrd``
    would load them."""
    scenarios = [Scenario(duration=20.0, initial_error_x=x) for x in (1.0, 3.0)]
    bp = scenario_blueprint(scenarios)
    files = []
    for i, sc in enumerate(scenarios):
        files.append(tmp_path / f"run{i}.rrd")
        with Recorder.for_scenario(sc, save=files[-1], recording_name=f"run {i}", blueprint=bp) as rec:
            rec.log_outcome(sc.simulate(recorder=rec, sample_every=10))
    both = tmp_path / "both.rrd"
    subprocess.run([rrd.rerun_executable(), "rrd", "merge", *map(str, files), "-o", str(both)], check=True,
                   capture_output=True, timeout=120)
    import rerun as rr

    assert len(rr.chunk.RrdReader(both).recordings()) == 2
    assert_drawn(both, tmp_path, GREEN, PURPLE)


def test_nan_gaps_are_drawn_as_gaps(tmp_path):
    """e(t) = sin(πt) over 10 s with NaN on [4, 6) s, alone in one plot: the purple line leaves a gap of a
    fifth of its width."""
    import rerun as rr
    import rerun.blueprint as rrb

    n = 4
    off = SIGNALS.offsets(n)
    t = np.arange(0.0, 10.0, 0.01)
    rows = np.full((t.size, SIGNALS.size(n)), np.nan)
    rows[:, off["t"][0]] = t
    rows[:, off["cm"][0]:off["cm"][1]] = 0.0
    rows[:, off["link_angles"][0]:off["link_angles"][1]] = 0.0
    e = np.sin(math.pi * t)
    e[(t >= 4.0) & (t < 6.0)] = np.nan
    rows[:, off["cross_track"][0]] = e
    whole = rrb.TimeAxis(view_range=rr.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                 end=rrb.TimeRangeBoundary.infinite()))
    bp = rrb.Blueprint(rrb.TimeSeriesView(origin="/", contents=[f"+ /{CROSS_TRACK}"], axis_x=whole),
                       rrb.BlueprintPanel(state="hidden"), rrb.SelectionPanel(state="hidden"),
                       rrb.TimePanel(state="hidden"))
    out = tmp_path / "gap.rrd"
    with Recorder(n, 0.14, 0.02, path_polyline=None, save=out, blueprint=bp) as rec:
        rec.append_rows(rows)
    def gap(img):
        columns = np.flatnonzero((np.abs(img - np.array(PURPLE)).max(axis=2) <= 40).sum(axis=0) > 0)
        if columns.size < 500:
            return f"the line is not drawn ({columns.size} columns)"
        gaps = np.sort(np.diff(columns))
        widest, span = int(gaps[-1]), int(columns[-1] - columns[0])
        if not 0.17 < widest / span < 0.23:                # 2 s of 10 s; measured 0.20
            return f"the widest gap is {widest} of {span} columns"
        if gaps[-2] > 3:                                   # and no other gap: the line is continuous
            return f"a second gap of {gaps[-2]} columns"
        return ""
    look(out, tmp_path, gap)
