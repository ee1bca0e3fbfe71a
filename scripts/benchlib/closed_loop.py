"""Single runs of the one simulation loop, as ratios to bare stepping.

Rows (N = 4 unless named; the stock scenario: slope path, look-ahead guidance, saturated PD heading law,
serpenoid gait, joint law and PFL, from the default initial error):

* ``stock rec``: all in C, recording at 100 Hz (``single.RECORDING``); ``stock``: without recording,
  every sample kept (``sample_every=1``, the API default);
* ``mixed user PD rec``: the stock stack with the user's own heading law in Python
  (``userparts.UserSaturatedPD``, the same law as the stock one, no kernel): the C stack calls it back
  once per control period; ``mixed plugin rec``: the same with ``examples/plugin_heading.py``'s law;
* ``python rec``: the wholly-Python controller (``controller_backend="python"``), recording
  (``python_duration``: 50 s in the full run, to keep the run short; its cost per step hardly depends
  on the length);
  ``python short``: the same configuration as the old bench's ``N=4 native python`` row (no recording,
  ``sample_every=1``, ``short_duration``), the "today" the wholly-Python controller is held to;
* ``N=32 rec``: N = 32, all in C, recording.
* ``500 pegs rec``: the stock run among 500 pegs (``PEG_FIELD``, a square lattice around the path; issue 17
  asks at most 2x ``stock rec`` per simulated second, ``obstacle_ratio``).

The rows run interleaved chunk by chunk (``single.interleaved``); the mixed and the wholly-Python runs
are checked against the C run (the same law must give the same run).
"""

from __future__ import annotations

import numpy as np

from snake_mj.scenario import Scenario

from .bare import with_ratio
from .common import Sizes
from .single import RECORDING, SingleRun, interleaved, summary
from .userparts import UserSaturatedPD

CHUNKS = 20
#: 500 pegs of radius 3 cm, 0.5 m apart, around the stock run's path (clear of its start)
PEG_FIELD = {"lattices": [{"kind": "square", "spacing": 0.5, "radius": 0.03, "area": [-6.0, -6.0, 3.5, 6.5],
                           "offset": [0.0, 0.25]}]}


def agreement(a, b) -> dict:
    """Max |difference| of CM [m], heading [rad] and torques [N m] between two runs' common samples."""
    n = min(len(a.t), len(b.t))
    if n == 0 or not np.array_equal(a.t[:n], b.t[:n]):
        return {"samples": 0, "cm_m": None, "heading_rad": None, "torque_nm": None}
    return {"samples": n, "cm_m": float(np.abs(a.cm[:n] - b.cm[:n]).max()),
            "heading_rad": float(np.abs(a.heading[:n] - b.heading[:n]).max()),
            "torque_nm": float(np.abs(a.torques[:n] - b.torques[:n]).max())}


def plugin_law():
    """``examples/plugin_heading.py``'s ``Proportional`` law, or None if the example cannot be imported."""
    try:
        from examples.plugin_heading import Proportional
    except ImportError:
        return None
    return Proportional()


def measure(sizes: Sizes, bare: dict) -> dict:
    D = sizes.scenario_duration
    runs = {
        "stock rec": SingleRun(Scenario(duration=D), **RECORDING, keep=True),
        "stock": SingleRun(Scenario(duration=D)),
        "mixed user PD rec": SingleRun(Scenario(duration=D, heading=UserSaturatedPD()), **RECORDING, keep=True),
        "python rec": SingleRun(Scenario(duration=sizes.python_duration), "python", **RECORDING, keep=True),
        "python short": SingleRun(Scenario(duration=sizes.short_duration), "python"),
        "N=32 rec": SingleRun(Scenario(duration=sizes.n32_duration, n_links=32), **RECORDING),
        "500 pegs rec": SingleRun(Scenario(duration=D, obstacles=PEG_FIELD), **RECORDING),
    }
    n_rounds = {"stock rec": sizes.scenario_rounds, "stock": sizes.scenario_rounds,
                "mixed user PD rec": sizes.scenario_rounds, "python rec": sizes.python_rounds,
                "python short": sizes.short_rounds, "N=32 rec": sizes.n32_rounds,
                "500 pegs rec": sizes.scenario_rounds}
    law = plugin_law()
    if law is not None:
        runs["mixed plugin rec"] = SingleRun(Scenario(duration=D, heading=law), **RECORDING)
        n_rounds["mixed plugin rec"] = sizes.scenario_rounds
    results = interleaved(runs, n_rounds, CHUNKS)
    rows = {}
    for key, run in runs.items():
        sc = run.scenario
        bare_key = "N=32" if sc.n_links == 32 else "snake4.xml"
        rows[key] = with_ratio({"n_links": sc.n_links, "path": sc.path.name, "heading": sc.heading.name,
                                "parts": {k: p.describe() for k, p in sc.parts().items()},
                                **summary(run, results[key])}, bare, bare_key)
    stock, mixed, python = (results[k][-1]["trajectory"] for k in ("stock rec", "mixed user PD rec", "python rec"))
    out = {"rows": rows, "chunks": CHUNKS,
           "agreement": {"mixed user PD rec vs stock rec": agreement(mixed, stock),
                         "python rec vs stock rec": agreement(python, stock)}}
    if law is None:
        out["skipped"] = {"mixed plugin rec": "examples.plugin_heading could not be imported"}
    a, b = rows["500 pegs rec"], rows["stock rec"]
    out["obstacle_ratio"] = {k: a[k] / b[k] for k in ("us_per_control_step_chunk_best",
                                                      "cpu_us_per_control_step_chunk_best")
                             if a.get(k) and b.get(k)}
    return out
