"""``save=PATH`` of ``simulate()`` and ``Scenario.simulate()``: the run written to a ``.rrd`` recording.

The recording is made by the recorder the command line uses (``snake_mj.recording.Recorder``), so it
explains itself in the viewer as the CLI's do: the run's parameters (``run/parameters``), a log on the
timeline (the start, every warning shown during the run, the end) and its status with the stop cause
(``run/status``). The file is written atomically: it appears at ``PATH`` when the run ends, however it
ends (a run that raises leaves the samples so far, with the status "not reported").
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

__all__ = ["path_polyline", "recorded_run", "simulation_recorder"]


def path_polyline(path, start, duration: float, n: int = 2000) -> np.ndarray:
    """(n, 2) points of ``path`` covering the projection of the start point ``start`` (x, y) and what the
    snake can reach in ``duration`` seconds (about 0.2 m/s), for drawing (the recording's path)."""
    g = path.project(np.asarray(start, float))
    g0 = min(g, 0.0) - 5.0 / path.arc_speed(0.0)
    g1 = path.lookahead(max(g, 0.0), 0.2 * duration + 5.0)
    return path.polyline(g0, g1, n)


def run_summary(traj) -> dict:
    """The numbers the status document shows beside the stop cause."""
    n = len(traj)
    simulated = max(float(traj.t[-1]) if n else 0.0, float(traj.details.get("t", 0.0)))
    return {"simulated_time": simulated, "samples": n, "wall_time": traj.wall_time,
            "real_time_factor": simulated / traj.wall_time if traj.wall_time > 0 else None,
            "controller_backend": traj.controller_backend}


def simulation_recorder(params, controller, save, duration: float, timestep: float, control_period: float | None,
                        initial, **kwargs):
    """A ``Recorder`` writing to ``save`` for ``simulate(params, controller, duration, initial, ...)``: the
    robot, the controller's path (if it has one) and parts, and the loop's settings as its parameters."""
    from snake_mj.recording import Recorder

    parameters = {"controller": type(controller).__name__}
    parts = getattr(controller, "parts", None) or {}
    for kind, part in parts.items():
        if part is not None:
            parameters[kind] = part.describe() if hasattr(part, "describe") else type(part).__name__
    parameters.update({f.name: getattr(params, f.name) for f in dataclasses.fields(params)})
    parameters.update(duration=duration, timestep=timestep,
                      control_period=control_period if control_period is not None else timestep, **kwargs)
    path = parts.get("path")
    start = initial.cm if initial is not None else (0.0, 0.0)
    polyline = path_polyline(path, start, duration) if path is not None else None
    rec = Recorder(params.n_links, params.link_half_length, params.link_radius, path_polyline=polyline,
                   save=save, recording_name=Path(save).stem, parameters=parameters, geometry_every=4)
    rec.log_event(f"run started: N = {params.n_links}, {duration:g} s, controller {parameters['controller']}",
                  "INFO", 0.0)
    return rec


def recorded_run(recorder, run):
    """``run(recorder)`` (a function that simulates with that recorder and returns the Trajectory), with
    the warnings shown meanwhile in the recording's log and its outcome in ``run/status``; the recorder
    is closed (the file finished) however the run ends."""
    try:
        with recorder.capture_warnings():
            traj = run(recorder)
        recorder.log_outcome(traj, summary=run_summary(traj))
    finally:
        recorder.close()
    return traj
