"""Symmetries of the physics and the controller, on every backend (issue 21, point 3).

None of these uses a number computed by an implementation: each compares two runs of the same backend
that a symmetry of the plane (or of time) maps onto each other.

* **Rigid motion.** Rotating the whole scenario by an angle a about the origin and translating it by c
  (the waypoints of the path, the initial CM error, the initial heading + a) rotates and translates the
  trajectory: p'(t) = R p(t) + c, theta_bar'(t) = theta_bar(t) + a, q'(t) = q(t), tau'(t) = tau(t).
  Friction (eqs. 12-13) is isotropic in the plane and expressed in each link's frame; the guidance and
  the heading law see only relative angles and distances.
* **Mirror.** Reflecting the scenario in the x axis (y -> -y, angles -> -angles) and the gait with it
  (S -> -S, which is the serpenoid with omega -> -omega and delta -> -delta: alpha sin(-omega t - (i-1)
  delta) = -alpha sin(omega t + (i-1) delta)) reflects the run: p_y, theta_bar, q, tau, phi0, e change sign.
* **Gait phase shift.** The serpenoid shifted by half a period is the mirrored gait (S(t + pi/omega) =
  -S(t)). So the run started from the mirror image of the state the original run reached at T = pi/omega,
  on the mirrored path and with the *same* gait, is the mirror image of the original run shifted by T:
  B(t) = mirror(A(t + T)). Likewise a whole period: started from A(2T) on the same path, B(t) = A(t + 2T).

Tolerances are rounding amplified by the closed loop over the run, about 100x the largest deviation
measured on any backend (in the comments; m, rad, N m, m/s, rad/s). On the Python backend, which takes
7-16 s a run here, one rotation is in the default suite and the other cases are marked slow; the
second and third rigid motions run natively by default and on the other backends with -m slow.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from snake_mj import SnakeState, native, simulate
from snake_mj.controllers import Lookahead, PathFollowingController, SaturatedHeadingPD, Serpenoid
from snake_mj.controllers.los import IntegralLOS
from snake_mj.controllers.waypoints import Waypoints
from snake_mj.scenario import Scenario
from tests.backends import in_python

BACKENDS = ["python", "native", "mixed", "batch"]
DURATION = 2.0
#: rotation and translation change every number's rounding: measured 8.8e-14 at most (a joint rate)
TOL_RIGID = 1e-11
#: the mirror flips signs only: measured 5.6e-15 at most (a torque); the phase shift 3.9e-15
TOL_MIRROR = 5e-13


def _backend_params(slow_python=True):
    out = []
    for b in BACKENDS:
        marks = [pytest.mark.skipif(b != "python" and not native.available(), reason="needs the native library")]
        if b == "python" and slow_python:
            marks.append(pytest.mark.slow)
        out.append(pytest.param(b, marks=marks))
    return out


POINTS = ((0.0, 0.0), (3.0, 0.5), (4.5, 3.0), (2.0, 5.0))


def _scenario(points=POINTS, error=(0.4, -0.6), heading=0.3, gait=Serpenoid(), guidance=Lookahead()):
    return Scenario(path=Waypoints(points=points, radius=0.8), guidance=guidance,
                    heading=SaturatedHeadingPD(k_p=0.6), gait=gait, initial_error_x=error[0],
                    initial_error_y=error[1], initial_heading=heading, duration=DURATION)


def _run(sc: Scenario, backend: str, initial: SnakeState | None = None, duration: float = DURATION):
    """The run of ``sc`` (from ``initial``, or its own initial state) on ``backend``: a dict of arrays."""
    initial = initial if initial is not None else sc.initial_state()
    if backend == "batch":
        from snake_mj.batch import simulate_batch

        b = simulate_batch((sc, [initial]), duration)
        assert b.status[0] == "completed"
        return {k: np.asarray(getattr(b, k))[0] for k in ("cm", "heading", "joint_angles", "torques", "phi0",
                                                           "cross_track", "cm_velocity", "heading_rate",
                                                           "joint_rates")}
    ctl = sc.make_controller()
    if backend == "mixed":
        ctl = PathFollowingController(sc.path, in_python(sc.heading), gait=sc.gait, joint_gains=sc.joint_gains(),
                                      guidance=sc.guidance)
    traj = simulate(sc.params(), ctl, duration, initial, sc.timestep, control_period=sc.control_period,
                    integrator=sc.integrator, friction=sc.friction,
                    controller_backend="auto" if backend == "mixed" else backend)
    assert traj.status == "completed" and traj.controller_backend == backend
    return {k: np.asarray(getattr(traj, k)) for k in ("cm", "heading", "joint_angles", "torques", "phi0",
                                                       "cross_track", "cm_velocity", "heading_rate", "joint_rates")}


def _rot(a):
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _close(got, want, what, tol=TOL_MIRROR):
    err = float(np.max(np.abs(np.asarray(got) - np.asarray(want))))
    assert err <= tol, f"{what}: {err:.3g}"


MOTIONS = [(2.1, (-3.0, 1.5)), (-math.pi / 2, (0.0, 0.0)), (math.pi, (10.0, -7.0))]


def _motion_params():
    """Every motion on every backend; outside -m slow the first on every backend and the others natively."""
    out = []
    for k, (angle, shift) in enumerate(MOTIONS):
        for p in _backend_params(slow_python=k > 0):
            slow = [pytest.mark.slow] if k > 0 and p.values[0] != "native" and pytest.mark.slow not in p.marks else []
            out.append(pytest.param(p.values[0], angle, shift, marks=[*p.marks, *slow], id=f"{p.values[0]}-{angle:.3g}"))
    return out


@pytest.mark.parametrize("backend,angle,shift", _motion_params())
def test_a_rotated_and_translated_scenario_rotates_and_translates_the_run(backend, angle, shift):
    base = _scenario()
    r, c = _rot(angle), np.array(shift)
    moved = _scenario(points=tuple(tuple(r @ p + c) for p in np.asarray(POINTS)),
                      error=tuple(r @ np.array([base.initial_error_x, base.initial_error_y])),
                      heading=base.initial_heading + angle)
    a, b = _run(base, backend), _run(moved, backend)
    # measured on every backend: 2.3e-14 m, 2e-14 rad, 8.3e-14 N m, 8.8e-14 rad/s at most
    _close(b["cm"], a["cm"] @ r.T + c, "cm", TOL_RIGID)
    _close(b["cm_velocity"], a["cm_velocity"] @ r.T, "cm velocity", TOL_RIGID)
    dh = np.remainder(b["heading"] - a["heading"] - angle + math.pi, 2 * math.pi) - math.pi
    _close(dh, 0.0, "heading", TOL_RIGID)
    for key in ("joint_angles", "torques", "phi0", "cross_track", "heading_rate", "joint_rates"):
        _close(b[key], a[key], key, TOL_RIGID)
    assert np.ptp(a["cm"][:, 0]) > 0.05          # the snake moved: the comparison is not of two rests


def _mirror_gait(g: Serpenoid) -> Serpenoid:
    return Serpenoid(alpha=g.alpha, omega=-g.omega, delta=-g.delta)


def _mirror_state(s: SnakeState) -> SnakeState:
    flip = np.array([1.0, -1.0])
    return SnakeState(cm=np.asarray(s.cm) * flip, heading=-s.heading, joint_angles=-np.asarray(s.joint_angles),
                      cm_velocity=np.asarray(s.cm_velocity) * flip, heading_rate=-s.heading_rate,
                      joint_rates=-np.asarray(s.joint_rates))


MIRRORED = tuple((x, -y) for x, y in POINTS)


def _mirrored_close(b, a, shift=0):
    """b is the mirror image of a (from row ``shift`` of a on)."""
    n = len(b["cm"])
    sl = slice(shift, shift + n)
    _close(b["cm"], a["cm"][sl] * [1.0, -1.0], "cm")
    _close(b["cm_velocity"], a["cm_velocity"][sl] * [1.0, -1.0], "cm velocity")
    for key in ("heading", "joint_angles", "torques", "phi0", "cross_track", "heading_rate", "joint_rates"):
        _close(b[key], -a[key][sl], key)


@pytest.mark.parametrize("backend", _backend_params())
@pytest.mark.parametrize("guidance", [Lookahead(), IntegralLOS(sigma=0.5)], ids=["lookahead", "ilos"])
def test_the_mirrored_scenario_mirrors_the_run(backend, guidance):
    base = _scenario(guidance=guidance)
    mirrored = _scenario(points=MIRRORED, error=(base.initial_error_x, -base.initial_error_y),
                         heading=-base.initial_heading, gait=_mirror_gait(base.gait), guidance=guidance)
    a, b = _run(base, backend), _run(mirrored, backend)
    _mirrored_close(b, a)                         # measured: 5.6e-15 at most (a torque)
    assert np.ptp(a["heading"]) > 0.05


def _state_at(run, k) -> SnakeState:
    return SnakeState(cm=run["cm"][k], heading=float(run["heading"][k]), joint_angles=run["joint_angles"][k],
                      cm_velocity=run["cm_velocity"][k], heading_rate=float(run["heading_rate"][k]),
                      joint_rates=run["joint_rates"][k])


@pytest.mark.parametrize("backend", _backend_params())
def test_a_gait_phase_shift_shifts_the_run(backend):
    """Half a period: the same gait from the mirrored state of t = pi/omega on the mirrored path is the
    mirrored run shifted by pi/omega; a whole period: from the state of t = 2 pi/omega, the run shifted."""
    base = _scenario()
    half = math.pi / base.gait.omega                        # 2.5 s: a whole number of control periods
    k = round(half / base.control_period)
    assert k * base.control_period == pytest.approx(half, abs=1e-12)
    a = _run(base, backend, duration=2 * half + DURATION)
    mirrored = _scenario(points=MIRRORED)                   # the same gait
    b = _run(mirrored, backend, initial=_mirror_state(_state_at(a, k)))
    _mirrored_close(b, a, shift=k)                          # measured: 3.9e-15 at most (a torque)
    c = _run(base, backend, initial=_state_at(a, 2 * k))
    for key in ("cm", "heading", "joint_angles", "torques", "phi0", "cross_track"):
        _close(c[key], a[key][2 * k:2 * k + len(c[key])], key)
