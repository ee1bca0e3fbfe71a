"""The stepping object (issue 16.2, 19.5): set_part in place, observe, reset at t0/phase, snapshot/restore,
one thread at a time."""

import math
import pickle
import threading
from dataclasses import dataclass

import numpy as np
import pytest

from snake_mj.controllers import (ConstantOffset, GaitController, HeadingLaw, Lookahead, Offset,
                                  PathFollowingController, SaturatedHeadingPD, Serpenoid, param)
from snake_mj.controllers.paths import Circle, Slope
from snake_mj import ParameterError, Simulation, SnakeParams, SnakeState, native, simulate
from snake_mj.instant import Instant, Snapshot

BACKENDS = ["python"] + (["auto"] if native.available() else [])
needs_c = pytest.mark.skipif(not native.available(), reason="needs the native library for the C form")
START = SnakeState.straight(4, cm=(-3.0, -2.0), heading=0.3)


def _pd(**kw):
    return PathFollowingController(Slope(), SaturatedHeadingPD(**kw))


@dataclass(frozen=True)
class _Spying(HeadingLaw):
    """phi0 = -k theta~ (no C kernel: called back in Python); keeps every context it receives."""

    name = "spying_test"
    k: float = param(0.4, "rad/rad", gt=0.0)

    def __call__(self, ctx, mem=None):
        _SEEN.append(ctx)
        return Offset(-self.k * ctx.heading_error)


_SEEN: list = []


# -- set_part ---------------------------------------------------------------------------------------
@needs_c
def test_set_part_with_the_same_kernel_rewrites_the_configuration_in_place():
    sim = Simulation(SnakeParams(), _pd(), initial=START, sample_every=5)
    sim.advance(0.2)
    fast, config = sim._fast, sim._fast.config
    before = config.copy()
    sim.set_part("heading", SaturatedHeadingPD(k_p=1.5, phi0_max=0.4))
    assert sim._fast is fast and sim._fast.config is config        # no rebuild, the same buffer
    changed = np.flatnonzero(before != config)
    assert changed.size >= 2                                        # k_p and phi0_max were written
    sim.advance(0.3)
    in_place = sim.finish()

    # the same run where the C form is rebuilt at that instant (what set_part did before)
    ref = Simulation(SnakeParams(), _pd(), initial=START, sample_every=5)
    ref.advance(0.2)
    ref.controller.heading_law = SaturatedHeadingPD(k_p=1.5, phi0_max=0.4)
    ref._rebuild(ref._fast, "heading", False)
    assert ref._fast is not fast
    ref.advance(0.3)
    np.testing.assert_array_equal(in_place.table, ref.finish().table)
    assert np.all(in_place.phi0[in_place.t > 0.2 + 1e-9] >= -0.4 - 1e-12)


@needs_c
def test_set_part_of_another_kernel_rebuilds_and_a_constant_offset_takes_effect_at_once():
    sim = Simulation(SnakeParams(), _pd(), initial=START)
    sim.advance(0.1)
    fast = sim._fast
    sim.set_part("heading", ConstantOffset(phi0=0.25))
    assert sim._fast is not fast
    sim.set_part("heading", ConstantOffset(phi0=-0.1))   # the same kernel now: in place
    fast = sim._fast
    part = sim.advance(0.05)
    assert sim._fast is fast and np.all(part.phi0 == -0.1)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_part_of_the_wrong_kind_is_refused_before_anything_changes(backend):
    sim = Simulation(SnakeParams(), _pd(), initial=START, controller_backend=backend)
    twin = Simulation(SnakeParams(), _pd(), initial=START, controller_backend=backend)
    sim.advance(0.05)
    twin.advance(0.05)
    parts = dict(sim.controller.parts)
    fast = sim._fast
    for kind, wrong in (("heading", Circle()), ("path", SaturatedHeadingPD()), ("gait", 3.0),
                        ("guidance", Serpenoid())):
        with pytest.raises(TypeError, match=f"expected a {kind} part"):
            sim.set_part(kind, wrong)
    assert sim.controller.parts == parts and sim._fast is fast
    sim.advance(0.05)
    twin.advance(0.05)
    np.testing.assert_array_equal(sim.finish().table, twin.finish().table)


@needs_c
def test_a_part_the_native_backend_cannot_run_changes_nothing():
    sim = Simulation(SnakeParams(), _pd(), initial=START, controller_backend="native")
    old = sim.controller.heading_law
    with pytest.raises(ParameterError) as err:
        sim.set_part("heading", _Spying())
    assert err.value.name == "controller_backend" and sim.controller.heading_law is old
    assert sim.advance(0.02).completed


@needs_c
def test_a_part_in_python_is_replaced_in_place_in_the_mixed_stack():
    sim = Simulation(SnakeParams(), PathFollowingController(Slope(), _Spying(k=0.3)), initial=START)
    assert sim.controller_backend == "mixed"
    sim.advance(0.05)
    fast = sim._fast
    sim.set_part("heading", _Spying(k=0.8))
    assert sim._fast is fast
    _SEEN.clear()
    part = sim.advance(0.01)
    # phi0 = -0.8 theta~ from the new part
    np.testing.assert_allclose(part.phi0, -0.8 * part.heading_error, rtol=0, atol=1e-15)


# -- observe ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_observe_is_what_the_controller_sees_and_changes_nothing(backend):
    _SEEN.clear()
    ctrl = PathFollowingController(Slope(), _Spying(), guidance=Lookahead(distance=0.7))
    sim = Simulation(SnakeParams(), ctrl, initial=START, controller_backend=backend)
    plain = Simulation(SnakeParams(), PathFollowingController(Slope(), _Spying(), guidance=Lookahead(distance=0.7)),
                       initial=START, controller_backend=backend)
    for _ in range(4):
        plain.advance(0.05)
        now = sim.observe()
        _SEEN.clear()
        first = sim.advance(0.05)
        ctx = _SEEN[0]                                    # what the heading law received at this instant
        assert isinstance(now, Instant) and now.k == sim.k - 50 and now.fault == ""
        np.testing.assert_array_equal(now.row, first.table[0])
        for name in ("t", "control_period", "theta_d", "theta_d_dot", "theta_d_ddot", "heading", "heading_rate",
                     "heading_error", "cross_track", "gamma_closest"):
            got, want = getattr(now, name), getattr(ctx, name)
            assert got == want or (math.isnan(got) and math.isnan(want)), name
        for name in ("cm", "cm_velocity", "q", "q_dot"):
            np.testing.assert_array_equal(getattr(now, name), getattr(ctx, name))
        for a, b in zip(now.gait, ctx.gait):
            np.testing.assert_array_equal(a, b)
        assert now.signal("cross_track") == now.cross_track and now.gamma == first.gamma[0]
        with pytest.raises(ValueError):
            now.cm[0] = 1.0
    # observing changed nothing: the run equals one that never observed
    np.testing.assert_array_equal(sim.finish().table, plain.finish().table)


def test_observe_of_a_plain_callable_gives_the_state_only():
    sim = Simulation(SnakeParams(), lambda t, s: np.zeros(3), initial=START)
    now = sim.observe()
    np.testing.assert_array_equal(now.cm, START.cm)
    assert math.isnan(now.cross_track) and math.isnan(now.signal("torques")[0])
    assert set(now.as_dict()) >= {"t", "cross_track", "heading_error", "theta_d", "cm", "gait"}


# -- reset at a time or a phase ----------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_reset_at_a_start_time_starts_the_gait_there(backend):
    sim = Simulation(SnakeParams(), GaitController(phi0=0.1), controller_backend=backend)
    sim.reset(START, t0=0.75)
    assert sim.k == 750 and sim.t == pytest.approx(0.75) and sim.data.time == pytest.approx(0.75)
    traj = (sim.advance(0.02), sim.finish())[1]
    assert traj.t[0] == pytest.approx(0.75) and len(traj) == 21
    S = np.array([Serpenoid()(t, 3)[0] for t in traj.t])
    np.testing.assert_allclose(traj.q_ref - 0.1, S, atol=1e-14)


def test_reset_at_a_gait_phase():
    sim = Simulation(SnakeParams(), GaitController())
    omega, dt = Serpenoid().omega, sim.control_period
    for phase in (0.0, 1.0, math.pi, 2 * math.pi + 0.5):
        sim.reset(START, phase=phase)
        assert abs(((omega * sim.t - phase + math.pi) % (2 * math.pi)) - math.pi) <= omega * dt / 2 + 1e-12


@pytest.mark.parametrize("kwargs,name", [(dict(t0=0.0015), "t0"), (dict(t0=-1.0), "t0"), (dict(t0=math.inf), "t0"),
                                         (dict(t0=1.0, phase=0.3), "phase"), (dict(phase=math.nan), "phase")])
def test_bad_starts_are_refused_and_change_nothing(kwargs, name):
    sim = Simulation(SnakeParams(), GaitController(), initial=START)
    sim.advance(0.01)
    with pytest.raises(ParameterError) as err:
        sim.reset(START, **kwargs)
    assert err.value.name == name and sim.k == 10


def test_a_phase_needs_a_gait_with_a_frequency():
    sim = Simulation(SnakeParams(), lambda t, s: np.zeros(3))
    with pytest.raises(ParameterError) as err:
        sim.reset(phase=1.0)
    assert err.value.name == "phase"


# -- snapshot and restore -----------------------------------------------------------------------------
def _stateful(kind):
    from snake_mj.controllers import make_part

    if kind == "mixed":
        return PathFollowingController(Slope(), _Spying())
    if kind == "ilos+cascaded":
        return PathFollowingController(Slope(), make_part("heading", "cascaded"),
                                       guidance=make_part("guidance", "ilos"))
    return _pd(k_d=0.2)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("kind", ["pd", "ilos+cascaded", "mixed"])
def test_restore_continues_bit_for_bit(backend, kind):
    sim = Simulation(SnakeParams(), _stateful(kind), initial=START, controller_backend=backend, sample_every=7)
    sim.advance(0.3)
    snap = sim.snapshot()
    sim.set_part("heading", ConstantOffset(phi0=0.2)) if kind == "pd" else None   # undone by restore
    sim.advance(0.25)
    sim.restore(snap)            # back to t = 0.3: the run from there as it was first
    sim.advance(0.3)
    first = sim.finish()
    sim.restore(pickle.loads(pickle.dumps(snap)))
    sim.advance(0.3)
    again = sim.finish()
    np.testing.assert_array_equal(first.table, again.table)
    # a fresh simulation of the same setup continues the same way, and equals a run never interrupted
    other = Simulation(SnakeParams(), _stateful(kind), controller_backend=backend, sample_every=7)
    other.restore(snap)
    other.advance(0.3)
    np.testing.assert_array_equal(other.finish().table, first.table)
    whole = simulate(SnakeParams(), _stateful(kind), 0.6, START, controller_backend=backend, sample_every=7)
    np.testing.assert_array_equal(whole.table, first.table)
    assert isinstance(snap, Snapshot) and snap.k == 300


def test_a_snapshot_of_another_setup_is_refused():
    snap = Simulation(SnakeParams(), _pd(), timestep=1e-3).snapshot()
    with pytest.raises(ParameterError):
        Simulation(SnakeParams(), _pd(), timestep=5e-4).restore(snap)
    with pytest.raises(TypeError):
        Simulation(SnakeParams(), _pd()).restore({"k": 3})


def test_a_snapshot_without_samples_starts_the_samples_there():
    sim = Simulation(SnakeParams(), _pd(), initial=START)
    sim.advance(0.1)
    snap = sim.snapshot(samples=False)
    sim.advance(0.1)
    sim.restore(snap)
    traj = (sim.advance(0.05), sim.finish())[1]
    assert traj.t[0] == pytest.approx(0.1) and len(traj) == 51


# -- one thread at a time -----------------------------------------------------------------------------
def test_a_second_thread_is_refused_at_once_and_the_first_run_is_intact():
    entered, release = threading.Event(), threading.Event()

    def ctrl(t, state):
        if abs(t - 0.02) < 1e-9 and not entered.is_set():
            entered.set()
            assert release.wait(60)
        return 0.02 * np.sin(3 * t + np.arange(3))

    sim = Simulation(SnakeParams(), ctrl, initial=START)
    errors = []
    first = threading.Thread(target=lambda: sim.advance(0.1))
    first.start()
    assert entered.wait(60)
    for call in (lambda: sim.advance(0.1), sim.finish, sim.observe, sim.snapshot,
                 lambda: sim.set_part("heading", ConstantOffset()), lambda: sim.reset()):
        try:
            call()
        except RuntimeError as exc:
            errors.append(str(exc))
    release.set()
    first.join(60)
    assert len(errors) == 6 and all("in use by another call" in e for e in errors)
    traj = sim.finish()
    np.testing.assert_array_equal(traj.table, simulate(SnakeParams(), ctrl, 0.1, START).table)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_pickled_simulation_continues_bit_for_bit(backend):
    sim = Simulation(SnakeParams(), _stateful("ilos+cascaded"), initial=START, controller_backend=backend,
                     sample_every=3)
    sim.advance(0.2)
    copy_ = pickle.loads(pickle.dumps(sim))
    assert copy_.k == sim.k and copy_.controller_backend == sim.controller_backend
    sim.advance(0.2)
    copy_.advance(0.2)
    np.testing.assert_array_equal(copy_.finish().table, sim.finish().table)
    with pytest.raises(TypeError, match="recorder or a progress"):
        pickle.dumps(Simulation(SnakeParams(), _pd(), progress=lambda t, end: None))


@pytest.mark.parametrize("backend", BACKENDS)
def test_set_part_equals_a_fresh_simulation_with_the_new_part_from_that_instant(backend):
    import dataclasses

    new = SaturatedHeadingPD(k_p=1.4, k_d=0.3, phi0_max=0.5)
    sim = Simulation(SnakeParams(), _pd(k_d=0.2), initial=START, controller_backend=backend, sample_every=4)
    sim.advance(0.2)
    at = sim.snapshot(samples=False)
    sim.set_part("heading", new)
    sim.advance(0.2)
    # a Simulation built with the new part, started from that instant's state and memories
    fresh = Simulation(SnakeParams(), _pd(k_p=1.4, k_d=0.3, phi0_max=0.5), controller_backend=backend,
                       sample_every=4)
    fresh.restore(dataclasses.replace(at, parts={**at.parts, "heading": fresh.controller.heading_law}))
    fresh.advance(0.2)
    np.testing.assert_array_equal(fresh.trajectory.table, sim.trajectory.table[-len(fresh.trajectory):])
    assert len(fresh.trajectory) == 50
