"""Physics checks of locomotion among obstacles (issue 17, point 5), independent of the implementation.

Each check recomputes what it asserts from MuJoCo's raw state with its own formulas: the ground friction
from eq. (13) at the link CMs, the contact forces from ``mj_contactForce`` in world axes, the links'
accelerations from ``mj_objectAcceleration``; nothing is read from the snake_mj code it checks."""

import mujoco
import numpy as np
import pytest

from snake_mj import SnakeParams, SnakeState, Simulation
from snake_mj.controllers.gait import Serpenoid
from snake_mj.controllers.path_following import GaitController
from snake_mj.obstacles import Contact, Lattice, Obstacles, capsules_overlap

P10 = SnakeParams(n_links=10, link_half_length=0.07, link_inertia=0.1 * 0.14 ** 2 / 12, c_t=1.0, c_n=10.0)
HEX = Lattice("hex", 0.25, 0.03, (-2.0, -2.0, 2.0, 2.0))


def clear_start(params, obstacles, seed):
    rng = np.random.default_rng(seed)
    while True:
        st = SnakeState(cm=rng.uniform(-0.3, 0.3, 2), heading=rng.uniform(-np.pi, np.pi),
                        joint_angles=np.zeros(params.n_links - 1))
        if not capsules_overlap(params, st, obstacles):
            return st


def external(sim):
    """At the simulation's current state, on a scratch copy: (sum of m_i a_i, ground friction of eq. 13,
    contact forces on the links, contacts, MuJoCo data)."""
    m, src, params = sim.plant.model, sim.plant.data, sim.params
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.ctrl[:] = src.qpos, src.qvel, src.ctrl
    mujoco.mj_fwdPosition(m, d)
    mujoco.mj_fwdVelocity(m, d)
    res = np.zeros(6)
    friction = np.zeros(2)
    for b in sim.plant.idx.bodies:
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, res, 0)
        v = res[3:5]
        t = d.xmat[b].reshape(3, 3)[:2, 0]           # the link's axis
        n = np.array([-t[1], t[0]])
        f = -params.c_t * (v @ t) * t - params.c_n * (v @ n) * n  # eq. (13), world axes
        d.xfrc_applied[b, :2] = f
        friction += f
    mujoco.mj_forward(m, d)
    mujoco.mj_rnePostConstraint(m, d)
    ma = np.zeros(2)
    for b in sim.plant.idx.bodies:
        mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, b, res, 0)
        ma += m.body_mass[b] * res[3:5]
    contact = np.zeros(2)
    for i in range(d.ncon):
        c = d.contact[i]
        fc = np.zeros(6)
        mujoco.mj_contactForce(m, d, i, fc)
        world = c.frame.reshape(3, 3).T @ fc[:3]     # the force on geom2, in world axes
        contact += (world if m.geom_bodyid[c.geom2] != 0 else -world)[:2]
    return ma, friction, contact, d.ncon, d


@pytest.mark.parametrize("gait, phi0", [(Serpenoid(), 0.0), (Serpenoid(alpha=0.8, omega=3.0, delta=0.5), 0.2),
                                        (Serpenoid(alpha=0.3, omega=1.0, delta=1.2), -0.4)])
def test_isotropic_ground_without_obstacles_the_cm_stays(gait, phi0):
    """c_t = c_n: sum f_i = -c N p' (eqs. 13, 5), so N m p'' = -c N p' and p' = 0 stays 0: the CM cannot
    move under any joint motion."""
    params = P10.replace(c_n=P10.c_t)
    st = SnakeState(cm=np.array([0.3, -0.2]), heading=0.7, joint_angles=np.zeros(9))
    sim = Simulation(params, GaitController(gait, phi0=phi0), initial=st)
    traj = sim.advance(10.0)
    assert np.abs(traj.joint_angles).max() > 0.1            # it did undulate
    assert np.linalg.norm(traj.cm - st.cm, axis=1).max() <= 1e-9


def _run_with_contacts(mu, seconds=3.0, every=10, seed=2):
    ob = Obstacles(lattices=[HEX], contact=Contact(mu=mu))
    sim = Simulation(P10, GaitController(Serpenoid()), obstacles=ob, initial=clear_start(P10, ob, seed))
    for k in range(int(seconds * 1000)):
        sim.advance(1e-3)
        if k % every == 0:
            yield sim


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_momentum_balance_with_contacts(mu):
    """N m a_CM = sum of the external forces (ground friction, eq. 13, and the obstacles' contact forces)
    at every sampled instant of a run with contacts (the issue asks 1e-3 relative; it closes to ~1e-12)."""
    touched, worst = 0, 0.0
    for sim in _run_with_contacts(mu):
        ma, friction, contact, ncon, _ = external(sim)
        if ncon:
            touched += 1
            worst = max(worst, np.linalg.norm(ma - friction - contact) / np.linalg.norm(contact))
    assert touched > 20
    assert worst < 1e-6


@pytest.mark.parametrize("mu, along_normal", [(0.0, True), (0.3, False)])
def test_frictionless_contact_forces_lie_along_the_normals(mu, along_normal):
    """The generalized constraint force MuJoCo applied equals J^T (f_n n) summed over the contacts (the
    normal component only, n the contact normal), for frictionless pegs; with mu = 0.3 it does not (a
    tangential part is there), which shows the check can fail."""
    worst, seen = 0.0, 0
    for sim in _run_with_contacts(mu, seconds=2.0):
        _, _, _, ncon, d = external(sim)
        if not ncon:
            continue
        m = sim.plant.model
        rebuilt = np.zeros(m.nv)
        for i in range(ncon):
            c = d.contact[i]
            fc = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, fc)
            normal = c.frame[:3]
            for geom, sign in ((c.geom2, 1.0), (c.geom1, -1.0)):
                body = m.geom_bodyid[geom]
                if body == 0:
                    continue
                jacp = np.zeros((3, m.nv))
                mujoco.mj_jac(m, d, jacp, None, c.pos, body)
                rebuilt += sign * jacp.T @ (fc[0] * normal)
        seen += 1
        worst = max(worst, np.linalg.norm(d.qfrc_constraint - rebuilt) / np.linalg.norm(d.qfrc_constraint))
    assert seen > 10
    if along_normal:
        assert worst < 1e-9
    else:
        assert worst > 1e-3


def test_penetration_stays_below_a_millimetre():
    """At the default contact parameters (solref 0.005 s, 1; solimp MuJoCo's) and every control instant
    of a run that keeps touching the pegs, no link is more than 1 mm inside a peg."""
    deepest, touched = 0.0, 0
    for sim in _run_with_contacts(0.0, seconds=3.0, every=1):
        d = sim.plant.data
        if d.ncon:
            touched += 1
            deepest = min(deepest, min(d.contact[i].dist for i in range(d.ncon)))
    assert touched > 200
    assert -1e-3 <= deepest < 0.0


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_reordering_the_obstacles_changes_nothing(mu):
    """The same pegs listed in another order: the same run (to rounding; measured: bit for bit)."""
    centres = HEX.centres()
    pegs = np.column_stack([centres, np.full(len(centres), HEX.radius)])
    order = np.random.default_rng(5).permutation(len(pegs))
    runs = []
    for rows in (pegs, pegs[order]):
        ob = Obstacles(pegs=rows.tolist(), contact=Contact(mu=mu))
        sim = Simulation(P10, GaitController(Serpenoid()), obstacles=ob, initial=clear_start(P10, ob, 2))
        sim.advance(4.0)
        runs.append(sim.finish())
    a, b = runs
    assert np.linalg.norm(a.cm[-1] - a.cm[0]) > 0.05
    assert np.abs(a.cm - b.cm).max() <= 1e-9 and np.abs(a.joint_angles - b.joint_angles).max() <= 1e-9
