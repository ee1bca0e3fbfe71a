"""Controllers for the planar snake: decisions only (no logging, no stepping).

* ``pfl``: partial feedback linearization (eqs. 17-23) from MuJoCo's mass matrix and bias forces.
* ``gait``: the serpenoid reference (eq. 28) and the joint PD law (eq. 29).
* ``heading``: heading laws for the offset phi0: the paper's (eqs. 32, 34, 37, 40) and a saturated PD.
* ``guidance``: line-of-sight guidance (eqs. 57-58) with an explicit law for the path variable gamma.
* ``path_following``: all of the above composed into one controller.
* ``native``: the same controller, built from the stock parts, evaluated in C (imported on its own:
  ``from controllers import native``; ``snake_mj.simulate`` uses it by default where it applies).
"""

from controllers.gait import JointGains, Serpenoid, joint_law
from controllers.guidance import ConstantRate, LineOfSight, Lookahead
from controllers.heading import (HeadingLawSingular, Offset, PaperHeadingLaw, ReferenceFilter,
                                 SaturatedHeadingPD, ZeroOffset, make_heading_law, wrap_angle)
from controllers.path_following import ControlInfo, GaitController, PathFollowingController
from controllers.pfl import PFLTerms, pfl_terms

__all__ = ["ConstantRate", "ControlInfo", "GaitController", "HeadingLawSingular", "JointGains",
           "LineOfSight", "Lookahead", "Offset", "PFLTerms", "PaperHeadingLaw", "PathFollowingController",
           "ReferenceFilter", "SaturatedHeadingPD", "Serpenoid", "ZeroOffset", "joint_law",
           "make_heading_law", "pfl_terms", "wrap_angle"]
