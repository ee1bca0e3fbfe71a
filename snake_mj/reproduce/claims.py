"""The reproduction's numbers: every quantity of the claims table, computed from the runs.

``compute_results(runs)`` returns the dictionary written to ``results.json``: the scenario's numbers, a
summary of each run, and the numbers of each claim (eqs. (25), (30); the sign of beta; Theorem I and
Remark 2; Theorem II and (41b)), with the criteria of the verdicts (``CRITERIA``) and the verdicts
(``snake_mj.reproduce.verdicts``). No wall-clock numbers: the simulation is deterministic.
"""

from __future__ import annotations

import json
import math

import numpy as np

from snake_mj.controllers.pfl import pfl_terms
from snake_mj.params import ParameterError
from snake_mj.reproduce.runs import LABELS, SAMPLE_EVERY
from snake_mj.reproduce.verdicts import verdicts
from snake_mj.scenario import Scenario

__all__ = ["CRITERIA", "SCHEMA", "compute_results", "joint_error", "slow_fast_roots"]

SCHEMA = 1

# Criteria of the verdicts (stored in results.json; verdicts() reads them from there).
CRITERIA = {
    "joint_error_max": 1e-3,        # eq. (25): last-quarter max |q~| below this [rad]
    "rate_rel_tol": 0.02,           # eq. (30): fitted decay rate within this fraction of the slow root
    "closed_form_rel_tol": 0.01,    # eq. (30): max |q~ - closed form| / max |q~(0)| below this
    "rate_fit_window": [0.5, 3.0],  # eq. (30): window of the log-linear fit [s]
    "epsilon_h": 0.1,               # eq. (26): last-quarter max |theta~| below epsilon_H [rad]
    "epsilon_cm": 0.05,             # eq. (27): last-quarter max |cross-track| below epsilon_CM [m]
    "kappa": 0.9,                   # Theorem II: kappa of (52) for the bound (55)
    "gamma_window_start": 0.5,      # Theorem II: Gamma over t >= this fraction of the run
    "ultimate_window_start": 0.75,  # Theorem II: measured ultimate |theta~_s| over t >= this fraction
    "identity_rel_tol": 1e-6,       # (41b): residual / max |theta''| below this = "matches"
    "rank_rtol": 1e-6,              # rank tests: singular values above rtol * largest
    "accessibility_times": [0.2, 0.4, 0.6, 0.8, 1.0],  # fractions of the pd run: gait states tested
}


def _num(x):
    """A JSON number: float, or None where not finite."""
    x = float(x)
    return x if math.isfinite(x) else None


def _nums(a):
    return [_num(v) for v in np.ravel(a)]


def _last(t: np.ndarray, fraction: float) -> np.ndarray:
    """Samples with t >= t_0 + fraction (t_end - t_0)."""
    return t >= t[0] + fraction * (t[-1] - t[0])


def slow_fast_roots(k_p: float, k_d: float) -> tuple[float, float]:
    """Roots of s^2 + k_d s + k_p (eq. 30), real for k_d^2 > 4 k_p: (slow, fast), both negative."""
    disc = k_d * k_d - 4 * k_p
    if disc <= 0:
        raise ParameterError("k_d", k_d, "k_d^2 > 4 k_p (real roots) for the decay-rate check")
    r = math.sqrt(disc)
    return (-k_d + r) / 2, (-k_d - r) / 2


def _sign_changes(x: np.ndarray) -> int:
    s = np.sign(x[np.isfinite(x) & (x != 0)])
    return int(np.count_nonzero(s[1:] != s[:-1]))


def joint_error(traj) -> np.ndarray:
    return traj.q_ref - traj.joint_angles


def _run_summary(sc: Scenario, traj, crit: dict) -> dict:
    t = traj.t
    out = {"status": traj.status, "message": traj.message,
           "details": {k: _num(v) for k, v in traj.details.items()},
           "duration": sc.duration, "simulated_time": _num(t[-1]), "samples": int(t.size)}
    if t.size < 4 or not np.isfinite(traj.cross_track).any():
        return out
    lq = _last(t, 0.75)
    qt = joint_error(traj)
    e, he = traj.cross_track, traj.heading_error
    below = np.abs(e) < crit["epsilon_cm"]
    # first time after which |e| stays below epsilon_CM
    settle = None
    if below[-1]:
        bad = np.flatnonzero(~below)
        settle = float(t[bad[-1] + 1]) if bad.size else float(t[0])
    start, end = traj.cm[0], traj.cm[-1]
    out.update({
        "last_quarter_max_abs_joint_error": _num(np.abs(qt[lq]).max()),
        "last_quarter_max_abs_heading_error": _num(np.abs(he[lq]).max()),
        "last_quarter_mean_abs_heading_error": _num(np.abs(he[lq]).mean()),
        "last_quarter_max_abs_cross_track": _num(np.abs(e[lq]).max()),
        "last_quarter_mean_abs_cross_track": _num(np.abs(e[lq]).mean()),
        "initial_cross_track": _num(e[0]),
        "final_cross_track": _num(e[-1]),
        "settling_time_cross_track": _num(settle) if settle is not None else None,
        "cm_start": _nums(start), "cm_end": _nums(end),
        "cm_displacement": _num(np.linalg.norm(end - start)),
        "mean_speed": _num(np.linalg.norm(end - start) / max(t[-1] - t[0], 1e-12)),
        "max_abs_phi0": _num(np.nanmax(np.abs(traj.phi0))),
    })
    return out


def _gait_claims(sc: Scenario, traj, crit: dict) -> dict:
    """Eqs. (25) and (30) on the joint law alone: fitted rate, closed-form comparison."""
    t = traj.t
    qt = joint_error(traj)
    slow, fast = slow_fast_roots(sc.k_p, sc.k_d)
    S0, S0_dot, _ = sc.gait(0.0, sc.n_links - 1)
    q0, qd0 = traj.joint_angles[0], traj.joint_rates[0]
    e0, ed0 = S0 - q0, S0_dot - qd0
    # closed-form solution of (30): q~ = a e^{s1 t} + b e^{s2 t}
    a = (ed0 - fast * e0) / (slow - fast)
    b = e0 - a
    closed = a[None, :] * np.exp(slow * t[:, None]) + b[None, :] * np.exp(fast * t[:, None])
    scale = float(np.abs(e0).max())
    m = np.abs(qt).max(axis=1)
    w0, w1 = crit["rate_fit_window"]
    w = (t >= w0) & (t <= w1) & (m > 0)
    rate = -float(np.polyfit(t[w], np.log(m[w]), 1)[0]) if np.count_nonzero(w) >= 2 else math.nan
    lq = _last(t, 0.75)
    return {
        "k_p": sc.k_p, "k_d": sc.k_d, "root_slow": slow, "root_fast": fast,
        "predicted_rate": -slow, "fitted_rate": _num(rate),
        "rate_rel_error": _num(abs(rate + slow) / -slow),
        "initial_max_abs_joint_error": scale,
        "max_abs_deviation_from_closed_form": _num(np.abs(qt - closed).max()),
        "rel_deviation_from_closed_form": _num(np.abs(qt - closed).max() / scale),
        "last_quarter_max_abs_joint_error": _num(np.abs(qt[lq]).max()),
        "final_max_abs_joint_error": _num(m[-1]),
    }


def _beta_claims(sc: Scenario, pd_traj, reg_traj) -> dict:
    from snake_mj.model import build_model
    from snake_mj.plant import Plant

    params = sc.params()
    plant = Plant(params, build_model(params))
    plant.set_state(sc.initial_state())
    terms = pfl_terms(plant.dynamics())
    period = 2 * math.pi / sc.omega
    t = pd_traj.t
    sb = pd_traj.sum_beta
    dem = pd_traj.phi0_demanded
    n_periods = (t[-1] - t[0]) / period
    reg_sb = reg_traj.sum_beta
    reg_dem = reg_traj.phi0_demanded
    reg_ok = np.isfinite(reg_dem)
    reg_t = reg_traj.t
    return {
        "beta_straight": _nums(terms.beta),
        "sum_beta_straight": _num(terms.beta.sum()),
        "f_n_straight": _num(terms.f_n),
        "gait_period": period,
        "observer_sum_beta_min": _num(np.nanmin(sb)),
        "observer_sum_beta_max": _num(np.nanmax(sb)),
        "observer_fraction_sum_beta_positive": _num(np.mean(sb[np.isfinite(sb)] > 0)),
        "observer_sum_beta_sign_changes_per_period": _num(_sign_changes(sb) / n_periods),
        "observer_median_abs_phi0_demanded": _num(np.nanmedian(np.abs(dem))),
        "observer_fraction_demand_beyond_bound": _num(np.mean(np.abs(dem[np.isfinite(dem)])
                                                              > sc.phi0_bound)),
        "observer_max_abs_phi0_demanded": _num(np.nanmax(np.abs(dem))),
        "phi0_bound": sc.phi0_bound,
        "regularized_fraction_clipped": _num(np.mean(np.abs(reg_dem[reg_ok]) > sc.phi0_bound)),
        "regularized_fraction_floored": _num(np.mean(np.abs(reg_sb[np.isfinite(reg_sb)])
                                                     < sc.sum_beta_min)),
        "regularized_sum_beta_sign_changes_per_second": _num(
            _sign_changes(reg_sb) / max(reg_t[-1] - reg_t[0], 1e-12)),
        "regularized_median_abs_phi0_demanded": _num(np.nanmedian(np.abs(reg_dem))),
    }


def _accessibility_claims(sc: Scenario, pd_traj, crit: dict) -> dict:
    from snake_mj.accessibility import accessibility_rank
    from snake_mj.state import SnakeState

    params = sc.params()
    rtol = crit["rank_rtol"]
    t = pd_traj.t
    states = [("straight, at rest (the paper's initial state)", 0.0, sc.initial_state())]
    for frac in crit["accessibility_times"]:
        k = min(int(round(frac * (t.size - 1))), t.size - 1)
        st = SnakeState(cm=pd_traj.cm[k], heading=float(pd_traj.heading[k]),
                        joint_angles=pd_traj.joint_angles[k], cm_velocity=pd_traj.cm_velocity[k],
                        heading_rate=float(pd_traj.heading_rate[k]), joint_rates=pd_traj.joint_rates[k])
        states.append((f"gait state of the default-law run at t = {t[k]:.2f} s", float(t[k]), st))

    def rank(case, st, extended=False):
        r = accessibility_rank(case, params, st, sc.epsilon, extended=extended, rtol=rtol,
                               k_theta_p=sc.k_theta_p, k_theta_d=sc.k_theta_d)
        return {"rank": int(r.rank), "dimension": int(r.dimension), "fields": len(r.fields_used),
                "singular_values": _nums(r.singular_values)}

    out = []
    for label, t_state, st in states:
        row = {"state": label, "t": t_state,
               "theorem1": rank("theorem1", st), "remark2": rank("remark2", st), "eq41": rank("eq41", st)}
        if t_state == 0.0:  # the straight shape: the paper's families are short; try deeper brackets
            row["theorem1_extended"] = rank("theorem1", st, True)
            row["remark2_extended"] = rank("remark2", st, True)
            row["eq41_extended"] = rank("eq41", st, True)
        out.append(row)
    return {"dimension": 2 * sc.n_links, "states": out}


def _theorem2_claims(runs: dict, crit: dict) -> dict:
    from snake_mj.ultimate_bound import (
        measure_perturbation,
        paper_heading_terms,
        ultimate_bound,
    )

    out = {}
    for name in ("pd", "paper_regularized"):
        sc, traj = runs[name]
        if traj.t.size < 5:
            continue
        t = traj.t
        t0, t1 = float(t[0]), float(t[-1])
        window = (t0 + crit["gamma_window_start"] * (t1 - t0), float(t[-2]))
        tail = t0 + crit["ultimate_window_start"] * (t1 - t0)
        meas = measure_perturbation(traj, sc.k_theta_p, sc.k_theta_d, window=window, tail_start=tail)
        b = ultimate_bound(sc.k_theta_p, sc.k_theta_d, meas.gamma, crit["kappa"])
        out[name] = {
            "gamma": meas.gamma, "gamma_window": list(meas.window), "tail_start": meas.tail_start,
            "measured_ultimate": meas.ultimate, "kappa": crit["kappa"],
            "P": _nums(b.P), "lambda_min": b.lambda_min, "lambda_max": b.lambda_max, "c3": b.c3,
            "c4": b.c4, "mu": b.mu, "bound": b.bound,
            "bound_over_measured": _num(b.bound / meas.ultimate) if meas.ultimate > 0 else None,
        }
    # eq. (41b)/(42) against the PFL identity, along the regularized run (samples where the law was exact)
    sc, traj = runs["paper_regularized"]
    if traj.t.size >= 5:
        terms = paper_heading_terms(traj, sc.params(), sc.make_controller(), sc.control_period)
        ex = terms.exact & np.isfinite(terms.theta_ddot)
        if ex.any():
            scale = float(np.abs(terms.theta_ddot[ex]).max())
            out["eq41b"] = {
                "exact_samples": int(np.count_nonzero(ex)), "samples": int(ex.size),
                "max_abs_theta_ddot": scale,
                "max_residual_derived": _num(np.abs(terms.theta_ddot[ex] - terms.derived[ex]).max()),
                "max_residual_paper": _num(np.abs(terms.theta_ddot[ex] - terms.paper[ex]).max()),
                "epsilon": sc.epsilon,
            }
    return out


def _scenario_numbers(sc: Scenario) -> dict:
    """The numbers the document quotes: the scenario's top-level fields and, under their flat names, the
    parameters of the parts the runs use (the pd law's and the paper law's, the serpenoid's, the slope's,
    the look-ahead's)."""
    from snake_mj.scenario import ALIASES, PART_FIELDS

    out = {k: v for k, v in sc.to_dict().items() if k not in PART_FIELDS and k != "plugins"}
    out.update({alias: getattr(sc, alias) for alias in ALIASES})
    return out


def compute_results(runs: dict, quick: bool = False) -> dict:
    """Every number of the claims table, from the runs of ``run_all`` (deterministic, no wall time)."""
    crit = json.loads(json.dumps(CRITERIA))
    base = Scenario()
    res = {"schema": SCHEMA, "quick": bool(quick), "criteria": crit,
           "scenario": _scenario_numbers(base),
           "runs": {name: _run_summary(sc, traj, crit) for name, (sc, traj) in runs.items()}}
    for name, (sc, _) in runs.items():
        res["runs"][name]["sample_period"] = SAMPLE_EVERY[name] * sc.control_period
        res["runs"][name]["label"] = LABELS[name]
    sc_g, tr_g = runs["gait"]
    res["eq30"] = _gait_claims(sc_g, tr_g, crit)
    res["beta"] = _beta_claims(runs["pd"][0], runs["pd"][1], runs["paper_regularized"][1])
    res["accessibility"] = _accessibility_claims(runs["pd"][0], runs["pd"][1], crit)
    res["theorem2"] = _theorem2_claims(runs, crit)
    res["verdicts"] = verdicts(res)
    return res
