"""Metrics of a run: the one definition shared by the CLI summary, the laws benchmark and the sweeps.

``run_metrics(traj, path)`` computes, from the kept samples of a ``Trajectory`` (NaN samples are left
out of every statistic; a statistic of no samples is None):

* ``time_to_5cm`` [s]: the first sample time after which |e| < 5 cm holds at every later sample
  (None if the last sample is not within 5 cm);
* ``last_quarter_max_abs_cross_track``, ``last_quarter_mean_abs_cross_track`` [m] and
  ``last_quarter_mean_abs_heading_error`` [rad]: over the samples with t >= t_0 + 3/4 (t_end - t_0),
  the last quarter of the simulated time;
* ``final_cross_track`` [m], ``final_heading_error`` [rad]: the last finite sample;
* ``mean_speed`` [m/s]: progress along the path, the arc length from the closest point gamma* of the
  first sample to that of the last, over the time between them (negative if the snake goes backwards);
* ``energy`` [J]: the actuators' absolute work, the trapezoidal rule for the integral of
  sum_i |tau_i q_i'| dt over the kept samples, tau_i the applied torques (``applied_torques``: the
  demanded ones clamped to a torque limit; without one they are the demanded ones);
* ``max_abs_torque`` [N m]: max |tau_i| of the applied torques over the kept samples and joints;
  ``max_abs_torque_demanded`` [N m]: the same of the demanded torques (``torques``);
* ``torque_saturated_fraction`` [-]: the fraction of kept samples at which some joint's demanded torque
  was clamped (0 without a torque limit);
* ``steady_speed`` [m/s]: progress along the path over the last quarter, the arc length from gamma* at
  its first sample to gamma* at its last over the time between them (it does not depend on which of
  two equidistant path points the start projects to, as ``mean_speed`` does);
* ``progress`` [m]: the arc length from gamma* of the first sample to that of the last (``mean_speed``
  times the time);
* ``last_quarter_mean_abs_path_heading_error`` [rad]: over the last quarter, the mean of
  |wrap(theta_bar - chi_p(gamma*))|, the heading against the path's tangent angle at the closest point:
  one reference for every guidance law (``last_quarter_mean_abs_heading_error`` is against each law's
  own theta_d); None without a path;
* ``last_quarter_mean_heading_lag`` [rad]: the signed mean over the last quarter of wrap(theta_bar -
  theta_d), how far the heading trails (or leads) the guidance's heading;
  ``last_quarter_mean_sideslip`` [rad]: the angle of the CM's mean velocity in the heading's frame over
  the last quarter, atan2(mean(p' . n_h), mean(p' . t_h)) with t_h = (cos theta_bar, sin theta_bar),
  n_h = (-sin theta_bar, cos theta_bar): the direction the CM moves in against the heading, the gait's
  lateral wiggle averaged out (> 0: the CM moves to the left of the heading); with the heading lag and
  the path heading error it splits the course's angle from the path, course - chi_p = (theta_bar -
  chi_p) + sideslip;
* ``steady_max_abs_torque``, ``transient_max_abs_torque`` [N m]: max |tau_i| of the applied torques
  over all joints, over the last quarter and over the samples before it;
* ``phi0_saturated_fraction`` [-] (with ``phi0_max``): the share of the last quarter's samples at which
  the heading law's demanded offset exceeded its limit, |phi0_demanded| > phi0_max (a sample without a
  demanded offset, NaN, counts as not saturated);
* ``phi0_variation_rate`` [rad/s]: the total variation of phi0 over the last quarter,
  sum_k |phi0[k+1] - phi0[k]| over its kept samples, divided by its duration (a measure of chattering;
  at 100 Hz sampling it is a lower bound of the 1 kHz signal's);
* ``cost_of_transport`` [-] (with ``weight`` = M g [N]): over the last quarter, the actuators' absolute
  work (as ``energy``) divided by the weight and the progress along the path, E / (M g d); None where the
  progress is not positive.

"Steady state" is the last quarter of the simulated time throughout, "transient" what comes before it.

``contact_metrics(traj)`` adds, for runs among obstacles (``snake_mj.contacts``; all zero without):

* ``contact_fraction`` [-]: the fraction of kept samples with at least one contact;
* ``max_contacts`` [-]: the most contacts at one sample;
* ``touched_obstacles`` [-]: how many different obstacles a link touched (at its strongest contact);
* ``mean_contact_force`` [N]: the mean over the samples with contact of the sum of the links' normal
  forces; ``max_contact_force`` [N]: the largest normal force on one link at one sample.

The torque statistics see only the kept samples: with ``sample_every = 10`` at 1 kHz control they are
sampled at 100 Hz, which resolves the gait (0.2 Hz and its harmonics) but can miss a peak shorter than
10 ms.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CONTACT_KEYS", "CROSS_TRACK_BAND", "METRIC_KEYS", "contact_metrics", "run_metrics"]

#: the keys of ``contact_metrics``, in order
CONTACT_KEYS = ("contact_fraction", "max_contacts", "touched_obstacles", "mean_contact_force",
                "max_contact_force")

#: |e| band of ``time_to_5cm`` [m]
CROSS_TRACK_BAND = 0.05

#: the keys of ``run_metrics``, in order
METRIC_KEYS = ("time_to_5cm", "last_quarter_max_abs_cross_track", "last_quarter_mean_abs_cross_track",
               "last_quarter_mean_abs_heading_error", "final_cross_track", "final_heading_error",
               "mean_speed", "energy", "max_abs_torque", "max_abs_torque_demanded", "torque_saturated_fraction",
               "steady_speed", "progress", "last_quarter_mean_abs_path_heading_error", "steady_max_abs_torque",
               "transient_max_abs_torque", "phi0_saturated_fraction", "phi0_variation_rate", "cost_of_transport",
               "last_quarter_mean_heading_lag", "last_quarter_mean_sideslip")


def _finite(x: np.ndarray) -> np.ndarray:
    return x[np.isfinite(x)]


def _stat(fn, x: np.ndarray):
    x = _finite(np.asarray(x, float))
    return float(fn(x)) if x.size else None


def time_to_band(t: np.ndarray, e: np.ndarray, band: float = CROSS_TRACK_BAND):
    """The first sample time after which |e| < band at every later finite sample, or None."""
    ok = np.isfinite(e)
    t, e = t[ok], e[ok]
    if not t.size or not abs(e[-1]) < band:
        return None
    outside = np.flatnonzero(~(np.abs(e) < band))
    return float(t[0]) if not outside.size else float(t[outside[-1] + 1])


def last_quarter(t: np.ndarray) -> np.ndarray:
    """Mask of the samples in the last quarter of the simulated time, t >= t_0 + 3/4 (t_end - t_0)."""
    if not t.size:
        return np.zeros(0, bool)
    return t >= t[0] + 0.75 * (t[-1] - t[0])


def _closest_gammas(path, cm: np.ndarray) -> tuple[float, float] | None:
    """gamma* of the first and the last CM, projected along the trajectory so that paths with a
    periodic gamma (the circle) keep counting (each projection hinted by the previous one)."""
    ok = np.isfinite(cm).all(axis=1)
    cm = cm[ok]
    if cm.shape[0] < 2:
        return None
    hint = None
    first = None
    # every sample: a hint must never jump more than half a period of a periodic path
    for p in cm:
        hint = path.project(p, hint)
        if first is None:
            first = hint
    return first, hint


def mean_speed(traj, path) -> float | None:
    """Mean progress along ``path`` [m/s] (see the module docstring); None without a path."""
    if path is None:
        return None
    t = np.asarray(traj.t, float)
    gamma = getattr(traj, "gamma_closest", None)
    if gamma is not None and np.isfinite(gamma).sum() >= 2:
        ok = np.isfinite(gamma)
        g0, g1, t0, t1 = float(gamma[ok][0]), float(gamma[ok][-1]), t[ok][0], t[ok][-1]
    else:
        ends = _closest_gammas(path, np.asarray(traj.cm, float)) if path is not None else None
        if ends is None:
            return None
        (g0, g1), ok = ends, np.isfinite(traj.cm).all(axis=1)
        t0, t1 = t[ok][0], t[ok][-1]
    if not t1 > t0:
        return None
    return float(path.arc_length(g0, g1) / (t1 - t0))


def energy(t: np.ndarray, torques: np.ndarray, joint_rates: np.ndarray) -> float | None:
    """Trapezoidal integral of sum_i |tau_i q_i'| over the samples [J]; None with fewer than two."""
    power = np.abs(np.asarray(torques, float) * np.asarray(joint_rates, float)).sum(axis=-1)
    ok = np.isfinite(power)
    if ok.sum() < 2:
        return None
    tt, pp = t[ok], power[ok]
    return float(np.sum(0.5 * (pp[1:] + pp[:-1]) * np.diff(tt)))


def _gammas(traj, path) -> np.ndarray | None:
    """gamma* per sample: the recorded one, else projected along the trajectory (None without either)."""
    gamma = getattr(traj, "gamma_closest", None)
    if gamma is not None and np.isfinite(gamma).sum() >= 2:
        return np.asarray(gamma, float)
    if path is None:
        return None
    out, hint = np.full(len(traj.t), np.nan), None
    for k, p in enumerate(np.asarray(traj.cm, float)):
        if np.isfinite(p).all():
            hint = out[k] = path.project(p, hint)
    return out


def _progress(path, t: np.ndarray, gamma: np.ndarray, mask: np.ndarray):
    """(arc length from the first to the last finite gamma* in ``mask``, the time between them)."""
    ok = mask & np.isfinite(gamma)
    if ok.sum() < 2:
        return None, None
    g, tt = gamma[ok], t[ok]
    return float(path.arc_length(g[0], g[-1])), float(tt[-1] - tt[0])


def _steady(traj, path, t, quarter, tau, phi0_max, weight) -> dict:
    """The steady-state and cost-of-control metrics of the module docstring."""
    out = dict.fromkeys(("steady_speed", "progress", "last_quarter_mean_abs_path_heading_error",
                         "phi0_saturated_fraction", "phi0_variation_rate", "cost_of_transport",
                         "last_quarter_mean_heading_lag", "last_quarter_mean_sideslip"))
    absmax = lambda x: np.abs(x).max()      # noqa: E731
    out["steady_max_abs_torque"] = _stat(absmax, tau[quarter].ravel()) if tau.size else None
    heading = np.asarray(traj.heading, float)
    # heading_error = wrap(theta_d - theta_bar): the lag theta_bar - theta_d is its negative
    out["last_quarter_mean_heading_lag"] = _stat(np.mean, -np.asarray(traj.heading_error, float)[quarter])
    v, hq = np.asarray(traj.cm_velocity, float)[quarter], heading[quarter]
    ok = np.isfinite(v).all(axis=1) & np.isfinite(hq) if v.size else np.zeros(0, bool)
    if ok.any():
        c, sn = np.cos(hq[ok]), np.sin(hq[ok])
        along = (v[ok, 0] * c + v[ok, 1] * sn).mean()
        across = (-v[ok, 0] * sn + v[ok, 1] * c).mean()
        out["last_quarter_mean_sideslip"] = float(math.atan2(across, along)) if along or across else None
    out["transient_max_abs_torque"] = _stat(absmax, tau[~quarter].ravel()) if tau.size else None
    phi0 = np.asarray(traj.phi0, float)[quarter]
    ok = np.isfinite(phi0)
    tq = t[quarter][ok]
    if tq.size >= 2 and tq[-1] > tq[0]:
        out["phi0_variation_rate"] = float(np.abs(np.diff(phi0[ok])).sum() / (tq[-1] - tq[0]))
    if phi0_max is not None and quarter.any():
        demanded = np.asarray(traj.phi0_demanded, float)[quarter]
        out["phi0_saturated_fraction"] = float(np.mean(np.isfinite(demanded) & (np.abs(demanded) > phi0_max)))
    gamma = _gammas(traj, path) if path is not None else None
    if gamma is None:
        return out
    out["progress"], _ = _progress(path, t, gamma, np.ones(t.size, bool))
    d, span = _progress(path, t, gamma, quarter)
    if d is not None and span > 0:
        out["steady_speed"] = d / span
    rows = np.flatnonzero(quarter & np.isfinite(gamma) & np.isfinite(heading))
    if rows.size:
        chi = np.array([math.atan2(*np.asarray(path.tangent(gamma[k]), float)[::-1]) for k in rows])
        out["last_quarter_mean_abs_path_heading_error"] = float(np.abs(np.angle(np.exp(1j * (heading[rows] - chi))))
                                                               .mean())
    if weight is not None and d is not None and d > 0 and tau.size:
        work = energy(t[quarter], tau[quarter], np.asarray(traj.joint_rates, float)[quarter])
        out["cost_of_transport"] = None if work is None else work / (weight * d)
    return out


def run_metrics(traj, path=None, *, phi0_max: float | None = None, weight: float | None = None) -> dict:
    """The metrics of the module docstring for a ``snake_mj.Trajectory`` on ``path`` (a
    ``snake_mj.paths.Path``; without it ``mean_speed`` and the path-based steady-state metrics are None).
    ``phi0_max`` [rad]: the heading law's offset limit (for ``phi0_saturated_fraction``); ``weight`` [N]:
    M g of the robot (for ``cost_of_transport``)."""
    t = np.asarray(traj.t, float)
    e = np.asarray(traj.cross_track, float)
    he = np.asarray(traj.heading_error, float)
    quarter = last_quarter(t)
    speed = mean_speed(traj, path) if t.size else None
    demanded = np.asarray(traj.torques, float)
    applied = getattr(traj, "applied_torques", None)
    tau = demanded if applied is None else np.asarray(applied, float)
    max_tau = _stat(np.max, np.abs(tau).ravel()) if tau.size else None
    both = np.isfinite(demanded).all(axis=-1) & np.isfinite(tau).all(axis=-1) if tau.size else np.zeros(0, bool)
    clamped = (demanded[both] != tau[both]).any(axis=-1)
    out = {
        "time_to_5cm": time_to_band(t, e) if t.size else None,
        "last_quarter_max_abs_cross_track": _stat(lambda x: np.abs(x).max(), e[quarter]),
        "last_quarter_mean_abs_cross_track": _stat(lambda x: np.abs(x).mean(), e[quarter]),
        "last_quarter_mean_abs_heading_error": _stat(lambda x: np.abs(x).mean(), he[quarter]),
        "final_cross_track": _stat(lambda x: x[-1], e),
        "final_heading_error": _stat(lambda x: x[-1], he),
        "mean_speed": None if speed is None or not math.isfinite(speed) else speed,
        "energy": energy(t, tau, traj.joint_rates) if t.size else None,
        "max_abs_torque": max_tau,
        "max_abs_torque_demanded": _stat(np.max, np.abs(demanded).ravel()) if demanded.size else None,
        "torque_saturated_fraction": float(clamped.mean()) if clamped.size else None,
        **_steady(traj, path, t, quarter, tau, phi0_max, weight),
    }
    return {k: out[k] for k in METRIC_KEYS}


def contact_metrics(traj) -> dict:
    """The contact statistics of the module docstring (NaN samples left out; None of no samples)."""
    count = np.asarray(traj.contact_count, float)
    ok = np.isfinite(count)
    if not ok.any():
        return dict.fromkeys(CONTACT_KEYS)
    count = count[ok]
    normal = np.nan_to_num(np.asarray(traj.contact_normal, float)[ok])
    ids = np.asarray(traj.contact_obstacle, float)[ok]
    touching = count > 0
    total = normal.sum(axis=1)
    return {
        "contact_fraction": float(touching.mean()),
        "max_contacts": int(count.max()),
        "touched_obstacles": int(np.unique(ids[np.isfinite(ids) & (ids > 0)]).size),
        "mean_contact_force": float(total[touching].mean()) if touching.any() else 0.0,
        "max_contact_force": float(normal.max()),
    }
