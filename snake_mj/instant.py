"""One instant of a run without stepping it: what ``Simulation.observe()`` returns, and ``Snapshot``.

``Instant`` holds the signals of the current control instant t_k as the controller sees them there: the
fields a heading law receives (``controllers.heading.HeadingContext``: the same names, the same values),
and the whole row of ``snake_mj.signals.SIGNALS`` that the next ``advance`` keeps as its first sample
(the torques it would apply, phi0, q_ref, ...). Its arrays are read-only.

``Snapshot`` is everything a ``Simulation`` carries from one control instant to the next, as plain
picklable data (numbers, numpy arrays, the parts): ``Simulation.restore(snapshot)`` continues from it
bit for bit as the run it was taken from did.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from snake_mj import signals

__all__ = ["Instant", "Snapshot"]

#: the numbers of an Instant that a heading law receives (HeadingContext's names)
CONTEXT_NUMBERS = ("t", "control_period", "theta_d", "theta_d_dot", "theta_d_ddot", "heading", "heading_rate",
                   "heading_error", "cross_track", "gamma_closest")


@functools.lru_cache(maxsize=64)
def _offsets(n_links: int) -> dict:
    return signals.SIGNALS.offsets(n_links)


@dataclass(frozen=True, eq=False)
class Instant:
    """The signals at control instant k (t = k * control_period), as the controller sees them there.

    Attributes:
        k: the control instant; t [s]; control_period [s].
        theta_d [rad], theta_d_dot [rad/s], theta_d_ddot [rad/s^2]: the guidance's desired heading and its
            feed-forward derivatives (NaN where the guidance gives none, or without a path).
        heading [rad], heading_rate [rad/s]: theta_bar and its rate (eq. 2).
        heading_error [rad]: theta~ = wrap(theta_d - theta_bar).
        cross_track [m]: e, the CM's distance from the path (signed, eq. 57's frame).
        gamma_closest [-]: the path variable of the CM's closest point; gamma [-]: that of the guidance's
            target.
        cm (2,) [m], cm_velocity (2,) [m/s], q (N-1,) [rad], q_dot (N-1,) [rad/s]: the state.
        gait: (S, S', S'') of the gait at t, each (N-1,) (NaN for a controller without a gait).
        row: the whole row of ``snake_mj.signals.SIGNALS`` at this instant (what the next ``advance``
            returns as its first sample, torques and phi0 included); ``signal(name)`` reads it.
        fault: "" or why the controller could not be evaluated here (then its signals are NaN).

    Controller signals are NaN for a controller that defines none (a plain callable is not called:
    ``observe`` gives its state only).
    """

    k: int
    t: float
    control_period: float
    theta_d: float
    theta_d_dot: float
    theta_d_ddot: float
    heading: float
    heading_rate: float
    heading_error: float
    cross_track: float
    gamma_closest: float
    gamma: float
    cm: np.ndarray
    cm_velocity: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    gait: tuple
    row: np.ndarray = field(repr=False)
    n_links: int = 0
    fault: str = ""

    def __post_init__(self) -> None:
        for a in (self.cm, self.cm_velocity, self.q, self.q_dot, self.row, *self.gait):
            a.setflags(write=False)

    def signal(self, name: str):
        """The value of signal ``name`` of ``snake_mj.signals.SIGNALS`` at this instant (a float or an
        array)."""
        lo, hi = _offsets(self.n_links)[name]
        return float(self.row[lo]) if signals.SIGNALS[name].width == "1" else self.row[lo:hi]

    def as_dict(self) -> dict:
        """The fields as a plain dict (arrays as lists; ``row`` as a list)."""
        out = {name: getattr(self, name) for name in ("k",) + CONTEXT_NUMBERS + ("gamma", "fault")}
        for name in ("cm", "cm_velocity", "q", "q_dot", "row"):
            out[name] = getattr(self, name).tolist()
        out["gait"] = [a.tolist() for a in self.gait]
        return out

    @classmethod
    def from_row(cls, k: int, control_period: float, n_links: int, row: np.ndarray, inputs: tuple | None,
                 fault: str = "") -> Instant:
        """From a signal row and, where the controller gave them, the heading law's feed-forward inputs
        ``(theta_d_dot, theta_d_ddot, (S, S', S''))``."""
        scalars, arrays = _layout(n_links)
        row = row.copy()
        row.setflags(write=False)            # the state arrays below are read-only views of it
        fields = {name: float(row[i]) for name, i in scalars}
        fields.update({name: row[lo:hi] for name, lo, hi in arrays})
        if inputs is not None:
            gait = tuple(inputs[2])
            for a in gait:
                a.setflags(write=False)
            fields.update(theta_d_dot=inputs[0], theta_d_ddot=inputs[1], gait=gait)
        else:
            nan = np.full(n_links - 1, math.nan)
            nan.setflags(write=False)
            fields.update(theta_d_dot=math.nan, theta_d_ddot=math.nan, gait=(nan, nan, nan))
        obj = object.__new__(cls)   # the frozen __init__ sets each field through object.__setattr__
        obj.__dict__.update(fields, k=k, t=k * control_period, control_period=control_period, row=row,
                            n_links=n_links, fault=fault)
        return obj


@functools.lru_cache(maxsize=64)
def _layout(n_links: int) -> tuple:
    """((field, column), ...) of the numbers and ((field, lo, hi), ...) of the arrays an Instant reads
    from a signal row."""
    off = _offsets(n_links)
    scalars = tuple((name, off[name][0]) for name in ("theta_d", "heading", "heading_rate", "heading_error",
                                                      "cross_track", "gamma_closest", "gamma"))
    arrays = tuple((field, *off[name]) for field, name in (("cm", "cm"), ("cm_velocity", "cm_velocity"),
                                                           ("q", "joint_angles"), ("q_dot", "joint_rates")))
    return scalars, arrays


@dataclass(frozen=True, eq=False)
class Snapshot:
    """A ``Simulation`` at one control instant, as plain data (picklable); see ``Simulation.snapshot``.

    Attributes:
        k: the control instant; t [s].
        setup: what the simulation must match to restore it (N, timestep, control period, integrator,
            friction, controller backend, the robot's parameters).
        mj_state: the MuJoCo state (``mujoco.mj_getState`` of ``mj_spec``: time, qpos, qvel, act, ctrl,
            applied forces, warm start, ...; not the userdata, which only arms the C controller).
        mj_spec: the ``mjtState`` bits of ``mj_state``; warnings: (mjNWARNING, 2) MuJoCo's warning
            counters (lastinfo, number), which the loop reads to detect a divergence.
        parts: kind -> the controller's part (None for a controller without parts).
        controller_memory: the Python controller's memories (closest-point hint, the guidance's and the
            heading law's memory, ``last``), deep copies; None for a controller without them.
        c_memory: the C form's memory (closest-point hint, the kernels' memories), its last record and the
            memories of the parts called back in Python; None without a C form.
        status, message, details, finished: the run's status at that instant.
        samples: the samples kept so far, (rows, width) (None: ``snapshot(samples=False)``).
        contacts: the contact signals of the last completed step (what ``state.contacts`` and the next
            sample hold; zeros without obstacles).

    The friction (eqs. 10-16) has no memory of its own: it is a function of the state.
    """

    k: int
    t: float
    setup: tuple
    mj_state: np.ndarray
    mj_spec: int
    warnings: np.ndarray
    parts: dict | None
    controller_memory: dict | None
    c_memory: dict | None
    status: str
    message: str
    details: dict
    finished: bool
    samples: np.ndarray | None
    contacts: np.ndarray | None = None
