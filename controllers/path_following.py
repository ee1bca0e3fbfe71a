"""The paper's controller stack, end to end: guidance -> heading law -> gait + joint law -> PFL.

At each control instant t, from the observed state:

1. the CM's closest point on the path, gamma* (hinted by the previous one), and the cross-track error e;
   the guidance law gives theta_d (eqs. 57-58 or a law that replaces them), and the heading error
   theta~ = wrap(theta_d - theta_bar);
2. the gait gives S(t), S'(t), S''(t) (eq. 28 without the offset);
3. the heading law gives the offset phi0 and its derivatives (eqs. 32-40, or another law);
4. the joint reference q_ref = S(t) + phi0 (eq. 28) and the joint law give the torques: by default the
   paper's, vartheta (eq. 29) turned into torques by partial feedback linearization (eq. 21) from
   mj_fullM, qfrc_bias and the generalized friction (the plant's, or the controller's own model where
   it is given a ``robot`` whose friction or ground differs from the plant's: a model mismatch);
5. the PFL terms are computed at every instant (once, shared with a heading law that asks), for
   sum beta in the record, whichever joint law runs.

The path, the guidance law, the heading law, the gait and the joint law are parts
(``controllers.parts``). The C form of this controller (``snake_mj.ccontrol``) evaluates the
same steps in the same order, with each part's C kernel, or a call back into the part's Python
implementation where it has none.

The controller is pure in the sense of this project: it reads the observation (and the dynamics the
plant computes on request), keeps only its parts' memory, never logs and never steps. After each call
``last`` holds a ``ControlInfo`` with the internal signals, for the simulation loop to record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .gait import JointGains, Serpenoid
from .guidance import Guidance, GuidanceContext, GuidanceOut, Lookahead
from .joint import JointContext, PFLJointLaw
from .heading import ConstantOffset, HeadingContext, HeadingLaw, Offset, SaturatedHeadingPD, \
    wrap_angle
from .pfl import pfl_terms

__all__ = ["MODEL_FIELDS", "ControlInfo", "GaitController", "PathFollowingController", "Setup", "model_differs"]


@dataclass(frozen=True, eq=False)
class ControlInfo:
    """Internal signals of one control step (NaN where a controller does not define them).

    q_ref (N-1,) [rad] (eq. 28); phi0 [rad]; theta_d [rad] (eq. 57); heading_error [rad]; cross_track
    [m]; gamma, the path variable of the guidance's target; gamma_closest, that of the CM's closest
    point; sum_beta, sum_i beta_i of eq. (22b) [-]; phi0_demanded [rad], the heading law's offset before
    any saturation or clipping.
    """

    q_ref: np.ndarray
    phi0: float
    theta_d: float
    heading_error: float
    cross_track: float
    gamma: float = math.nan
    sum_beta: float = math.nan
    phi0_demanded: float = math.nan
    gamma_closest: float = math.nan


@dataclass(frozen=True)
class Setup:
    """What a part's ``init`` may read once per run: the control period [s], N, the controller's robot
    model (``SnakeParams``), the joint gains, the gait and the path (None without one)."""

    control_period: float
    n_links: int
    robot: object
    joint_gains: JointGains
    gait: object
    path: object


class _LegacyHeading:
    """A heading law written for the earlier protocol (``reset(control_period)`` and
    ``__call__(ctx) -> Offset``), run as a part without a C kernel."""

    c_kernel = None
    kind = "heading"

    def __init__(self, law):
        self.law = law
        self.name = getattr(law, "name", type(law).__name__)

    def init(self, setup):
        if hasattr(self.law, "reset"):
            self.law.reset(setup.control_period)
        return None

    def __call__(self, ctx, mem) -> Offset:
        return self.law(ctx)


class _LegacyGammaLaw:
    """A gamma law written for the earlier protocol (``gamma(path, t, gamma_closest)``) as line of sight
    to p_d(gamma) (eqs. 57-58), run as a part without a C kernel."""

    c_kernel = None
    kind = "guidance"

    def __init__(self, law):
        self.law = law
        self.name = getattr(law, "name", type(law).__name__)

    def init(self, setup):
        return None

    def __call__(self, ctx: GuidanceContext, mem) -> GuidanceOut:
        gamma = float(self.law.gamma(ctx.path, ctx.t, ctx.gamma_closest))
        target = ctx.path.point(gamma)
        return GuidanceOut(theta_d=math.atan2(target[1] - ctx.cm[1], target[0] - ctx.cm[0]), gamma=gamma)


def _heading_part(law):
    if law is None:
        return SaturatedHeadingPD()
    if isinstance(law, HeadingLaw) or (hasattr(law, "init") and getattr(law, "kind", "") == "heading"):
        return law
    return _LegacyHeading(law)


def _guidance_part(law):
    if law is None:
        return Lookahead()
    if isinstance(law, Guidance):
        return law
    if hasattr(law, "gamma"):
        return _LegacyGammaLaw(law)
    raise TypeError(f"guidance must be a controllers.guidance.Guidance part (or an object with "
                    f"gamma(path, t, gamma_closest)), got {type(law).__name__}")


def _make(cls, **fields):
    """An instance of the frozen context dataclass ``cls`` from all its fields, without the generated
    ``__init__`` (which sets each field through ``object.__setattr__``: several microseconds per control
    step); the loop's values need no checking."""
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


class PathFollowingController:
    """Path following with a gait, a heading law and a guidance law on a path, with the joint law (29) and
    PFL (21) (Secs. 5-7).

    Args:
        path: a ``controllers.paths.Path``, or None for no guidance (theta_d, theta~, e are NaN).
        heading_law: a heading part, ``SaturatedHeadingPD()`` by default.
        gait: a gait part, ``Serpenoid()`` (Sec. 8 numbers) by default.
        joint_gains: ``JointGains`` (k_p = 500, k_d = 200).
        gamma_law: the guidance law (the earlier name of ``guidance``), ``Lookahead(0.5)`` by default.
        guidance: the guidance law (takes precedence over ``gamma_law``).
        robot: the controller's model of the robot (``SnakeParams``); None: the plant's. Heading laws may
            read it, and where it differs from the plant's (``model_differs``) the PFL uses its friction
            (a model mismatch) instead of the plant's true friction forces, and its gravity (a flat
            model of an inclined plant does not cancel the plant's gravity).
        joint_law: a joint part (``controllers.joint``), ``PFLJointLaw()`` (eqs. 29, 21) by default.
    """

    def __init__(self, path, heading_law=None, gait=None, joint_gains: JointGains | None = None,
                 gamma_law=None, *, guidance=None, robot=None, joint_law=None):
        self.path = path
        self.heading_law = _heading_part(heading_law)
        self.gait = gait if gait is not None else Serpenoid()
        self.joint_gains = joint_gains if joint_gains is not None else JointGains()
        self.guidance = _guidance_part(guidance if guidance is not None else gamma_law) \
            if path is not None else None
        self.robot = robot
        self.joint_law = joint_law if joint_law is not None else PFLJointLaw()
        if getattr(self.joint_law, "kind", None) != "joint" or not callable(self.joint_law):
            raise TypeError(f"joint_law must be a joint part (controllers.joint.JointLaw), got "
                            f"{type(self.joint_law).__name__}")
        self.last: ControlInfo | None = None
        self._control_period = None
        self._model = None
        self._nominal = None

    @property
    def parts(self) -> dict:
        """The parts by kind (path and guidance are None without a path)."""
        return {"path": self.path, "guidance": self.guidance, "heading": self.heading_law, "gait": self.gait,
                "joint": self.joint_law}

    def setup(self, control_period: float, n_links: int, robot=None) -> Setup:
        return Setup(control_period=control_period, n_links=n_links,
                     robot=self.robot if self.robot is not None else robot, joint_gains=self.joint_gains,
                     gait=self.gait, path=self.path)

    def reset(self, control_period: float, robot=None) -> None:
        """Called by the simulation before the first step, with the plant's ``SnakeParams``."""
        self._control_period = control_period
        self._model = self.robot if self.robot is not None else robot
        self._nominal = self.robot if (self.robot is not None and robot is not None
                                       and model_differs(self.robot, robot)) else None
        n = self._model.n_links if self._model is not None else None
        setup = self.setup(control_period, n, robot)
        self._guidance_mem = self.guidance.init(setup) if self.guidance is not None else None
        self._heading_mem = self.heading_law.init(setup)
        self._hint = None
        self.last = None

    def __call__(self, t: float, obs) -> np.ndarray:
        if self._control_period is None:
            raise RuntimeError("reset(control_period) must be called before the first step")
        q, q_dot = obs.joint_angles, obs.joint_rates
        cm, heading = obs.cm, obs.heading
        # 1. guidance
        if self.path is not None:
            gamma_c, e = self.path.cross_track(cm, self._hint)
            self._hint = gamma_c
            g = self.guidance(_make(GuidanceContext, t=t, control_period=self._control_period, cm=cm,
                                    cm_velocity=obs.cm_velocity, heading=heading,
                                    heading_rate=obs.heading_rate, path=self.path,
                                    gamma_closest=gamma_c, cross_track=e), self._guidance_mem)
            theta_d = float(g.theta_d)
            heading_error = float(wrap_angle(theta_d - heading))
        else:
            gamma_c = e = theta_d = heading_error = math.nan
            g = GuidanceOut(theta_d=math.nan)
        # 2. gait
        gait = self.gait(t, q.size)
        cache: list = []

        def pfl():
            if not cache:
                cache.append(pfl_terms(obs.dynamics(self._nominal) if self._nominal is not None
                                       else obs.dynamics()))
            return cache[0]

        # 3. heading law
        off = self.heading_law(_make(
            HeadingContext, t=t, control_period=self._control_period, theta_d=theta_d,
            theta_d_dot=float(g.theta_d_dot),
            theta_d_ddot=float(g.theta_d_ddot), heading=heading, heading_rate=obs.heading_rate,
            heading_error=heading_error, cross_track=float(e), gamma_closest=float(gamma_c), cm=cm,
            cm_velocity=obs.cm_velocity, q=q, q_dot=q_dot, gait=gait, gait_part=self.gait,
            joint_gains=self.joint_gains, robot=self._model, pfl=pfl), self._heading_mem)
        # 4. joint law: by default (29) and PFL (21)
        S, S_dot, S_ddot = gait
        q_ref = S + off.phi0                                         # eq. (28)
        tau = self.joint_law(_make(JointContext, t=t, q_ref=q_ref, q_ref_dot=S_dot + off.phi0_dot,
                                   q_ref_ddot=S_ddot + off.phi0_ddot, q=q, q_dot=q_dot,
                                   joint_gains=self.joint_gains, pfl=pfl,
                                   contacts=getattr(obs, "contacts", None), heading=heading))
        # 5. the PFL terms, for the record
        terms = pfl()
        self.last = _make(ControlInfo, q_ref=q_ref, phi0=float(off.phi0), theta_d=theta_d,
                          heading_error=heading_error, cross_track=float(e), gamma=float(g.gamma),
                          sum_beta=sum(terms.beta.tolist()), phi0_demanded=float(off.phi0_demanded),
                          gamma_closest=float(gamma_c))
        return tau


#: the fields of a robot model (``SnakeParams``) whose difference from the plant's makes the PFL use the
#: controller's own model: its friction (eqs. 10-16) and its ground (gravity, incline)
MODEL_FIELDS = ("c_t", "c_n", "mu_t", "mu_n", "link_mass", "gravity", "coulomb_smoothing", "incline",
                "incline_direction")


def model_differs(a, b) -> bool:
    """True if the robot models a and b (``SnakeParams``) differ in a field of ``MODEL_FIELDS``."""
    return any(getattr(a, f) != getattr(b, f) for f in MODEL_FIELDS)


class GaitController(PathFollowingController):
    """The gait with a constant offset phi0 under the joint law and PFL (no path, no guidance)."""

    def __init__(self, gait=None, joint_gains: JointGains | None = None, phi0: float = 0.0, *, robot=None,
                 joint_law=None):
        super().__init__(None, ConstantOffset(phi0=phi0), gait=gait, joint_gains=joint_gains, robot=robot,
                         joint_law=joint_law)

    @property
    def phi0(self) -> float:
        return self.heading_law.phi0
