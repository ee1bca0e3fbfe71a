"""The obstacle-aided locomotion benchmark: ``python -m snake_mj.benchmark --suite obstacles --out DIR``.

Hexagonal peg fields of several spacings x isotropic and anisotropic ground x frictionless and
mu = 0.3 pegs x controllers x seeded starts (issue 17, point 6). Every run is a ``Scenario`` (the one
loop, the C stack where the parts have kernels) on the sweep engine (``snake_mj.sweep.sweep``: a local
pool of worker processes, or any engine, e.g. Dask). ``DIR/benchmark.json`` holds every run and every
cell's statistics; ``DIR/trails_*.png`` the CM trails over the field per cell.

The snake: N = 10 links of m = 0.1 kg, 2l = 0.14 m (a body length of 1.4 m), J = m (2l)^2 / 12, capsule
radius 0.02 m; pegs of radius 0.03 m. The gait is the serpenoid of Sec. 8 (alpha = pi/6, omega = 2 pi/5,
delta = 2 pi/9) with zero offset (heading law "zero": no steering, the field alone decides where the snake
goes). Each start (seed s): the CM uniform in a 1 m square at the field's centre, the heading uniform in
[-pi, pi), the body in the gait's shape at t = 0 (``initial_shape = "gait"``), drawn again until the body
is clear of the pegs. Ground: isotropic c_t = c_n = 1 N s/m (without obstacles the CM cannot move at all:
any progress is the pegs'), anisotropic c_t = 1, c_n = 10 N s/m.

Per run: ``displacement`` (|p(T) - p(0)|, m), ``speed`` (displacement / T, m/s), ``success`` (at least one
body length per 10 s: speed >= 1.4 m / 10 s), ``jammed`` (in contact during at least half of the last 2 s
while the CM moved less than 2 cm in them), and the contact statistics of ``snake_mj.metrics.
contact_metrics``. Per cell: the success rate, the mean and median speed, the jam rate, the mean contact
fraction and force.

The controllers: ``pfl`` (the paper's joint law (29) through PFL (21): stiff, in C), ``pd`` (the compliant
servo of ``controllers.joint``, in C), ``directional`` (the contact-aware servo of ``controllers.joint``,
in Python: it reads the contacts; its equations are this project's own after two abstracts, see there).
"""

from __future__ import annotations

import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

from snake_mj import command
from snake_mj.obstacles import Lattice, Obstacles, capsules_overlap
from snake_mj.scenario import Scenario
from snake_mj.state import SnakeState

__all__ = ["BODY_LENGTH", "CONTROLLERS", "GROUNDS", "plan", "render_table", "run_obstacles", "run_record",
           "write_doc"]

N_LINKS, HALF_LENGTH, MASS, RADIUS, PEG_RADIUS = 10, 0.07, 0.1, 0.02, 0.03
BODY_LENGTH = 2 * HALF_LENGTH * N_LINKS   # [m]
SPACINGS = (0.25, 0.30, 0.40)             # hex lattice centre spacings [m]
GROUNDS = {"isotropic": {"c_t": 1.0, "c_n": 1.0}, "anisotropic": {"c_t": 1.0, "c_n": 10.0}}
FRICTIONS = (0.0, 0.3)                    # peg friction mu
CONTROLLERS = {"pfl": {"law": "pfl"}, "pd": {"law": "pd", "k_p": 2.0, "k_d": 0.05},
               "directional": {"law": "directional", "k_p": 2.0, "k_d": 0.05, "gain": 0.8, "force_scale": 1.0}}
SEEDS, DURATION, FIELD = 20, 10.0, 4.0    # starts per cell; run [s]; half side of the field [m]
QUICK = {"spacings": (0.25,), "grounds": ("anisotropic",), "frictions": (0.0,), "seeds": 2, "duration": 2.0}


def _base(spacing: float, ground: str, mu: float, controller: str, duration: float) -> dict:
    return {
        "n_links": N_LINKS, "link_half_length": HALF_LENGTH, "link_mass": MASS,
        "link_inertia": MASS * (2 * HALF_LENGTH) ** 2 / 12, **GROUNDS[ground],
        "path": "straight", "heading": "zero", "initial_shape": "gait", "duration": duration,
        "joint": dict(CONTROLLERS[controller]),
        "obstacles": {"lattices": [{"kind": "hex", "spacing": spacing, "radius": PEG_RADIUS,
                                    "area": [-FIELD, -FIELD, FIELD, FIELD]}],
                      "contact": {"mu": mu}},
    }


def _starts(base: dict, seeds: int) -> list[dict]:
    """The seeded starts clear of the pegs (seed s: ``numpy.random.default_rng(s)``, redrawn until clear):
    initial_error_x/y (p_d(0) = 0 on the straight path) and the heading."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)   # the isotropic ground's warning
        probe = Scenario.from_dict({k: v for k, v in base.items() if k != "obstacles"})
    params = probe.params()
    obstacles = Obstacles.from_dict(base["obstacles"])
    shape = probe.initial_state()          # the gait's shape at t = 0 (Scenario.initial_state), moved below
    out = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        for _ in range(1000):
            cm = rng.uniform(-0.5, 0.5, 2)
            heading = float(rng.uniform(-math.pi, math.pi))
            trial = SnakeState(cm=cm, heading=heading, joint_angles=shape.joint_angles)
            if not capsules_overlap(params, trial, obstacles):
                out.append({"initial_error_x": float(-cm[0]), "initial_error_y": float(-cm[1]),
                            "initial_heading": heading})
                break
        else:
            raise RuntimeError(f"no start clear of the pegs in 1000 draws (seed {seed})")
    return out


def plan(quick: bool = False, seeds: int | None = None) -> list[dict]:
    """Every run: {"cell": (spacing, ground, mu, controller), "seed", "values" (scenario keys)}; ``seeds``
    overrides the starts per cell (fewer: a reduced run, not the benchmark)."""
    q = QUICK if quick else {}
    spacings, grounds = q.get("spacings", SPACINGS), q.get("grounds", tuple(GROUNDS))
    frictions, duration = q.get("frictions", FRICTIONS), q.get("duration", DURATION)
    seeds = seeds if seeds is not None else q.get("seeds", SEEDS)
    runs = []
    for spacing in spacings:
        for ground in grounds:
            for mu in frictions:
                starts = None   # the same starts for every controller of a layout
                for controller in CONTROLLERS:
                    base = _base(spacing, ground, mu, controller, duration)
                    starts = starts or _starts(base, seeds)
                    for seed, start in enumerate(starts):
                        runs.append({"cell": (spacing, ground, mu, controller), "seed": seed,
                                     "values": {**base, **start}})
    return runs


def run_record(traj, duration: float) -> dict:
    """The per-run numbers of the module docstring from a trajectory."""
    from snake_mj.metrics import contact_metrics

    t, cm = traj.t, traj.cm
    ok = np.isfinite(cm).all(axis=1)
    t, cm = t[ok], cm[ok]
    displacement = float(np.linalg.norm(cm[-1] - cm[0])) if len(cm) else 0.0
    simulated = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    speed = displacement / simulated if simulated > 0 else 0.0
    last = t >= t[-1] - 2.0 if len(t) else np.zeros(0, bool)
    contact = np.asarray(traj.contact_count, float)[ok][last] if len(t) else np.zeros(0)
    moved = float(np.linalg.norm(cm[last][-1] - cm[last][0])) if last.any() else 0.0
    return {
        "status": traj.status, "displacement": displacement, "speed": speed,
        "success": bool(speed >= BODY_LENGTH / 10.0),
        "jammed": bool(contact.size and (contact > 0).mean() >= 0.5 and moved < 0.02),
        **contact_metrics(traj), "trail": cm[:: max(1, len(cm) // 100)].round(4).tolist(),
    }


def _cells(records: list[dict]) -> list[dict]:
    cells: dict[tuple, list] = {}
    for r in records:
        cells.setdefault(tuple(r["cell"]), []).append(r)
    out = []
    for (spacing, ground, mu, controller), rs in cells.items():
        speeds = np.array([r["speed"] for r in rs])
        out.append({
            "spacing": spacing, "ground": ground, "mu": mu, "controller": controller, "runs": len(rs),
            "completed": sum(r["status"] == "completed" for r in rs),
            "success_rate": float(np.mean([r["success"] for r in rs])),
            "mean_speed": float(speeds.mean()), "median_speed": float(np.median(speeds)),
            "max_speed": float(speeds.max()),
            "jam_rate": float(np.mean([r["jammed"] for r in rs])),
            "mean_contact_fraction": float(np.mean([r["contact_fraction"] or 0.0 for r in rs])),
            "mean_contact_force": float(np.mean([r["mean_contact_force"] or 0.0 for r in rs])),
        })
    return out


def _figures(records: list[dict], out: Path) -> list[str]:
    """One figure per layout (spacing, ground, mu): the pegs and every run's CM trail, per controller."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    layouts: dict[tuple, list] = {}
    for r in records:
        layouts.setdefault(tuple(r["cell"][:3]), []).append(r)
    names = []
    for (spacing, ground, mu), rs in layouts.items():
        fig, axes = plt.subplots(1, len(CONTROLLERS), figsize=(4.2 * len(CONTROLLERS), 4.2), squeeze=False)
        pegs = Lattice("hex", spacing, PEG_RADIUS, (-1.6, -1.6, 1.6, 1.6)).centres()
        for ax, controller in zip(axes[0], CONTROLLERS):
            for x, y in pegs:
                ax.add_patch(plt.Circle((x, y), PEG_RADIUS, color="0.6"))
            for r in rs:
                if r["cell"][3] == controller:
                    trail = np.array(r["trail"])
                    ax.plot(trail[:, 0], trail[:, 1], lw=1.0, color="tab:green" if r["success"] else "tab:red")
                    ax.plot(*trail[0], "k.", ms=3)
            ax.set_title(f"{controller}: {sum(r['success'] for r in rs if r['cell'][3] == controller)}/"
                         f"{sum(r['cell'][3] == controller for r in rs)} succeed", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xlim(-1.6, 1.6)
            ax.set_ylim(-1.6, 1.6)
        fig.suptitle(f"hex {spacing:g} m, {ground} ground, peg mu = {mu:g}: CM trails (green: >= 1 body "
                     "length / 10 s)", fontsize=9)
        name = f"trails_{spacing:g}_{ground}_{mu:g}.png"
        fig.savefig(out / name, dpi=80)
        plt.close(fig)
        names.append(name)
    return names


def run_obstacles(out, quick: bool = False, workers: int | None = None, engine=None, progress=None,
                  seeds: int | None = None) -> dict:
    """Run the suite (see the module docstring) into ``out``; returns what ``benchmark.json`` holds."""
    from snake_mj.sweep import sweep

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = plan(quick, seeds)
    duration = runs[0]["values"]["duration"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        scenarios = [Scenario.from_dict(r["values"]) for r in runs]
    started = time.perf_counter()
    trajectories = sweep(scenarios, processes=workers, engine=engine, sample_every=100)
    wall = time.perf_counter() - started
    records = []
    for r, traj in zip(runs, trajectories):
        records.append({"cell": list(r["cell"]), "seed": r["seed"], **run_record(traj, duration),
                        "start": {k: r["values"][k] for k in ("initial_error_x", "initial_error_y", "initial_heading")}})
    data = {"suite": "obstacles", "quick": quick, "seeds": max(r["seed"] for r in runs) + 1, "runs": len(records), "wall_time": wall,
            "workers": workers, "body_length": BODY_LENGTH, "duration": duration,
            "cells": _cells(records), "records": records}
    data["figures"] = _figures(records, out)
    command.write_atomic(out / "benchmark.json", json.dumps(data, indent=1))
    if progress is not None:
        progress(len(records), len(records), None)
    return data


#: the markers between which ``write_doc`` puts the results table
BEGIN, END = "<!-- results: generated by python -m snake_mj.benchmark --suite obstacles --doc -->", "<!-- /results -->"


def render_table(data: dict) -> str:
    """The cells of ``data`` (``benchmark.json``) as a Markdown table."""
    lines = [f"{data['runs']} runs, {data.get('seeds', '?')} starts per cell, {data['duration']:g} s each"
             + (" (a reduced run, not the benchmark)" if data.get("seeds", SEEDS) < SEEDS or data.get("quick") else ""),
             "", "| spacing [m] | ground | peg mu | controller | success | mean speed [m/s] | median | max | "
             "jams | in contact | mean contact force [N] |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in sorted(data["cells"], key=lambda c: (c["spacing"], c["ground"], c["mu"], c["controller"])):
        lines.append(f"| {c['spacing']:g} | {c['ground']} | {c['mu']:g} | {c['controller']} | "
                     f"{c['success_rate']:.0%} | {c['mean_speed']:.3f} | {c['median_speed']:.3f} | "
                     f"{c['max_speed']:.3f} | {c['jam_rate']:.0%} | {c['mean_contact_fraction']:.0%} | "
                     f"{c['mean_contact_force']:.2f} |")
    return "\n".join(lines)


def write_doc(data: dict, doc) -> Path:
    """Put ``render_table(data)`` between the markers of ``doc`` (appended with them if absent)."""
    doc = Path(doc)
    text = doc.read_text() if doc.exists() else ""
    block = f"{BEGIN}\n{render_table(data)}\n{END}"
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        text = head + block + rest.split(END, 1)[1]
    else:
        text = text + ("\n" if text else "") + block + "\n"
    command.write_atomic(doc, text)
    return doc
