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

import math
from dataclasses import dataclass, field

import numpy as np

from snake_mj import signals

__all__ = ["Instant", "Snapshot"]

#: the numbers of an Instant that a heading law receives (HeadingContext's names)
CONTEXT_NUMBERS = ("t", "control_period", "theta_d", "theta_d_dot", "theta_d_ddot", "heading", "heading_rate",
                   "heading_error", "cross_track", "gamma_closest")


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
        lo, hi = signals.SIGNALS.offsets(self.n_links)[name]
        return float(self.row[lo]) if signals.SIGNALS[name].width == "1" else self.row[lo:hi]

    def as_dict(self) -> dict:
        """The fields as a plain dict (arrays as lists; ``row`` as a list)."""
        out = {name: getattr(self, name) for name in ("k",) + CONTEXT_NUMBERS + ("gamma", "fault")}
        for name in ("cm", "cm_velocity", "q", "q_dot", "row"):
            out[name] = getattr(self, name).tolist()
        out["gait"] = [a.tolist() for a in self.gait]
        return out

    @classmethod
    def from_row(cls, k: int, control_period: float, n_links: int, row: np.ndarray, inputs: dict | None,
                 fault: str = "") -> Instant:
        """From a signal row and, where the controller gave them, the heading law's inputs (the names of
        ``snake_mj.signals.HEADING_IN``)."""
        off = signals.SIGNALS.offsets(n_links)
        nj = n_links - 1

        def one(name):
            return float(row[off[name][0]])

        def many(name):
            lo, hi = off[name]
            return row[lo:hi].copy()

        nan = np.full(nj, math.nan)
        if inputs is not None:
            extra = dict(theta_d_dot=inputs["theta_d_dot"], theta_d_ddot=inputs["theta_d_ddot"],
                         gait=(inputs["S"], inputs["S_dot"], inputs["S_ddot"]))
        else:
            extra = dict(theta_d_dot=math.nan, theta_d_ddot=math.nan, gait=(nan, nan.copy(), nan.copy()))
        return cls(k=k, t=k * control_period, control_period=control_period, theta_d=one("theta_d"),
                   heading=one("heading"), heading_rate=one("heading_rate"),
                   heading_error=one("heading_error"), cross_track=one("cross_track"),
                   gamma_closest=one("gamma_closest"), gamma=one("gamma"), cm=many("cm"),
                   cm_velocity=many("cm_velocity"), q=many("joint_angles"), q_dot=many("joint_rates"),
                   row=row.copy(), n_links=n_links, fault=fault, **extra)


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
