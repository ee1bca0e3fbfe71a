"""The API's short forms (issue 20.5): Scenario.simulation(), save= on the run functions, Trajectory.to_arrow()
and to_pandas(), Simulation.model and .data."""

import sys

import mujoco
import numpy as np
import pytest

from snake_mj import Simulation, SnakeParams, SnakeState, rrd, simulate
from snake_mj.controllers import PathFollowingController, SaturatedHeadingPD
from snake_mj.controllers.paths import Slope
from snake_mj.recording.contract import RUN_LOG, RUN_PARAMETERS, RUN_STATUS
from snake_mj.scenario import Scenario


def test_a_scenario_makes_its_simulation_with_its_timestep_and_control_period():
    sc = Scenario(duration=0.2, timestep=5e-4, control_period=2e-3, initial_error_x=1.0)
    sim = sc.simulation(sample_every=2)
    assert sim.timestep == 5e-4 and sim.control_period == 2e-3 and sim.model.opt.timestep == 5e-4
    sim.advance(0.2)
    np.testing.assert_array_equal(sim.finish().table, sc.simulate(sample_every=2).table)
    with pytest.raises(TypeError, match="belong to the scenario"):
        sc.simulation(timestep=1e-3)


def test_model_and_data_are_the_ones_stepped():
    sim = Scenario(duration=0.1).simulation()
    assert isinstance(sim.model, mujoco.MjModel) and isinstance(sim.data, mujoco.MjData)
    qpos = sim.data.qpos.copy()
    sim.advance(0.01)
    assert not np.array_equal(sim.data.qpos, qpos) and sim.data.time == pytest.approx(0.01)
    assert sim.model.opt.timestep == sim.timestep


def _static_text(path, entity):
    return str(rrd.read_static(path, entity, "TextDocument:text"))


def test_scenario_simulate_save_writes_a_recording_that_explains_itself(tmp_path):
    sc = Scenario(duration=0.3, initial_error_x=1.0)
    out = tmp_path / "run.rrd"
    traj = sc.simulate(save=out, sample_every=10)
    assert out.exists() and traj.completed and len(traj) == 31
    back = rrd.read_trajectory(out)
    np.testing.assert_allclose(back.cm, traj.cm)
    status = _static_text(out, RUN_STATUS)
    params = _static_text(out, RUN_PARAMETERS)
    assert "completed" in status and "simulated_time" in status
    assert "heading.k_p" in params and "c_n" in params
    assert not list(tmp_path.glob("*.partial*"))          # finished and renamed onto out


def test_simulate_save_writes_a_recording_of_a_stopped_run(tmp_path):
    from snake_mj.controllers import PaperHeadingLaw

    out = tmp_path / "paper.rrd"
    traj = simulate(SnakeParams(), PathFollowingController(Slope(), PaperHeadingLaw()), 0.1,
                    SnakeState.straight(4, cm=(-3.0, -2.0)), save=out)
    assert traj.status == "controller_fault"
    status = _static_text(out, RUN_STATUS)
    assert "controller_fault" in status and "sum_beta" in status
    params = _static_text(out, RUN_PARAMETERS)
    assert "PathFollowingController" in params and "paper" in params and "link_mass" in params
    assert rrd.read_trajectory(out).status == "controller_fault"


def test_save_and_recorder_together_are_refused(tmp_path):
    with pytest.raises(TypeError):
        simulate(SnakeParams(), PathFollowingController(Slope(), SaturatedHeadingPD()), 0.01,
                 save=tmp_path / "a.rrd", recorder=object())
    with pytest.raises(TypeError):
        Scenario(duration=0.01).simulate(save=tmp_path / "b.rrd", recorder=object())


def test_to_arrow_keeps_every_signal_with_its_unit():
    traj = Scenario(duration=0.05).simulate()
    table = traj.to_arrow()
    assert table.num_rows == len(traj) and table.schema.metadata[b"status"] == b"completed"
    np.testing.assert_array_equal(table.column("t").to_numpy(), traj.t)
    cm = np.array(table.column("cm").to_pylist())
    np.testing.assert_array_equal(cm, traj.cm)
    joints = np.array(table.column("joint_angles").to_pylist())
    np.testing.assert_array_equal(joints, traj.joint_angles)
    assert table.schema.field("cross_track").metadata[b"unit"] == b"m"


def test_flat_columns_name_every_value():
    traj = Scenario(duration=0.02).simulate()
    cols = traj.columns()
    assert len(cols) == traj.table.shape[1]
    np.testing.assert_array_equal(cols["cm_y"], traj.cm[:, 1])
    np.testing.assert_array_equal(cols["joint_angles_3"], traj.joint_angles[:, 2])
    np.testing.assert_array_equal(cols["heading"], traj.heading)


def test_to_pandas_without_pandas_names_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)      # import pandas raises ImportError
    traj = Scenario(duration=0.01).simulate()
    with pytest.raises(ImportError, match="pandas"):
        traj.to_pandas()


class _FakeFrame:
    """What to_pandas needs of pandas.DataFrame, for a machine without pandas (it is not a dependency)."""

    def __init__(self, columns):
        self.columns = dict(columns)
        self.attrs = {}

    def __len__(self):
        return len(next(iter(self.columns.values())))

    def __getitem__(self, name):
        class Column:
            def __init__(self, values):
                self.values = values

            def to_numpy(self):
                return np.asarray(self.values)
        return Column(self.columns[name])


def test_to_pandas(monkeypatch):
    """With pandas if it is installed (tested with 2.3.3), else with a stand-in module: no skip."""
    try:
        import pandas as pd
        frame_type = pd.DataFrame
    except ImportError:
        import types

        monkeypatch.setitem(sys.modules, "pandas", types.SimpleNamespace(DataFrame=_FakeFrame))
        frame_type = _FakeFrame
    traj = Scenario(duration=0.02).simulate()
    frame = traj.to_pandas()
    assert isinstance(frame, frame_type) and len(frame) == len(traj)
    np.testing.assert_array_equal(frame["cm_x"].to_numpy(), traj.cm[:, 0])
    np.testing.assert_array_equal(frame["joint_angles_2"].to_numpy(), traj.joint_angles[:, 1])
    assert frame.attrs["status"] == "completed" and frame.attrs["n_links"] == 4


def test_the_recording_logs_the_start_the_warnings_and_the_end(tmp_path):
    import warnings

    import rerun as rr

    class Warner:                      # a plain callable controller that warns once
        def __call__(self, t, state):
            if t == 0.01:
                warnings.warn("the controller is unsure", RuntimeWarning)
            return np.zeros(3)

    out = tmp_path / "log.rrd"
    with pytest.warns(RuntimeWarning):
        simulate(SnakeParams(), Warner(), 0.05, save=out)
    chunks = rr.chunk.RrdReader(out).stream().filter(content="/" + RUN_LOG, is_static=False).to_chunks()
    texts = [x[0] for c in chunks for x in c.to_record_batch().column("TextLog:text").to_pylist()]
    assert texts[0].startswith("run started") and any("unsure" in t for t in texts)
    assert "completed" in texts[-1]
