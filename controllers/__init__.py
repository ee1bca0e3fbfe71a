"""Controllers for the planar snake: decisions only (no logging, no stepping, no MuJoCo).

* ``parts``: the registry of exchangeable parts (paths, guidance laws, heading laws, gaits), their
  typed parameters, and plugins.
* ``paths``: desired paths p_d(gamma) (eq. 56): slope, straight, circle, sine; ``waypoints``: a polyline
  with its corners blended by arcs.
* ``guidance``: guidance laws for theta_d (eqs. 57-58): look-ahead and constant-rate line of sight.
* ``los``: path-tangential line of sight with the path's curvature fed forward (Breivik and Fossen),
  integral LOS (Børhaug, Pavlov and Pettersen), adaptive LOS (Fossen) and the course-based integral LOS
  of Lekkas and Fossen.
* ``heading``: heading laws for the offset phi0: the paper's (eqs. 32, 34, 37, 40), a saturated PD, zero
  and constant offsets.
* ``pdff``: the saturated PD offset law with the guidance's theta_d' fed forward through the averaged model.
* ``cascaded``: the heading law of Liljebäck, Haugstuen and Pettersen's cascaded controller, on the
  averaged model whose constants ``averaged`` computes from the robot and the gait.
* ``gait``: the serpenoid reference (eq. 28) and the joint PD law (eq. 29).
* ``joint``: joint laws (the kind "joint"): the paper's (29) with PFL (21), and a compliant servo.
* ``policy``: a trained policy (numpy MLP) as the heading law ``policy``, and its observation.
* ``pfl``: partial feedback linearization (eqs. 17-23) from the plant's mass matrix and bias forces.
* ``path_following``: all of the above composed into one controller.

The C form of a controller (its parts' C kernels, inside ``mj_step``) is built on the plant side:
``snake_mj.ccontrol``.
"""

from .averaged import AveragedModel, averaged_model
from .cascaded import CascadedHeading
from .gait import Gait, JointGains, Serpenoid, joint_law
from .guidance import ConstantRate, Guidance, GuidanceContext, GuidanceOut, Lookahead, PointLOS
from .heading import (ConstantOffset, HeadingContext, HeadingLaw, HeadingLawSingular, Offset,
                                 PaperHeadingLaw, ReferenceFilter, SaturatedHeadingPD, ZeroOffset,
                                 make_heading_law, wrap_angle)
from .parts import (KINDS, Param, Part, load_plugins, lookup, make_part, param, parameters,
                               register, registered)
from .joint import CompliantPD, DirectionalCompliance, JointContext, JointLaw, PFLJointLaw
from .los import AdaptiveLOS, CourseILOS, IntegralLOS, PathTangentialLOS
from .pdff import FeedforwardPD
from .path_following import ControlInfo, GaitController, PathFollowingController, Setup
from .paths import Circle, Path, Sine, Slope, Straight, make_path
from .pfl import PFLTerms, pfl_terms
from .policy import PolicyHeading, policy_observation
from .waypoints import Waypoints

__all__ = ["AdaptiveLOS", "AveragedModel", "CascadedHeading", "CourseILOS", "FeedforwardPD", "IntegralLOS",
           "PathTangentialLOS", "averaged_model",
           "KINDS", "Circle", "CompliantPD", "ConstantOffset", "ConstantRate", "ControlInfo",
           "DirectionalCompliance", "Gait", "GaitController",
           "Guidance", "GuidanceContext", "GuidanceOut", "HeadingContext", "HeadingLaw",
           "HeadingLawSingular", "JointContext", "JointGains", "JointLaw", "Lookahead", "Offset", "PFLJointLaw", "PFLTerms", "Param", "Part",
           "PaperHeadingLaw", "Path", "PathFollowingController", "PolicyHeading", "PointLOS", "ReferenceFilter",
           "SaturatedHeadingPD", "Serpenoid", "Setup", "Sine", "Slope", "Straight", "Waypoints", "ZeroOffset",
           "joint_law", "load_plugins", "lookup", "make_heading_law", "make_part", "make_path", "param",
           "parameters", "pfl_terms", "policy_observation", "register", "registered", "wrap_angle"]
