"""The C form of the controller stack (snake_mj.ccontrol) against the Python classes it mirrors.

Every stock part has a C kernel; a part without one is called back in Python with the rest of the stack
in C ("mixed"). Each configuration is held to the Python controller at one instant (1e-12) and over
whole runs (1e-9).
"""

import ctypes
import math
import threading
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from snake_mj.controllers import (AdaptiveLOS, CascadedHeading, ConstantRate, CourseILOS, FeedforwardPD,
                                  GaitController, Guidance,
                                  GuidanceOut, HeadingLaw,
                         IntegralLOS, JointGains, Lookahead, Offset, PaperHeadingLaw, PathFollowingController,
                         PathTangentialLOS, SaturatedHeadingPD, Serpenoid, ZeroOffset, param)
from snake_mj.controllers.gait import Gait
from snake_mj.controllers.paths import Circle, Sine, Slope, Straight
from snake_mj.controllers.waypoints import Waypoints
from snake_mj import ControllerFault, ParameterError, Plant, SnakeParams, SnakeState, build_model, native, \
    signals, simulate
from snake_mj.scenario import Scenario
from snake_mj.sim import Observation
from tests.conftest import random_state

pytestmark = pytest.mark.skipif(not native.available(), reason="the C form needs the native library")

from snake_mj import ccontrol as cc  # noqa: E402


# -- parts without a C kernel: called back in Python ----------------------------------------------------
@dataclass(frozen=True)
class PyPD(HeadingLaw):
    """The saturated PD in Python only (no kernel): the mixed form must equal the all-C one."""

    name = "test_py_pd"
    k_p: float = param(0.6, "rad/rad", gt=0.0)

    def __call__(self, ctx, mem=None):
        demand = self.k_p * ctx.heading_error
        return Offset(-min(max(demand, -math.pi / 4), math.pi / 4), phi0_demanded=-demand)


@dataclass(frozen=True)
class PyBetaLaw(HeadingLaw):
    """A law that reads the PFL terms, with memory (a counter), and the feed-forward NaNs."""

    name = "test_py_beta"

    def init(self, setup):
        return [0]

    def __call__(self, ctx, mem):
        mem[0] += 1
        terms = ctx.pfl()
        assert math.isnan(ctx.theta_d_dot)
        return Offset(0.05 * math.tanh(terms.beta.sum() * 10 + 0.01 * terms.f_n + 1e-3 * mem[0]),
                      phi0_demanded=float(terms.offset.sum()))


@dataclass(frozen=True)
class PyLookahead(Guidance):
    name = "test_py_lookahead"
    distance: float = param(0.7, "m", gt=0.0)

    def __call__(self, ctx, mem=None):
        gamma = ctx.path.lookahead(ctx.gamma_closest, self.distance)
        x, y = ctx.path.point(gamma)
        return GuidanceOut(theta_d=math.atan2(y - ctx.cm[1], x - ctx.cm[0]), gamma=gamma)


@dataclass(frozen=True)
class PyGait(Gait):
    name = "test_py_gait"
    alpha: float = param(0.4, "rad", ge=0.0)

    def __call__(self, t, n):
        phase = 1.1 * t + np.arange(n) * 0.6
        return self.alpha * np.sin(phase), 1.1 * self.alpha * np.cos(phase), -1.21 * self.alpha * np.sin(phase)


class PySlope(Slope):
    """A subclass without its own c_kernel: it runs in Python, as a path hook."""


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
    "sine-pd": lambda: PathFollowingController(Sine(amplitude=0.7, wavelength=3.0)),
    "gait": lambda: GaitController(gait=Serpenoid(alpha=0.3), phi0=0.1),
    # mixed: one part in Python each
    "py-heading": lambda: PathFollowingController(Sine(), PyPD()),
    "py-beta": lambda: PathFollowingController(Circle(), PyBetaLaw()),
    "py-guidance": lambda: PathFollowingController(Slope(), guidance=PyLookahead()),
    "py-gait": lambda: PathFollowingController(Circle(radius=3.0), gait=PyGait()),
    "py-path": lambda: PathFollowingController(PySlope(kappa_1=2.0, kappa_2=-1.0)),
    # the field's laws (controllers/los.py, controllers/cascaded.py)
    "circle-los-cascaded": lambda: PathFollowingController(Circle(radius=1.5), CascadedHeading(),
                                                           guidance=PathTangentialLOS()),
    "sine-ilos-pd": lambda: PathFollowingController(Sine(), guidance=IntegralLOS(sigma=0.05, feedforward=True)),
    "straight-ilos-cascaded": lambda: PathFollowingController(
        Straight(direction=(1.0, 1.0)), CascadedHeading(k_theta=20.0, speed_time_constant=0.0, v_min=0.01,
                                                        cancel_gait_mean=True, lambda_1=120.0, lambda_2=500.0),
        guidance=IntegralLOS()),
    "slope-los-filtered": lambda: PathFollowingController(
        Slope(), CascadedHeading(lambda_1=0.5, lambda_2=20.0, omega_f=0.9),
        guidance=PathTangentialLOS(distance=0.8, feedforward=False)),
    "py-path-los": lambda: PathFollowingController(PySlope(kappa_1=2.0, kappa_2=-1.0), CascadedHeading(),
                                                   guidance=IntegralLOS(feedforward=True)),
    "waypoints-ilos-cascaded": lambda: PathFollowingController(
        Waypoints(points=((-1.0, -1.0), (2.0, 0.5), (3.0, 3.0), (0.0, 4.0)), radius=0.8), CascadedHeading(),
        guidance=IntegralLOS(sigma=0.04, feedforward=True)),
    "waypoints-pd": lambda: PathFollowingController(Waypoints()),
    "sine-alos-cascaded": lambda: PathFollowingController(Sine(), CascadedHeading(),
                                                          guidance=AdaptiveLOS(gamma=0.5, feedforward=True)),
    "sine-los-pd-ff": lambda: PathFollowingController(Sine(), FeedforwardPD(k_p=0.8, k_d=0.1),
                                                      guidance=PathTangentialLOS()),
    "circle-course-ilos-pd": lambda: PathFollowingController(
        Circle(radius=1.5), guidance=CourseILOS(kappa=0.4, feedforward=True, rate_time_constant=0.3)),
    "gait-cascaded": lambda: PathFollowingController(None, CascadedHeading(cancel_gait_mean=True, lambda_1=80.0,
                                                                           lambda_2=300.0)),
}
MIXED = {"py-heading", "py-beta", "py-guidance", "py-gait", "py-path", "py-path-los"}
RECORDED = ("torques", "q_ref", "phi0", "theta_d", "heading_error", "cross_track", "gamma", "gamma_closest",
            "sum_beta", "phi0_demanded", "cm", "cm_velocity", "heading", "heading_rate", "joint_angles",
            "joint_rates", "link_angles")


def _field(record, n, name):
    lo, hi = signals.SIGNALS.offsets(n)[name]
    return record[lo] if hi == lo + 1 and signals.SIGNALS[name].width == "1" else record[lo:hi]


def _python_instant(ctl, plant, t):
    cm, heading, q, cmv, hr, qd, theta = plant.state_arrays()
    tau = ctl(t, Observation._trusted(plant, cm, heading, q, cmv, hr, qd))
    info = ctl.last
    values = dict(torques=tau, q_ref=info.q_ref, phi0=info.phi0, theta_d=info.theta_d,
                  heading_error=info.heading_error, cross_track=info.cross_track, gamma=info.gamma,
                  gamma_closest=info.gamma_closest, sum_beta=info.sum_beta, phi0_demanded=info.phi0_demanded,
                  cm=cm, cm_velocity=cmv, heading=heading, heading_rate=hr, joint_angles=q, joint_rates=qd,
                  link_angles=theta)
    return values


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("n,coulomb", [(3, False), (4, False), (4, True), (8, True)])
def test_one_instant_equals_python(rng, name, n, coulomb):
    """Torques, internal signals and the converted state agree with the Python controller to 1e-12."""
    params = SnakeParams(n_links=n, mu_t=0.05 if coulomb else 0.0, mu_n=0.3 if coulomb else 0.0)
    for trial in range(4):
        plant = Plant(params, build_model(params))
        plant.set_state(random_state(rng, n))
        ctl, twin = CONTROLLERS[name](), CONTROLLERS[name]()
        ctl.reset(1e-3, params)
        twin.reset(1e-3, params)
        fast = cc.compile_controller(twin, plant)
        fast.reset(1e-3)
        assert fast.backend == ("mixed" if name in MIXED else "native")
        t = float(rng.uniform(0, 100))
        assert fast(t) == 0, fast.take_hook_error()
        want = _python_instant(ctl, plant, t)
        tau_c = plant.data.ctrl[plant.idx.motors].copy()
        scale = max(1.0, np.abs(want["torques"]).max())
        np.testing.assert_allclose(tau_c, want["torques"], rtol=0, atol=1e-12 * scale)
        for key in RECORDED:
            got = _field(fast.record, n, key)
            size = np.abs(np.nan_to_num(np.asarray(want[key], float))).max(initial=1.0)
            tol = 1e-12 * (scale if key == "torques" else max(1.0, size))
            np.testing.assert_allclose(got, want[key], rtol=0, atol=tol, err_msg=key)


def test_circle_keeps_counting_revolutions_like_python(rng):
    """The closest-point hint carries gamma* past +-pi r as the Python controller does (two turns, both
    ways)."""
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    ctl, twin = CONTROLLERS["circle-zero"](), CONTROLLERS["circle-zero"]()
    ctl.reset(1e-3, params)
    fast = cc.compile_controller(twin, plant)
    fast.reset(1e-3)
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
        want = _python_instant(ctl, plant, 0.01 * k)
        for key in ("gamma", "gamma_closest", "cross_track"):
            assert _field(fast.record, 4, key) == pytest.approx(want[key], abs=1e-12)
        gammas.append(_field(fast.record, 4, "gamma_closest"))
    assert max(gammas) > 3.5 * np.pi * 1.5 and min(gammas) < -1.5 * np.pi * 1.5


@pytest.mark.parametrize("name,friction,duration", [
    ("slope-pd", "native", 10.0), ("slope-pd", "stage", 1.0), ("slope-pd", "held", 1.0),
    ("slope-pd-kd", "native", 3.0), ("straight-rate", "native", 3.0), ("circle-zero", "native", 3.0),
    ("sine-pd", "native", 5.0), ("gait", "native", 3.0), ("py-heading", "native", 3.0),
    ("py-beta", "native", 2.0), ("py-guidance", "native", 2.0), ("py-gait", "native", 2.0),
    ("py-path", "native", 2.0), ("circle-los-cascaded", "native", 3.0), ("sine-ilos-pd", "native", 2.0),
    ("straight-ilos-cascaded", "native", 2.0), ("slope-los-filtered", "native", 2.0),
    ("py-path-los", "native", 1.0), ("waypoints-ilos-cascaded", "native", 3.0), ("waypoints-pd", "native", 1.0),
    ("gait-cascaded", "native", 1.0), ("sine-alos-cascaded", "native", 2.0),
    ("circle-course-ilos-pd", "native", 2.0), ("sine-los-pd-ff", "native", 2.0)])
def test_closed_loop_equals_python(name, friction, duration):
    """Whole runs agree to 1e-9 with the Python controller (same loop, same friction mode)."""
    params = SnakeParams(mu_n=0.2) if name == "slope-pd-kd" else SnakeParams()
    initial = SnakeState.straight(4, cm=(3.0, 2.0)) if name != "gait" else SnakeState.straight(4)
    runs = {be: simulate(params, CONTROLLERS[name](), duration, initial, friction=friction,
                         controller_backend=be, sample_every=7)
            for be in ("auto", "python")}
    fast, plain = runs["auto"], runs["python"]
    assert fast.controller_backend == ("mixed" if name in MIXED else "native")
    assert plain.controller_backend == "python"
    assert fast.completed and plain.completed and len(fast) == len(plain)
    np.testing.assert_array_equal(fast.t, plain.t)
    for key in RECORDED:
        a, b = getattr(fast, key), getattr(plain, key)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=key)
        scale = max(1.0, np.nanmax(np.abs(b), initial=1.0))
        assert np.nanmax(np.abs(a - b), initial=0.0) < 1e-9 * scale, key


def test_the_paper_scenario_runs_native_by_default():
    traj = Scenario(duration=0.05).simulate()
    assert traj.controller_backend == "native" and traj.completed


@pytest.mark.parametrize("make,reason,backend", [
    (lambda: PathFollowingController(Slope(), PaperHeadingLaw(regularize=True)),
     "the heading 'paper' (PaperHeadingLaw) has no C kernel", "mixed"),
    (lambda: PathFollowingController(Slope(), type("MyPD", (SaturatedHeadingPD,), {})()),
     "(MyPD) has no C kernel", "mixed"),
    (lambda: PathFollowingController(PySlope()), "(PySlope) has no C kernel", "mixed"),
    (lambda: type("Mine", (PathFollowingController,), {})(Slope()), "the controller Mine", "python"),
    (lambda: (lambda t, s: np.zeros(3)), "the controller function", "python"),
    (lambda: GaitController(gait=type("G", (Serpenoid,), {})()), "(G) has no C kernel", "mixed"),
])
def test_parts_without_a_kernel_are_called_back(make, reason, backend):
    """auto runs the rest in C (or all in Python without a C form); native refuses, naming the part."""
    assert reason in cc.native_support(make(), strict=True)
    traj = simulate(SnakeParams(), make(), 0.01, SnakeState.straight(4, cm=(3.0, 2.0)))
    assert traj.controller_backend == backend and traj.completed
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
    assert ctl.last.cross_track == traj.cross_track[-1] and ctl.last.sum_beta == traj.sum_beta[-1]


def test_divergence_is_caught_like_python():
    """Joint gains far beyond what a 1 ms hold can take blow the state up; both report it alike."""
    gains = JointGains(k_p=1e7, k_d=1e5)
    runs = {be: simulate(SnakeParams(), GaitController(joint_gains=gains), 2.0, controller_backend=be)
            for be in ("native", "python")}
    fast, plain = runs["native"], runs["python"]
    assert fast.status == plain.status == "diverged"
    assert fast.details["t"] == pytest.approx(plain.details["t"], abs=2e-3)
    assert np.isfinite(fast.cm).all() and len(fast) < 2001


def test_a_singular_mass_matrix_is_code_3_in_c_and_linalgerror_in_python():
    """A massless, inertia-free chain has M_uu = 0: the C form returns code 3 (a controller fault for
    the loop), the Python PFL raises numpy.linalg.LinAlgError (a controller fault too)."""
    params = SnakeParams()
    model = build_model(params)
    model.body_mass[:] = 0.0
    model.body_inertia[:] = 0.0
    plant = Plant(params, model)
    fast = cc.compile_controller(GaitController(), plant)
    fast.reset(1e-3)
    assert fast(0.0) == 3 and "positive definite" in fast.explain(3)
    ctl = GaitController()
    ctl.reset(1e-3, params)
    with pytest.raises(np.linalg.LinAlgError, match="positive definite"):
        _python_instant(ctl, plant, 0.0)
    with pytest.raises(ParameterError, match="model"):   # simulate refuses a model of other masses
        simulate(params, GaitController(), 0.01, model=model)


class _Fault(HeadingLaw):
    """Raises a ControllerFault at t >= 0.005, or a bug (a ZeroDivisionError) if asked."""

    name = "test_fault"
    kind = "heading"

    def __init__(self, bug=False):
        self.bug = bug

    def init(self, setup):
        return None

    def __call__(self, ctx, mem=None):
        if ctx.t >= 0.005:
            if self.bug:
                return 1 / 0
            raise ControllerFault("the law gave up", answer=42.0)
        return Offset(0.0)


def test_a_fault_of_a_python_part_stops_the_run_as_in_python():
    runs = {be: simulate(SnakeParams(), PathFollowingController(Slope(), _Fault()), 0.05,
                         controller_backend=be) for be in ("auto", "python")}
    assert runs["auto"].controller_backend == "mixed"
    for traj in runs.values():
        assert traj.status == "controller_fault" and "the law gave up" in traj.message
        assert traj.details == {"t": 0.005, "answer": 42.0} and len(traj) == 6
    assert np.abs(runs["auto"].cm - runs["python"].cm).max() < 1e-12   # measured 4e-19


def test_a_bug_in_a_python_part_propagates():
    for be in ("auto", "python"):
        with pytest.raises(ZeroDivisionError):
            simulate(SnakeParams(), PathFollowingController(Slope(), _Fault(bug=True)), 0.05,
                     controller_backend=be)


def test_configuration_is_checked_by_the_library():
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    fast = cc.compile_controller(CONTROLLERS["slope-pd"](), plant)
    good = fast.config.copy()
    header = cc._HEADER
    for key, value in (("path", 7.0), ("heading", 9.0), ("format", float(cc._FORMAT + 1)), ("joint", 9.0), ("n_links", 5.0),
                       ("k_p", math.nan), ("mem_size", 1e12), ("size", 3.0), ("path_at", -1.0)):
        fast.config[:] = good
        fast.config[header.index(key)] = value
        with pytest.raises(ValueError, match=repr(key)):
            fast._check(plant.model)
    fast.config[:] = good
    fast.config[int(good[header.index("path_at")])] = 0.0  # kappa_1 = 0 is not a line
    with pytest.raises(ValueError, match="entry"):
        fast._check(plant.model)


def test_the_library_calls_the_bindings_own_mujoco():
    """The MuJoCo functions handed to the controller are those of the loaded bindings' library."""
    lib = native._libmujoco()
    assert lib.mj_version() == mujoco.mj_version()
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
def test_inside_mj_step_equals_the_separate_call_bit_for_bit(control_period, monkeypatch):
    """In mj_step's first forward pass MuJoCo has computed exactly what the separate call computes."""
    params = SnakeParams()
    initial = SnakeState.straight(4, cm=(3.0, 2.0))

    def run():
        return simulate(params, CONTROLLERS["slope-pd"](), 3.0, initial, control_period=control_period,
                        sample_every=5)

    inside = run()
    # the same native friction, the controller called between the steps
    monkeypatch.setattr(cc.CController, "runs_in_step", property(lambda self: False))
    separate = run()
    monkeypatch.undo()
    assert inside.controller_backend == separate.controller_backend == "native"
    np.testing.assert_array_equal(inside.table, separate.table)
    plain = simulate(params, CONTROLLERS["slope-pd"](), 3.0, initial, control_period=control_period,
                     controller_backend="python", sample_every=5)
    assert np.abs(inside.cm - plain.cm).max() < 1e-9


def test_the_in_step_protocol(rng):
    """Armed for instant k, the step evaluates the controller once, at the state of t_k, then disarms."""
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    plant.set_state(random_state(rng, 4))
    fast = cc.compile_controller(CONTROLLERS["slope-pd"](), plant)
    fast.reset(2e-3)
    m, d = plant.model, plant.data
    before = mujoco.MjData(m)
    before.qpos[:], before.qvel[:] = d.qpos, d.qvel
    with native.native_friction(d), fast.in_step(2e-3) as ud:
        ud[cc.TICK] = 7
        mujoco.mj_step(m, d)
        assert ud[cc.TICK] == -1 and ud[cc.CODE] == 0
        inside = fast.record.copy()
        ctrl = d.ctrl.copy()
        mujoco.mj_step(m, d)  # not armed: the torques stay, the record too
        np.testing.assert_array_equal(d.ctrl, ctrl)
        np.testing.assert_array_equal(fast.record, inside)
    assert not d.userdata.any()  # zeroed on exit
    other = Plant(params, m, before)
    fast2 = cc.compile_controller(CONTROLLERS["slope-pd"](), other)
    fast2.reset(2e-3)
    assert fast2(7 * 2e-3) == 0
    np.testing.assert_array_equal(fast2.record, inside)


def test_userdata_of_another_data_or_a_forged_slot_is_refused():
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    fast = cc.compile_controller(CONTROLLERS["slope-pd"](), plant)
    fast.reset(1e-3)
    other = mujoco.MjData(plant.model)
    with native.native_friction(plant.data), fast.in_step(1e-3) as ud:
        for slot in (ud[1], 12345.0, -3.0, 1e300, math.nan):   # the real slot, then forged ones
            other.userdata[:] = ud
            other.userdata[1] = slot
            other.userdata[cc.TICK] = 0
            mujoco.mj_step(plant.model, other)
            assert other.userdata[cc.TICK] == -1 and other.userdata[cc.CODE] == 6
            assert not other.ctrl.any()
    assert "no controller attached" in fast.explain(6)


def test_userdata_is_cleared_and_the_slot_freed_however_the_context_ends():
    params = SnakeParams()
    plant = Plant(params, build_model(params))
    fast = cc.compile_controller(CONTROLLERS["slope-pd"](), plant)
    for error in (KeyboardInterrupt, ValueError):
        with pytest.raises(error), fast.in_step(1e-3) as ud:
            ud[cc.TICK] = 3
            raise error
        assert not plant.data.userdata.any() and fast._slot is None


def test_a_model_without_the_userdata_cannot_run_in_step():
    params = SnakeParams()
    plant = Plant(params, _explicit_model(params))
    fast = cc.compile_controller(CONTROLLERS["slope-pd"](), plant)
    assert not fast.runs_in_step
    with pytest.raises(ValueError, match="userdata"), fast.in_step(1e-3):
        pass


def test_runs_in_threads_at_once_equal_runs_one_after_the_other():
    """The callback is process-global; each run arms its own data and slot, so concurrent runs do not
    mix (a mixed controller too: its Python part takes the GIL)."""
    params = [SnakeParams(), SnakeParams(c_n=30.0), SnakeParams(n_links=6)]
    starts = [SnakeState.straight(p.n_links, cm=(3.0, 2.0 - i)) for i, p in enumerate(params)]
    makers = [CONTROLLERS["slope-pd"], CONTROLLERS["py-heading"], CONTROLLERS["sine-pd"]]

    def run(i):
        return simulate(params[i], makers[i](), 1.0, starts[i], sample_every=10)

    alone = [run(i) for i in range(3)]
    together = [None] * 3
    threads = [threading.Thread(target=lambda i=i: together.__setitem__(i, run(i))) for i in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for a, b in zip(alone, together):
        assert b.completed and b.controller_backend == a.controller_backend != "python"
        np.testing.assert_array_equal(a.table, b.table)


@pytest.mark.parametrize("integrator", ["euler", "implicit", "implicitfast"])
def test_every_integrator_takes_the_controller_inside_its_step(integrator):
    """One forward pass per step (Euler, implicit) or four (RK4): the first is the one at t_k."""
    initial = SnakeState.straight(4, cm=(3.0, 2.0))
    runs = [simulate(SnakeParams(), CONTROLLERS["slope-pd"](), 1.0, initial, integrator=integrator,
                     controller_backend=be, sample_every=10) for be in ("native", "python")]
    assert runs[0].controller_backend == "native" and runs[0].completed and runs[1].completed
    assert np.abs(runs[0].cm - runs[1].cm).max() < 1e-9
    assert np.abs(runs[0].torques - runs[1].torques).max() < 1e-9 * np.abs(runs[1].torques).max()


def test_a_nominal_friction_model_is_used_by_the_pfl_in_both_forms():
    """A controller whose robot model has other friction than the plant computes its PFL with its own
    friction, in C as in Python; and that changes the torques."""
    plant_params = SnakeParams(c_n=20.0)
    nominal = SnakeParams(c_n=16.0, mu_n=0.05)
    initial = SnakeState.straight(4, cm=(3.0, 2.0))
    runs = {be: simulate(plant_params, PathFollowingController(Slope(), robot=nominal), 2.0, initial,
                         controller_backend=be, sample_every=10) for be in ("native", "python")}
    assert np.abs(runs["native"].table - runs["python"].table).max() < 1e-9
    exact = simulate(plant_params, PathFollowingController(Slope()), 2.0, initial, sample_every=10)
    assert np.abs(exact.torques - runs["native"].torques).max() > 1e-3
