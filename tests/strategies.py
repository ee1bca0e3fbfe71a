"""Hypothesis strategies shared by the property tests (tests/test_properties_*.py)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from snake_mj.controllers.waypoints import Waypoints

finite = dict(allow_nan=False, allow_infinity=False)
#: an angle on, beside or far from the +-pi seam
seam_angle = st.one_of(st.sampled_from([math.pi, -math.pi, math.pi - 1e-12, -math.pi + 1e-12]),
                       st.floats(math.pi - 0.05, math.pi, **finite), st.floats(-math.pi, -math.pi + 0.05, **finite),
                       st.floats(-math.pi, math.pi, **finite))


@st.composite
def waypoint_paths(draw):
    """3-5 waypoints with legs of 2-5 m and turns of up to 150 degrees either way (some towards -x, so
    that the tangent crosses the seam), the largest radius that fits times a factor in (0.05, 1]."""
    n = draw(st.integers(3, 5))
    a = draw(seam_angle)
    pts = [(0.0, 0.0)]
    for _ in range(n - 1):
        length = draw(st.floats(2.0, 5.0))
        pts.append((pts[-1][0] + length * math.cos(a), pts[-1][1] + length * math.sin(a)))
        a += draw(st.floats(-2.6, 2.6))
    legs = np.diff(np.asarray(pts), axis=0)
    turn = [abs(math.atan2(legs[k - 1, 0] * legs[k, 1] - legs[k - 1, 1] * legs[k, 0], legs[k - 1] @ legs[k]))
            for k in range(1, len(legs))]
    tans = [0.0] + [math.tan(b / 2) for b in turn] + [0.0]
    fit = min([float(np.hypot(*legs[k])) / (tans[k] + tans[k + 1]) for k in range(len(legs))
               if tans[k] + tans[k + 1] > 1e-9], default=50.0)
    return Waypoints(points=tuple(pts), radius=min(fit, 50.0) * draw(st.floats(0.05, 1.0)))
