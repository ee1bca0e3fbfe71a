"""The benchmark's targets (issue 8, point 5) and its diagnostic runs, evaluated from the records.

Targets, each computed from the records with the criterion stated here, never assumed:

* ``circle``, ``sine``: on the path (nominal case) the best law keeps the last-quarter mean |e| <= 1 cm;
* ``incline``: on the straight path with the 5 deg incline across it, integral LOS (``ilos-pd``) keeps the
  last-quarter mean |e| <= 5 mm where look-ahead LOS (``lookahead-pd``) keeps >= 2 cm;
* ``cascaded``: the cascaded law converges on the straight and slope paths (nominal): |e| < 5 cm from a
  time on (``time_to_5cm``) that is before the last quarter of the run, and the last-quarter mean |e| is
  below 1 cm.

Diagnostics (extra runs, not laws x paths x cases): the averaged-model constants against the plant (the
gait with a constant offset phi0 turns at turn_gain v_bar phi0), and the cascaded law with the source's
gait-mean feed-forward (``cancel_gait_mean``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DIAGNOSTIC_OFFSETS", "TARGETS", "diagnostic_runs", "evaluate_targets", "offset_turn"]

TARGETS = {
    "circle": "circle, nominal: the best law's last-quarter mean |e| <= 1 cm",
    "sine": "sine, nominal: the best law's last-quarter mean |e| <= 1 cm",
    "incline": "straight, 5° incline across: ilos-pd's last-quarter mean |e| <= 5 mm, lookahead-pd's >= 2 cm",
    "cascaded": "cascaded converges on straight and slope (nominal): |e| < 5 cm from before the last "
                "quarter on, last-quarter mean |e| < 1 cm",
}

#: the constant offsets [rad] of the averaged-model check, and its duration [s] (the first 20 s are left out)
DIAGNOSTIC_OFFSETS = (0.05, 0.1, -0.2)
DIAGNOSTIC_DURATION = 60.0


def _find(records, **keys):
    out = [r for r in records if all(r.get(k) == v for k, v in keys.items())]
    return out[0] if out else None


def evaluate_targets(records: list[dict], duration: float) -> dict:
    """{target: {"criterion", "measured" (words), "values", "met" (True, False or None: not run)}}."""
    out = {}
    lq = "last_quarter_mean_abs_cross_track"
    for path in ("circle", "sine"):
        rows = [r for r in records if r["path"] == path and r["case"] == "nominal" and r["status"] == "completed"
                and r[lq] is not None]
        if not rows:
            out[path] = {"criterion": TARGETS[path], "measured": "not run", "values": {}, "met": None}
            continue
        best = min(rows, key=lambda r: r[lq])
        out[path] = {"criterion": TARGETS[path],
                     "measured": f"best: {best['law']}, {best[lq] * 1000:.3g} mm",
                     "values": {r["law"]: r[lq] for r in rows}, "met": bool(best[lq] <= 0.01)}
    ilos = _find(records, path="straight", case="incline", law="ilos-pd")
    los = _find(records, path="straight", case="incline", law="lookahead-pd")
    if ilos is None or los is None or ilos[lq] is None or los[lq] is None:
        out["incline"] = {"criterion": TARGETS["incline"], "measured": "not run", "values": {}, "met": None}
    else:
        out["incline"] = {"criterion": TARGETS["incline"],
                          "measured": f"ilos-pd {ilos[lq] * 1000:.3g} mm, lookahead-pd {los[lq] * 1000:.3g} mm",
                          "values": {"ilos-pd": ilos[lq], "lookahead-pd": los[lq]},
                          "met": bool(ilos[lq] <= 0.005 and los[lq] >= 0.02)}
    parts, met, values = [], True, {}
    for path in ("straight", "slope"):
        r = _find(records, path=path, case="nominal", law="cascaded")
        if r is None:
            met = None
            continue
        t5 = r["time_to_5cm"]
        ok = r["status"] == "completed" and t5 is not None and t5 < 0.75 * duration and r[lq] is not None \
            and r[lq] < 0.01
        values[path] = {"time_to_5cm": t5, lq: r[lq]}
        mean = "no finite sample" if r[lq] is None else f"{r[lq] * 1000:.3g} mm"   # None: no TypeError
        parts.append(f"{path}: |e| < 5 cm from t = {t5:.3g} s, mean {mean}" if t5 is not None
                     else f"{path}: never within 5 cm ({r['status']})")
        met = met and ok if met is not None else None
    out["cascaded"] = {"criterion": TARGETS["cascaded"], "measured": "; ".join(parts) or "not run",
                       "values": values, "met": met}
    return out


#: the gains of the sensitivity runs: cascaded-ilos on the sine with (Delta [m], k_theta [1/s^2])
SENSITIVITY = ((0.25, 30.0), (0.35, 30.0), (0.35, 60.0), (0.5, 30.0), (0.5, 60.0))


def diagnostic_runs(quick: bool):
    """(id, kind, scenario keys) of the diagnostic runs: the constant offsets (straight path), the cascaded
    law with the source's gait-mean feed-forward (straight path), and the gain sensitivity of
    ``cascaded-ilos`` on the sine (not in the quick version)."""
    duration = 10.0 if quick else DIAGNOSTIC_DURATION
    offsets = DIAGNOSTIC_OFFSETS[:1] if quick else DIAGNOSTIC_OFFSETS
    runs = [(f"diag-offset{phi:+g}", "offset", {"path": "straight", "heading": "constant", "heading.phi0": phi,
                                                "duration": duration}) for phi in offsets]
    runs.append(("diag-cascaded-gait-mean", "gait_mean",
                 {"path": "straight", "heading": "cascaded", "heading.cancel_gait_mean": True, "guidance": "los",
                  "guidance.feedforward": False, "duration": 10.0 if quick else 200.0}))
    if not quick:
        for delta, k in SENSITIVITY:
            runs.append((f"diag-sine-ilos-D{delta:g}-k{k:g}", "sensitivity",
                         {"path": "sine", "heading": "cascaded", "heading.k_theta": k, "guidance": "ilos",
                          "guidance.feedforward": True, "guidance.distance": delta, "duration": 200.0}))
    return runs


def offset_turn(trace: dict, skip: float = 20.0) -> tuple[float, float]:
    """(mean turn rate [rad/s], mean speed [m/s]) of a constant-offset run over t >= ``skip`` (whole gait
    periods when the run is 20 + 5 k s long): the heading's change over the time, and the length of the
    CM's path sampled once per second over the time."""
    t, h, cm = (np.asarray(trace[k], float) for k in ("t", "heading", "cm"))
    keep = t >= min(skip, 0.5 * t[-1])
    t, h, cm = t[keep], h[keep], cm[keep]
    rate = (h[-1] - h[0]) / (t[-1] - t[0])
    step = max(1, int(round(1.0 / (t[1] - t[0]))))
    pts = cm[::step]
    speed = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() / (t[::step][-1] - t[0]))
    return float(rate), speed if math.isfinite(speed) else math.nan
