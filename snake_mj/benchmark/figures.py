"""The benchmark's figures (matplotlib, the ``plot`` extra): per path, the CM trails of all laws and e(t).

``path_figure(path_name, polyline, traces, out)`` draws, for one path and one case, the path (dashed)
with the CM trail of each law from the first seeded start on the left, and on the right, per law, the
median over the seeded starts of |e|(t) (each run's |e| averaged over one gait period, 5 s, so that the
gait's own wiggle does not hide the trend; log scale) with the band between its quartiles, into a small
PNG. The traces are the runs' thinned samples (``runner.TRACE_EVERY``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snake_mj.params import ParameterError

__all__ = ["COLORS", "path_figure", "require_matplotlib", "seed_band"]

#: one colour per law, in the order of ``suite.LAWS``
COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#17becf", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#bcbd22",
          "#7f7f7f")


def require_matplotlib():
    """matplotlib.pyplot with the Agg backend; ParameterError naming the ``plot`` extra if missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ParameterError("matplotlib", "missing", "installed: pip install \".[plot]\" (the figures of "
                             "the benchmark need it)") from None
    return plt


def _gait_mean_abs(t: np.ndarray, e: np.ndarray, window: float = 5.0) -> np.ndarray:
    """|e| averaged over the ``window`` [s] (one gait period) ending at each sample (fewer at the start)."""
    a = np.abs(e)
    a = np.where(np.isfinite(a), a, 0.0)
    c = np.concatenate([[0.0], np.cumsum(a)])
    lo = np.searchsorted(t, t - window, side="left")
    idx = np.arange(t.size)
    return (c[idx + 1] - c[lo]) / (idx + 1 - lo)


def seed_band(traces: list[dict], window: float = 5.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, q25, median, q75) over the runs ``traces`` of their gait-period mean |e| (``_gait_mean_abs``) on
    the longest run's sample times (a run that stopped early counts only while it ran)."""
    longest = max(traces, key=lambda tr: len(tr["t"]))
    t = np.asarray(longest["t"], float)
    rows = np.full((len(traces), t.size), np.nan)
    for k, tr in enumerate(traces):
        tk = np.asarray(tr["t"], float)
        rows[k, :tk.size] = _gait_mean_abs(tk, np.asarray(tr["e"], float), window)
    q25, med, q75 = np.nanpercentile(rows, [25, 50, 75], axis=0)
    return t, q25, med, q75


def path_figure(title: str, polyline: np.ndarray, traces: dict[str, list[dict]], out: Path) -> Path:
    """Write ``out`` (PNG): the path and the CM trails of the first run of each law (left), the median
    and quartile band of |e|(t) over each law's runs (right) (``traces``: law name -> the runs' traces,
    each {"t", "cm", "e"}, the first seed first)."""
    plt = require_matplotlib()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.0), constrained_layout=True,
                                 gridspec_kw={"width_ratios": [1.2, 1.0]})
    line = np.asarray(polyline, float)
    cms = [np.asarray(trs[0]["cm"], float) for trs in traces.values()]
    pts = np.concatenate([c[np.isfinite(c).all(axis=1)] for c in cms]) if cms else line
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    keep = ((line >= lo) & (line <= hi)).all(axis=1)
    shown = np.where(keep[:, None], line, np.nan)          # a gap where the path leaves the frame, not a chord
    ax.plot(shown[:, 0], shown[:, 1], "k--", lw=1.0, label="path")
    for k, (law, trs) in enumerate(traces.items()):
        cm = np.asarray(trs[0]["cm"], float)
        color = COLORS[k % len(COLORS)]
        ax.plot(cm[:, 0], cm[:, 1], color=color, lw=1.0, label=law)
        t, lo_q, med, hi_q = seed_band(trs)
        bx.fill_between(t, np.maximum(lo_q, 1e-5), np.maximum(hi_q, 1e-5), color=color, alpha=0.2, lw=0)
        bx.semilogy(t, np.maximum(med, 1e-5), color=color, lw=1.0, label=law)
    ax.plot(*cms[0][0], "ko", ms=4) if cms else None
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{title}: CM trails")
    ax.legend(fontsize=7, loc="best")
    bx.axhline(0.01, color="0.6", lw=0.8, ls=":")
    bx.axhline(0.05, color="0.6", lw=0.8, ls="--")
    bx.set_xlabel("t [s]")
    bx.set_ylabel("|e|, mean over 5 s: median, quartiles [m]")
    bx.set_ylim(1e-4, 10)
    bx.set_title(f"{title}: |e| (1 cm dotted, 5 cm dashed)")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out
