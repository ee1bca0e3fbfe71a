"""The recording contract (docs/recording.md): what goes into an .rrd file comes back out unchanged.

Each test writes synthetic samples for N = 4 to a temporary file and reads the file back with
snake_mj.rrd (no viewer): every signal in order and content on the `sim_time` duration timeline, the
link capsules drawn where the links are, the path and CM trail, the blueprint; a file stays valid
(`rerun rrd verify`) when the run raises inside the `with` block; optional signals are NaN; bad shapes
raise ValueError naming the argument and the expected shape.
"""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from snake_mj import rrd
from snake_mj.recording import (CM, CM_TRAIL, CROSS_TRACK, HEADING, HEADING_ERROR, JOINT_ERROR, JOINT_Q,
                                JOINT_Q_REF, PATH, PHI0, SIGNAL_ENTITIES, SNAKE, TIMELINE, TORQUE, Recorder,
                                capsule_poses, series_names)

N = 4
L = 0.14            # half-length [m]
R = 0.02            # radius [m]
DT = 1e-3           # sample period [s]
T0 = 1.001          # first time: 1.001 s * 1e9 is not an integer in floating point (rounding check)
PATH_XY = np.c_[np.linspace(0.0, 5.0, 11), 0.2 * np.linspace(0.0, 5.0, 11)]


def synthetic(k: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """K samples with a geometrically consistent snake: links chained tail to head."""
    t = T0 + DT * np.arange(k)
    theta = 0.3 * np.sin(2.0 * t[:, None] + np.arange(N)) + 0.05 * rng.normal(size=(k, N))
    e = np.stack([np.cos(theta), np.sin(theta)], axis=-1)                      # (K, N, 2)
    link_cm = 2 * L * (np.cumsum(e, axis=1) - e) + L * e + rng.normal(size=(k, 1, 2))
    q = theta[:, :-1] - theta[:, 1:]                                            # eq. (1)
    return dict(
        t=t, cm=link_cm.mean(axis=1), heading=theta.mean(axis=1), theta_d=rng.normal(size=k),
        heading_error=rng.normal(size=k), cross_track=rng.normal(size=k), q=q,
        q_ref=q + 0.01 * rng.normal(size=q.shape), phi0=rng.normal(size=k),
        torque=rng.normal(size=(k, N - 1)), link_cm=link_cm, link_angle=theta)


def sample(data: dict, k: int) -> dict:
    out = {name: value[k] for name, value in data.items() if name != "t"}
    for name in ("heading", "theta_d", "heading_error", "cross_track", "phi0"):
        out[name] = float(out[name])
    return out


def record(path, data: dict, **kwargs) -> None:
    with Recorder(N, L, R, path_polyline=PATH_XY, save=path, **kwargs) as rec:
        for k in range(data["t"].size):
            rec.append(float(data["t"][k]), **sample(data, k))


def expected_signals(data: dict) -> dict[str, np.ndarray]:
    col = lambda name: data[name][:, None]  # noqa: E731
    return {
        CM: data["cm"], HEADING: np.hstack([col("heading"), col("theta_d")]),
        HEADING_ERROR: col("heading_error"), CROSS_TRACK: col("cross_track"), JOINT_Q: data["q"],
        JOINT_Q_REF: data["q_ref"], JOINT_ERROR: data["q_ref"] - data["q"], PHI0: col("phi0"),
        TORQUE: data["torque"],
    }


def rotate(quat_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate v by unit quaternions (x, y, z, w): v + 2w (u × v) + 2 u × (u × v)."""
    u, w = quat_xyzw[..., :3], quat_xyzw[..., 3:]
    uv = np.cross(u, v)
    return v + 2 * w * uv + 2 * np.cross(u, uv)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """2 500 samples (two full blocks of 1 000 and a partial one), geometry every 10th sample."""
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    data = synthetic(2500, np.random.default_rng(1))
    record(path, data, block_size=1000, geometry_every=10)
    return path, data


# --- signals -------------------------------------------------------------------------------------

@pytest.mark.parametrize("entity", SIGNAL_ENTITIES)
def test_every_signal_reads_back_unchanged_in_order(recorded, entity):
    path, data = recorded
    t, values = rrd.read_series(path, entity)
    np.testing.assert_array_equal(np.rint(t * 1e9), np.rint(data["t"] * 1e9))   # 1 ns resolution
    np.testing.assert_array_equal(values, expected_signals(data)[entity])      # float64, bit for bit


def test_series_names_are_static_and_in_column_order(recorded):
    path, _ = recorded
    names = series_names(N)
    assert names[CM] == ["p_x", "p_y"] and names[HEADING] == ["θ̄", "θ_d"]
    assert names[JOINT_Q] == ["q_1", "q_2", "q_3"]
    for entity in SIGNAL_ENTITIES:
        assert rrd.read_static(path, entity, "SeriesLines:names") == names[entity]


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


# --- geometry ------------------------------------------------------------------------------------

def test_world_entities_exist(recorded):
    path, _ = recorded
    found = rrd.entities(path)
    assert {SNAKE, PATH, CM_TRAIL, *SIGNAL_ENTITIES} <= found


def test_capsules_lie_on_the_links_every_geometry_sample(recorded):
    path, data = recorded
    t, translations = rrd.read_component(path, SNAKE, "Capsules3D:translations")
    t_q, quaternions = rrd.read_component(path, SNAKE, "Capsules3D:quaternions")
    np.testing.assert_array_equal(t, t_q)
    np.testing.assert_allclose(t, data["t"][::10], atol=1e-9, rtol=0)
    assert translations.shape == (250, N, 3) and quaternions.shape == (250, N, 4)
    theta, link_cm = data["link_angle"][::10], data["link_cm"][::10]
    axis = rotate(quaternions.astype(float), np.array([0.0, 0.0, 1.0]))      # local +z in world
    direction = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1)
    np.testing.assert_allclose(axis, direction, atol=1e-6)
    lengths = rrd.read_static(path, SNAKE, "Capsules3D:lengths")
    np.testing.assert_allclose(lengths, 2 * L)
    np.testing.assert_allclose(rrd.read_static(path, SNAKE, "Capsules3D:radii"), R)
    # the capsule runs from its translation (rear end) over 2l: its middle is the link's CM
    middle = translations + L * axis
    np.testing.assert_allclose(middle[..., :2], link_cm, atol=1e-5)
    np.testing.assert_allclose(middle[..., 2], 0.0, atol=1e-6)


def test_cm_trail_and_path(recorded):
    path, data = recorded
    t, points = rrd.read_component(path, CM_TRAIL, "Points3D:positions")
    np.testing.assert_allclose(t, data["t"][::10], atol=1e-9, rtol=0)
    np.testing.assert_allclose(points[:, 0, :2], data["cm"][::10], atol=1e-5)
    np.testing.assert_array_equal(points[:, 0, 2], 0.0)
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


def test_exception_inside_with_leaves_a_valid_file_with_every_sample(tmp_path):
    path = tmp_path / "crash.rrd"
    data = synthetic(1234, np.random.default_rng(2))
    with pytest.raises(RuntimeError, match="controller blew up"):
        with Recorder(N, L, R, path_polyline=PATH_XY, save=path, block_size=500) as rec:
            for k in range(1234):
                rec.append(float(data["t"][k]), **sample(data, k))
            raise RuntimeError("controller blew up")
    assert rec.closed
    assert rrd.verify(path)
    t, q = rrd.read_series(path, JOINT_Q)
    assert t.size == 1234
    np.testing.assert_array_equal(q, data["q"])


def test_append_block_writes_the_same_file_content_as_append(tmp_path, recorded):
    path_one, data = recorded
    path_block = tmp_path / "block.rrd"
    with Recorder(N, L, R, path_polyline=PATH_XY, save=path_block, block_size=1000, geometry_every=10) as rec:
        for lo, hi in [(0, 7), (7, 1500), (1500, 1501), (1501, 2500)]:     # pieces across block edges
            rec.append_block(data["t"][lo:hi], **{k: v[lo:hi] for k, v in data.items() if k != "t"})
    assert rrd.verify(path_block)
    for entity in SIGNAL_ENTITIES:
        t1, v1 = rrd.read_series(path_one, entity)
        t2, v2 = rrd.read_series(path_block, entity)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(v1, v2)
    for entity, component in [(SNAKE, "Capsules3D:translations"), (SNAKE, "Capsules3D:quaternions"),
                              (CM_TRAIL, "Points3D:positions")]:
        t1, v1 = rrd.read_component(path_one, entity, component)
        t2, v2 = rrd.read_component(path_block, entity, component)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(v1, v2)


@pytest.mark.parametrize("every", [1, 7])
def test_geometry_every_nth_sample_counted_from_the_first(tmp_path, every):
    path = tmp_path / "g.rrd"
    data = synthetic(100, np.random.default_rng(3))
    record(path, data, block_size=13, geometry_every=every)
    t, _ = rrd.read_component(path, SNAKE, "Capsules3D:translations")
    np.testing.assert_allclose(t, data["t"][::every], atol=1e-9, rtol=0)
    assert rrd.read_series(path, CM)[0].size == 100


def test_explicit_recording_stream_is_used(tmp_path):
    path = tmp_path / "explicit.rrd"
    stream = rr.RecordingStream("snake_mj_test_explicit")
    data = synthetic(10, np.random.default_rng(4))
    with Recorder(N, L, R, path_polyline=None, save=path, recording=stream) as rec:
        assert rec.recording is stream
        rec.append_block(data["t"], **{k: v for k, v in data.items() if k != "t"})
    assert rrd.verify(path) and rrd.has_blueprint(path)
    assert PATH not in rrd.entities(path)              # path_polyline=None: no path
    assert rrd.read_series(path, TORQUE)[1].shape == (10, N - 1)


def test_a_stream_with_its_own_sinks_keeps_them_and_gets_the_blueprint(tmp_path):
    path = tmp_path / "own.rrd"
    stream = rr.RecordingStream("snake_mj_test_own_sinks")
    stream.save(path)                                   # the caller's sink
    data = synthetic(5, np.random.default_rng(11))
    with Recorder(N, L, R, path_polyline=PATH_XY, recording=stream) as rec:
        rec.append_block(data["t"], **{k: v for k, v in data.items() if k != "t"})
    stream.disconnect()                                 # the caller owns the sink, so closes it
    assert rrd.verify(path) and rrd.has_blueprint(path)
    np.testing.assert_array_equal(rrd.read_series(path, CM)[1], data["cm"])


# --- optional signals ----------------------------------------------------------------------------

def test_undefined_optional_signals_are_recorded_as_nan_in_the_same_rows(tmp_path):
    path = tmp_path / "nan.rrd"
    data = synthetic(30, np.random.default_rng(5))
    with Recorder(N, L, R, path_polyline=PATH_XY, save=path, block_size=8) as rec:
        for k in range(20):
            s = sample(data, k)
            s.update(theta_d=None, heading_error=math.nan, cross_track=None, phi0=None,
                     q_ref=None if k % 2 else math.nan)
            rec.append(float(data["t"][k]), **s)
        rec.append_block(data["t"][20:], **{k: v[20:] for k, v in data.items() if k != "t"}
                         | {"theta_d": None, "heading_error": math.nan, "q_ref": None})
    heading = rrd.read_series(path, HEADING)[1]
    np.testing.assert_array_equal(heading[:, 0], data["heading"])
    assert np.isnan(heading[:, 1]).all()
    assert np.isnan(rrd.read_series(path, HEADING_ERROR)[1]).all()
    cross_track = rrd.read_series(path, CROSS_TRACK)[1][:, 0]
    assert np.isnan(cross_track[:20]).all()
    np.testing.assert_array_equal(cross_track[20:], data["cross_track"][20:])
    for entity in (JOINT_Q_REF, JOINT_ERROR):
        t, values = rrd.read_series(path, entity)
        assert values.shape == (30, N - 1) and np.isnan(values).all()
    np.testing.assert_array_equal(rrd.read_series(path, JOINT_Q)[1], data["q"])


# --- bad input -----------------------------------------------------------------------------------

BAD_SAMPLES = [
    ("cm", np.zeros(3), "(2,)"),
    ("q", np.zeros(N), "(3,)"),
    ("q_ref", np.zeros((1, N - 1)), "(3,)"),
    ("torque", [0.0, 0.0], "(3,)"),
    ("link_cm", np.zeros((N, 3)), "(4, 2)"),
    ("link_angle", np.zeros(N - 1), "(4,)"),
    ("heading", np.zeros(2), "scalar"),
    ("phi0", [0.1], "scalar"),
]


@pytest.mark.parametrize("name,value,expected", BAD_SAMPLES, ids=[b[0] for b in BAD_SAMPLES])
def test_wrong_shape_in_append_names_the_argument_and_the_shape(tmp_path, name, value, expected):
    data = synthetic(3, np.random.default_rng(6))
    with Recorder(N, L, R, path_polyline=None, save=tmp_path / "bad.rrd") as rec:
        rec.append(float(data["t"][0]), **sample(data, 0))
        bad = sample(data, 1) | {name: value}
        with pytest.raises(ValueError, match=rf"^{name}: expected .*{re.escape(expected)}"):
            rec.append(float(data["t"][1]), **bad)
        rec.append(float(data["t"][1]), **sample(data, 1))     # nothing of the bad sample was kept
    t, q = rrd.read_series(tmp_path / "bad.rrd", JOINT_Q)
    np.testing.assert_array_equal(q, data["q"][:2])


@pytest.mark.parametrize("name,shape,expected", [
    ("cm", (5, 3), "(5, 2)"), ("q", (5, N), "(5, 3)"), ("link_cm", (5, N, 1), "(5, 4, 2)"),
    ("link_angle", (4, N), "(5, 4)"), ("heading", (5, 1), "(5,)"),
])
def test_wrong_shape_in_append_block_names_the_argument_and_the_shape(tmp_path, name, shape, expected):
    data = synthetic(5, np.random.default_rng(7))
    arrays = {k: v for k, v in data.items() if k != "t"} | {name: np.zeros(shape)}
    with Recorder(N, L, R, path_polyline=None, save=tmp_path / "bad.rrd") as rec:
        with pytest.raises(ValueError, match=rf"^{name}: expected shape {re.escape(expected)}"):
            rec.append_block(data["t"], **arrays)


def test_time_must_be_finite_and_not_decrease(tmp_path):
    data = synthetic(3, np.random.default_rng(8))
    with Recorder(N, L, R, path_polyline=None, save=tmp_path / "t.rrd") as rec:
        rec.append(1.0, **sample(data, 0))
        with pytest.raises(ValueError, match="^t: .*decrease"):
            rec.append(0.5, **sample(data, 1))
        with pytest.raises(ValueError, match="^t: .*finite"):
            rec.append(math.nan, **sample(data, 1))
        with pytest.raises(ValueError, match="^t: .*decrease"):
            rec.append_block(np.array([2.0, 1.5]), **{k: v[:2] for k, v in data.items() if k != "t"})
        rec.append(1.0, **sample(data, 1))                   # equal times are allowed


def test_bad_constructor_arguments(tmp_path):
    with pytest.raises(ValueError, match="n_links"):
        Recorder(1, L, R, path_polyline=None, save=tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="path_polyline: expected shape"):
        Recorder(N, L, R, path_polyline=np.zeros((5, 4)), save=tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="somewhere to send"):
        Recorder(N, L, R, path_polyline=None)


def test_close_is_idempotent_and_append_after_close_fails(tmp_path):
    data = synthetic(2, np.random.default_rng(9))
    rec = Recorder(N, L, R, path_polyline=None, save=tmp_path / "c.rrd")
    rec.append(0.0, **sample(data, 0))
    rec.close()
    rec.close()
    with pytest.raises(RuntimeError, match="closed"):
        rec.append(1.0, **sample(data, 1))
    assert rrd.verify(tmp_path / "c.rrd")


# --- processes that die, viewers ------------------------------------------------------------------

@pytest.mark.slow
def test_killed_writer_leaves_a_readable_file_that_repair_completes(tmp_path):
    """Without close() (SIGKILL, os._exit) the footer is missing: verify fails, the rows already sent
    are readable, and `rerun rrd migrate` (rrd.repair) completes the file."""
    path = tmp_path / "killed.rrd"
    script = textwrap.dedent(f"""
        import os, numpy as np
        from snake_mj.recording import Recorder
        rec = Recorder({N}, {L}, {R}, path_polyline=None, save={str(path)!r}, block_size=100)
        z = np.zeros
        for k in range(250):
            rec.append(k * 1e-3, cm=z(2), heading=0.0, theta_d=0.0, heading_error=0.0, cross_track=0.0,
                       q=z(3) + k, q_ref=z(3), phi0=0.0, torque=z(3), link_cm=z((4, 2)), link_angle=z(4))
        rec.flush()
        os._exit(0)
    """)
    repo = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(repo), *sys.path]))
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=120)
    assert not rrd.verify(path)
    t, q = rrd.read_series(path, JOINT_Q)
    np.testing.assert_array_equal(q[:, 0], np.arange(250.0))
    assert rrd.repair(path)
    assert rrd.read_series(path, JOINT_Q)[1].shape == (250, N - 1)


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
        data = synthetic(1500, np.random.default_rng(10))
        record(path, data, connect=f"rerun+http://127.0.0.1:{port}/proxy")
        assert rrd.verify(path) and rrd.has_blueprint(path)
        np.testing.assert_array_equal(rrd.read_series(path, TORQUE)[1], data["torque"])
    finally:
        try:
            os.killpg(server.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        server.wait(timeout=10)
