"""The joint law as a part (issue 17, point 3): kind "joint", the paper's ``pfl`` (29)+(21) and the
compliant ``pd``, their equations, their C kernels held to Python, and their selection."""

import json
import pathlib
import subprocess
import sys
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from snake_mj import SnakeParams, SnakeState, Plant, build_model, simulate
from snake_mj import ccontrol as cc
from snake_mj.controllers import (Circle, CompliantPD, GaitController, JointGains, PathFollowingController,
                                  PFLJointLaw, Serpenoid, Slope, registered)
from snake_mj.controllers.joint import JointContext, JointLaw
from snake_mj.controllers.parts import register
from snake_mj.params import ParameterError
from snake_mj.scenario import Scenario
from snake_mj.sim import Simulation
from tests.conftest import random_state
from tests.test_ccontrol import RECORDED, _field, _python_instant

pytestmark = pytest.mark.skipif(not __import__("snake_mj.native", fromlist=["x"]).available(),
                                reason="the native library is unavailable")


@register
@dataclass(frozen=True)
class PyServo(JointLaw):
    """A joint law without a C kernel."""

    name = "test-py-servo"

    def __call__(self, ctx):
        return 1.5 * (ctx.q_ref - ctx.q)


CONTROLLERS = {
    "slope-pfl": lambda: PathFollowingController(Slope(), joint_law=PFLJointLaw()),
    "slope-pd": lambda: PathFollowingController(Slope(), joint_law=CompliantPD(k_p=3.0, k_d=0.1)),
    "circle-pd-limited": lambda: PathFollowingController(Circle(radius=2.0), joint_law=CompliantPD(
        k_p=5.0, k_d=0.2, torque_limit=0.05)),
    "gait-pd": lambda: GaitController(Serpenoid(alpha=0.8), phi0=0.1, joint_law=CompliantPD(k_p=2.0, k_d=0.0)),
}


def _ctx(rng, nj, gains=JointGains(), pfl=None):
    return JointContext(t=0.3, q_ref=rng.normal(size=nj), q_ref_dot=rng.normal(size=nj),
                        q_ref_ddot=rng.normal(size=nj), q=rng.normal(size=nj), q_dot=rng.normal(size=nj),
                        joint_gains=gains, pfl=pfl)


def test_the_kind_and_its_stock_laws_are_registered():
    assert set(registered("joint")) >= {"pfl", "pd"}
    assert Scenario().joint == PFLJointLaw()
    assert PathFollowingController(Slope()).parts["joint"] == PFLJointLaw()


def test_pd_is_the_stated_servo(rng):
    """tau_i = k_p (q_ref_i - q_i) + k_d (q_ref'_i - q'_i), clipped to +-torque_limit; q_ref'' is not read."""
    ctx = _ctx(rng, 5)
    law = CompliantPD(k_p=2.5, k_d=0.3)
    for i in range(5):
        assert law(ctx)[i] == pytest.approx(2.5 * (ctx.q_ref[i] - ctx.q[i]) + 0.3 * (ctx.q_ref_dot[i] - ctx.q_dot[i]))
    limited = CompliantPD(k_p=2.5, k_d=0.3, torque_limit=0.4)(ctx)
    free = law(ctx)
    assert np.all(np.abs(limited) <= 0.4) and np.any(np.abs(free) > 0.4)
    inside = np.abs(free) < 0.4
    np.testing.assert_array_equal(limited[inside], free[inside])
    np.testing.assert_array_equal(limited[~inside], 0.4 * np.sign(free[~inside]))


@pytest.mark.parametrize("field, value", [("k_p", 0.0), ("k_d", -1.0), ("torque_limit", -0.1), ("k_p", float("nan"))])
def test_pd_refuses_bad_gains(field, value):
    with pytest.raises(ParameterError, match=f"joint.{field}"):
        CompliantPD(**{field: value})


def test_pfl_makes_the_joint_accelerations_vartheta(rng):
    """With the pfl law's torques applied, MuJoCo's joint accelerations are vartheta of eq. (29) (eq. 22a),
    and the joint error obeys q~'' + k_d q~' + k_p q~ = 0 (eq. 30)."""
    params = SnakeParams(n_links=5)
    plant = Plant(params, build_model(params, friction_actuators=True))
    plant.set_state(random_state(rng, 5))
    from snake_mj.controllers.pfl import pfl_terms

    gains = JointGains(300.0, 40.0)
    st = plant.state()
    ctx = _ctx(rng, 4, gains, pfl=lambda: pfl_terms(plant.dynamics()))
    ctx = JointContext(**{**ctx.__dict__, "q": st.joint_angles.copy(), "q_dot": st.joint_rates.copy()})
    tau = PFLJointLaw()(ctx)
    m, d = plant.model, plant.data
    d.ctrl[plant.idx.motors] = tau
    mujoco.mj_forward(m, d)
    qdd = d.qacc[plant.idx.joint_dof]
    err, err_dot = ctx.q_ref - ctx.q, ctx.q_ref_dot - ctx.q_dot
    np.testing.assert_allclose(ctx.q_ref_ddot - qdd + gains.k_d * err_dot + gains.k_p * err, 0.0, atol=1e-8)


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("n", [3, 6])
def test_one_instant_c_equals_python(rng, name, n):
    params = SnakeParams(n_links=n)
    for _ in range(3):
        plant = Plant(params, build_model(params))
        plant.set_state(random_state(rng, n))
        ctl, twin = CONTROLLERS[name](), CONTROLLERS[name]()
        ctl.reset(1e-3, params)
        fast = cc.compile_controller(twin, plant, strict=True)
        fast.reset(1e-3)
        t = float(rng.uniform(0, 50))
        assert fast(t) == 0
        want = _python_instant(ctl, plant, t)
        scale = max(1.0, np.abs(want["torques"]).max())
        np.testing.assert_allclose(plant.data.ctrl[plant.idx.motors], want["torques"], rtol=0, atol=1e-12 * scale)
        for key in RECORDED:
            size = np.abs(np.nan_to_num(np.asarray(want[key], float))).max(initial=1.0)
            np.testing.assert_allclose(_field(fast.record, n, key), want[key], rtol=0, atol=1e-12 * max(1.0, size),
                                       err_msg=key)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_closed_loop_c_equals_python(name):
    initial = SnakeState.straight(4, cm=(3.0, 2.0))
    runs = {be: simulate(SnakeParams(), CONTROLLERS[name](), 2.0, initial, controller_backend=be, sample_every=7)
            for be in ("native", "python")}
    fast, plain = runs["native"], runs["python"]
    assert fast.controller_backend == "native" and fast.completed and plain.completed
    for key in RECORDED:
        a, b = getattr(fast, key), getattr(plain, key)
        scale = max(1.0, np.nanmax(np.abs(b), initial=1.0))
        assert np.nanmax(np.abs(a - b), initial=0.0) < 1e-9 * scale, key


def test_a_joint_law_without_kernel_runs_the_whole_controller_in_python():
    ctl = GaitController(joint_law=PyServo())
    traj = simulate(SnakeParams(), ctl, 0.2, SnakeState.straight(4))
    assert traj.controller_backend == "python" and traj.completed
    with pytest.raises(ParameterError, match="joint law 'test-py-servo'"):
        simulate(SnakeParams(), GaitController(joint_law=PyServo()), 0.2, SnakeState.straight(4),
                 controller_backend="native")


def test_a_non_part_is_refused():
    with pytest.raises(TypeError, match="joint_law"):
        PathFollowingController(Slope(), joint_law=lambda ctx: 0)


def test_set_part_swaps_the_joint_law_between_advances():
    ctl = GaitController(Serpenoid())
    sim = Simulation(SnakeParams(), ctl)
    sim.advance(0.5)
    sim.set_part("joint", CompliantPD(k_p=1.0))
    assert sim.controller_backend == "native"
    sim.advance(0.5)
    ref = GaitController(Serpenoid())
    ref_sim = Simulation(SnakeParams(), ref, controller_backend="python")
    ref_sim.advance(0.5)
    ref_sim.set_part("joint", CompliantPD(k_p=1.0))
    ref_sim.advance(0.5)
    np.testing.assert_allclose(sim.trajectory.torques, ref_sim.trajectory.torques, atol=1e-9)


def test_scenario_toml_and_cli_select_the_joint_law(tmp_path):
    sc = Scenario(joint="pd", **{"joint.k_p": 4.0})
    assert sc.joint == CompliantPD(k_p=4.0) and sc.make_controller().joint_law == CompliantPD(k_p=4.0)
    assert sc.to_dict()["joint"] == {"law": "pd", "k_p": 4.0, "k_d": 0.05, "torque_limit": 0.0}
    assert Scenario.from_dict(sc.to_dict()).joint == sc.joint
    f = tmp_path / "s.toml"
    f.write_text('[joint]\nlaw = "pd"\ntorque_limit = 0.2\n')
    assert Scenario.from_toml(f).joint == CompliantPD(torque_limit=0.2)
    with pytest.raises(ParameterError, match="joint"):
        Scenario(joint="stiff")
    root = pathlib.Path(__file__).resolve().parents[1]
    out = tmp_path / "s.json"
    r = subprocess.run([sys.executable, "-m", "snake_mj.run", "--no-save", "--quiet", "--duration", "0.5",
                        "--joint-law", "pd", "--joint.k_d", "0.2", "--summary-json", str(out)],
                       capture_output=True, text=True, cwd=root, timeout=300)
    assert r.returncode == 0, r.stderr
    summary = json.loads(out.read_text())
    assert summary["scenario"]["joint"] == {"law": "pd", "k_p": 2.0, "k_d": 0.2, "torque_limit": 0.0}
    assert summary["controller_backend"] == "native"


def test_directional_compliance_equations(rng):
    """k_i = k_p (1 + a tanh(((F_i + F_{i+1}) . e(theta_bar)) / F_0)); tau_i = k_i (q_ref - q) + k_d (q_ref' - q');
    without contacts it is the pd servo."""
    from snake_mj.contacts import Contacts
    from snake_mj.controllers import DirectionalCompliance

    n = 5
    law = DirectionalCompliance(k_p=2.0, k_d=0.1, gain=0.5, force_scale=2.0)
    heading = 0.7
    force = np.zeros((n, 2))
    force[1] = 3.0 * np.array([np.cos(heading), np.sin(heading)])       # link 2 pushed forward, 3 N
    force[3] = -1.0 * np.array([np.cos(heading), np.sin(heading)])      # link 4 held back, 1 N
    force[3] += 5.0 * np.array([-np.sin(heading), np.cos(heading)])     # and pushed sideways: not counted
    contacts = Contacts(count=2, normal=np.zeros(n), tangential=np.zeros(n), force=force, point=np.zeros((n, 2)),
                        obstacle=np.zeros(n, int))
    ctx = _ctx(rng, n - 1)
    ctx = JointContext(**{**ctx.__dict__, "contacts": contacts, "heading": heading})
    along = [0.0, 3.0, 0.0, -1.0, 0.0]
    for i in range(n - 1):
        k = 2.0 * (1 + 0.5 * np.tanh((along[i] + along[i + 1]) / 2.0))
        want = k * (ctx.q_ref[i] - ctx.q[i]) + 0.1 * (ctx.q_ref_dot[i] - ctx.q_dot[i])
        assert law(ctx)[i] == pytest.approx(want, rel=1e-12)
    k = law.stiffness(ctx)
    assert k[0] > 2.0 and k[1] > 2.0 and k[2] < 2.0 and k[3] < 2.0
    bare = JointContext(**{**ctx.__dict__, "contacts": None})
    np.testing.assert_array_equal(law(bare), CompliantPD(k_p=2.0, k_d=0.1)(bare))
    with pytest.raises(ParameterError, match="joint.gain"):
        DirectionalCompliance(gain=1.0)


@pytest.mark.slow
def test_directional_compliance_sees_the_run_contacts():
    """In a run among pegs the law gets the loop's contacts (the Python backend) and its stiffness moves."""
    from snake_mj.controllers import DirectionalCompliance
    from snake_mj.obstacles import Lattice, Obstacles

    seen = []

    @dataclass(frozen=True)
    class Spy(DirectionalCompliance):
        def __call__(self, ctx):
            seen.append(self.stiffness(ctx))
            return super().__call__(ctx)

    params = SnakeParams(n_links=10, link_half_length=0.07, link_inertia=0.1 * 0.14 ** 2 / 12, c_t=1.0, c_n=10.0)
    ob = Obstacles(lattices=[Lattice("hex", 0.25, 0.03, (-2.0, -2.0, 2.0, 2.0))])
    from tests.test_contacts import clear_start

    traj = simulate(params, GaitController(Serpenoid(), joint_law=Spy()), 1.0, clear_start(ob), obstacles=ob)
    assert traj.controller_backend == "python" and traj.contact_count.max() > 0
    k = np.array(seen)
    assert k.min() < 2.0 < k.max()
