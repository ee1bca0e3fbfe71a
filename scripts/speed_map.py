"""Heat map of a sweep's mean forward speed over two swept axes, beside the averaged model's shape.

    python scripts/speed_map.py OUT PNG                      # the two axes of the sweep in OUT
    python scripts/speed_map.py OUT PNG --x c_n --y alpha    # choose them (others are averaged over)
    python scripts/speed_map.py OUT PNG --no-model           # the simulation only

Reads ``OUT/runs`` (``python -m snake_mj.sweep``). Each cell is the mean of ``mean_speed`` (progress
along the path over the run, ``snake_mj.metrics``) over the completed runs with those two axis values;
a cell with no completed run is grey. With the model (default), a second panel shows the averaged
model's prediction for the same runs, scaled by one factor so that it matches the simulation at the
cell of the smallest positive predicted speed whose simulated speed is positive too (smallest amplitude,
least anisotropy: where averaging is most valid), and a third the ratio simulation / scaled model: 1
where the averaged model's shape holds. Where no cell has both speeds positive (a path the snake does
not progress along) the model is left out, saying so. An axis of text (a law, a path) keeps the spec's
order.

The averaged model. First-order averaging of the control-oriented model of Liljebäck et al. (its
forward-velocity equation, book eq. 6.35: v_t' = -(c_t/m) v_t + (2 c_p/(N m)) v_n e^T phi
- (c_p/(N m)) phi^T A Dbar phi', c_p = (c_n - c_t)/(2l), read from the implementation in
albertomors/snekloc MATLAB/co_model.m) over one gait period, with phi_i = alpha sin(omega t + (i-1)
delta) and no offset: e^T phi averages to zero and so does its product with the slow v_n, and the
average of phi^T A Dbar phi' is (alpha^2 omega / 2) sum_ij (A Dbar)_ij sin((i-j) delta). Hence the
steady forward speed

    v = c_p alpha^2 omega k_delta / (2 N c_t),   k_delta = -sum_ij (A Dbar)_ij sin((i - j) delta),

which grows linearly in c_n/c_t - 1, with alpha^2 and with omega. This derivation is ours: the book's
own closed form could not be read from the sources available here (docs/sweeps.md). The model's joint
coordinates are lateral link displacements, not angles, so only the shape is compared (one scale).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def k_delta(n_links: int, delta: float) -> float:
    """-sum_ij (A Dbar)_ij sin((i - j) delta) for N links (A, D of the control-oriented model)."""
    n = n_links
    a = np.eye(n - 1, n) + np.eye(n - 1, n, 1)
    d = np.eye(n - 1, n) - np.eye(n - 1, n, 1)
    dbar = d.T @ np.linalg.inv(d @ d.T)
    i = np.arange(n - 1)
    return float(-np.sum((a @ dbar) * np.sin((i[:, None] - i[None, :]) * delta)))


def averaged_speed(n_links, half_length, c_t, c_n, alpha, omega, delta) -> float:
    """The averaged model's steady forward speed (module docstring), in the model's own units."""
    c_p = (c_n - c_t) / (2 * half_length)
    return c_p * alpha ** 2 * omega * k_delta(n_links, delta) / (2 * n_links * c_t)


def _model_inputs(scenario):
    """(N, l, c_t, c_n, alpha, omega, delta) of a scenario (its gait a serpenoid)."""
    p, g = scenario.params(), scenario.gait
    return p.n_links, p.link_half_length, p.c_t, p.c_n, g.alpha, g.omega, g.delta


def _axis_values(rows: list[dict], axis: str) -> list:
    """The axis's values: sorted if numbers, else (text: a law, a path) in the order of the rows."""
    values = list(dict.fromkeys(r[axis] for r in rows))
    return sorted(values) if all(isinstance(v, (int, float)) for v in values) else values


def label(value) -> str:
    """A tick label: a number to 3 significant digits, anything else as it is."""
    return f"{value:.3g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)


def model_scale(sim: np.ndarray, model: np.ndarray):
    """The one factor that scales the model onto the simulation, and its cell: at the cell of the
    smallest positive predicted speed whose simulated speed is positive too (where averaging is most
    valid). ``(scale, i, j)``, or ``None`` when no cell has both positive (e.g. a path the snake does not
    progress along): the model's shape is then not compared, rather than scaled by a negative factor."""
    ok = np.isfinite(sim) & np.isfinite(model) & (model > 0) & (sim > 0)
    if not ok.any():
        return None
    i, j = np.unravel_index(np.argmin(np.where(ok, model, np.inf)), model.shape)
    return float(sim[i, j] / model[i, j]), int(i), int(j)


def grid(rows: list[dict], x: str, y: str, value) -> tuple[list, list, np.ndarray]:
    """The values of x and y (sorted numbers, or text in the rows' order), and the mean of ``value(row)``
    over the completed rows of each cell."""
    xs = _axis_values(rows, x)
    ys = _axis_values(rows, y)
    total = np.zeros((len(ys), len(xs)))
    count = np.zeros((len(ys), len(xs)))
    for r in rows:
        v = value(r)
        if r["status"] == "completed" and v is not None and math.isfinite(v):
            i, j = ys.index(r[y]), xs.index(r[x])
            total[i, j] += v
            count[i, j] += 1
    with np.errstate(invalid="ignore"):
        return xs, ys, np.where(count > 0, total / np.maximum(count, 1), np.nan)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out", help="the sweep's output directory")
    p.add_argument("png", help="the figure to write")
    p.add_argument("--x", help="axis along x (default: the first of the sweep's two axes)")
    p.add_argument("--y", help="axis along y (default: the other)")
    p.add_argument("--no-model", action="store_true", help="only the simulation's map")
    args = p.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from snake_mj.scenario import Scenario
    from snake_mj.sweep import load_spec, read_runs

    out = Path(args.out)
    table = read_runs(out)
    spec = load_spec(out / "spec.toml")
    varied = [a for i, a in enumerate(spec.axes) if len({r.values[i] for r in spec.runs}) > 1]
    x = args.x or (varied[0] if varied else None)
    y = args.y or next((a for a in varied if a != x), None)
    if x not in spec.axes or y not in spec.axes or x == y:
        p.error(f"choose two different swept axes with --x/--y (the sweep's: {', '.join(spec.axes)})")
    rows = table.to_pylist()
    xs, ys, sim = grid(rows, x, y, lambda r: r["mean_speed"])
    others = [a for a in varied if a not in (x, y)]
    note = f"mean over {', '.join(others)}; " if others else ""
    failed = sum(r["status"] != "completed" for r in rows)

    fit_text, ratio = None, None
    if not args.no_model:
        model_of = {}
        for r in spec.runs:
            model_of[r.index] = averaged_speed(*_model_inputs(Scenario.from_dict(spec.mapping(r))))
        _, _, model = grid(rows, x, y, lambda r: model_of[r["run_index"]])
        fit = model_scale(sim, model)
        if fit is None:
            print("the averaged model is not compared: no cell where both the simulated and the predicted "
                  "mean speed are positive (the model is of forward speed along a straight line)")
        else:
            scale, i, j = fit
            fitted = scale * model
            ok = np.isfinite(sim) & np.isfinite(model) & (model != 0)
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.where(ok, sim / fitted, np.nan)
            fit_text = (f"model scaled by {scale:.4g} to match at {x} = {label(xs[j])}, {y} = {label(ys[i])}; "
                        f"simulation / model from {np.nanmin(ratio):.2f} to {np.nanmax(ratio):.2f}")

    speed_panels = [("simulation (MuJoCo): mean forward speed", sim)]
    if fit_text:
        speed_panels.append(("averaged model (Liljebäck et al.), one scale", fitted))
    vmin, vmax = np.nanmin(sim), np.nanmax(sim)  # the simulation's range; the model's beyond it saturates
    n = len(speed_panels) + (ratio is not None)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n + 1.0, 4.6), squeeze=False, constrained_layout=True)
    axes = axes[0]
    viridis = matplotlib.colormaps["viridis"].with_extremes(bad="0.8")

    def draw(ax, title, values, cmap, lo, hi, fmt):
        im = ax.imshow(values, origin="lower", cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
        ax.set_xticks(range(len(xs)), [label(v) for v in xs])
        ax.set_yticks(range(len(ys)), [label(v) for v in ys])
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(title, fontsize=10)
        if len(xs) * len(ys) <= 150:
            for i in range(len(ys)):
                for j in range(len(xs)):
                    if np.isfinite(values[i, j]):
                        ax.text(j, i, fmt(values[i, j]), ha="center", va="center", fontsize=7,
                                color="white" if values[i, j] < 0.5 * (lo + hi) else "black")
        return im

    def cm_s(v):
        return f"{100 * v:.1f}" if abs(v) >= 5e-4 else "0.0"

    for ax, (title, values) in zip(axes, speed_panels):
        im = draw(ax, title, values, viridis, vmin, vmax, cm_s)
    fig.colorbar(im, ax=list(axes[:len(speed_panels)]), label="mean forward speed [m/s] (cells: cm/s)",
                 extend="max" if fit_text and np.nanmax(fitted) > vmax else "neither")
    if ratio is not None:
        im = draw(axes[-1], "simulation / model", ratio, matplotlib.colormaps["magma"].with_extremes(bad="0.8"),
                  0.0, 1.1, lambda v: f"{v:.2f}")
        fig.colorbar(im, ax=axes[-1], label="simulation / scaled model [-]")
    fig.suptitle(f"{out.name}: {len(rows)} runs, {failed} not completed; {note}"
                 + (fit_text if fit_text else ""), fontsize=8)
    fig.savefig(args.png, dpi=130)
    print(f"wrote {args.png}")
    if fit_text:
        print(fit_text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
