"""Reliability and recording internals no other test pins (issue 21): which partial file is recovered and
which are left, whether a temporary file is visible to readers, the cleanup of a killed driver's
leftovers, the units of the free-space check, the stop time and status text of interrupted and faulted
runs, the follow view's origin.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from snake_mj import rrd
from snake_mj import run as cli
from snake_mj.recording import Recorder
from snake_mj.recording.contract import FOLLOW
from snake_mj.recording.sinks import lock_path
from snake_mj.recording.text import outcome_markdown, outcome_text
from snake_mj.scenario import Scenario
from snake_mj.sweep import load_spec, read_runs
from snake_mj.sweep import store

SPEC = """
[sweep]
chunk_size = 1
trajectory_every = 0.5
[base]
duration = 1.0
path = "straight"
[grid]
initial_error_y = [0.5, 1.0]
"""


# -- which partial is recovered ---------------------------------------------------------------------------
def _recording(path: Path, duration: float) -> Path:
    sc = Scenario(duration=duration)
    with Recorder.for_scenario(sc, save=path) as rec:
        sc.simulate(recorder=rec, sample_every=100)
    return path


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    return _recording(d / "a.rrd", 0.5).read_bytes(), _recording(d / "b.rrd", 1.0).read_bytes()


def test_recover_takes_the_newest_partial_by_time_and_leaves_the_others(tmp_path, two_runs):
    """The newest by modification time (not by name or pid: here they order the other way), whose backup
    goes with it; the older partial stays."""
    short, long_ = two_runs
    target = tmp_path / "r.rrd"
    older, newer = tmp_path / "r.partial-900.rrd", tmp_path / "r.partial-100.rrd"
    older.write_bytes(long_)
    newer.write_bytes(short)
    backup = tmp_path / "r.partial-100.backup.rrd"
    backup.write_bytes(b"x")
    os.utime(older, (1_000_000, 1_000_000))
    os.utime(newer, (2_000_000, 2_000_000))
    assert rrd.recover(target) == target
    assert rrd.read_series(target, "signals/cm")[0][-1] == pytest.approx(0.5)     # the newer (short) run
    assert older.exists() and not newer.exists() and not backup.exists()


def test_recover_skips_the_partial_of_a_run_still_writing(tmp_path, two_runs):
    short, long_ = two_runs
    target = tmp_path / "r.rrd"
    dead, live = tmp_path / "r.partial-11.rrd", tmp_path / f"r.partial-{os.getpid()}.rrd"
    dead.write_bytes(long_)
    live.write_bytes(short)
    os.utime(dead, (1_000_000, 1_000_000))                                    # the live one is newer
    lock = lock_path(target)
    lock.write_text(str(os.getpid()))
    with open(lock) as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)                                       # held, as a writing run does
        rrd.recover(target)
    assert rrd.read_series(target, "signals/cm")[0][-1] == pytest.approx(1.0)     # the dead run's
    assert live.exists() and not dead.exists()


def test_nothing_to_recover_names_the_live_writer(tmp_path, two_runs):
    target = tmp_path / "r.rrd"
    (tmp_path / f"r.partial-{os.getpid()}.rrd").write_bytes(two_runs[0])
    lock = lock_path(target)
    lock.write_text(str(os.getpid()))
    with open(lock) as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        with pytest.raises(FileNotFoundError, match=f"pid {os.getpid()} is still writing"):
            rrd.recover(target)


# -- the sweep store: temporary files and leftovers ---------------------------------------------------------
@pytest.fixture
def out_dir(tmp_path):
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SPEC)
    spec = load_spec(spec_path)
    return spec, tmp_path / "out"


def _rows(spec, k):
    r = spec.runs[k]
    schema = store.runs_schema(spec.axes, spec.axis_types)
    row = {name: None for name in schema.names}
    row.update(run_id=r.run_id, run_index=r.index, status="completed")
    return [row]


def test_a_chunk_is_written_under_a_hidden_name_and_readers_never_see_it(out_dir, monkeypatch):
    """Until its rename a chunk is a '.'-file, which ``pyarrow.parquet.read_table`` of the folder (and
    ``read_runs``) does not read: a half-written file (here: garbage) is invisible."""
    spec, out = out_dir
    renames = []
    real = os.replace
    monkeypatch.setattr(store.os, "replace", lambda a, b: (renames.append((Path(a), Path(b))), real(a, b))[1])
    with store.OutputDir(out, spec) as o:
        o.write("c0", _rows(spec, 0), [])
        (out / "runs" / ".tmp-part-c1-1-2.parquet").write_bytes(b"half a parquet file")
        table = read_runs(out)
    assert table.num_rows == 1
    tmp, final = next((a, b) for a, b in renames if b.name == "part-c0.parquet")
    assert tmp.name.startswith(".tmp-") and tmp.parent == final.parent      # same folder: an atomic rename


def test_opening_removes_a_killed_drivers_leftovers_only(out_dir):
    """Temporary files in both folders, and trajectories whose chunk's runs were never written; the
    trajectories of a finished chunk and every runs file stay."""
    spec, out = out_dir
    with store.OutputDir(out, spec) as o:
        o.write("c0", _rows(spec, 0), [])
    traj = out / "trajectories"
    table = pa.table({"x": [1.0]})
    pq.write_table(table, traj / "part-c0.parquet")             # its runs are there: kept
    pq.write_table(table, traj / "part-orphan.parquet")         # its runs are not: removed
    for folder in (out / "runs", traj):
        (folder / ".tmp-x-1-2.parquet").write_bytes(b"x")
    with store.OutputDir(out, spec):
        pass
    assert sorted(p.name for p in traj.iterdir()) == ["part-c0.parquet"]
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["part-c0.parquet"]


# -- the free-space check's units ------------------------------------------------------------------------
def test_free_space_is_the_blocks_available_to_users_times_the_fragment_size(monkeypatch, tmp_path):
    """f_bavail (not f_bfree, which counts root's reserve) times f_frsize (the unit of the counts; f_bsize
    is the preferred I/O size and may differ), in bytes."""
    fake = SimpleNamespace(f_bavail=10, f_bfree=1000, f_frsize=4096, f_bsize=65536, f_blocks=5000)
    monkeypatch.setattr(cli.os, "statvfs", lambda p: fake)
    assert cli._free_bytes(tmp_path / "r.rrd") == 40960


# -- the recording's status: stop time and text -----------------------------------------------------------
@pytest.mark.parametrize("status,word", [("interrupted", "interrupted"), ("controller_fault", None),
                                         ("diverged", None)])
def test_the_status_text_of_a_stopped_run_says_how_and_when(status, word):
    text = outcome_text(status, "stopped by SIGTERM", {"t": 12.3456, "phi0": 0.5}, 12.3456)
    assert f"({status})" in text or f"run {status}" in text
    assert "at t = 12.3456 s" in text and "stopped by SIGTERM" in text and "phi0 = 0.5" in text
    assert "t = 12.3456 s" in outcome_markdown(status, "cause", {}, 12.3456)
    if word:
        assert word in text


@pytest.mark.parametrize("status,details,t_end", [
    ("interrupted", {}, 0.7),                              # no time of its own: the last sample's
    ("controller_fault", {"t": 0.65, "phi0": 2.0}, 0.65),  # a stop with its own time: that one
    ("diverged", {"t": 0.701}, 0.701)])
def test_the_recorded_outcome_states_the_stop_time(tmp_path, status, details, t_end):
    """``log_outcome`` puts the stop's time in the status document and the log line's time (not the run's
    duration, not the last sample's where the stop has its own), and the status in words."""
    from snake_mj.recording.contract import RUN_LOG, RUN_STATUS

    sc = Scenario(duration=100.0)
    out = tmp_path / "r.rrd"
    traj = SimpleNamespace(t=np.array([0.0, 0.35, 0.7]), status=status, message=f"the cause of {status}",
                           details=details)
    with Recorder.for_scenario(sc, save=out) as rec:
        rec.log_outcome(_Sized(traj))
    doc = rrd.read_static(out, RUN_STATUS, "TextDocument:text")
    doc = doc[0] if isinstance(doc, list) else doc
    assert f"at simulated time t = {t_end:.4f} s" in doc and f"the cause of {status}" in doc
    assert f"({status})" in doc or f"Status: {status}" in doc
    times, lines = rrd.read_component(out, RUN_LOG, "TextLog:text")
    ours = [(t, str(x)) for t, x in zip(times, lines) if f"the cause of {status}" in str(x)]
    assert len(ours) == 1 and ours[0][0] == pytest.approx(t_end, abs=1e-12)
    assert f"at t = {t_end:.4f} s" in ours[0][1]


class _Sized:
    """A trajectory stand-in with the attributes ``log_outcome`` reads."""

    def __init__(self, ns):
        self.t, self.status, self.message, self.details = ns.t, ns.status, ns.message, ns.details

    def __len__(self):
        return len(self.t)


def test_the_follow_views_origin_is_the_frame_that_moves_with_the_cm():
    from snake_mj.recording.blueprint import default_blueprint

    bp = default_blueprint([np.array([[0.0, 0.0], [5.0, 1.0]])], 1.12)
    views = []

    def walk(x):
        for c in getattr(x, "contents", None) or []:
            if hasattr(c, "origin") and getattr(c, "name", "").startswith("Follow"):
                views.append(c)
            walk(c)

    walk(bp.root_container)
    assert len(views) == 1 and str(views[0].origin).strip("/") == FOLLOW
