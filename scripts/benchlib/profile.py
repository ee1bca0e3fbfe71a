"""Where the time of one control step goes (N = 4, the stock scenario).

* cProfile of the loops of ``profile_duration`` s runs of the stock stack in C, of the mixed controller
  (the user's heading law in Python, ``userparts.UserSaturatedPD``), of the wholly-Python controller and
  of the stock stack with the sine path in Python (``userparts.python_form``), each from the default
  initial error (the start of the approach to the path): the top functions by own time (tottime) and by
  cumulative time, in us per control step. The profiler adds its own cost to every Python call (the
  run's us per control step under the profiler is given beside the unprofiled one), so compare rows
  with each other;
* isolated calls at a moving state of ``models/snake4.xml``, each timed from a Python loop (best of 5
  means): bare ``mj_step``, with the C friction callback, with the stock C controller and with the mixed
  controller armed inside it, each C form as a separate call, and the Python pieces (the state
  conversion, the dynamics, the PFL terms, the whole Python controller).
"""

from __future__ import annotations

import cProfile
import pstats
from pathlib import Path

import mujoco

from snake_mj.controllers.paths import PATHS
from snake_mj import SnakeParams, native
from snake_mj.plant import Plant
from snake_mj.scenario import Scenario
from snake_mj.sim import Observation, Simulation

from .common import ROOT, SNAKE4_XML, Sizes, moving_state, us_per_call
from .userparts import UserSaturatedPD, python_form


def _function_name(key: tuple) -> str:
    filename, line, name = key
    if filename == "~":
        return name  # a builtin, e.g. "<built-in method mujoco._functions.mj_step>"
    path = Path(filename)
    try:
        shown = str(path.resolve().relative_to(ROOT))
    except ValueError:
        parts = path.parts
        shown = "/".join(parts[parts.index("site-packages") + 1:]) if "site-packages" in parts else path.name
    return f"{shown}:{line}({name})"


def _simulation(scenario: Scenario, backend: str) -> Simulation:
    return Simulation(scenario.params(), scenario.make_controller(), timestep=scenario.timestep,
                      control_period=scenario.control_period, integrator=scenario.integrator,
                      friction=scenario.friction, controller_backend=backend, initial=scenario.initial_state())


def cprofile(scenario: Scenario, backend: str, top: int) -> dict:
    """cProfile of the loop of one run (``Simulation.advance``; building the model and the C form is left
    out): the top functions by tottime and by cumtime."""
    sim = _simulation(scenario, backend)
    prof = cProfile.Profile()
    prof.enable()
    traj = sim.advance(scenario.duration)
    prof.disable()
    plain = _simulation(scenario, backend).advance(scenario.duration)
    ticks = round(scenario.duration / scenario.control_period)
    stats = pstats.Stats(prof).stats  # {(file, line, name): (primitive calls, calls, tottime, cumtime, callers)}

    def row(key, value):
        _, calls, tottime, cumtime, _ = value
        return {"function": _function_name(key), "calls_per_control_step": calls / ticks,
                "tottime_us_per_control_step": tottime / ticks * 1e6,
                "cumtime_us_per_control_step": cumtime / ticks * 1e6}
    by_tot = sorted(stats.items(), key=lambda kv: -kv[1][2])[:top]
    by_cum = sorted(stats.items(), key=lambda kv: -kv[1][3])[:top]
    return {"controller_backend": sim.controller_backend, "duration_s": scenario.duration,
            "us_per_control_step_under_cprofile": traj.wall_time / ticks * 1e6,
            "us_per_control_step_unprofiled": plain.wall_time / ticks * 1e6,
            "top_by_tottime": [row(k, v) for k, v in by_tot], "top_by_cumtime": [row(k, v) for k, v in by_cum]}


def isolated(number: int) -> dict:
    """us per call of single calls at a moving state of models/snake4.xml."""
    from snake_mj.controllers.pfl import pfl_terms
    from snake_mj.ccontrol import TICK, compile_controller

    params = SnakeParams()
    m = mujoco.MjModel.from_xml_path(str(SNAKE4_XML))
    plant = Plant(params, m, moving_state(m))
    d = plant.data
    mujoco.mj_forward(m, d)
    period = Scenario().control_period
    stock = Scenario().make_controller()
    stock.reset(period, params)
    cm, heading, q, cmv, hr, qd, _ = plant.state_arrays()
    obs = Observation(cm=cm, heading=heading, joint_angles=q, cm_velocity=cmv, heading_rate=hr, joint_rates=qd,
                      plant=plant)
    dyn = plant.dynamics()
    out = {
        "mj_step (snake4.xml, no friction)": us_per_call(lambda: mujoco.mj_step(m, d), number),
        "mj_fwdPosition + mj_fwdVelocity": us_per_call(
            lambda: (mujoco.mj_fwdPosition(m, d), mujoco.mj_fwdVelocity(m, d)), number),
        "Plant.state_arrays": us_per_call(plant.state_arrays, number),
        "Plant.dynamics": us_per_call(plant.dynamics, number),
        "pfl_terms(dynamics)": us_per_call(lambda: pfl_terms(dyn), number),
        "Python controller (t, obs), the stock stack": us_per_call(lambda: stock(0.5, obs), number),
    }
    if not native.available():
        return out
    with native.native_friction(d):
        out["mj_step (snake4.xml, C friction callback)"] = us_per_call(lambda: mujoco.mj_step(m, d), number)
    for label, law in (("stock C controller", None), ("mixed controller (user PD called back)", UserSaturatedPD())):
        sc = Scenario() if law is None else Scenario(heading=law)
        ctrl = sc.make_controller()
        ctrl.reset(period, params)
        fast = compile_controller(ctrl, plant)
        fast.reset(period)
        out[f"{label}, a separate call (runs the position and velocity stages itself)"] = us_per_call(
            lambda: fast(0.5), number)
        with native.native_friction(d), fast.in_step(period) as ud:
            def armed_step(ud=ud):
                ud[TICK] = 0
                mujoco.mj_step(m, d)
            out[f"mj_step (snake4.xml, C friction callback) with the {label} armed inside"] = us_per_call(
                armed_step, number)
        fast.detach()
    writer = native.writer(m)
    out["C friction into xfrc_applied (one direct call)"] = us_per_call(lambda: writer(d), number)
    return out


def measure(sizes: Sizes) -> dict:
    D = sizes.profile_duration
    runs = {"C": (Scenario(duration=D), "auto"),
            "mixed user PD": (Scenario(duration=D, heading=UserSaturatedPD()), "auto"),
            "Python": (Scenario(duration=D), "python"),
            "sine path in Python": (Scenario(duration=D, path=python_form(PATHS["sine"]())), "auto")}
    return {"duration_s": D, "cprofile": {k: cprofile(sc, be, sizes.profile_top) for k, (sc, be) in runs.items()},
            "isolated_us": isolated(sizes.isolated_number)}
