"""The reproduction's runs: the paper's Sec. 8 scenario with each heading law, simulated and recorded.

* ``paper``: the paper's heading law (32), (34), (40) as written (``heading_law="paper"``). It stops at its
  first singularity, which is at t = 0 from the paper's initial condition (straight shape: sum beta = 0).
* ``paper_regularized``: the same law with ``regularize=True`` (|sum beta| floored, phi0 clipped): **not
  the paper's law**, run so that there is something to plot. Sampled at every control step.
* ``pd``: the default heading law (``SaturatedHeadingPD``), wrapped in ``PaperLawObserver``, which also
  evaluates the paper's demand (40) at every step without applying it (the diagnostic of sum beta).
* ``gait``: the joint law (29) alone (``GaitController``, phi0 = 0) from the paper's initial shape, the
  experiment for eqs. (25) and (30) with exact reference derivatives.

The four recordings share one application id and one blueprint (``snake_mj.recording.scenario_blueprint``):
``rerun out/*.rrd`` opens them side by side.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from snake_mj.controllers.heading import PaperHeadingLaw
from snake_mj.controllers.path_following import GaitController, HeadingContext
from snake_mj.controllers.pfl import pfl_terms
from snake_mj.progress import ProgressBar
from snake_mj.scenario import Scenario

__all__ = ["FULL", "GEOMETRY_RATE", "LABELS", "QUICK", "SAMPLE_EVERY", "PaperLawObserver", "run_all",
           "scenarios"]

# Durations [s] and sampling (control steps per stored sample) of each run.
FULL = {"pd": 200.0, "paper_regularized": 60.0, "gait": 10.0, "paper": 200.0}
QUICK = {"pd": 10.0, "paper_regularized": 5.0, "gait": 5.0, "paper": 10.0}
SAMPLE_EVERY = {"pd": 10, "paper_regularized": 1, "gait": 1, "paper": 1}
GEOMETRY_RATE = 25.0          # recorded snake geometry per simulated second [Hz]

LABELS = {
    "pd": "default law (saturated PD on φ0, not the paper's law)",
    "paper_regularized": "paper's law, regularized (not the paper's law)",
    "paper": "paper's law as written (eqs. 32, 34, 40)",
    "gait": "joint law (29) alone, φ0 = 0",
}


# --- a controller that evaluates the paper's law without applying it ------------------------------------

class PaperLawObserver:
    """Delegate the torques to ``inner`` and evaluate the paper's heading law (eq. 40) alongside.

    At each control instant the wrapped ``PathFollowingController`` computes the torques as usual; the
    observer then hands the same observation (theta_d, theta~ from the inner controller's guidance, the
    gait, the joint gains, and the PFL terms ``pfl_terms(obs.dynamics())``) to its own
    ``PaperHeadingLaw`` and keeps that law's sum beta and demanded phi0 in ``last`` (a copy of the inner
    ``ControlInfo`` with ``sum_beta`` and ``phi0_demanded`` replaced). The demand is never applied. The law
    is built with ``regularize=True`` so that it never stops the run; its ``phi0_demanded`` is the value of
    (40) before clipping (with |sum beta| floored at ``sum_beta_min`` where it is smaller). Pure: no
    logging, no stepping.
    """

    def __init__(self, inner, law: PaperHeadingLaw):
        if not getattr(law, "regularize", False):
            raise ValueError("PaperLawObserver needs a PaperHeadingLaw with regularize=True")
        self.inner = inner
        self.law = law
        self.last = None

    def reset(self, control_period: float) -> None:
        self.inner.reset(control_period)
        self._dt = control_period
        self._mem = self.law.init(self.inner.setup(control_period, None))
        self.last = None

    def __call__(self, t: float, obs) -> np.ndarray:
        tau = self.inner(t, obs)
        info = self.inner.last
        cache: list = []

        def pfl():
            if not cache:
                cache.append(pfl_terms(obs.dynamics()))
            return cache[0]

        q = obs.joint_angles
        ctx = HeadingContext(t=t, control_period=self._dt, theta_d=info.theta_d, theta_d_dot=math.nan,
                             theta_d_ddot=math.nan, heading=obs.heading, heading_rate=obs.heading_rate,
                             heading_error=info.heading_error, cross_track=info.cross_track,
                             gamma_closest=info.gamma_closest, cm=obs.cm, cm_velocity=obs.cm_velocity, q=q,
                             q_dot=obs.joint_rates, gait=self.inner.gait(t, q.size), gait_part=self.inner.gait,
                             joint_gains=self.inner.joint_gains, robot=None, pfl=pfl)
        off = self.law(ctx, self._mem)
        self.last = replace(info, sum_beta=off.sum_beta, phi0_demanded=off.phi0_demanded)
        return tau


# --- runs ------------------------------------------------------------------------------------------------

def scenarios(quick: bool = False) -> dict[str, Scenario]:
    """The scenario of each run (the paper's Sec. 8 numbers; only the heading law and duration vary)."""
    dur = QUICK if quick else FULL
    base = Scenario()
    return {
        "paper": base.replace(heading_law="paper", duration=dur["paper"]),
        "paper_regularized": base.replace(heading_law="paper", regularize=True,
                                          duration=dur["paper_regularized"]),
        "pd": base.replace(heading_law="pd", duration=dur["pd"]),
        "gait": base.replace(heading_law="zero", duration=dur["gait"]),
    }


def _controller(name: str, sc: Scenario):
    if name == "gait":
        return GaitController(sc.gait, sc.joint_gains(), phi0=0.0)
    ctrl = sc.make_controller()
    if name == "pd":
        law = sc.replace(heading_law="paper", regularize=True).make_heading_law()
        return PaperLawObserver(ctrl, law)
    return ctrl


def run_all(out: Path | None, quick: bool = False, show_progress: bool | None = None) -> dict:
    """Simulate every run; write ``out/<run>.rrd`` if ``out`` is given. Returns {name: (scenario, traj)}.
    A run that ends interrupted (KeyboardInterrupt, a signal) ends the reproduction there: its recording
    is finished, and KeyboardInterrupt is raised with the runs so far as ``runs``."""
    from snake_mj.recording import Recorder, scenario_blueprint
    from snake_mj.sim import simulate

    if show_progress is None:
        show_progress = sys.stderr.isatty()
    runs = {}
    todo = scenarios(quick)
    blueprint = scenario_blueprint(todo.values()) if out is not None else None
    for name, sc in todo.items():
        params = sc.params()
        every = SAMPLE_EVERY[name]
        geometry_every = max(1, int(round(1.0 / (GEOMETRY_RATE * every * sc.control_period))))
        recorder = None
        if out is not None:
            recorder = Recorder.for_scenario(sc, save=out / f"{name}.rrd", geometry_every=geometry_every,
                                             recording_name=f"{name}: {LABELS[name]}", blueprint=blueprint)
        progress = ProgressBar(show_progress, label=f"{name:<18}")
        try:
            traj = simulate(params, _controller(name, sc), sc.duration, sc.initial_state(), sc.timestep,
                            control_period=sc.control_period, integrator=sc.integrator,
                            friction=sc.friction, recorder=recorder, sample_every=every, progress=progress)
            if recorder is not None:
                recorder.log_outcome(traj)
        finally:
            progress.close()
            if recorder is not None:
                recorder.close()
        runs[name] = (sc, traj)
        if traj.status == "interrupted":   # Ctrl-C or a signal (snake_mj.command): the rest is not run
            stop = KeyboardInterrupt(f"{name}: {traj.message}")
            stop.runs = runs
            raise stop
    return runs
