"""Contacts as signals (issue 17, point 2): the contact columns of the sample table, what a controller
sees, the summary's contact statistics and the recording's obstacles and arrows."""

import mujoco
import numpy as np
import pytest

from snake_mj import SnakeParams, SnakeState, Simulation, signals
from snake_mj.contacts import Contacts, contact_block
from snake_mj.controllers.gait import Serpenoid
from snake_mj.controllers.path_following import GaitController
from snake_mj.metrics import contact_metrics
from snake_mj.obstacles import Contact, Lattice, Obstacles, capsules_overlap
from snake_mj.scenario import Scenario

P10 = SnakeParams(n_links=10, link_half_length=0.07, link_inertia=0.1 * 0.14 ** 2 / 12, c_t=1.0, c_n=10.0)
HEX = Lattice("hex", 0.25, 0.03, (-2.0, -2.0, 2.0, 2.0))


def clear_start(obstacles, seed=2):
    rng = np.random.default_rng(seed)
    while True:
        st = SnakeState(cm=rng.uniform(-0.3, 0.3, 2), heading=rng.uniform(-np.pi, np.pi), joint_angles=np.zeros(9))
        if not capsules_overlap(P10, st, obstacles):
            return st


def test_contact_signals_are_declared_at_the_end_of_the_record():
    names = signals.SIGNALS.names
    assert names[-len(signals.CONTACT_SIGNALS):] == signals.CONTACT_SIGNALS
    assert contact_block(10) == (signals.SIGNALS.size(10) - 71, signals.SIGNALS.size(10))


@pytest.mark.parametrize("backend", ["auto", "python"])
def test_without_obstacles_every_contact_column_is_zero(backend):
    traj = Scenario(duration=0.5).simulate(controller_backend=backend)
    lo, hi = contact_block(4)
    assert np.array_equal(traj.table[:, lo:hi], np.zeros((len(traj), hi - lo)))


class Spy(GaitController):
    """Keeps the contacts it was shown at each instant."""

    def __call__(self, t, obs):
        self.seen.append((t, obs.contacts))
        return super().__call__(t, obs)


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_contact_columns_from_mujoco_and_what_the_controller_sees(mu):
    """Each row's contact columns are recomputed here from MuJoCo's contacts after the step that ended at
    that instant (sum of normal forces, |friction|, world force on the link, obstacle of the strongest
    contact); the controller sees exactly the row's contacts (none at t = 0); frictionless contacts have
    no tangential part and a force of the size of the normal one."""
    ob = Obstacles(lattices=[HEX], contact=Contact(mu=mu))
    ctl = Spy(Serpenoid())
    ctl.seen = []
    sim = Simulation(P10, ctl, obstacles=ob, initial=clear_start(ob), controller_backend="python")
    m, d = sim.plant.model, sim.plant.data
    link = {int(b): i for i, b in enumerate(sim.plant.idx.bodies)}
    expected = []
    for _ in range(800):
        sim.advance(1e-3)
        normal, tang, force, ids = np.zeros(10), np.zeros(10), np.zeros((10, 2)), np.zeros(10)
        best = np.full(10, -1.0)
        for i in range(d.ncon):
            c = d.contact[i]
            f = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, f)
            world = c.frame.reshape(3, 3).T @ f[:3]
            for g, other, sign in ((c.geom2, c.geom1, 1.0), (c.geom1, c.geom2, -1.0)):
                b = int(m.geom_bodyid[g])
                if b in link:
                    li = link[b]
                    normal[li] += f[0]
                    tang[li] += np.hypot(f[1], f[2])
                    force[li] += sign * world[:2]
                    if f[0] > best[li]:
                        best[li] = f[0]
                        ids[li] = int(m.geom(other).name.split("_")[1])
        expected.append((d.ncon, normal, tang, force, ids))
    traj = sim.finish()
    assert len(traj) == 801
    assert np.all(traj.contact_count[0] == 0) and np.all(traj.contact_normal[0] == 0)
    touched = 0
    for k, (ncon, normal, tang, force, ids) in enumerate(expected, start=1):
        assert traj.contact_count[k] == ncon
        np.testing.assert_allclose(traj.contact_normal[k], normal, atol=1e-12)
        np.testing.assert_allclose(traj.contact_tangential[k], tang, atol=1e-12)
        np.testing.assert_allclose(np.column_stack([traj.contact_force_x[k], traj.contact_force_y[k]]), force,
                                   atol=1e-12)
        np.testing.assert_array_equal(traj.contact_obstacle[k], ids)
        touched += ncon > 0
    assert touched > 100
    if mu == 0.0:
        assert np.all(traj.contact_tangential == 0.0)
        single = traj.contact_normal > 0
        magnitude = np.hypot(traj.contact_force_x, traj.contact_force_y)
        # a link with one contact: |force| = normal force
        one = single & (traj.contact_count[:, None] == 1)
        np.testing.assert_allclose(magnitude[one], traj.contact_normal[one], rtol=1e-12)
    else:
        assert traj.contact_tangential.max() > 0.0
    # what the controller saw at t_k is the row of t_k
    lo, hi = contact_block(10)
    for k, (t, contacts) in enumerate(ctl.seen[:len(traj)]):
        want = Contacts.from_block(traj.table[k, lo:hi], 10)
        assert contacts.count == want.count and np.array_equal(contacts.normal, want.normal)
        assert np.array_equal(contacts.obstacle, want.obstacle) and np.array_equal(contacts.point, want.point)


def test_contact_points_lie_on_the_obstacle_they_name():
    ob = Obstacles(lattices=[HEX])
    sim = Simulation(P10, GaitController(Serpenoid()), obstacles=ob, initial=clear_start(ob))
    traj = sim.advance(2.0)
    caps = ob.capsules
    k, i = np.nonzero(traj.contact_obstacle > 0)
    assert len(k) > 50
    ids = traj.contact_obstacle[k, i].astype(int)
    points = np.column_stack([traj.contact_point_x[k, i], traj.contact_point_y[k, i]])
    dist = np.linalg.norm(points - caps[ids - 1, :2], axis=1)
    # MuJoCo's contact point is midway between the two surfaces: within the link radius of the peg's
    assert np.all(dist < HEX.radius + P10.link_radius) and np.all(dist > HEX.radius - 2e-3)


def test_native_and_python_loops_record_the_same_contacts():
    from snake_mj import native

    if not native.available():
        pytest.skip("needs the native library (the C loop's contacts)")
    ob = Obstacles(lattices=[HEX], contact=Contact(mu=0.3))
    st = clear_start(ob)
    runs = [Simulation(P10, GaitController(Serpenoid()), obstacles=ob, initial=st, controller_backend=be)
            .advance(2.0) for be in ("auto", "python")]
    assert runs[0].controller_backend == "native"
    lo, hi = contact_block(10)
    a, b = runs[0].table[:, lo:hi], runs[1].table[:, lo:hi]
    assert np.abs(a).max() > 0
    np.testing.assert_allclose(a, b, atol=1e-8 * np.abs(b).max())


def test_contact_metrics():
    ob = Obstacles(lattices=[HEX])
    traj = Simulation(P10, GaitController(Serpenoid()), obstacles=ob, initial=clear_start(ob)).advance(2.0)
    m = contact_metrics(traj)
    touching = traj.contact_count > 0
    assert m["contact_fraction"] == pytest.approx(touching.mean())
    assert m["max_contacts"] == traj.contact_count.max()
    assert m["touched_obstacles"] == len(set(traj.contact_obstacle[traj.contact_obstacle > 0].astype(int)))
    assert m["mean_contact_force"] == pytest.approx(traj.contact_normal.sum(axis=1)[touching].mean())
    assert m["max_contact_force"] == traj.contact_normal.max() > 0
    free = contact_metrics(Scenario(duration=0.2).simulate())
    assert free == {"contact_fraction": 0.0, "max_contacts": 0, "touched_obstacles": 0,
                    "mean_contact_force": 0.0, "max_contact_force": 0.0}


def test_the_recording_has_the_obstacles_and_the_contact_arrows(tmp_path):
    from snake_mj.recording import Recorder
    from snake_mj.recording.contract import CONTACTS, OBSTACLES
    import rerun as rr

    sc = Scenario.from_toml(__import__("pathlib").Path(__file__).resolve().parents[1]
                            / "examples" / "obstacles" / "hex_field.toml").replace(duration=3.0)
    path = tmp_path / "o.rrd"
    with Recorder.for_scenario(sc, save=path, geometry_every=10) as rec:
        traj = sc.simulate(recorder=rec, sample_every=10)
    assert traj.contact_count.max() > 0
    reader = rr.chunk.RrdReader(str(path))
    static = reader.stream().filter(content=f"/{OBSTACLES}", is_static=True).to_chunks()
    assert static, "no obstacles in the recording"
    batch = static[0].to_record_batch()
    lengths = [c for c in batch.schema.names if "lengths" in c.lower()]
    assert lengths and len(batch.column(lengths[0])[0]) == len(sc.obstacles)
    arrows = reader.stream().filter(content=f"/{CONTACTS}", is_static=False).to_chunks()
    total = sum(len([v for v in row if v is not None]) for ch in arrows
                for name in ch.to_record_batch().schema.names if "vectors" in name.lower()
                for row in ch.to_record_batch().column(name).to_pylist() if row)
    assert total > 0
