"""A waypoint path: the polyline through given points with its corners blended by circular arcs.

``Waypoints(points=((x0, y0), ..., (xn, yn)), radius=R)`` (``[path] name = "waypoints"``, ``points =
[[x, y], ...]``) is the polyline P_0 -> P_1 -> ... -> P_n whose corner at each inner waypoint P_k is
replaced by the arc of radius R tangent to both segments (a fillet). That is the switching rule: instead
of jumping from segment k to segment k+1 (a circle of acceptance around P_k switches the active segment
at once, and the desired heading jumps by the turn angle), the path itself turns from the direction of
segment k to that of segment k+1 along the arc, so the tangent is continuous (G1) and every guidance law
sees a smooth path. The arc at P_k with turn angle beta_k (signed, counter-clockwise positive, |beta_k| < pi)

* starts d_k = R tan(|beta_k| / 2) before P_k on segment k and ends d_k after it on segment k+1,
* has its centre R to the left (beta_k > 0) or right (beta_k < 0) of segment k at its start,
* and its curvature is sign(beta_k) / R; the lines have curvature 0.

The arcs must fit: d_k + d_{k+1} <= |P_{k+1} - P_k| for every segment (and d_1 <= |P_1 - P_0|,
d_{n-1} <= |P_n - P_{n-1}|), else ``ParameterError`` on ``path.radius`` with the largest radius that fits.
gamma is the arc length from P_0 [m]. Before P_0 and after P_n the path continues along the first and
last segments' directions (rays), so it is defined for every gamma and the snake keeps going straight
past the last waypoint.

The geometry is computed once into pieces (``pieces``: one row per line or arc) that both this class and
its C kernel (``snake_mj/_cparts.c``, ``waypoints``) evaluate; the projection is the global minimiser over
all pieces (ties within 1e-12 broken by the hint, as ``Sine.project``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .parts import param, register
from .paths import Path, _gamma_array, _optional_finite, _point2, _wrap_pi
from snake_mj.limits import WAYPOINTS_MAX, check_count
from snake_mj.params import ParameterError, check_finite

__all__ = ["LINE", "ARC", "Waypoints"]

#: piece kinds, and the layout of a row of ``Waypoints.pieces``:
#: line: [LINE, s0, length, x0, y0, ux, uy, 0]; arc: [ARC, s0, length, cx, cy, sign, phi0, R]
#: (a point at arc length s: c + R (cos phi, sin phi), phi = phi0 + sign (s - s0) / R)
LINE, ARC = 0.0, 1.0
_WIDTH = 8


@register
@dataclass(frozen=True)
class Waypoints(Path):
    """Waypoints joined by lines, each corner blended by an arc of ``radius``; gamma = arc length [m].

    See the module docstring."""

    points: tuple[tuple[float, float], ...] = param(
        ((0.0, 0.0), (4.0, 0.0), (6.0, 3.0), (10.0, 3.0), (12.0, 0.0), (16.0, 0.0), (18.0, 3.0)), "m",
        "the waypoints P_0 .. P_n, at least two, consecutive ones distinct")
    radius: float = param(1.5, "m", "radius R of the arcs that blend the corners", gt=0.0)

    name = "waypoints"
    c_kernel = "waypoints"

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.points) < 2:
            raise ParameterError(self.qualified("points"), self.points, "at least two points [[x, y], ...]")
        check_count(self.qualified("points"), len(self.points), WAYPOINTS_MAX, "waypoints")
        self.pieces  # noqa: B018 - validates the geometry

    # -- the pieces
    @cached_property
    def pieces(self) -> np.ndarray:
        """(K, 8) rows of lines and arcs, in order of gamma (layout in ``LINE``/``ARC``)."""
        pts = np.asarray(self.points, float)
        seg = np.diff(pts, axis=0)
        length = np.hypot(seg[:, 0], seg[:, 1])
        if not (length > 0).all():
            k = int(np.flatnonzero(~(length > 0))[0])
            raise ParameterError(self.qualified("points"), self.points,
                                 f"consecutive distinct points (points {k} and {k + 1} coincide)")
        u = seg / length[:, None]
        r = self.radius
        turns = [math.atan2(u[k - 1, 0] * u[k, 1] - u[k - 1, 1] * u[k, 0], float(u[k - 1] @ u[k]))
                 for k in range(1, len(pts) - 1)]
        for k, beta in enumerate(turns, start=1):
            if not abs(beta) < math.pi - 1e-9:
                raise ParameterError(self.qualified("points"), self.points,
                                     f"no U-turn at a waypoint (the path reverses at point {k})")
        tans = [0.0] + [math.tan(abs(b) / 2.0) for b in turns] + [0.0]
        d = [r * x for x in tans]
        for k in range(len(seg)):
            if d[k] + d[k + 1] > length[k] * (1 + 1e-12):
                fit = min(length[j] / (tans[j] + tans[j + 1]) for j in range(len(seg)) if tans[j] + tans[j + 1])
                raise ParameterError(self.qualified("radius"), r, f"a radius whose arcs fit the segments "
                                     f"(segment {k} is {length[k]:.4g} m long; the largest radius that fits "
                                     f"all is {fit:.4g} m)")
        rows, s = [], 0.0
        for k in range(len(seg)):
            start = pts[k] + d[k] * u[k]
            run = length[k] - d[k] - d[k + 1]
            rows.append([LINE, s, run, start[0], start[1], u[k, 0], u[k, 1], 0.0])
            s += run
            if k + 1 < len(seg) and d[k + 1] > 0.0:
                beta = turns[k]
                sign = 1.0 if beta > 0 else -1.0
                begin = pts[k + 1] - d[k + 1] * u[k]
                centre = begin + sign * r * np.array([-u[k, 1], u[k, 0]])
                phi0 = math.atan2(begin[1] - centre[1], begin[0] - centre[0])
                arc = r * abs(beta)
                rows.append([ARC, s, arc, centre[0], centre[1], sign, phi0, r])
                s += arc
        out = np.array(rows, float)
        out.setflags(write=False)
        return out

    @property
    def length(self) -> float:
        """The arc length from P_0 to P_n [m]."""
        last = self.pieces[-1]
        return float(last[1] + last[2])

    def c_params(self, setup=None) -> list[float]:
        """What the kernel reads: the number of pieces K, then the K rows of ``pieces``."""
        return [float(len(self.pieces)), *self.pieces.ravel().tolist()]

    def _piece_index(self, g: np.ndarray) -> np.ndarray:
        """The piece of each gamma: the last piece whose s0 <= gamma (the first before P_0)."""
        return np.clip(np.searchsorted(self.pieces[:, 1], g, side="right") - 1, 0, len(self.pieces) - 1)

    # -- geometry
    def _eval(self, gamma):
        g = _gamma_array("gamma", gamma)
        rows = self.pieces[self._piece_index(g)]
        ds = g - rows[..., 1]
        is_arc = rows[..., 0] == ARC
        radius = np.where(is_arc, rows[..., 7], 1.0)
        phi = rows[..., 6] + rows[..., 5] * ds / radius
        c, s = np.cos(phi), np.sin(phi)
        x = np.where(is_arc, rows[..., 3] + radius * c, rows[..., 3] + ds * rows[..., 5])
        y = np.where(is_arc, rows[..., 4] + radius * s, rows[..., 4] + ds * rows[..., 6])
        tx = np.where(is_arc, -rows[..., 5] * s, rows[..., 5])
        ty = np.where(is_arc, rows[..., 5] * c, rows[..., 6])
        kappa = np.where(is_arc, rows[..., 5] / radius, 0.0)
        return x, y, tx, ty, kappa

    def point(self, gamma) -> np.ndarray:
        """p_d(gamma) [m]; shape (..., 2)."""
        x, y, _, _, _ = self._eval(gamma)
        return np.stack([x, y], axis=-1)

    def tangent(self, gamma) -> np.ndarray:
        """dp_d/dgamma, unit length (gamma is arc length) [-]; shape (..., 2)."""
        _, _, tx, ty, _ = self._eval(gamma)
        return np.stack([tx, ty], axis=-1)

    def curvature(self, gamma):
        """kappa: 0 on the lines, sign(beta_k) / R on the arcs [1/m] (at a junction: the next piece's)."""
        k = self._eval(gamma)[4]
        return float(k) if np.ndim(k) == 0 else k

    def arc_length(self, gamma_start: float, gamma_end: float) -> float:
        """gamma_end - gamma_start [m] (gamma is arc length)."""
        return check_finite("gamma_end", gamma_end) - check_finite("gamma_start", gamma_start)

    def lookahead(self, gamma, distance):
        """gamma + distance (gamma is arc length)."""
        g, d = _gamma_array("gamma", gamma), _gamma_array("distance", distance)
        out = g + d
        return float(out) if out.ndim == 0 else out

    def project(self, p, gamma_hint: float | None = None) -> float:
        """gamma* minimising |p - p_d(gamma)| over every piece (lines by the clamped orthogonal
        projection, the first and last unclamped beyond P_0 and P_n; arcs by the radial projection where
        it falls inside the arc, else their ends, which the lines next to them hold). Candidates within
        1e-12 (relative) of the smallest distance tie: the one nearest ``gamma_hint`` wins (without a
        hint the smallest gamma); the arc's centre, equidistant from the whole arc, gives its start."""
        p = _point2("p", p)
        hint = _optional_finite("gamma_hint", gamma_hint)
        x, y = float(p[0]), float(p[1])
        best, cands = math.inf, []
        last = len(self.pieces) - 1
        for k, (kind, s0, length, a, b, c, dd, r) in enumerate(self.pieces.tolist()):
            if kind == LINE:   # from (a, b) along (c, dd)
                t = (x - a) * c + (y - b) * dd
                if k > 0:
                    t = max(t, 0.0)
                if k < last:
                    t = min(t, length)
                px, py = a + t * c, b + t * dd
                g = s0 + t
            else:              # centre (a, b), sign c, start angle dd, radius r
                ang = math.atan2(y - b, x - a) if (x != a or y != b) else dd
                ds = c * _wrap_pi(ang - dd) * r
                if not 0.0 <= ds <= length:
                    continue
                g = s0 + ds
                phi = dd + c * ds / r
                px, py = a + r * math.cos(phi), b + r * math.sin(phi)
            d2 = (x - px) * (x - px) + (y - py) * (y - py)
            if d2 < best:
                best = d2
            cands.append((g, d2))
        tol = best + 1e-12 * max(best, 1e-300)
        tied = [g for g, d2 in cands if d2 <= tol]
        if hint is None:
            return float(min(tied))
        return float(min(tied, key=lambda g: abs(g - hint)))

    def describe(self) -> str:
        pts = ", ".join(f"({x:g}, {y:g})" for x, y in self.points)
        return (f"waypoints {pts} blended by arcs of radius {self.radius:g} m; gamma = arc length [m], "
                f"{self.length:.4g} m from the first to the last")

