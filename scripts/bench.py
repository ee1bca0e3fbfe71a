"""Speed and accuracy of snake-mj against bare MuJoCo stepping, in one run.

    python scripts/bench.py                    # full (a few minutes on 2 cores)
    python scripts/bench.py --quick            # short runs, same tables (noisier)
    python scripts/bench.py --json bench.json  # also write every number

Sections:

(a) bare ``mj_step`` of the same models and integrator (RK4 at 1 ms): ``models/snake4.xml`` and
    ``build_model(SnakeParams(n_links=N))`` for N = 4, 8, 16, 32, with and without the native friction
    actuators; from a Python loop (what ``snake_mj.sim`` pays) and from a C loop (``Batch(nsim=1).step
    (nstep=k)``).
(b) the closed-loop paper scenario ``Scenario(n_links=N).simulate()`` with friction "stage" and "native",
    without and with a Rerun ``Recorder`` writing a temporary .rrd: us per control step, real-time factor,
    ratio to bare Python-loop stepping of the same model.
(c) ``snake_mj.batch.simulate_batch`` for B = 256 paper scenarios (N = 4): simulated steps per second
    over all snakes, against bare ``Batch`` stepping of the same model on the same threads and against
    bare single-thread ``mj_step`` times the number of cores.
(d) accuracy of the default integrator (RK4, 1 ms) against ``snake_mj.reference.simulate_reference``
    (an independent Lagrangian model integrated with DOP853 at rtol 1e-10, same zero-order hold).
(e) a profile of the single-run closed loop (cProfile, plus isolated timings of each call per control
    step).

Times are wall-clock and best-of-repeats; on a shared machine they are noisy (the JSON records the load
average at the start and the end).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from controllers.pfl import pfl_terms  # noqa: E402
from snake_mj import SnakeParams, SnakeState, build_model, simulate  # noqa: E402
from snake_mj.batch import simulate_batch  # noqa: E402
from snake_mj.plant import Dynamics  # noqa: E402
from snake_mj.scenario import Scenario  # noqa: E402

LINKS = (4, 8, 16, 32)
FRICTIONS = ("stage", "actuators")


def _best(fn, repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls of fn() [s]."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _moving_state(model: mujoco.MjModel) -> mujoco.MjData:
    """An MjData with a bent, moving snake (the cost of a step hardly depends on it)."""
    d = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    d.qpos[:] = rng.uniform(-0.3, 0.3, model.nq)
    d.qvel[:] = rng.uniform(-0.3, 0.3, model.nv)
    return d


# ---------------------------------------------------------------------------------------- (a)

def bare_python_us(model: mujoco.MjModel, steps: int, repeats: int) -> float:
    d = _moving_state(model)
    step = mujoco.mj_step

    def run():
        for _ in range(steps):
            step(model, d)
    return _best(run, repeats) / steps * 1e6


def bare_c_us(model: mujoco.MjModel, steps: int, repeats: int) -> float:
    b = mujoco.batch.Batch(model, 1, 1)
    d = _moving_state(model)
    b.qpos[:], b.qvel[:] = d.qpos, d.qvel
    return _best(lambda: b.step(nstep=steps), repeats) / steps * 1e6


def section_bare(steps: int, repeats: int) -> dict:
    out = {}
    xml = ROOT / "models" / "snake4.xml"
    models = {"snake4.xml": mujoco.MjModel.from_xml_path(str(xml))}
    for n in LINKS:
        models[f"N={n}"] = build_model(SnakeParams(n_links=n))
        models[f"N={n} native"] = build_model(SnakeParams(n_links=n), friction_actuators=True)
    for name, m in models.items():
        out[name] = {"python_loop_us": bare_python_us(m, steps, repeats),
                     "c_loop_us": bare_c_us(m, steps, repeats), "nu": m.nu, "nv": m.nv,
                     "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
                     "timestep": m.opt.timestep}
    return out


# ---------------------------------------------------------------------------------------- (b)

def closed_loop(n: int, friction: str, duration: float, record: bool, repeats: int) -> dict:
    scenario = Scenario(n_links=n, duration=duration, friction=friction)
    best, close_s, status = math.inf, math.nan, ""
    for _ in range(repeats):
        if record:
            from snake_mj.recording import Recorder

            path = scenario.make_path()
            with tempfile.TemporaryDirectory() as tmp:
                p = scenario.params()
                rec = Recorder(n, p.link_half_length, p.link_radius,
                               path_polyline=path.polyline(-3.0, 10.0, 100), save=Path(tmp) / "b.rrd")
                try:
                    traj = scenario.simulate(recorder=rec)
                finally:
                    t0 = time.perf_counter()
                    rec.close()
                    close_s = time.perf_counter() - t0
        else:
            traj = scenario.simulate()
        best = min(best, traj.wall_time)
        status = traj.status
    ticks = round(duration / scenario.control_period)
    us = best / ticks * 1e6
    return {"us_per_control_step": us, "real_time_factor": scenario.control_period / (us * 1e-6),
            "status": status, "recorder_close_s": close_s}


def section_closed_loop(duration: float, repeats: int, bare: dict) -> tuple[dict, str | None]:
    try:
        import snake_mj.recording  # noqa: F401
        recording_note = None
    except ImportError as exc:  # pragma: no cover - depends on the checkout
        recording_note = f"snake_mj.recording not importable ({exc}); recording skipped"
    out = {}
    for n in LINKS:
        for friction in FRICTIONS:
            for record in (False, True):
                if record and recording_note:
                    continue
                r = closed_loop(n, friction, duration, record, repeats)
                bare_key = f"N={n} native" if friction == "native" else f"N={n}"
                r["bare_us"] = bare[bare_key]["python_loop_us"]
                r["ratio_to_bare"] = r["us_per_control_step"] / r["bare_us"]
                out[f"N={n} {friction}{' rec' if record else ''}"] = r
    return out, recording_note


# ---------------------------------------------------------------------------------------- (c)

def section_batch(n_sim: int, duration: float, threads: tuple[int, ...], repeats: int, bare: dict) -> dict:
    """Steps per second of the closed-loop batch and of bare stepping, measured interleaved.

    Every variant runs once per round and keeps its best round, so that a variant is not penalised
    for the moments when another process holds a core (on a shared machine they come and go).
    """
    rng = np.random.default_rng(7)
    base = Scenario(duration=duration)
    initial = [SnakeState.straight(4, cm=rng.uniform(-3, 3, 2), heading=rng.uniform(-math.pi, math.pi))
               for _ in range(n_sim)]
    steps = round(duration / base.timestep)
    model = build_model(SnakeParams(), friction_actuators=True)
    none, acc = mujoco.mjtStage.mjSTAGE_NONE, mujoco.mjtStage.mjSTAGE_ACC

    def closed(nthread, **kwargs):
        def run():
            traj = simulate_batch((base, initial), nthread=nthread, **kwargs)
            if not traj.completed:
                raise RuntimeError(f"batch run did not complete: {set(traj.status)}")
            return traj.wall_time
        return run

    def bare_batch(nthread, stage, fields, nstep):
        b = mujoco.batch.Batch(model, n_sim, nthread)
        for f in fields:
            b.bind(f)
        d = _moving_state(model)
        b.qpos[:], b.qvel[:] = d.qpos, d.qvel
        b.forward()
        calls = max(1, steps // nstep)

        def run():
            t0 = time.perf_counter()
            for _ in range(calls):
                b.step(nstep=nstep, stage=stage)
            return (time.perf_counter() - t0) * steps / (calls * nstep)
        return run

    variants = {}
    for nt in threads:
        variants[f"{nt} thr: closed loop, record_every=1"] = closed(nt, record_every=1)
        variants[f"{nt} thr: closed loop, record_every=100"] = closed(nt, record_every=100)
        variants[f"{nt} thr: closed loop, record_every=100, persistent"] = closed(
            nt, record_every=100, persistent=True)
        variants[f"{nt} thr: bare Batch, step() per period"] = bare_batch(nt, none, (), 1)
        variants[f"{nt} thr: bare Batch, step(nstep=100)"] = bare_batch(nt, none, (), 100)
        variants[f"{nt} thr: Batch step(stage=ACC) + M, qfrc_bias, qfrc_actuator"] = bare_batch(
            nt, acc, ("M", "qfrc_bias", "qfrc_actuator"), 1)
    best = {k: math.inf for k in variants}
    for _ in range(repeats):
        for k, run in variants.items():
            best[k] = min(best[k], run())
    out = {"n_sim": n_sim, "threads": list(threads), "duration": duration, "n_links": 4,
           "repeats": repeats}
    for k, seconds in best.items():
        out[k] = {"steps_per_s": n_sim * steps / seconds,
                  "us_per_snake_step": seconds / (n_sim * steps) * 1e6}
    for nt in threads:
        out[f"{nt} thr: bare single-thread mj_step x {nt}"] = {
            "steps_per_s": nt / (bare["N=4 native"]["python_loop_us"] * 1e-6)}
        ref = out[f"{nt} thr: bare Batch, step() per period"]["steps_per_s"]
        for k, v in out.items():
            if k.startswith(f"{nt} thr:"):
                v["ratio_to_bare_batch"] = v["steps_per_s"] / ref
    return out


# ---------------------------------------------------------------------------------------- (d)

class _ReferenceObservation:
    """A SnakeState-like observation whose dynamics() comes from the independent reference model.

    The reference uses the paper's coordinates q = [q_a, theta_bar, p]; collocated PFL does not depend
    on the choice of unactuated coordinates, so pfl_terms gives the same torques from them.
    """

    def __init__(self, model, state: SnakeState):
        self._model, self._state = model, state
        self.cm, self.heading = state.cm, state.heading
        self.joint_angles, self.joint_rates = state.joint_angles, state.joint_rates
        self.cm_velocity, self.heading_rate = state.cm_velocity, state.heading_rate

    def dynamics(self) -> Dynamics:
        m, s = self._model, self._state
        q, qd = s.q(), s.qdot()
        nj = m.n_joints
        tau_f = -m.friction(q, qd)  # the paper's tau_f is -Q_f (snake_mj.reference)
        w = np.zeros(m.n_dof)
        w[nj] = 1.0
        return Dynamics(mass_matrix=m.mass_matrix(q), bias=m.coriolis(q, qd) - m.friction(q, qd),
                        friction=tau_f, actuated=np.arange(nj), unactuated=np.arange(nj, nj + 3),
                        heading_weights=w)


def section_accuracy(duration: float) -> dict:
    from snake_mj.reference import ReferenceModel, simulate_reference

    out = {"reference": "snake_mj.reference.simulate_reference (DOP853, rtol 1e-10, atol 1e-12, "
                        "same 1 ms zero-order hold)", "duration": duration}
    for n in (4, 8):
        params = SnakeParams(n_links=n)
        z = np.arange(n - 1)

        def open_loop(t, s, z=z):
            return 0.05 * np.sin(6 * math.pi / 5 * t + z * 2 * math.pi / 9)
        t0 = time.perf_counter()
        ref = simulate_reference(params, open_loop, duration, SnakeState.straight(n))
        ref_wall = time.perf_counter() - t0
        for friction in ("stage", "native", "held"):
            traj = simulate(params, open_loop, duration, SnakeState.straight(n), friction=friction)
            out[f"open loop N={n} {friction}"] = {
                "cm_error_m": float(np.abs(traj.cm - ref.cm).max()),
                "heading_error_rad": float(np.abs(traj.heading - ref.heading).max()),
                "reference_wall_s": ref_wall}

    scenario = Scenario(duration=duration)
    model = ReferenceModel(scenario.params())
    ctrl = scenario.make_controller()
    ctrl.reset(scenario.control_period)
    t0 = time.perf_counter()
    ref = simulate_reference(scenario.params(), lambda t, s: ctrl(t, _ReferenceObservation(model, s)),
                             duration, scenario.initial_state(), scenario.control_period)
    ref_wall = time.perf_counter() - t0
    for friction in ("stage", "actuators"):
        traj = scenario.replace(friction=friction).simulate()
        out[f"closed loop (paper scenario) N=4 {friction}"] = {
            "cm_error_m": float(np.abs(traj.cm - ref.cm).max()),
            "heading_error_rad": float(np.abs(traj.heading - ref.heading).max()),
            "reference_wall_s": ref_wall}
    return out


# ---------------------------------------------------------------------------------------- (e)

def _us(fn, number: int) -> float:
    """Best-of-5 mean time of fn() [us]."""
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best * 1e6


class _Clock:
    """Accumulates the wall time of wrapped callables, by name."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, name: str, fn):
        seconds, calls, perf = self.seconds, self.calls, time.perf_counter
        seconds.setdefault(name, 0.0)
        calls.setdefault(name, 0)

        def timed(*args, **kwargs):
            t0 = perf()
            try:
                return fn(*args, **kwargs)
            finally:
                seconds[name] += perf() - t0
                calls[name] += 1
        return timed


class _TimedController:
    """The controller, timed; reset/last and the rest are forwarded (simulate looks them up)."""

    def __init__(self, controller, clock: _Clock):
        self._call = clock.wrap("controller(t, obs)", controller.__call__)
        self._controller = controller

    def __call__(self, t, obs):
        return self._call(t, obs)

    def __getattr__(self, name):
        return getattr(self._controller, name)


#: (indent, label, module, attribute): what the in-loop profile wraps, as a tree.
_PROFILE_TREE = (
    (1, "controller(t, obs)", None, None),
    (2, "guidance LineOfSight.__call__", "controllers.guidance", "LineOfSight.__call__"),
    (3, "path.cross_track", "snake_mj.paths", "Path.cross_track"),
    (3, "path.lookahead", "snake_mj.paths", "_ConstantSpeedPath.lookahead"),
    (3, "path.point", "snake_mj.paths", "Slope.point"),
    (2, "gait Serpenoid.__call__", "controllers.gait", "Serpenoid.__call__"),
    (2, "heading law SaturatedHeadingPD.__call__", "controllers.heading", "SaturatedHeadingPD.__call__"),
    (2, "joint_law", "controllers.path_following", "joint_law"),
    (2, "obs.dynamics() = Plant.dynamics", "snake_mj.plant", "Plant.dynamics"),
    (3, "mj_fwdPosition", "mujoco", "mj_fwdPosition"),
    (3, "mj_fwdVelocity", "mujoco", "mj_fwdVelocity"),
    (3, "LinkFriction.evaluate (+4/step inside apply for 'stage')", "snake_mj.friction",
     "LinkFriction.evaluate"),
    (3, "LinkFriction.generalized", "snake_mj.friction", "LinkFriction.generalized"),
    (3, "mj_fullM", "mujoco", "mj_fullM"),
    (2, "pfl_terms", "controllers.path_following", "pfl_terms"),
    (3, "scipy cho_factor", "controllers.pfl", "cho_factor"),
    (3, "scipy cho_solve", "controllers.pfl", "cho_solve"),
    (2, "PFLTerms.torque", "controllers.pfl", "PFLTerms.torque"),
    (1, "Plant.state_arrays", "snake_mj.plant", "Plant.state_arrays"),
    (1, "mj_step", "mujoco", "mj_step"),
    (2, "LinkFriction.apply (stage callback)", "snake_mj.friction", "LinkFriction.apply"),
    (1, "sim._store_state", "snake_mj.sim", "_store_state"),
)


def _resolve(module: str, attribute: str):
    """(owner, name) of module.attribute where attribute may be Class.method; None if absent."""
    import importlib

    owner = importlib.import_module(module)
    *path, name = attribute.split(".")
    for part in path:
        owner = getattr(owner, part, None)
        if owner is None:
            return None
    return (owner, name) if hasattr(owner, name) else None


def in_loop_profile(scenario: Scenario) -> tuple[list[tuple[int, str, float, float]], float, list[str]]:
    """Run scenario.simulate() with the calls of _PROFILE_TREE timed in place.

    Returns rows (indent, label, us per control step, calls per control step), the loop's us per step,
    and the labels that could not be wrapped (renamed in the code).
    """
    clock = _Clock()
    saved, missing = [], []
    for _, label, module, attribute in _PROFILE_TREE:
        if module is None:
            continue
        target = _resolve(module, attribute)
        if target is None:
            missing.append(label)
            continue
        owner, name = target
        original = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
        saved.append((owner, name, original))
        setattr(owner, name, clock.wrap(label, original))
    try:
        controller = _TimedController(scenario.make_controller(), clock)
        from snake_mj.sim import simulate as run

        traj = run(scenario.params(), controller, scenario.duration, scenario.initial_state(),
                   scenario.timestep, control_period=scenario.control_period,
                   integrator=scenario.integrator, friction=scenario.friction)
    finally:
        for owner, name, original in reversed(saved):
            setattr(owner, name, original)
    ticks = len(traj)
    rows = []
    for indent, label, _, _ in _PROFILE_TREE:
        if clock.calls.get(label):
            rows.append((indent, label, clock.seconds[label] / ticks * 1e6, clock.calls[label] / ticks))
    return rows, traj.wall_time / ticks * 1e6, missing


def section_profile(duration: float, number: int) -> dict:
    """cProfile of Scenario().simulate(), an in-loop breakdown, and isolated timings of alternatives."""
    from scipy.linalg import cho_factor, cho_solve

    out = {}
    for friction in FRICTIONS:
        scenario = Scenario(duration=duration, friction=friction)
        prof = cProfile.Profile()
        prof.enable()
        traj = scenario.simulate()
        prof.disable()
        stream = io.StringIO()
        pstats.Stats(prof, stream=stream).sort_stats("tottime").print_stats(18)
        out[f"cprofile {friction}"] = {"us_per_step_under_profiler": traj.wall_time / len(traj) * 1e6,
                                       "top": stream.getvalue()}
        plain = min(scenario.simulate().wall_time for _ in range(2)) / (round(duration * 1000) + 1) * 1e6
        # the quietest of three wrapped runs (another process may hold a core for a while)
        rows, loop_us, missing = min((in_loop_profile(scenario) for _ in range(3)), key=lambda r: r[1])
        out[f"in-loop {friction}"] = {"loop_us_per_step_unwrapped": plain,
                                      "loop_us_per_step_wrapped": loop_us, "rows": rows,
                                      "not_wrapped": missing}

    # isolated timings of the 3x3 solve and of the alternatives
    m = build_model(SnakeParams(), friction_actuators=True)
    d = _moving_state(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    muu = full[:3, :3].copy()
    rhs = np.ones((3, 5))
    chol = cho_factor(muu)
    lfac, y = muu.copy(), np.empty(3)

    def mju():
        lfac[:] = muu
        mujoco.mju_cholFactor(lfac, 0.0)
        mujoco.mju_cholSolve(y, lfac, rhs[:, 0])
    idx = np.array([0, 1, 2])
    out["isolated_us"] = {
        "scipy cho_factor (3x3)": _us(lambda: cho_factor(muu), number),
        "scipy cho_solve (3x3, 5 rhs)": _us(lambda: cho_solve(chol, rhs), number),
        "np.linalg.solve (3x3, 5 rhs)": _us(lambda: np.linalg.solve(muu, rhs), number),
        "mju_cholFactor + mju_cholSolve (3x3, 1 rhs)": _us(mju, number),
        "np.ix_ (one block)": _us(lambda: np.ix_(idx, idx), number),
        "mj_fwdPosition + mj_fwdVelocity": _us(
            lambda: (mujoco.mj_fwdPosition(m, d), mujoco.mj_fwdVelocity(m, d)), number),
        "mj_fwdActuation (gives qfrc_actuator = native friction)": _us(
            lambda: mujoco.mj_fwdActuation(m, d), number),
        "mj_fullM": _us(lambda: mujoco.mj_fullM(m, d, full), number),
        "mj_step (native model)": _us(lambda: mujoco.mj_step(m, d), number),
    }
    return out


# ------------------------------------------------------------------------------------- printing

def _print_table(title: str, header: list[str], rows: list[list]) -> None:
    print(f"\n{title}")
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(header)]
    print("  ".join(str(h).ljust(w) for h, w in zip(header, widths)))
    for r in rows:
        print("  ".join(str(c).ljust(w) for c, w in zip(r, widths)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="write every number to this JSON file")
    ap.add_argument("--quick", action="store_true", help="short runs (for CI; noisier)")
    ap.add_argument("--skip", default="", help="comma-separated sections to skip: a,b,c,d,e")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="batch threads")
    args = ap.parse_args(argv)
    skip = set(filter(None, args.skip.split(",")))
    quick = args.quick
    results = {"mujoco": mujoco.__version__, "numpy": np.__version__, "cpus": os.cpu_count(),
               "quick": quick, "loadavg_start": os.getloadavg(),
               "note": "wall-clock, best of repeats, on a machine shared with other work: noisy"}
    repeats = 2 if quick else 3

    bare = section_bare(2000 if quick else 10000, repeats)
    results["a_bare_mj_step"] = bare
    _print_table("(a) bare mj_step, RK4 at 1 ms [us/step]", ["model", "nv", "nu", "python loop", "C loop"],
                 [[k, v["nv"], v["nu"], f"{v['python_loop_us']:.2f}", f"{v['c_loop_us']:.2f}"]
                  for k, v in bare.items()])

    if "b" not in skip:
        cl, note = section_closed_loop(0.5 if quick else 2.0, repeats if quick else 2, bare)
        results["b_closed_loop"] = cl
        results["b_note"] = note
        _print_table("(b) closed-loop paper scenario (PFL + gait + saturated PD + LOS), 1 kHz",
                     ["run", "us/control step", "real-time factor", "bare us/step", "ratio to bare"],
                     [[k, f"{v['us_per_control_step']:.1f}", f"{v['real_time_factor']:.2f}",
                       f"{v['bare_us']:.2f}", f"{v['ratio_to_bare']:.1f}"] for k, v in cl.items()])
        if note:
            print(note)

    if "c" not in skip:
        threads = tuple(sorted({1, args.threads}))
        bt = section_batch(256, 0.1 if quick else 0.3, threads, 2 if quick else 5, bare)
        results["c_batch"] = bt
        _print_table("(c) batch: B = 256 snakes, N = 4 (best of interleaved rounds)",
                     ["run", "simulated steps/s", "us per snake-step", "ratio to bare Batch step()"],
                     [[k, f"{v['steps_per_s']:.3g}", f"{1e6 / v['steps_per_s']:.2f}",
                       f"{v['ratio_to_bare_batch']:.2f}"] for k, v in bt.items() if isinstance(v, dict)])

    if "d" not in skip:
        acc = section_accuracy(1.0 if quick else 10.0)
        results["d_accuracy"] = acc
        print(f"\n(d) accuracy against {acc['reference']}, {acc['duration']:g} s")
        for k, v in acc.items():
            if isinstance(v, dict):
                print(f"  {k:42s} CM error {v['cm_error_m']:.3g} m   heading error "
                      f"{v['heading_error_rad']:.3g} rad")

    if "e" not in skip:
        prof = section_profile(0.5 if quick else 2.0, 300 if quick else 2000)
        results["e_profile"] = prof
        print("\n(e) profile of Scenario().simulate(), N = 4")
        for key in ("cprofile stage", "cprofile native"):
            print(f"--- {key}: {prof[key]['us_per_step_under_profiler']:.0f} us/step under cProfile")
            print("\n".join(prof[key]["top"].splitlines()[:30]))
        for friction in FRICTIONS:
            r = prof[f"in-loop {friction}"]
            print(f"--- in-loop breakdown, friction={friction}: loop "
                  f"{r['loop_us_per_step_unwrapped']:.0f} us/step ({r['loop_us_per_step_wrapped']:.0f} with "
                  "the timers) [us per control step, calls per step]")
            for indent, label, us, calls in r["rows"]:
                print(f"  {'  ' * indent}{label:<{62 - 2 * indent}} {us:8.1f}  {calls:4.1f}")
            if r["not_wrapped"]:
                print(f"  (not found, not timed: {', '.join(r['not_wrapped'])})")
        print("--- isolated calls [us]")
        for k, v in prof["isolated_us"].items():
            print(f"  {k:60s} {v:8.2f}")

    results["loadavg_end"] = os.getloadavg()
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=float) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
