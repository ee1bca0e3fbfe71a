"""Disturbances of the plant (not of the controller): a ground incline, a friction mismatch, a joint torque
limit. The plant changes; the controller keeps its nominal model (flat ground, the nominal friction)."""

import json
import math

import mujoco
import numpy as np
import pytest

from snake_mj.controllers import GaitController, PathFollowingController
from snake_mj.controllers.paths import Straight
from snake_mj import ParameterError, Plant, SnakeParams, SnakeState, build_model, native, simulate
from snake_mj.metrics import run_metrics
from snake_mj.run import main
from snake_mj.scenario import Scenario
from tests.conftest import random_state

INCLINE = math.radians(5.0)


def test_each_link_feels_m_g_sin_incline_downhill_and_coulomb_uses_m_g_cos():
    """On a 5 deg incline with downhill direction 30 deg, the generalized gravity on the root slides is
    N m g sin(i) along the downhill direction, and the friction's normal force is m g cos(i)."""
    p = SnakeParams(incline=INCLINE, incline_direction=math.radians(30.0), mu_t=0.1, mu_n=0.3)
    model = build_model(p)
    plant = Plant(p, model)
    plant.set_state(SnakeState(cm=(0.3, -0.2), heading=0.7, joint_angles=[0.3, -0.5, 0.2]))
    mujoco.mj_forward(model, plant.data)
    force = -plant.data.qfrc_bias[plant.idx.root_dof[:2]]   # at rest: the bias is minus gravity
    g_plane = p.n_links * p.link_mass * p.gravity * math.sin(INCLINE)
    np.testing.assert_allclose(force, g_plane * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))]),
                               rtol=0, atol=1e-14)
    mg = p.link_mass * p.gravity * math.cos(INCLINE)
    assert p.normal_force == mg and plant.friction._mg_mu.tolist() == [mg * 0.1, mg * 0.3]
    data = model.numeric("snake_friction").data
    assert data[5] == mg * 0.1 and data[6] == mg * 0.3
    flat = SnakeParams()
    assert flat.normal_force == flat.link_mass * flat.gravity and flat.gravity_vector() == (0.0, 0.0, 0.0)


def test_a_straight_snake_slides_down_an_incline_at_its_terminal_speed():
    """With zero torques (the gait switched off) a straight snake lying along the downhill direction slides
    at m g sin(i) / c_t, across it at m g sin(i) / c_n (viscous friction)."""
    p = SnakeParams(incline=INCLINE, incline_direction=0.0)
    for heading, c in ((0.0, p.c_t), (math.pi / 2, p.c_n)):
        traj = simulate(p, lambda t, s: np.zeros(3), 3.0, SnakeState.straight(4, heading=heading),
                        sample_every=100)
        v = traj.cm_velocity[-1]
        terminal = p.link_mass * p.gravity * math.sin(INCLINE) / c
        # the transient m / c <= 0.1 s has long decayed; what is left is rounding (measured < 1e-12 m/s)
        assert v[0] == pytest.approx(terminal, rel=1e-9) and abs(v[1]) < 1e-12


@pytest.mark.parametrize("backend", ["auto", "python"])
def test_a_flat_model_of_an_inclined_plant_does_not_cancel_its_gravity(rng, backend):
    """The controller's flat model gives the bias of the flat plant at the same state (its PFL sees no
    gravity); the C form computes the same."""
    inclined = SnakeParams(incline=INCLINE, incline_direction=-1.0, mu_n=0.2)
    flat = SnakeParams(mu_n=0.2)
    state = random_state(rng, 4)
    plant, flat_plant = Plant(inclined, build_model(inclined)), Plant(flat, build_model(flat))
    plant.set_state(state)
    flat_plant.set_state(state)
    seen = plant.dynamics(flat)
    want = flat_plant.dynamics()
    np.testing.assert_allclose(seen.bias, want.bias, rtol=0, atol=1e-13)   # measured 4e-17
    np.testing.assert_allclose(seen.friction, want.friction, rtol=0, atol=1e-13)
    assert np.abs(plant.dynamics().bias - want.bias).max() > 0.05          # the plant's own: gravity
    if backend == "auto" and not native.available():
        pytest.skip("no native library")
    # whole runs: the flat-model controller on the inclined plant, C against Python
    runs = {be: simulate(inclined, PathFollowingController(Straight(), robot=flat), 2.0,
                         SnakeState.straight(4, cm=(0.0, -0.5)), controller_backend=be, sample_every=10)
            for be in (backend, "python")}
    assert runs[backend].completed
    assert np.nanmax(np.abs(runs[backend].table - runs["python"].table)) < 1e-9


def test_the_scenario_keeps_the_controller_on_its_nominal_model():
    s = Scenario(incline=5.0, incline_direction=-90.0, friction_mismatch=0.3, torque_limit=0.4)
    plant, model = s.params(), s.controller_params()
    assert plant.incline == pytest.approx(INCLINE) and model.incline == 0.0
    assert plant.incline_direction == pytest.approx(-math.pi / 2)
    assert (plant.c_t, plant.c_n) == pytest.approx((1.3, 26.0)) and (model.c_t, model.c_n) == (1.0, 20.0)
    assert plant.torque_limit == 0.4 and s.make_controller().robot == model
    assert Scenario().make_controller().robot is None      # no disturbance: the plant is the model
    for key, value in (("incline", 90.0), ("incline", -1.0), ("friction_mismatch", -1.0),
                       ("torque_limit", -0.1)):
        with pytest.raises(ParameterError) as err:
            Scenario(**{key: value})
        assert err.value.name == key


@pytest.mark.parametrize("backend", ["auto", "python"])
def test_a_torque_limit_clamps_what_the_actuators_apply(backend):
    """The record keeps the demanded and the applied torques; MuJoCo's actuator force is the applied one,
    and the limit binds in the transient only (0.4 N m: the steady gait needs about 0.33 N m)."""
    if backend == "auto" and not native.available():
        pytest.skip("no native library")
    duration = 12.0 if backend == "auto" else 2.0        # the Python form: the clamp only (1 s per s)
    s = Scenario(duration=duration, torque_limit=0.4)
    traj = s.simulate(controller_backend=backend, sample_every=10)
    assert traj.completed
    demanded, applied = traj.torques, traj.applied_torques
    np.testing.assert_array_equal(applied, np.clip(demanded, -0.4, 0.4))
    m = run_metrics(traj, s.path)
    assert m["max_abs_torque"] == 0.4 and m["max_abs_torque_demanded"] > 0.5
    free = Scenario(duration=duration).simulate(controller_backend=backend, sample_every=10)
    np.testing.assert_array_equal(free.applied_torques, free.torques)
    if backend == "auto":
        late = traj.t > 8.0
        assert (np.abs(demanded[~late]) > 0.4).any() and not (np.abs(demanded[late]) > 0.4).any()
        assert 0 < m["torque_saturated_fraction"] < 0.3      # measured 0.118 of the first 12 s
    # MuJoCo applied exactly that torque over the period
    p = s.params()
    plant = Plant(p, build_model(p))
    plant.set_state(SnakeState.straight(4, cm=(-3.0, -2.0)))
    plant.data.ctrl[plant.idx.motors] = [1.0, -0.2, -3.0]
    mujoco.mj_forward(plant.model, plant.data)
    np.testing.assert_array_equal(plant.data.actuator_force[plant.idx.motors], [0.4, -0.2, -0.4])
    np.testing.assert_array_equal(plant.applied_torques(np.array([1.0, -0.2, -3.0])), [0.4, -0.2, -0.4])


def test_a_friction_mismatch_changes_the_plant_not_the_pfl_model():
    """The PFL computes with the nominal friction: the torques differ from the matched controller's on the
    same mismatched plant."""
    s = Scenario(duration=2.0, friction_mismatch=0.3)
    mismatched = s.simulate(sample_every=10)
    matched = simulate(s.params(), PathFollowingController(s.path), 2.0, s.initial_state(), sample_every=10)
    assert mismatched.completed and np.abs(mismatched.torques - matched.torques).max() > 1e-3


def test_the_command_line_takes_the_disturbances(tmp_path):
    summary = tmp_path / "s.json"
    assert main(["--path", "straight", "--duration", "2", "--no-save", "--quiet", "--incline", "5",
                 "--incline-direction", "-90", "--friction-mismatch", "0.2", "--torque-limit", "0.4",
                 "--summary-json", str(summary)]) == 0
    s = json.loads(summary.read_text())
    assert s["scenario"]["incline"] == 5.0 and s["scenario"]["incline_direction"] == -90.0
    assert s["scenario"]["friction_mismatch"] == 0.2 and s["scenario"]["torque_limit"] == 0.4
    assert s["max_abs_torque"] == pytest.approx(0.4) and s["max_abs_torque_demanded"] > 0.4


def test_a_prebuilt_model_must_match_the_disturbances():
    p = SnakeParams(incline=INCLINE)
    with pytest.raises(ParameterError, match="gravity"):
        simulate(p, GaitController(), 0.01, model=build_model(SnakeParams()))
    q = SnakeParams(torque_limit=0.3)
    with pytest.raises(ParameterError, match="torque_limit"):
        simulate(q, GaitController(), 0.01, model=build_model(SnakeParams()))
