"""The benchmark's targets and its diagnostic runs, evaluated from the cells (``cells``: the seeded runs of
each law, path and case, summed up).

Targets, each computed from the cells with the criterion stated here, never assumed. "Median" is the
median over a cell's seeded starts of the last-quarter mean |e|; a law **qualifies** for a target only
where phi0 was saturated less than 1 % of the steady-state time in every run of its cell
(``cells.SATURATION_LIMIT``):

* ``circle``, ``sine``: on the path (nominal case) the best qualifying law's median is <= 1 cm;
* ``incline``: on the straight path with the 5 deg incline across it, integral LOS (``ilos-pd``) qualifies
  with a median <= 5 mm where look-ahead LOS (``lookahead-pd``) keeps a median >= 2 cm;
* ``cascaded``: the cascaded law inside its theorem's hypothesis (``cascaded-theorem``, Delta > |X/Y|)
  converges on the straight and slope paths (nominal): every seeded run succeeds (``cells.succeeded``),
  the median is below 1 cm, and it qualifies. This is the verdict that tests the theorem; the same
  numbers of ``cascaded`` (Delta = 0.25 m, outside the hypothesis) are given beside it.

A target is not run (``met`` None) only where its cells are missing; a cell whose runs gave no
last-quarter |e| at all (every one failed before it) counts as run and not met.

In the quick version (a few seconds per run) the targets are not judged: ``met`` is None and the
measured text says so.

Diagnostics (extra runs, not laws x paths x cases): the averaged-model constants against the plant (the
gait with a constant offset phi0 turns at turn_gain v_bar phi0), the cascaded law with the source's
gait-mean feed-forward (``cancel_gait_mean``), and a gain-sensitivity grid of ``cascaded-ilos`` on the sine
from the paper's start.
"""

from __future__ import annotations

import math

import numpy as np

from snake_mj.benchmark.cells import find_cell

__all__ = ["DIAGNOSTIC_OFFSETS", "TARGETS", "diagnostic_runs", "evaluate_targets", "offset_turn"]

TARGETS = {
    "circle": "circle, nominal: the best qualifying law's median last-quarter mean |e| <= 1 cm",
    "sine": "sine, nominal: the best qualifying law's median last-quarter mean |e| <= 1 cm",
    "incline": "straight, 5° incline across: ilos-pd qualifies with a median <= 5 mm, lookahead-pd's median "
               ">= 2 cm",
    "cascaded": "cascaded-theorem (Δ > |X/Y|) converges on straight and slope (nominal): every run succeeds, "
                "median < 1 cm, qualifies",
}

#: the constant offsets [rad] of the averaged-model check, and its duration [s] (the first 20 s are left out)
DIAGNOSTIC_OFFSETS = (0.05, 0.1, -0.2)
DIAGNOSTIC_DURATION = 60.0

LQ = "last_quarter_mean_abs_cross_track"


def _median(cell) -> float | None:
    return None if cell is None else cell["stats"][LQ]["median"]


def _mm(x) -> str:
    return "—" if x is None else f"{x * 1000:.3g} mm"


def _sat(cell) -> str:
    m = cell["stats"]["phi0_saturated_fraction"]["max"]
    return "φ0 saturation n/a" if m is None else f"φ0 saturated up to {100 * m:.2g} % of the steady state"


def evaluate_targets(table: list[dict], quick: bool = False) -> dict:
    """{target: {"criterion", "measured" (words), "values", "met" (True, False or None: not run or the
    quick version)}} from the cells ``table``."""
    out = {}
    for path in ("circle", "sine"):
        ran = [c for c in table if c["path"] == path and c["case"] == "nominal"]
        if not ran:
            out[path] = {"criterion": TARGETS[path], "measured": "not run", "values": {}, "met": None}
            continue
        rows = [c for c in ran if _median(c) is not None]
        ok = [c for c in rows if c["saturation_ok"]]
        best_all = min(rows, key=_median) if rows else None
        words = []
        met = None
        if ok:
            best = min(ok, key=_median)
            words.append(f"best qualifying: {best['law']}, median {_mm(_median(best))}")
            met = bool(_median(best) <= 0.01)
        else:
            words.append("no law qualifies")
            met = False
        if best_all is not None and not best_all["saturation_ok"]:
            words.append(f"{best_all['law']} keeps {_mm(_median(best_all))} but does not qualify ({_sat(best_all)})")
        out[path] = {"criterion": TARGETS[path], "measured": "; ".join(words),
                     "values": {c["law"]: {"median": _median(c), "saturation_ok": c["saturation_ok"]} for c in rows},
                     "met": met}
    ilos = find_cell(table, "ilos-pd", "straight", "incline")
    los = find_cell(table, "lookahead-pd", "straight", "incline")
    if ilos is None or los is None:
        out["incline"] = {"criterion": TARGETS["incline"], "measured": "not run", "values": {}, "met": None}
    else:
        out["incline"] = {"criterion": TARGETS["incline"],
                          "measured": f"ilos-pd median {_mm(_median(ilos))} ({_sat(ilos)}), lookahead-pd median "
                                      f"{_mm(_median(los))}",
                          "values": {"ilos-pd": _median(ilos), "lookahead-pd": _median(los)},
                          "met": bool(_median(ilos) is not None and _median(los) is not None
                                      and _median(ilos) <= 0.005 and ilos["saturation_ok"] and _median(los) >= 0.02)}
    parts, met, values = [], True, {}
    for path in ("straight", "slope"):
        c = find_cell(table, "cascaded-theorem", path, "nominal")
        if c is None:
            met = None
            continue
        t5 = c["stats"]["time_to_5cm"]["median"]
        values[path] = {"success_rate": c["success_rate"], "median": _median(c), "time_to_5cm_median": t5}
        parts.append(f"{path}: {100 * c['success_rate']:.0f} % of runs succeed, median t(|e| < 5 cm) "
                     + ("—" if t5 is None else f"{t5:.3g} s") + f", median {_mm(_median(c))}")
        ok = c["success_rate"] == 1.0 and _median(c) is not None and _median(c) < 0.01 and c["saturation_ok"]
        met = met and ok if met is not None else None
        outside = find_cell(table, "cascaded", path, "nominal")
        if outside is not None and _median(outside) is not None:
            parts[-1] += (f" (cascaded at Δ = 0.25 m, outside the hypothesis: {100 * outside['success_rate']:.0f} %, "
                          f"median {_mm(_median(outside))})")
    out["cascaded"] = {"criterion": TARGETS["cascaded"], "measured": "; ".join(parts) or "not run",
                       "values": values, "met": met}
    if quick:
        for t in out.values():
            t["met"] = None
            t["measured"] = "not judged (quick version: the numbers mean nothing): " + t["measured"]
    return out


#: the gains of the sensitivity runs: cascaded-ilos on the sine with (Delta [m], k_theta [1/s^2])
SENSITIVITY = ((0.25, 30.0), (0.25, 60.0), (0.35, 30.0), (0.35, 60.0), (0.5, 30.0), (0.5, 60.0))


def diagnostic_runs(quick: bool):
    """(id, kind, scenario keys) of the diagnostic runs: the constant offsets (straight path), the cascaded
    law with the source's gait-mean feed-forward and without it (straight path), and the gain sensitivity of
    ``cascaded-ilos`` on the sine (not in the quick version)."""
    duration = 10.0 if quick else DIAGNOSTIC_DURATION
    offsets = DIAGNOSTIC_OFFSETS[:1] if quick else DIAGNOSTIC_OFFSETS
    runs = [(f"diag-offset{phi:+g}", "offset", {"path": "straight", "heading": "constant", "heading.phi0": phi,
                                                "duration": duration}) for phi in offsets]
    for kind, cancel in (("gait_mean", True), ("plain", False)):
        runs.append((f"diag-cascaded-{kind.replace('_', '-')}", kind,
                     {"path": "straight", "heading": "cascaded", "heading.cancel_gait_mean": cancel,
                      "guidance": "los", "guidance.feedforward": False, "duration": 10.0 if quick else 200.0}))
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
