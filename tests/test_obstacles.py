"""Obstacles in the scenario and the model (issue 17, point 1): layouts, their checks, the MjSpec, the
TOML/CLI keys, and that a run without obstacles is exactly today's."""

import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from snake_mj import SnakeParams, SnakeState, Simulation, limits
from snake_mj.controllers.gait import Serpenoid
from snake_mj.controllers.path_following import GaitController
from snake_mj.model import build_spec, obstacle_name
from snake_mj.obstacles import (Channel, Contact, Lattice, Obstacles, Peg, RandomField, Wall, capsules_overlap,
                                segment_distance)
from snake_mj.params import ParameterError
from snake_mj.scenario import Scenario

P10 = SnakeParams(n_links=10, link_half_length=0.07, link_inertia=0.1 * 0.14 ** 2 / 12, c_t=1.0, c_n=1.0)


# -- layouts -------------------------------------------------------------------------------------------
def test_square_lattice_nodes_are_the_grid_inside_the_area():
    lat = Lattice("square", 0.5, 0.05, area=(0.0, 0.0, 2.0, 1.0))
    c = lat.centres()
    xs, ys = np.meshgrid(np.arange(5) * 0.5, np.arange(3) * 0.5)
    assert sorted(map(tuple, np.round(c, 12))) == sorted(zip(xs.ravel(), ys.ravel()))


def test_hex_lattice_rows_and_shift():
    s = 0.3
    c = Lattice("hex", s, 0.05, area=(0.0, 0.0, 3.0, 3.0)).centres()
    rows = np.unique(np.round(c[:, 1], 9))
    assert np.allclose(np.diff(rows), s * math.sqrt(3) / 2)
    first = c[np.isclose(c[:, 1], rows[0]), 0]
    second = c[np.isclose(c[:, 1], rows[1]), 0]
    assert np.isclose(first.min(), 0.0) and np.isclose(second.min(), s / 2)
    # nearest neighbours all at the spacing
    d = np.linalg.norm(c[:, None] - c[None], axis=-1) + np.eye(len(c)) * 9
    assert np.allclose(d.min(axis=1), s)


def test_lattice_offset_shifts_the_nodes():
    a = Lattice("square", 0.5, 0.05, area=(0.0, 0.0, 3.0, 3.0)).centres()
    b = Lattice("square", 0.5, 0.05, area=(0.0, 0.0, 3.0, 3.0), offset=(0.1, 0.2)).centres()
    assert np.all(b >= [0.0, 0.0]) and np.all(b <= 3.0)
    assert np.allclose(np.sort((b - [0.1, 0.2])[:, 0] % 0.5), 0.0)
    assert len(a) == 49 and len(b) == 36


def test_random_field_density_gap_area_and_seed():
    f = RandomField(density=20.0, radius=0.03, seed=3, min_gap=0.05, area=(-1.0, -2.0, 2.0, 1.0))
    c = f.centres()
    assert len(c) == round(20.0 * 9.0)
    assert np.all(c >= [-1.0, -2.0]) and np.all(c <= [2.0, 1.0])
    d = np.linalg.norm(c[:, None] - c[None], axis=-1) + np.eye(len(c)) * 9
    assert d.min() >= 2 * 0.03 + 0.05
    assert np.array_equal(c, RandomField(20.0, 0.03, 3, 0.05, (-1.0, -2.0, 2.0, 1.0)).centres())
    assert not np.array_equal(c, RandomField(20.0, 0.03, 4, 0.05, (-1.0, -2.0, 2.0, 1.0)).centres())


def test_random_field_too_dense_for_its_gap_is_refused():
    with pytest.raises(ParameterError, match="obstacles.random.density"):
        Obstacles(random=[RandomField(density=400.0, radius=0.03, min_gap=0.05, area=(0, 0, 1, 1))])


def test_channel_walls_are_width_apart_between_inner_faces():
    ch = Channel(0.0, 0.0, 3.0, 4.0, width=0.4, thickness=0.1)
    left, right = ch.walls()
    gap = segment_distance([left.x0, left.y0], [left.x1, left.y1], [right.x0, right.y0], [right.x1, right.y1])
    assert np.isclose(gap - left.thickness, 0.4)
    # the left wall lies to the left of the direction (0, 0) -> (3, 4)
    assert 3.0 * left.y0 - 4.0 * left.x0 > 0 > 3.0 * right.y0 - 4.0 * right.x0


def test_ids_follow_the_documented_order():
    ob = Obstacles(pegs=[[9, 9, 0.1]], lattices=[Lattice("square", 1.0, 0.1, (0, 20, 1, 20.5))],
                   random=[RandomField(4.0, 0.05, 1, 0.0, (30, 30, 31, 31))], walls=[[0, -5, 1, -5, 0.2]],
                   channels=[[0, -9, 1, -9, 1.0, 0.2]])
    caps = ob.capsules
    assert len(ob) == 1 + 2 + 4 + 1 + 2 and ob.n_pegs == 7
    assert tuple(caps[0]) == (9, 9, 9, 9, 0.1)
    assert np.allclose(caps[1:3, 1], 20.0) and np.all(caps[3:7, 0] >= 30)
    assert tuple(caps[7]) == (0, -5, 1, -5, 0.1)
    assert np.allclose(caps[8:10, 1], [-9 + 0.6, -9 - 0.6])


@pytest.mark.parametrize("values, field", [
    ({"pegs": [[0, 0, float("nan")]]}, "obstacles.pegs.radius"),
    ({"pegs": [[float("inf"), 0, 0.1]]}, "obstacles.pegs.x"),
    ({"pegs": [[0, 0, -0.1]]}, "obstacles.pegs.radius"),
    ({"pegs": [[0, 0]]}, "obstacles.pegs"),
    ({"pegs": "x"}, "obstacles.pegs"),
    ({"walls": [[0, 0, 0, 0, 0.1]]}, "obstacles.walls"),
    ({"walls": [[0, 0, 1, 0, 0.0]]}, "obstacles.walls.thickness"),
    ({"lattices": {"kind": "triangle"}}, "obstacles.lattices.kind"),
    ({"lattices": {"spacing": 0.1, "radius": 0.05}}, "obstacles.lattices.radius"),
    ({"lattices": {"area": [0, 0, -1, 1]}}, "obstacles.lattices.area"),
    ({"lattices": {"spacing": 0.1, "colour": 1}}, "obstacles.lattices.colour"),
    ({"random": {"seed": -1}}, "obstacles.random.seed"),
    ({"contact": {"mu": -0.1}}, "obstacles.contact.mu"),
    ({"contact": {"condim": 2}}, "obstacles.contact.condim"),
    ({"contact": {"solref": [0.0, 1.0]}}, "obstacles.contact.solref"),
    ({"contact": {"solimp": [0.9, 0.95, 0.001]}}, "obstacles.contact.solimp"),
    ({"contact": {"margin": float("nan")}}, "obstacles.contact.margin"),
    ({"self_collision": 1}, "obstacles.self_collision"),
    ({"pillars": []}, "obstacles.pillars"),
])
def test_bad_layouts_name_the_field(values, field):
    with pytest.raises(ParameterError) as exc:
        Obstacles.from_dict(values)
    assert exc.value.name == field


def test_too_many_obstacles_are_refused_before_placing_any(monkeypatch):
    monkeypatch.setattr(limits, "OBSTACLES_MAX", 100)
    with pytest.raises(ParameterError, match="at most 100 obstacles"):
        Obstacles(lattices=[Lattice("square", 0.1, 0.01, (0, 0, 1, 1))])
    with pytest.raises(ParameterError, match="OBSTACLES_MAX"):
        Obstacles(random=[RandomField(1e9, 0.01, 0, 0.0, (0, 0, 1, 1))])   # not drawn: counted first
    assert len(Obstacles(lattices=[Lattice("square", 0.2, 0.01, (0, 0, 1, 1))])) == 36


def test_overlap_with_the_start_is_found_by_plane_geometry():
    st = SnakeState.straight(4, cm=(0.0, 0.0))          # links along x from -0.56 to 0.56, radius 0.02
    p = SnakeParams()
    assert capsules_overlap(p, st, Obstacles(pegs=[[0.0, 0.05, 0.02]])) == []          # 1 cm clear
    hits = capsules_overlap(p, st, Obstacles(pegs=[[0.0, 0.03, 0.02]]))               # 1 cm deep
    assert [(i, k) for i, k, _ in hits] == [(2, 1), (3, 1)] and np.isclose(hits[0][2], 0.01)
    assert capsules_overlap(p, st, Obstacles(pegs=[[0.6, 0.0, 0.02]]))[0][:2] == (4, 1)  # past the head end
    assert capsules_overlap(p, st, Obstacles(walls=[[0.1, -1, 0.1, 1, 0.01]]))[0][1] == 1  # a wall across


# -- the model -----------------------------------------------------------------------------------------
def test_no_obstacles_leaves_the_model_exactly_as_today():
    for kwargs in ({}, {"friction_actuators": True}):
        xml = build_spec(**kwargs).to_xml()
        assert build_spec(obstacles=None, **kwargs).to_xml() == xml
        assert build_spec(obstacles=Obstacles(), **kwargs).to_xml() == xml
    assert "obstacles" not in Scenario().to_dict()


@pytest.mark.parametrize("friction, backend", [("auto", "auto"), ("stage", "python")])
def test_a_run_without_obstacles_is_bit_for_bit_the_same(friction, backend):
    """``Obstacles()`` is no obstacles at all. (Measured once against the merge base: the sha256 of the
    sample table of ``Scenario(duration=5).simulate()``, in main's columns, is the same on main and here,
    both backends; the contact columns are zero, ``tests/test_contacts.py``.)"""
    from snake_mj import simulate

    sc = Scenario(duration=0.5, friction=friction)
    runs = [simulate(sc.params(), sc.make_controller(), 0.5, sc.initial_state(), friction=friction,
                     controller_backend=backend, obstacles=ob) for ob in (None, Obstacles())]
    runs.append(sc.simulate(controller_backend=backend))
    for run in runs[1:]:
        assert np.array_equal(runs[0].cm, run.cm) and np.array_equal(runs[0].torques, run.torques)


def test_obstacle_geoms_and_contact_filtering():
    ob = Obstacles(pegs=[[1.0, 1.0, 0.05]], walls=[[0, -1, 2, -1, 0.1]], contact=Contact(mu=0.3, margin=0.001))
    m = build_spec(P10, obstacles=ob).compile()
    assert not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    peg, wall = m.geom(obstacle_name(1)), m.geom(obstacle_name(2))
    assert peg.bodyid[0] == 0 and wall.bodyid[0] == 0
    assert peg.size[0] == 0.05 and wall.size[0] == 0.05
    for g in (peg, wall):
        assert (g.contype[0], g.conaffinity[0], g.condim[0]) == (0, 1, 3)
        assert g.friction[0] == 0.3 and g.margin[0] == 0.001
    for i in range(1, 11):
        link = m.geom(f"capsule_{i}")
        assert (link.contype[0], link.conaffinity[0], link.friction[0]) == (1, 0, 0.3)
    frictionless = build_spec(P10, obstacles=Obstacles(pegs=[[1, 1, 0.05]])).compile()
    assert frictionless.geom(obstacle_name(1)).condim[0] == 1 and frictionless.geom("capsule_1").condim[0] == 1


def _folded(n):
    """A body whose tail folds back across its front half."""
    q = np.zeros(n - 1)
    q[n // 2 - 1] = 3.0
    return SnakeState(cm=np.zeros(2), heading=0.0, joint_angles=q)


@pytest.mark.parametrize("self_collision, expect", [(False, 0), (True, 1)])
def test_links_collide_with_links_only_when_asked(self_collision, expect):
    from snake_mj.plant import Plant

    ob = Obstacles(pegs=[[5.0, 5.0, 0.05]], self_collision=self_collision)
    m = build_spec(P10, obstacles=ob).compile()
    plant = Plant(P10, m)
    plant.set_state(_folded(10))
    mujoco.mj_forward(m, plant.data)
    link_pairs = [(c.geom1, c.geom2) for c in plant.data.contact[:plant.data.ncon]]
    assert (len(link_pairs) > 0) == bool(expect)


def test_a_peg_stops_the_links():
    """A straight snake that holds its shape (a stiff joint servo), sliding sideways into a peg 3 cm away:
    its body never gets into the peg (the ends bend past it: the middle stops, the CM 1 cm short of where
    it slides without the peg, about 5 cm, m v / c)."""
    from snake_mj.obstacles import link_segments

    ob = Obstacles(pegs=[[0.0, 0.08, 0.03]])
    st = SnakeState(cm=np.zeros(2), heading=0.0, joint_angles=np.zeros(9), cm_velocity=np.array([0.0, 0.5]))
    ends = []
    for obstacles in (ob, None):
        sim = Simulation(P10, lambda t, s: -5.0 * s.joint_angles - 0.05 * s.joint_rates, initial=st,
                         obstacles=obstacles, friction="stage")
        least = np.inf
        for _ in range(30):
            sim.advance(0.01)
            rear, front = link_segments(P10, sim.state)
            least = min(least, segment_distance(rear, front, [0.0, 0.08], [0.0, 0.08]).min())
        ends.append((sim.state.cm[1], least))
    (with_peg, least), (free, _) = ends
    assert free > 0.045
    assert with_peg < free - 0.005 and 0.03 + 0.02 - 1e-3 < least < 0.03 + 0.02 + 1e-3


def test_sleeping_statics_change_no_bit():
    ob = Obstacles(lattices=[Lattice("hex", 0.25, 0.03, (-1.5, -1.5, 1.5, 1.5))])
    st = _clear_start(ob)
    runs = []
    for sleep in (True, False):
        o = Obstacles(lattices=ob.lattices, sleep=sleep)
        sim = Simulation(P10, GaitController(Serpenoid()), initial=st, obstacles=o)
        sim.advance(1.0)
        runs.append(sim.finish())
    assert np.array_equal(runs[0].cm, runs[1].cm) and np.array_equal(runs[0].torques, runs[1].torques)


def _clear_start(ob, seed=0):
    rng = np.random.default_rng(seed)
    while True:
        st = SnakeState(cm=rng.uniform(-0.3, 0.3, 2), heading=rng.uniform(-np.pi, np.pi), joint_angles=np.zeros(9))
        if not capsules_overlap(P10, st, ob):
            return st


def test_simulation_refuses_an_overlapping_start_before_any_step():
    ob = Obstacles(pegs=[[0.0, 0.0, 0.05]])
    with pytest.raises(ParameterError, match="link 5 overlaps obstacle 1"):
        Simulation(P10, lambda t, s: np.zeros(9), obstacles=ob)
    sim = Simulation(P10, lambda t, s: np.zeros(9), obstacles=ob, initial=SnakeState.straight(10, cm=(0, 1)))
    with pytest.raises(ParameterError, match="overlap"):
        sim.reset(SnakeState.straight(10))


def test_a_prebuilt_model_must_have_the_same_obstacles():
    ob = Obstacles(pegs=[[3.0, 0.0, 0.05]])
    m = build_spec(P10).compile()
    with pytest.raises(ParameterError, match="1 obstacles"):
        Simulation(P10, lambda t, s: np.zeros(9), obstacles=ob, model=m)
    m = build_spec(P10, obstacles=ob).compile()
    with pytest.raises(ParameterError, match="0 obstacles"):
        Simulation(P10, lambda t, s: np.zeros(9), model=m)
    Simulation(P10, lambda t, s: np.zeros(9), obstacles=ob, model=m)


# -- scenario, TOML, CLI ---------------------------------------------------------------------------------
def test_scenario_keys_round_trip_and_merge():
    sc = Scenario(obstacles={"pegs": [[0.0, 0.0, 0.1]], "contact": {"mu": 0.3}})
    assert sc.obstacles == Obstacles(pegs=[Peg(0.0, 0.0, 0.1)], contact=Contact(mu=0.3))
    assert Scenario.from_dict(sc.to_dict()).obstacles == sc.obstacles
    assert Scenario.from_dict(sc.flat()).obstacles == sc.obstacles
    later = sc.replace(**{"obstacles.contact.condim": 1, "obstacles.walls": [[0, 3, 1, 3, 0.1]]})
    assert later.obstacles.contact == Contact(mu=0.3, condim=1) and later.obstacles.walls == (Wall(0, 3, 1, 3, 0.1),)
    assert later.obstacles.pegs == sc.obstacles.pegs


def test_scenario_refuses_overlapping_start_naming_the_source():
    with pytest.raises(ParameterError, match="key obstacles"):
        Scenario.from_dict({"obstacles": {"pegs": [[-3.0, -2.0, 0.05]]}})   # the default start's CM
    with pytest.raises(ParameterError, match=r"obstacles.pegs.radius.*key obstacles"):
        Scenario.from_dict({"obstacles": {"pegs": [[0.0, 0.0, float("nan")]]}})


def test_toml_obstacles(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('duration = 1.0\n[obstacles]\npegs = [[0.0, 0.0, 0.1], [1.0, 0.5, 0.05]]\n'
                 '[[obstacles.lattices]]\nkind = "square"\nspacing = 0.5\nradius = 0.02\narea = [5, 5, 6, 6]\n'
                 '[obstacles.contact]\nmu = 0.2\n')
    sc = Scenario.from_toml(f)
    assert len(sc.obstacles) == 2 + 9 and sc.obstacles.contact.mu == 0.2


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "snake_mj.run", "--no-save", "--quiet", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_cli_obstacle_flags(tmp_path):
    import json
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    out = tmp_path / "s.json"
    r = _cli("--duration", "0.2", "--obstacles.pegs", "[[0, 0, 0.05]]", "--obstacles.contact.mu", "0.3",
             "--summary-json", str(out), cwd=root)
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["scenario"]["obstacles"] == {"pegs": [[0, 0, 0.05]], "contact": {"mu": 0.3}}
    r = _cli("--duration", "0.2", "--obstacles.pegs", "[[-3, -2, 0.05]]", cwd=root)
    assert r.returncode == 2 and "flag --obstacles.pegs" in r.stderr and "overlap" in r.stderr


def test_the_batch_refuses_obstacles_instead_of_ignoring_them():
    from snake_mj import native
    from snake_mj.batch import simulate_batch

    if not native.available():
        pytest.skip("the batch needs the native library")
    sc = Scenario(duration=0.1, obstacles={"pegs": [[5.0, 5.0, 0.1]]})
    with pytest.raises(ParameterError, match=r"scenarios\[1\].obstacles"):
        simulate_batch([Scenario(duration=0.1), sc])
