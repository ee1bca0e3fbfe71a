"""The C form of the controller stack (controllers.native) against the Python classes it mirrors."""

import ctypes
import math

import mujoco
import numpy as np
import pytest

from controllers import (ConstantRate, GaitController, JointGains, Lookahead, PaperHeadingLaw,
                         PathFollowingController, SaturatedHeadingPD, Serpenoid, ZeroOffset)
from controllers import native as nc
from snake_mj import ParameterError, Plant, SnakeParams, SnakeState, build_model, native, simulate
from snake_mj.paths import Circle, Sine, Slope, Straight
from snake_mj.scenario import Scenario
from snake_mj.sim import Observation
from tests.conftest import random_state

pytestmark = pytest.mark.skipif(not native.available(), reason="native library unavailable")

CONTROLLERS = {
    "slope-pd": lambda: PathFollowingController(Slope()),
    "slope-pd-kd": lambda: PathFollowingController(Slope(kappa_1=3.0, kappa_2=-0.5),
                                                   SaturatedHeadingPD(k_p=2.0, k_d=0.3, phi0_max=0.2)),
    "straight-rate": lambda: PathFollowingController(Straight(origin=(1.0, -2.0), direction=(1.0, 2.0)),
                                                     gamma_law=ConstantRate(0.3, -1.0)),
    "circle-zero": lambda: PathFollowingController(Circle(center=(0.5, 0.2), radius=1.5), ZeroOffset(),
                                                   gait=Serpenoid(0.4, 1.0, 0.5),
                                                   joint_gains=JointGains(300.0, 50.0),
                                                   gamma_law=Lookahead(0.8)),
    "gait": lambda: GaitController(gait=Serpenoid(alpha=0.3), phi0=0.1),
}


def _python_instant(ctl, plant, t):
    cm, heading, q, cmv, hr, qd, theta = plant.state_arrays()
    tau = ctl(t, Observation._trusted(plant, cm, heading, q, cmv, hr, qd))
    return tau, ctl.last, (cm, heading, q, cmv, hr, qd, theta)


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("n,coulomb", [(3, False), (4, False), (4, True), (8, True)])
def test_one_instant_equals_python(rng, name, n, coulomb):
    """Torques, internal signals and the converted state agree with the Python controller to 1e-12."""
    params = SnakeParams(n_links=n, mu_t=0.05 if coulomb else 0.0, mu_n=0.3 if coulomb else 0.0)
    for trial in range(5):
        plant = Plant(params, build_model(params))
        plant.set_state(random_state(rng, n))
        ctl = CONTROLLERS[name]()
        ctl.reset(1e-3)
        fast = nc.compile_controller(ctl, plant)
        t = float(rng.uniform(0, 100))
        assert fast(t) == 0
        tau_c = plant.data.ctrl[plant.idx.motors].copy()
        tau_p, info, (cm, heading, q, cmv, hr, qd, theta) = _python_instant(ctl, plant, t)
        scale = max(1.0, np.abs(tau_p).max())
        np.testing.assert_allclose(tau_c, tau_p, rtol=0, atol=1e-12 * scale)
        np.testing.assert_array_equal(fast.torques, tau_c)
        np.testing.assert_allclose(fast.q_ref, info.q_ref, rtol=0, atol=1e-13)
        for field in ("phi0", "theta_d", "heading_error", "cross_track", "gamma", "phi0_demanded"):
            np.testing.assert_allclose(fast.scalar(field), getattr(info, field), rtol=0, atol=1e-12,
                                       err_msg=field)
        np.testing.assert_allclose(fast.cm, cm, rtol=0, atol=1e-13)
        np.testing.assert_allclose(fast.cm_velocity, cmv, rtol=0, atol=1e-13)
        np.testing.assert_allclose(fast.link_angles, theta, rtol=0, atol=1e-13)
        np.testing.assert_array_equal(fast.joint_angles, q)
        np.testing.assert_array_equal(fast.joint_rates, qd)
        assert fast.scalar("heading") == pytest.approx(heading, abs=1e-13)
        assert fast.scalar("heading_rate") == pytest.approx(hr, abs=1e-13)


def test_circle_keeps_counting_revolutions_like_python(rng):
    """The closest-point hint carries gamma* past +-pi r as LineOfSight does (two turns, both ways)."""
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    make = CONTROLLERS["circle-zero"]
    ctl = make()
    ctl.reset(1e-3)
    fast = nc.compile_controller(ctl, plant)
    base = random_state(rng, 4)
    angles = np.concatenate([np.linspace(0, 4 * np.pi, 60), np.linspace(4 * np.pi, -2 * np.pi, 80)])
    gammas = []
    for k, a in enumerate(angles):
        r = 1.5 + 0.3 * math.sin(k)
        cm = np.array([0.5, 0.2]) + r * np.array([math.cos(a), math.sin(a)])
        plant.set_state(SnakeState(cm=cm, heading=base.heading, joint_angles=base.joint_angles,
                                   cm_velocity=base.cm_velocity, heading_rate=base.heading_rate,
                                   joint_rates=base.joint_rates))
        assert fast(0.01 * k) == 0
        _, info, _ = _python_instant(ctl, plant, 0.01 * k)
        assert fast.scalar("gamma") == pytest.approx(info.gamma, abs=1e-12)
        assert fast.scalar("cross_track") == pytest.approx(info.cross_track, abs=1e-12)
        gammas.append(fast.scalar("gamma"))
    assert max(gammas) > 3.5 * np.pi * 1.5 and min(gammas) < -1.5 * np.pi * 1.5


@pytest.mark.parametrize("name,friction,duration", [
    ("slope-pd", "native", 10.0), ("slope-pd", "stage", 1.0), ("slope-pd", "held", 1.0),
    ("slope-pd-kd", "native", 3.0), ("straight-rate", "native", 3.0), ("circle-zero", "native", 3.0),
    ("gait", "native", 3.0)])
def test_closed_loop_equals_python(name, friction, duration):
    """Whole runs agree to 1e-9 with the Python controller (same loop, same friction mode)."""
    params = SnakeParams(mu_n=0.2) if name == "slope-pd-kd" else SnakeParams()
    initial = SnakeState.straight(4, cm=(3.0, 2.0)) if name != "gait" else SnakeState.straight(4)
    runs = {be: simulate(params, CONTROLLERS[name](), duration, initial, friction=friction,
                         controller_backend=be, sample_every=7)
            for be in ("native", "python")}
    fast, plain = runs["native"], runs["python"]
    assert fast.controller_backend == "native" and plain.controller_backend == "python"
    assert fast.completed and plain.completed and len(fast) == len(plain)
    np.testing.assert_array_equal(fast.t, plain.t)
    assert np.abs(fast.cm - plain.cm).max() < 1e-9
    assert np.abs(fast.joint_angles - plain.joint_angles).max() < 1e-9
    assert np.abs(fast.torques - plain.torques).max() < 1e-9 * max(1.0, np.abs(plain.torques).max())
    for field in ("q_ref", "phi0", "theta_d", "heading_error", "cross_track", "phi0_demanded"):
        a, b = getattr(fast, field), getattr(plain, field)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=field)
        assert np.nanmax(np.abs(a - b), initial=0.0) < 1e-9, field
    np.testing.assert_array_equal(fast.sum_beta, plain.sum_beta)  # NaN: these laws define no sum beta


def test_the_paper_scenario_runs_native_by_default():
    traj = Scenario(duration=0.05).simulate()
    assert traj.controller_backend == "native" and traj.completed


@pytest.mark.parametrize("make,reason", [
    (lambda: PathFollowingController(Sine()), "the path Sine has no C form"),
    (lambda: PathFollowingController(Slope(), PaperHeadingLaw(regularize=True)),
     "the heading law PaperHeadingLaw"),
    (lambda: PathFollowingController(Slope(), type("MyPD", (SaturatedHeadingPD,), {})()),
     "the heading law MyPD"),
    (lambda: type("Mine", (PathFollowingController,), {})(Slope()), "the controller Mine"),
    (lambda: (lambda t, s: np.zeros(3)), "the controller function"),
    (lambda: GaitController(gait=type("G", (Serpenoid,), {})()), "the gait G"),
])
def test_parts_without_a_c_form_run_in_python(make, reason):
    """auto falls back to Python; native refuses with the reason; python is always Python."""
    assert reason in nc.native_support(make())
    traj = simulate(SnakeParams(), make(), 0.01, SnakeState.straight(4, cm=(3.0, 2.0)))
    assert traj.controller_backend == "python" and traj.completed
    with pytest.raises(ParameterError, match="controller_backend") as err:
        simulate(SnakeParams(), make(), 0.01, controller_backend="native")
    assert reason in str(err.value)


def test_actuator_friction_has_no_native_controller():
    """The C form maps the native friction for the PFL; the actuator model has none, so Python runs."""
    ctl = CONTROLLERS["slope-pd"]
    traj = simulate(SnakeParams(), ctl(), 0.01, friction="actuators")
    assert traj.controller_backend == "python"
    with pytest.raises(ParameterError, match="native friction"):
        simulate(SnakeParams(), ctl(), 0.01, friction="actuators", controller_backend="native")


def test_bad_backend_is_refused():
    with pytest.raises(ParameterError) as err:
        simulate(SnakeParams(), CONTROLLERS["slope-pd"](), 0.01, controller_backend="cuda")
    assert err.value.name == "controller_backend"


def test_last_signals_are_left_on_the_controller():
    ctl = CONTROLLERS["slope-pd"]()
    traj = simulate(SnakeParams(), ctl, 0.02, SnakeState.straight(4, cm=(3.0, 2.0)))
    assert traj.controller_backend == "native"
    np.testing.assert_array_equal(ctl.last.q_ref, traj.q_ref[-1])
    assert ctl.last.cross_track == traj.cross_track[-1] and math.isnan(ctl.last.sum_beta)


def test_divergence_is_caught_like_python():
    """Joint gains far beyond what a 1 ms hold can take blow the state up; both report it alike."""
    gains = JointGains(k_p=1e7, k_d=1e5)
    runs = {be: simulate(SnakeParams(), GaitController(joint_gains=gains), 2.0, controller_backend=be)
            for be in ("native", "python")}
    fast, plain = runs["native"], runs["python"]
    assert fast.status == plain.status == "diverged"
    assert fast.details["t"] == pytest.approx(plain.details["t"], abs=2e-3)
    assert np.isfinite(fast.cm).all() and len(fast) < 2001


def test_singular_mass_matrix_is_a_controller_fault():
    """A massless, inertia-free chain has M_uu = 0; the C form stops as the Python PFL does."""
    params = SnakeParams()
    results = {}
    for be in ("native", "python"):
        model = build_model(params)
        model.body_mass[:] = 0.0
        model.body_inertia[:] = 0.0
        results[be] = simulate(params, GaitController(), 0.01, model=model, controller_backend=be)
    fast, plain = results["native"], results["python"]
    assert fast.status == plain.status == "controller_fault"
    assert "positive definite" in fast.message and "positive definite" in plain.message
    assert len(fast) == len(plain) == 1 and np.isnan(fast.torques).all()


def test_configuration_is_checked_by_the_library():
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    good = nc._config(CONTROLLERS["slope-pd"]())
    nc.NativeController(good, plant)  # accepted
    for key, value in (("path", 7.0), ("heading", 3.0), ("path2", 0.0), ("alpha", math.nan),
                       ("format", 2.0)):
        bad = dict(good, **{key: value})
        if key == "path2":
            bad["path3"] = 0.0
        with pytest.raises(ValueError, match=repr(key)):
            nc.NativeController(bad, plant)


def test_the_library_calls_the_bindings_own_mujoco():
    """The MuJoCo functions handed to the controller are those of the loaded bindings' library."""
    lib = native._libmujoco()
    assert lib.mj_version() == mujoco.mj_version()
    # a control callback installed through the bindings is seen by a forward pass through ctypes
    model = build_model(SnakeParams())
    data = mujoco.MjData(model)
    calls = []
    lib.mj_forward.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    mujoco.set_mjcb_control(lambda m, d: calls.append(1))
    try:
        lib.mj_forward(model._address, data._address)
    finally:
        mujoco.set_mjcb_control(None)
    assert calls == [1]


def _explicit_model(params):
    """The same model without the userdata that lets the controller run inside mj_step."""
    from snake_mj import build_spec

    spec = build_spec(params)
    spec.nuserdata = 0
    return spec.compile()


@pytest.mark.parametrize("control_period", [1e-3, 3e-3])
def test_inside_mj_step_equals_the_separate_call_bit_for_bit(control_period):
    """In mj_step's first forward pass MuJoCo has computed exactly what the separate call computes."""
    params = SnakeParams()
    initial = SnakeState.straight(4, cm=(3.0, 2.0))
    runs = [simulate(params, CONTROLLERS["slope-pd"](), 3.0, initial, control_period=control_period,
                     model=model, sample_every=5)
            for model in (build_model(params), _explicit_model(params))]
    assert build_model(params).nuserdata >= 5 and _explicit_model(params).nuserdata == 0
    inside, separate = runs
    assert inside.controller_backend == separate.controller_backend == "native"
    for field in ("cm", "heading", "joint_angles", "joint_rates", "torques", "q_ref", "theta_d",
                  "cross_track"):
        np.testing.assert_array_equal(getattr(inside, field), getattr(separate, field), err_msg=field)
    plain = simulate(params, CONTROLLERS["slope-pd"](), 3.0, initial, control_period=control_period,
                     controller_backend="python", sample_every=5)
    assert np.abs(inside.cm - plain.cm).max() < 1e-9


def test_the_in_step_protocol(rng):
    """Armed for instant k, the step evaluates the controller once, at the state of t_k, then disarms."""
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    plant.set_state(random_state(rng, 4))
    fast = nc.compile_controller(CONTROLLERS["slope-pd"](), plant)
    m, d = plant.model, plant.data
    before = mujoco.MjData(m)
    before.qpos[:], before.qvel[:] = d.qpos, d.qvel
    with native.native_friction(m), fast.in_step(2e-3) as ud:
        ud[nc.TICK] = 7
        mujoco.mj_step(m, d)
        assert ud[nc.TICK] == -1 and ud[nc.CODE] == 0
        inside = fast.record.copy()
        ctrl = d.ctrl.copy()
        mujoco.mj_step(m, d)  # not armed: the torques stay, the record too
        np.testing.assert_array_equal(d.ctrl, ctrl)
        np.testing.assert_array_equal(fast.record, inside)
    assert not d.userdata.any()  # zeroed on exit
    # the separate call at the state before the first step, t = 7 * 2 ms
    other = Plant(params, m, before)
    fast2 = nc.compile_controller(CONTROLLERS["slope-pd"](), other)
    assert fast2(7 * 2e-3) == 0
    np.testing.assert_array_equal(fast2.record, inside)


def test_userdata_of_another_data_is_refused(rng):
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    fast = nc.compile_controller(CONTROLLERS["slope-pd"](), plant)
    other = mujoco.MjData(plant.model)
    with native.native_friction(plant.model), fast.in_step(1e-3) as ud:
        other.userdata[:] = ud
        other.userdata[nc.TICK] = 0
        mujoco.mj_step(plant.model, other)
        assert other.userdata[nc.TICK] == -1 and other.userdata[nc.CODE] == 6
        assert not other.ctrl.any()
        assert "another model or data" in fast.explain(6)


def test_userdata_is_cleared_however_the_context_ends():
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    fast = nc.compile_controller(CONTROLLERS["slope-pd"](), plant)
    for error in (KeyboardInterrupt, ValueError):
        with pytest.raises(error), fast.in_step(1e-3) as ud:
            ud[nc.TICK] = 3
            raise error
        assert not plant.data.userdata.any()


def test_a_model_without_the_userdata_cannot_run_in_step():
    params = SnakeParams()
    plant = Plant(params, _explicit_model(params))
    fast = nc.compile_controller(CONTROLLERS["slope-pd"](), plant)
    assert not fast.runs_in_step
    with pytest.raises(ValueError, match="userdata"), fast.in_step(1e-3):
        pass


def test_runs_in_threads_at_once_equal_runs_one_after_the_other():
    """The callback is process-global; each run arms its own data, so concurrent runs do not mix."""
    import threading

    params = [SnakeParams(), SnakeParams(c_n=30.0), SnakeParams(n_links=6)]
    starts = [SnakeState.straight(p.n_links, cm=(3.0, 2.0 - i)) for i, p in enumerate(params)]

    def run(i):
        return simulate(params[i], CONTROLLERS["slope-pd"](), 1.0, starts[i], sample_every=10)

    alone = [run(i) for i in range(3)]
    together = [None] * 3
    threads = [threading.Thread(target=lambda i=i: together.__setitem__(i, run(i))) for i in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for a, b in zip(alone, together):
        assert b.controller_backend == "native" and b.completed
        np.testing.assert_array_equal(a.cm, b.cm)
        np.testing.assert_array_equal(a.torques, b.torques)


@pytest.mark.parametrize("integrator", ["euler", "implicit", "implicitfast"])
def test_every_integrator_takes_the_controller_inside_its_step(integrator):
    """One forward pass per step (Euler, implicit) or four (RK4): the first is the one at t_k."""
    initial = SnakeState.straight(4, cm=(3.0, 2.0))
    runs = [simulate(SnakeParams(), CONTROLLERS["slope-pd"](), 1.0, initial, integrator=integrator,
                     controller_backend=be, sample_every=10) for be in ("native", "python")]
    assert runs[0].controller_backend == "native" and runs[0].completed and runs[1].completed
    assert np.abs(runs[0].cm - runs[1].cm).max() < 1e-9
    assert np.abs(runs[0].torques - runs[1].torques).max() < 1e-9 * np.abs(runs[1].torques).max()
