"""The recording contract (docs/recording.md): what goes into an .rrd file comes back out unchanged.

Each test writes rows of the sample table (``snake_mj.signals.SIGNALS``) for N = 4 to a temporary file and
reads the file back with snake_mj.rrd (no viewer): every signal entity in order and content on the
`sim_time` duration timeline, derived from the schema (a signal added to it is recorded without a change
to the recorder); the link capsules drawn where the links are (against the test's own chain of links);
the follow frame, the path, the blueprint, the run's text; a file is valid when the run raises inside the
``with`` block; bad input raises ValueError naming the argument and the expected shape.
"""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from snake_mj import rrd, signals
from snake_mj.recording import (
    APPLICATION_ID, CM_TRAIL, FOLLOW, FOLLOW_ARROWS, GRID, HEADING, JOINT_ERROR, PATH, RUN_LOG,
    RUN_PARAMETERS, RUN_STATUS, SIGNAL_ENTITIES, SNAKE, TIMELINE, Recorder, RecordingBusy, capsule_poses,
    default_blueprint, same_branch, series_names, signal_entities,
)
from snake_mj.signals import SIGNALS
from snake_mj.trajectory import Trajectory

N = 4
L = 0.14            # half-length [m]
R = 0.02            # radius [m]
DT = 1e-3           # sample period [s]
T0 = 1.001          # first time: 1.001 s * 1e9 is not an integer in floating point (rounding check)
PATH_XY = np.c_[np.linspace(0.0, 5.0, 11), 0.2 * np.linspace(0.0, 5.0, 11)]
OFF = SIGNALS.offsets(N)
ROOT = Path(__file__).resolve().parents[1]


def col(rows, name):
    lo, hi = OFF[name]
    return rows[:, lo] if SIGNALS[name].width == "1" else rows[:, lo:hi]


def chain(cm, theta):
    """Link CMs (K, N, 2) from the CM and the link angles: r_{i+1} = r_i + l (e_i + e_{i+1}), then
    shifted so that their mean is the CM (Sec. 2; the test's own construction)."""
    k = theta.shape[0]
    r = np.zeros((k, N, 2))
    for i in range(1, N):
        r[:, i, 0] = r[:, i - 1, 0] + L * (np.cos(theta[:, i - 1]) + np.cos(theta[:, i]))
        r[:, i, 1] = r[:, i - 1, 1] + L * (np.sin(theta[:, i - 1]) + np.sin(theta[:, i]))
    return r - r.mean(axis=1, keepdims=True) + cm[:, None, :]


def synthetic(k: int, rng: np.random.Generator, t0: float = T0) -> np.ndarray:
    """K rows of the sample table; the heading grows past 2π so that θ_d (wrapped) is on another branch."""
    rows = rng.normal(size=(k, SIGNALS.size(N)))
    t = t0 + DT * np.arange(k)
    rows[:, OFF["t"][0]] = t
    theta = 0.3 * np.sin(2.0 * t[:, None] + np.arange(N)) + 0.05 * rng.normal(size=(k, N)) + 3.0 * t[:, None]
    lo, hi = OFF["link_angles"]
    rows[:, lo:hi] = theta
    rows[:, OFF["heading"][0]] = theta.mean(axis=1)
    rows[:, OFF["theta_d"][0]] = np.angle(np.exp(1j * (theta.mean(axis=1) + 0.3 * rng.normal(size=k))))
    lo, hi = OFF["joint_angles"]
    rows[:, lo:hi] = theta[:, :-1] - theta[:, 1:]                               # eq. (1)
    return rows


def rotate(quat_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate v by unit quaternions (x, y, z, w): v + 2w (u × v) + 2 u × (u × v)."""
    u, w = quat_xyzw[..., :3], quat_xyzw[..., 3:]
    uv = np.cross(u, v)
    return v + 2 * w * uv + 2 * np.cross(u, uv)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """2 500 rows (two full blocks of 1 000 and a partial one), geometry every 10th row."""
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    rows = synthetic(2500, np.random.default_rng(1))
    with Recorder(N, L, R, path_polyline=PATH_XY, save=path, block_size=1000, geometry_every=10,
                  flush_every_s=math.inf) as rec:
        rec.append_rows(rows[:7])
        rec.append_rows(rows[7:])
    return path, rows


# --- signals -------------------------------------------------------------------------------------

def test_the_signal_entities_come_from_the_schema():
    entities = signal_entities()
    assert [s.name for s in entities[HEADING]] == ["heading", "theta_d"]      # SIGNALS order
    assert set(SIGNAL_ENTITIES) == {s.entity for s in SIGNALS if s.entity} | {JOINT_ERROR}
    names = series_names(N)
    assert names[HEADING] == ["θ̅", "θ_d"] and names["signals/joints/q"] == ["q_1", "q_2", "q_3"]
    assert names[JOINT_ERROR] == ["q̃_1", "q̃_2", "q̃_3"]


@pytest.mark.parametrize("entity", [e for e in SIGNAL_ENTITIES if e != JOINT_ERROR])
def test_every_signal_entity_reads_back_its_table_columns(recorded, entity):
    path, rows = recorded
    t, values = rrd.read_series(path, entity)
    np.testing.assert_array_equal(np.rint(t * 1e9), np.rint(col(rows, "t") * 1e9))   # 1 ns resolution
    expected = [col(rows, s.name).reshape(len(rows), -1) for s in signal_entities()[entity]]
    if entity == HEADING:       # θ_d drawn on θ̄'s branch
        expected[1] = same_branch(expected[1], expected[0])
    np.testing.assert_array_equal(values, np.hstack(expected))                # float64, bit for bit


def test_theta_d_is_on_the_branch_of_theta_bar_and_equal_modulo_two_pi(recorded):
    path, rows = recorded
    _, heading = rrd.read_series(path, HEADING)
    theta_bar, theta_d = col(rows, "heading"), col(rows, "theta_d")
    assert np.abs(theta_bar).max() > 10.0                                     # several turns
    np.testing.assert_array_equal(heading[:, 0], theta_bar)
    assert np.all(np.abs(heading[:, 1] - theta_bar) <= math.pi)
    turns = (heading[:, 1] - theta_d) / (2 * math.pi)
    np.testing.assert_allclose(turns, np.rint(turns), atol=1e-12)            # measured 1e-15


def test_joint_errors_are_q_ref_minus_q(recorded):
    path, rows = recorded
    _, qt = rrd.read_series(path, JOINT_ERROR)
    np.testing.assert_array_equal(qt, col(rows, "q_ref") - col(rows, "joint_angles"))


def test_read_signals_and_read_trajectory_give_the_table_back(recorded):
    path, rows = recorded
    sig = rrd.read_signals(path)
    assert sig["n_links"] == N
    traj = rrd.read_trajectory(path)
    assert isinstance(traj, Trajectory) and len(traj) == len(rows)
    for s in SIGNALS:
        if s.entity and s.name != "theta_d":
            np.testing.assert_array_equal(traj.signal(s.name), col(rows, s.name))
        elif not s.entity and s.name != "t":
            assert np.isnan(traj.signal(s.name)).all()                   # not recorded
    np.testing.assert_array_equal(traj.t, np.rint(col(rows, "t") * 1e9) / 1e9)


def test_series_names_are_static_and_in_column_order(recorded):
    path, _ = recorded
    for entity, names in series_names(N).items():
        assert rrd.read_static(path, entity, "SeriesLines:names") == names


def test_the_only_timeline_is_sim_time_a_duration(recorded):
    path, _ = recorded
    chunks = rr.chunk.RrdReader(path).stream().filter(is_static=False).to_chunks()
    assert chunks
    for chunk in chunks:
        assert chunk.timeline_names == [TIMELINE], chunk.entity_path
        assert chunk.to_record_batch().schema.field(TIMELINE).type == "duration[ns]"


def test_signals_go_out_in_blocks_not_per_sample(recorded):
    path, _ = recorded
    chunks = rr.chunk.RrdReader(path).stream().filter(content="/signals/cm", is_static=False).to_chunks()
    assert sorted(c.num_rows for c in chunks) == [500, 1000, 1000]


def test_a_signal_added_to_the_schema_is_recorded_and_read_without_a_change(tmp_path, monkeypatch):
    extra = signals.Signal("yaw_torque", "1", "N m", "a new signal", "", "signals/yaw_torque", ("τ_z",))
    layout = signals.Layout("signals", "SIG", SIGNALS.signals + (extra,), SIGNALS.doc)
    monkeypatch.setattr(signals, "SIGNALS", layout)
    n_cols = layout.size(N)
    rows = np.hstack([synthetic(30, np.random.default_rng(12)), np.arange(30.0)[:, None]])
    assert rows.shape[1] == n_cols
    path = tmp_path / "extra.rrd"
    with Recorder(N, L, R, path_polyline=None, save=path) as rec:
        rec.append_rows(rows)
    t, values = rrd.read_series(path, "signals/yaw_torque")
    np.testing.assert_array_equal(values[:, 0], np.arange(30.0))
    assert rrd.read_static(path, "signals/yaw_torque", "SeriesLines:names") == ["τ_z"]
    np.testing.assert_array_equal(rrd.read_signals(path)["yaw_torque"], np.arange(30.0))
    # and the default layout gives it a plot
    names = [v.name for v in _views(default_blueprint())]
    assert "yaw_torque" in names


def _views(bp):
    out, todo = [], [bp.root_container]
    while todo:
        c = todo.pop()
        for x in getattr(c, "contents", []):
            (todo if hasattr(x, "contents") and not hasattr(x, "origin") else out).append(x)
    return out


# --- geometry ------------------------------------------------------------------------------------

def test_world_entities_exist(recorded):
    path, _ = recorded
    found = rrd.entities(path)
    assert {SNAKE, PATH, GRID, CM_TRAIL, FOLLOW, FOLLOW_ARROWS, RUN_STATUS, *SIGNAL_ENTITIES} <= found


def test_capsules_lie_on_the_links_every_geometry_row(recorded):
    path, rows = recorded
    t, translations = rrd.read_component(path, SNAKE, "Capsules3D:translations")
    t_q, quaternions = rrd.read_component(path, SNAKE, "Capsules3D:quaternions")
    np.testing.assert_array_equal(t, t_q)
    np.testing.assert_allclose(t, col(rows, "t")[::10], atol=1e-9, rtol=0)
    assert translations.shape == (250, N, 3) and quaternions.shape == (250, N, 4)
    theta, cm = col(rows, "link_angles")[::10], col(rows, "cm")[::10]
    axis = rotate(quaternions.astype(float), np.array([0.0, 0.0, 1.0]))      # local +z in world
    direction = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1)
    np.testing.assert_allclose(axis, direction, atol=1e-6)                   # float32: measured 9e-8
    lengths = rrd.read_static(path, SNAKE, "Capsules3D:lengths")
    np.testing.assert_allclose(lengths, 2 * L)
    np.testing.assert_allclose(rrd.read_static(path, SNAKE, "Capsules3D:radii"), R)
    # the capsule runs from its translation (rear end) over 2l: its middle is the link's CM
    middle = translations + L * axis
    np.testing.assert_allclose(middle[..., :2], chain(cm, theta), atol=2e-6)   # float32: measured 1.2e-7
    np.testing.assert_allclose(middle[..., 2], 0.0, atol=1e-6)


def test_follow_frame_cm_trail_and_heading_arrows(recorded):
    path, rows = recorded
    t, points = rrd.read_component(path, CM_TRAIL, "Points3D:positions")
    np.testing.assert_allclose(t, col(rows, "t")[::10], atol=1e-9, rtol=0)
    cm = col(rows, "cm")[::10]
    np.testing.assert_allclose(points[:, 0, :2], cm, atol=2e-6)     # float32: measured 1.1e-7
    np.testing.assert_array_equal(points[:, 0, 2], 0.0)
    _, frame = rrd.read_component(path, FOLLOW, "Transform3D:translation")
    np.testing.assert_allclose(frame[:, 0, :2], cm, atol=2e-6)
    _, arrows = rrd.read_component(path, FOLLOW_ARROWS, "Arrows3D:vectors")
    for j, name in enumerate(("heading", "theta_d")):
        angle = col(rows, name)[::10]
        np.testing.assert_allclose(arrows[:, j, :2], 2 * L * N * np.c_[np.cos(angle), np.sin(angle)],
                                   atol=1e-6)                                   # measured 6e-8
    strips = rrd.read_static(path, PATH, "LineStrips3D:strips")
    assert len(strips) == 1
    np.testing.assert_allclose(np.asarray(strips[0]), np.c_[PATH_XY, np.zeros(len(PATH_XY))], atol=1e-6)


def test_capsule_poses_turn_local_z_onto_the_link_axis():
    theta = np.linspace(-4.0, 4.0, 33)
    link_cm = np.c_[np.cos(3 * theta), theta]
    translations, quaternions = capsule_poses(link_cm, theta, 0.25)
    np.testing.assert_allclose(np.linalg.norm(quaternions, axis=-1), 1.0, atol=1e-6)
    axis = rotate(quaternions.astype(float), np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(axis, np.c_[np.cos(theta), np.sin(theta), 0 * theta], atol=1e-6)
    np.testing.assert_allclose(translations[:, :2] + 0.25 * axis[:, :2], link_cm, atol=1e-6)


def test_rows_with_a_non_finite_state_draw_no_snake(tmp_path):
    rows = synthetic(20, np.random.default_rng(13))
    rows[10:, OFF["cm"][0]] = np.nan
    path = tmp_path / "nan.rrd"
    with Recorder(N, L, R, path_polyline=None, save=path, geometry_every=1) as rec:
        rec.append_rows(rows)
    t, _ = rrd.read_component(path, SNAKE, "Capsules3D:translations")
    np.testing.assert_allclose(t, col(rows, "t")[:10], atol=1e-9)
    assert np.isnan(rrd.read_series(path, "signals/cm")[1][10:, 0]).all()     # the signal keeps its NaN


# --- the run's text --------------------------------------------------------------------------------

def _text(path, entity):
    value = rrd.read_static(path, entity, "TextDocument:text")
    return value[0] if isinstance(value, list) else value


def _log(path):
    t, _ = rrd.read_component(path, RUN_LOG, "TextLog:text")
    chunks = rr.chunk.RrdReader(path).stream().filter(content="/" + RUN_LOG, is_static=False).to_chunks()
    texts, levels = [], []
    for c in chunks:
        b = c.to_record_batch()
        texts += [x[0] for x in b.column("TextLog:text").to_pylist()]
        levels += [x[0] for x in b.column("TextLog:level").to_pylist()]
    return t, texts, levels


def test_parameters_events_and_the_outcome_are_in_the_recording(tmp_path):
    path = tmp_path / "text.rrd"
    rows = synthetic(100, np.random.default_rng(14), t0=0.0)
    rows[:, OFF["sum_beta"][0]] = 0.0
    traj = Trajectory(rows, N, status="controller_fault", message="the law divided by zero",
                      details={"t": 0.099, "sum_beta": -6.66e-16, "sigma": 63.28})
    with Recorder(N, L, R, path_polyline=None, save=path, parameters={"heading": "paper", "k_p": 500.0}) as rec:
        rec.log_event("started", "INFO", 0.0)
        rec.append_rows(rows)
        with pytest.warns(RuntimeWarning, match="friction"), rec.capture_warnings():
            import warnings

            warnings.warn("friction looks odd", RuntimeWarning)
        rec.log_outcome(traj, summary={"final_cross_track": 0.25}, explanation="Σβ is 0 when straight.")
    params = _text(path, RUN_PARAMETERS)
    assert "| `heading` | paper |" in params and "| `k_p` | 500.0 |" in params
    status = _text(path, RUN_STATUS)
    assert status.startswith("### Status: stopped (controller_fault)")
    assert "t = 0.0990 s" in status and "the law divided by zero" in status
    assert "| `sum_beta` | -6.66e-16 |" in status and "| `sigma` | 63.28 |" in status
    assert "Σβ is 0 when straight." in status and "| `final_cross_track` | 0.25 |" in status
    t, texts, levels = _log(path)
    assert levels == ["INFO", "WARN", "ERROR"]
    np.testing.assert_allclose(t, [0.0, 0.099, 0.099], atol=1e-9)
    assert "friction looks odd" in texts[1]
    assert texts[2].startswith("run stopped (controller_fault) at t = 0.0990 s: the law divided by zero")
    assert "sum_beta = -6.66e-16" in texts[2]
    assert rrd.read_trajectory(path).status == "controller_fault"


def test_a_recorder_closed_without_an_outcome_says_so(tmp_path):
    path = tmp_path / "quiet.rrd"
    with Recorder(N, L, R, path_polyline=None, save=path) as rec:
        rec.append_rows(synthetic(5, np.random.default_rng(15)))
    assert _text(path, RUN_STATUS).startswith("### Status: not reported")
    assert "5 samples from t = 1.0010 s to t = 1.0050 s" in _text(path, RUN_STATUS)
    assert rrd.read_trajectory(path).status == "unknown"


# --- the file ------------------------------------------------------------------------------------

def test_file_verifies_and_holds_the_blueprint(recorded):
    path, _ = recorded
    assert rrd.verify(path)
    assert rrd.has_blueprint(path)


def test_verify_is_not_fooled_by_a_file_that_is_no_rrd(tmp_path):
    junk = tmp_path / "junk.rrd"
    junk.write_text("not a recording\n")
    assert not rrd.verify(junk)                 # `rerun rrd verify` exits 0 here: "0 files verified"
    assert not rrd.verify(tmp_path / "missing.rrd")


def test_exception_inside_with_leaves_a_valid_file_with_every_row(tmp_path):
    path = tmp_path / "crash.rrd"
    rows = synthetic(1234, np.random.default_rng(2))
    with pytest.raises(RuntimeError, match="controller blew up"):
        with Recorder(N, L, R, path_polyline=PATH_XY, save=path, block_size=500) as rec:
            for k in range(1234):
                rec.append_rows(rows[k:k + 1])
            raise RuntimeError("controller blew up")
    assert rec.closed
    assert rrd.verify(path)
    t, q = rrd.read_series(path, "signals/joints/q")
    assert t.size == 1234
    np.testing.assert_array_equal(q, col(rows, "joint_angles"))


def test_append_by_name_writes_the_same_file_content_as_rows(tmp_path, recorded):
    path_rows, rows = recorded
    path_one = tmp_path / "one.rrd"
    names = [s.name for s in SIGNALS if s.name != "t"]
    with Recorder(N, L, R, path_polyline=PATH_XY, save=path_one, block_size=1000, geometry_every=10) as rec:
        for row in rows:
            rec.append(float(row[OFF["t"][0]]), **{n: col(row[None], n)[0] for n in names})
    for entity in SIGNAL_ENTITIES:
        t1, v1 = rrd.read_series(path_rows, entity)
        t2, v2 = rrd.read_series(path_one, entity)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(v1, v2)
    for entity, component in [(SNAKE, "Capsules3D:translations"), (SNAKE, "Capsules3D:quaternions"),
                              (CM_TRAIL, "Points3D:positions")]:
        np.testing.assert_array_equal(rrd.read_component(path_rows, entity, component)[1],
                                      rrd.read_component(path_one, entity, component)[1])


def test_signals_not_given_are_nan_in_the_same_rows(tmp_path):
    path = tmp_path / "nan.rrd"
    rows = synthetic(30, np.random.default_rng(5))
    with Recorder(N, L, R, path_polyline=PATH_XY, save=path, block_size=8) as rec:
        for row in rows:
            r = row[None]
            rec.append(float(row[0]), cm=col(r, "cm")[0], heading=col(r, "heading")[0],
                       joint_angles=col(r, "joint_angles")[0], link_angles=col(r, "link_angles")[0],
                       torques=col(r, "torques")[0], theta_d=None)
    heading = rrd.read_series(path, HEADING)[1]
    np.testing.assert_array_equal(heading[:, 0], col(rows, "heading"))
    assert np.isnan(heading[:, 1]).all()
    for entity in ("signals/joints/q_ref", JOINT_ERROR, "signals/phi0", "signals/cross_track"):
        t, values = rrd.read_series(path, entity)
        assert t.size == 30 and np.isnan(values).all()
    np.testing.assert_array_equal(rrd.read_series(path, "signals/joints/q")[1], col(rows, "joint_angles"))


@pytest.mark.parametrize("every", [1, 7])
def test_geometry_every_nth_row_counted_from_the_first(tmp_path, every):
    path = tmp_path / "g.rrd"
    rows = synthetic(100, np.random.default_rng(3))
    with Recorder(N, L, R, path_polyline=None, save=path, block_size=13, geometry_every=every) as rec:
        for lo in range(0, 100, 9):
            rec.append_rows(rows[lo:lo + 9])
    t, _ = rrd.read_component(path, SNAKE, "Capsules3D:translations")
    np.testing.assert_allclose(t, col(rows, "t")[::every], atol=1e-9, rtol=0)
    assert rrd.read_series(path, "signals/cm")[0].size == 100


def test_explicit_recording_stream_is_used(tmp_path):
    path = tmp_path / "explicit.rrd"
    stream = rr.RecordingStream("snake_mj_test_explicit")
    with Recorder(N, L, R, path_polyline=None, save=path, recording=stream) as rec:
        assert rec.recording is stream
        rec.append_rows(synthetic(10, np.random.default_rng(4)))
    assert rrd.verify(path) and rrd.has_blueprint(path)
    assert PATH not in rrd.entities(path)              # path_polyline=None: no path
    assert rrd.read_series(path, "signals/torque")[1].shape == (10, N - 1)


def test_a_stream_with_its_own_sinks_keeps_them_and_gets_the_blueprint(tmp_path):
    path = tmp_path / "own.rrd"
    stream = rr.RecordingStream("snake_mj_test_own_sinks")
    stream.save(path)                                   # the caller's sink
    rows = synthetic(5, np.random.default_rng(11))
    with Recorder(N, L, R, path_polyline=PATH_XY, recording=stream) as rec:
        rec.append_rows(rows)
    stream.disconnect()                                 # the caller owns the sink, so closes it
    assert rrd.verify(path) and rrd.has_blueprint(path)
    np.testing.assert_array_equal(rrd.read_series(path, "signals/cm")[1], col(rows, "cm"))


# --- runs side by side (benchmark, sweep) ------------------------------------------------------------

def _store_ids(path):
    reader = rr.chunk.RrdReader(path)
    return ({(r.application_id, r.recording_id) for r in reader.recordings()},
            {b.application_id for b in reader.blueprints()})


def test_runs_share_one_application_and_one_blueprint_with_one_recording_each(tmp_path):
    from snake_mj.recording import scenario_blueprint
    from snake_mj.scenario import Scenario

    scenarios = [Scenario(duration=1.0, initial_error_x=x) for x in (1.0, 2.0)]
    bp = scenario_blueprint(scenarios)
    paths = []
    for i, sc in enumerate(scenarios):
        paths.append(tmp_path / f"run{i}.rrd")
        with Recorder.for_scenario(sc, save=paths[-1], recording_name=f"run {i}", blueprint=bp) as rec:
            rec.append_rows(synthetic(3, np.random.default_rng(i), t0=0.0))
    ids = [_store_ids(p) for p in paths]
    (app0, rec0), = ids[0][0]
    (app1, rec1), = ids[1][0]
    assert app0 == app1 == APPLICATION_ID and rec0 != rec1
    assert ids[0][1] == ids[1][1] == {APPLICATION_ID}
    # the same blueprint in both files: the same views and containers (the same ids)
    def blueprint_views(p):
        reader = rr.chunk.RrdReader(p)
        return {c.entity_path for b in reader.blueprints() for c in reader.stream(store=b).to_chunks()
                if c.entity_path.startswith(("/view/", "/container/"))}
    views = blueprint_views(paths[0])
    assert len(views) > 10 and views == blueprint_views(paths[1])
    for i, p in enumerate(paths):
        name = rrd.read_static(p, "__properties", "RecordingInfo:name")
        assert name == [f"run {i}"] or name == f"run {i}"


# --- bad input -----------------------------------------------------------------------------------

@pytest.mark.parametrize("name,value,expected", [
    ("cm", np.zeros(3), "(2,)"), ("joint_angles", np.zeros(N), "(3,)"), ("q_ref", np.zeros((1, N - 1)), "(3,)"),
    ("torques", [0.0, 0.0], "(3,)"), ("link_angles", np.zeros(N - 1), "(4,)"), ("heading", np.zeros(2), "scalar"),
    ("phi0", [0.1], "scalar"),
])
def test_wrong_shape_in_append_names_the_argument_and_the_shape(tmp_path, name, value, expected):
    rows = synthetic(3, np.random.default_rng(6))
    with Recorder(N, L, R, path_polyline=None, save=tmp_path / "bad.rrd") as rec:
        rec.append_rows(rows[:1])
        with pytest.raises(ValueError, match=rf"^{name}: expected .*{re.escape(expected)}"):
            rec.append(float(rows[1, 0]), **{name: value})
        rec.append_rows(rows[1:2])                          # nothing of the bad sample was kept
    t, q = rrd.read_series(tmp_path / "bad.rrd", "signals/joints/q")
    np.testing.assert_array_equal(q, col(rows, "joint_angles")[:2])


def test_bad_rows_and_names_are_refused(tmp_path):
    rows = synthetic(5, np.random.default_rng(7))
    with Recorder(N, L, R, path_polyline=None, save=tmp_path / "t.rrd") as rec:
        with pytest.raises(ValueError, match=rf"^rows: expected shape \(K, {SIGNALS.size(N)}\) for N = 4"):
            rec.append_rows(rows[:, :-1])
        with pytest.raises(ValueError, match="^warp: not a signal"):
            rec.append(0.0, warp=1.0)
        rec.append_rows(rows[2:])
        with pytest.raises(ValueError, match="must not decrease"):
            rec.append_rows(rows[:2])
        bad = rows[:1].copy()
        bad[0, 0] = math.nan
        with pytest.raises(ValueError, match="finite"):
            rec.append_rows(bad)
    assert rrd.read_series(tmp_path / "t.rrd", "signals/cm")[0].size == 3


def test_constructor_checks(tmp_path):
    with pytest.raises(ValueError, match="n_links"):
        Recorder(1, L, R, path_polyline=None, save=tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="path_polyline: expected shape"):
        Recorder(N, L, R, path_polyline=np.zeros((5, 4)), save=tmp_path / "y.rrd")
    with pytest.raises(ValueError, match="somewhere to send"):
        Recorder(N, L, R, path_polyline=None)


def test_close_is_idempotent_and_append_after_close_fails(tmp_path):
    rows = synthetic(2, np.random.default_rng(9))
    rec = Recorder(N, L, R, path_polyline=None, save=tmp_path / "c.rrd")
    rec.append_rows(rows[:1])
    rec.close()
    rec.close()
    with pytest.raises(RuntimeError, match="closed"):
        rec.append_rows(rows[1:])
    assert rrd.verify(tmp_path / "c.rrd")


def test_close_from_a_signal_handler_finishes_the_file(tmp_path):
    """A handler that closes the recorder while the main thread appends: the file is complete and holds
    every row appended before the signal."""
    path = tmp_path / "sig.rrd"
    rows = synthetic(4000, np.random.default_rng(16))
    rec = Recorder(N, L, R, path_polyline=None, save=path, block_size=100)
    fired = []

    def handler(signum, frame):
        fired.append(rec.samples)
        rec.close()
        rec.close()                          # twice: nothing happens
    old = signal.signal(signal.SIGUSR1, handler)
    try:
        with pytest.raises(RuntimeError, match="closed"):
            for k in range(4000):
                if k == 2345:
                    os.kill(os.getpid(), signal.SIGUSR1)
                rec.append_rows(rows[k:k + 1])
    finally:
        signal.signal(signal.SIGUSR1, old)
    assert fired and rrd.verify(path)
    t, _ = rrd.read_series(path, "signals/cm")
    assert t.size >= fired[0] and t.size == rec.samples


# --- never lost ------------------------------------------------------------------------------------

def test_the_run_writes_a_partial_file_and_renames_it_at_the_end(tmp_path):
    target = tmp_path / "run.rrd"
    target.write_bytes(b"the previous recording")
    rec = Recorder(N, L, R, path_polyline=None, save=target)
    rec.append_rows(synthetic(50, np.random.default_rng(17)))
    rec.flush()
    assert target.read_bytes() == b"the previous recording"              # untouched while running
    partial = rec.file.partial
    assert partial.exists() and partial.name == f"run.partial-{os.getpid()}.rrd"
    assert rrd.read_series(partial, "signals/cm")[0].size == 50            # readable meanwhile
    with pytest.raises(RecordingBusy, match="another run"):
        Recorder(N, L, R, path_polyline=None, save=target)
    rec.close()
    assert not partial.exists() and rrd.verify(target)
    assert not (tmp_path / "run.rrd.lock").exists()
    with Recorder(N, L, R, path_polyline=None, save=target):              # the lock is free again
        pass


def test_the_partial_file_is_fsynced_as_the_run_goes(tmp_path, monkeypatch):
    synced = []
    real = os.fsync

    def fsync(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd") else fd)
        real(fd)
    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr("snake_mj.recording.recorder.SYNC_S", 0.0)
    rec = Recorder(N, L, R, path_polyline=None, save=tmp_path / "s.rrd", flush_every_s=1e-9)
    rec.append_rows(synthetic(10, np.random.default_rng(18)))
    assert any(str(s).endswith(rec.file.partial.name) for s in synced), synced
    rec.close()


SLOW_RUN = """
import sys, time
from snake_mj.recording import Recorder
from snake_mj.scenario import Scenario
from snake_mj.sim import Simulation
sc = Scenario(duration=1000.0)
rec = Recorder.for_scenario(sc, save=sys.argv[1], geometry_every=4)
sim = Simulation(sc.params(), sc.make_controller(), recorder=rec, sample_every=10, initial=sc.initial_state(),
                 controller_backend="python")
while True:
    sim.advance(0.5)
    print(f"{sim.t:.3f} {time.monotonic():.3f}", flush=True)
"""


@pytest.mark.slow
def test_after_sigkill_the_old_file_survives_and_the_run_is_recoverable_up_to_a_second_before(tmp_path):
    target = tmp_path / "killed.rrd"
    target.write_bytes(b"old")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", SLOW_RUN, str(target)], env=env, stdout=subprocess.PIPE,
                            text=True)
    seen = []
    try:
        for line in proc.stdout:
            seen.append(tuple(map(float, line.split())))
            if seen[-1][1] - seen[0][1] >= 3.0:       # 3 s of wall time into the run
                break
        killed_at = time.monotonic()
        proc.kill()
    finally:
        proc.wait(timeout=30)
    assert target.read_bytes() == b"old"                          # the previous file survives
    # what was simulated up to about a second (AUTO_FLUSH_S) of wall time before the kill is there
    done_before = max(t for t, wall in seen if wall <= killed_at - 1.5)
    r = subprocess.run([sys.executable, "-m", "snake_mj.rrd", "recover", str(target)], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert rrd.verify(target)
    t, _ = rrd.read_series(target, "signals/cm")
    assert t[-1] >= done_before, (t[-1], seen)
    assert _text(target, RUN_STATUS).startswith("### Status: running")
    assert not list(tmp_path.glob("*.partial-*"))


# --- viewers --------------------------------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_file_and_live_grpc_sink_together(tmp_path):
    """save= and connect= at once: a headless `rerun --serve-grpc` proxy stands in for the viewer."""
    port = _free_port()
    # `rerun` in a venv is a wrapper that runs the real binary as its child: give the server its own
    # process group and end the whole group, else the binary outlives the test.
    server = subprocess.Popen([rrd.rerun_executable(), "--serve-grpc", "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    pytest.skip("could not start `rerun --serve-grpc`")
                time.sleep(0.1)
        path = tmp_path / "tee.rrd"
        rows = synthetic(1500, np.random.default_rng(10))
        with Recorder(N, L, R, path_polyline=PATH_XY, save=path,
                      connect=f"rerun+http://127.0.0.1:{port}/proxy") as rec:
            rec.append_rows(rows)
        assert rrd.verify(path) and rrd.has_blueprint(path)
        np.testing.assert_array_equal(rrd.read_series(path, "signals/torque")[1], col(rows, "torques"))
    finally:
        try:
            os.killpg(server.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        server.wait(timeout=10)


def test_the_contract_page_lists_every_signal_entity_with_its_series():
    text = (ROOT / "docs" / "recording.md").read_text(encoding="utf-8")
    for entity, names in series_names(N).items():
        rows = [line for line in text.splitlines() if line.startswith(f"| `{entity}` |")]
        assert rows, f"docs/recording.md has no row for {entity}"
        assert f'`"{names[0]}"`' in rows[0], (entity, names[0])
