"""Desired paths p_d(γ) for the guidance law (paper Sec. 7, eqs. 56-58, and Sec. 8).

The paper steers the snake's centre of mass p = (p_x, p_y) towards a planar path given by a path
variable γ,

    p_d(γ) = (p_xd(γ), p_yd(γ))                                    (eq. 56)

and the guidance law points the heading at the current desired point,

    θ_d = atan2(p_yd(γ) − p_y, p_xd(γ) − p_x)                       (eqs. 57-58).

The paper does not say how γ evolves; a guidance controller typically takes γ* = the closest point of
the path to p (:meth:`Path.project`) plus a look-ahead of some metres of arc length
(:meth:`Path.lookahead`), and reports the signed cross-track error (:meth:`Path.cross_track`). This
module answers those geometric questions; it decides nothing.

Conventions
-----------
* γ is dimensionless in general; its unit is fixed by each path. For :class:`Straight`,
  :class:`Circle` and :class:`Sine` (in x), γ is in metres; for the paper's :class:`Slope` one unit
  of γ is ‖(1/κ1, 1/κ2)‖ metres of arc (≈ 1.118 m for κ1 = −1, κ2 = 2).
* The direction of travel is increasing γ. :meth:`Path.tangent` is dp_d/dγ, *not* normalised.
* The normal n̂ is the LEFT unit normal: the unit tangent rotated by +90° (counter-clockwise),
  n̂ = (−t̂_y, t̂_x). The cross-track error e = (p − p_d(γ*))·n̂ is positive when p lies to the left
  of the direction of travel and negative to the right; |e| is the distance from p to the path.
  For the counter-clockwise :class:`Circle` the left normal points to the centre, so e > 0 inside.

Example
-------
>>> path = make_path("slope")                  # the paper's Sec. 8 path, κ1 = −1, κ2 = 2
>>> gamma, e = path.cross_track((3.0, 2.0))
>>> target = path.point(path.lookahead(gamma, 0.5))
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType

import numpy as np
from scipy.special import ellipeinc

from .parts import Part, make_part, param, register, registry_view
from snake_mj.params import ParameterError, check_finite, check_int

__all__ = ["Path", "Slope", "Straight", "Circle", "Sine", "PATHS", "make_path"]


# ----------------------------------------------------------------------------------------- helpers

def _gamma_array(name: str, gamma) -> np.ndarray:
    """γ as a float array (any shape); ParameterError if not finite real numbers."""
    if isinstance(gamma, float) and math.isfinite(gamma):   # the common scalar case, cheaply
        return np.asarray(gamma, dtype=float)
    try:
        arr = np.asarray(gamma, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, gamma, "finite real number(s)") from None
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, gamma, "finite real number(s)")
    return arr


def _scalar(gamma) -> bool:
    """True for a finite Python float: the control step's case, which the paths serve without numpy."""
    return type(gamma) is float and math.isfinite(gamma)


def _point2(name: str, value) -> np.ndarray:
    """A finite 2-vector (x, y) as a float array of shape (2,)."""
    if (type(value) is np.ndarray and value.shape == (2,) and value.dtype == np.float64
            and math.isfinite(value[0]) and math.isfinite(value[1])):   # the common case, cheaply
        return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "a finite 2-vector (x, y) [m]") from None
    if arr.shape != (2,):
        raise ParameterError(name, value, f"a finite 2-vector (x, y) [m], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, value, "a finite 2-vector (x, y) [m]")
    return arr


def _optional_finite(name: str, value) -> float | None:
    return None if value is None else check_finite(name, value)


def _stack(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(..., 2) array from two broadcastable arrays of components."""
    x, y = np.broadcast_arrays(x, y)
    return np.stack([x, y], axis=-1)


def _wrap_pi(angle: float) -> float:
    """angle wrapped to [−π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


# ---------------------------------------------------------------------------------------- the base

class Path(Part, ABC):
    """A planar desired path p_d(γ) (eq. 56), travelled in the direction of increasing γ: a part of kind
    "path" (``controllers.parts``), pure geometry.

    Subclasses are frozen dataclasses whose parameters (:func:`controllers.parts.param`) are the path's
    public geometric description (what a C kernel reads), and implement :meth:`point`, :meth:`tangent`,
    :meth:`project`, :meth:`arc_length` and :meth:`lookahead`; the rest (:meth:`cross_track`,
    :meth:`normal`, :meth:`curvature`, :meth:`polyline`, ...) is shared.
    """

    kind = "path"

    # -- geometry every path defines
    @abstractmethod
    def point(self, gamma) -> np.ndarray:
        """p_d(γ) (eq. 56) [m].

        Parameters
        ----------
        gamma : float or array_like, shape (...)
            Path variable(s) γ.

        Returns
        -------
        ndarray, shape (..., 2)
            (p_xd(γ), p_yd(γ)) [m].
        """

    @abstractmethod
    def tangent(self, gamma) -> np.ndarray:
        """dp_d/dγ, not normalised [m per unit γ]; shape (..., 2) for γ of shape (...)."""

    @abstractmethod
    def project(self, p, gamma_hint: float | None = None) -> float:
        """γ* of the point of the path closest to p (global minimiser of ‖p − p_d(γ)‖²).

        Parameters
        ----------
        p : array_like, shape (2,)
            A point (x, y) [m], e.g. the CM (p_x, p_y).
        gamma_hint : float, optional
            A nearby γ (e.g. the previous γ*). It selects among equivalent or equidistant answers
            (see each subclass); it never makes the answer a merely local minimum.

        Returns
        -------
        float
            γ*.
        """

    @abstractmethod
    def arc_length(self, gamma_start: float, gamma_end: float) -> float:
        """Signed arc length ∫ ‖dp_d/dγ‖ dγ from gamma_start to gamma_end [m]."""

    @abstractmethod
    def lookahead(self, gamma, distance):
        """The γ' reached from γ after ``distance`` metres of arc length along increasing γ.

        Parameters
        ----------
        gamma : float or array_like
            Start value(s) of γ.
        distance : float or array_like
            Arc length to travel [m], broadcast against ``gamma``. Negative values travel backwards
            (towards decreasing γ).

        Returns
        -------
        float or ndarray
            γ' with arc_length(γ, γ') = distance; a float when both inputs are scalars.
        """

    def describe(self) -> str:
        """One line: the formula and the numbers."""
        return repr(self)

    # -- shared helpers
    def arc_speed(self, gamma) -> np.ndarray | float:
        """‖dp_d/dγ‖ [m per unit γ]; a float for scalar γ."""
        speed = np.linalg.norm(self.tangent(gamma), axis=-1)
        return float(speed) if np.ndim(speed) == 0 else speed

    def unit_tangent(self, gamma) -> np.ndarray:
        """t̂ = (dp_d/dγ) / ‖dp_d/dγ‖, the direction of travel [-]; shape (..., 2)."""
        t = self.tangent(gamma)
        if t.ndim == 1:   # scalar gamma: avoid the generic reduction
            return t / math.hypot(t[0], t[1])
        return t / np.linalg.norm(t, axis=-1, keepdims=True)

    def normal(self, gamma) -> np.ndarray:
        """n̂, the LEFT unit normal: t̂ rotated by +90°, n̂ = (−t̂_y, t̂_x) [-]; shape (..., 2)."""
        t = self.unit_tangent(gamma)
        if t.ndim == 1:
            return np.array([-t[1], t[0]])
        return np.stack([-t[..., 1], t[..., 0]], axis=-1)

    def tangent_angle(self, gamma) -> np.ndarray | float:
        """Path angle atan2(dp_yd/dγ, dp_xd/dγ) [rad], in (−π, π]; a float for scalar γ."""
        t = self.tangent(gamma)
        angle = np.arctan2(t[..., 1], t[..., 0])
        return float(angle) if np.ndim(angle) == 0 else angle

    def curvature(self, gamma) -> np.ndarray | float:
        """Signed curvature κ(γ) = (x' y'' − y' x'') / ‖p_d'‖³ [1/m] (> 0 where the path turns left);
        a float for scalar γ. Computed from :meth:`tangent` by a central difference (step 1e-5 of the
        arc length); paths with a closed form override it."""
        g = _gamma_array("gamma", gamma)
        h = 1e-5 / np.maximum(np.asarray(self.arc_speed(g)), 1e-300)
        t = self.tangent(g)
        dt = (self.tangent(g + h) - self.tangent(g - h)) / (2.0 * h)[..., None]
        k = (t[..., 0] * dt[..., 1] - t[..., 1] * dt[..., 0]) / np.hypot(t[..., 0], t[..., 1]) ** 3
        return float(k) if np.ndim(k) == 0 else k

    def cross_track(self, p, gamma_hint: float | None = None) -> tuple[float, float]:
        """Closest path point and signed cross-track error of p.

        Parameters
        ----------
        p : array_like, shape (2,)
            A point (x, y) [m].
        gamma_hint : float, optional
            Passed to :meth:`project`.

        Returns
        -------
        gamma_star : float
            :meth:`project` (p, gamma_hint).
        e : float
            e = (p − p_d(γ*))·n̂(γ*) [m], n̂ the left unit normal: e > 0 when p lies to the LEFT of
            the direction of travel (increasing γ), e < 0 to the right. |e| is the distance from p to
            the path (at the minimiser, p − p_d(γ*) is parallel to n̂).
        """
        p = _point2("p", p)
        gamma_star = self.project(p, gamma_hint)
        e = float(np.dot(p - self.point(gamma_star), self.normal(gamma_star)))
        return gamma_star, e

    def polyline(self, gamma_start: float, gamma_end: float, n: int = 200) -> np.ndarray:
        """n points p_d(γ) for γ evenly spaced from gamma_start to gamma_end (inclusive), shape (n, 2)."""
        a = check_finite("gamma_start", gamma_start)
        b = check_finite("gamma_end", gamma_end)
        n = check_int("n", n, 2)
        return self.point(np.linspace(a, b, n))


class _ConstantSpeedPath(Path):
    """A path with constant arc speed ‖dp_d/dγ‖ = ``_speed``: arc length and look-ahead are exact."""

    @property
    @abstractmethod
    def _speed(self) -> float:
        """The constant ‖dp_d/dγ‖ [m per unit γ]."""

    def arc_length(self, gamma_start: float, gamma_end: float) -> float:
        """Signed arc length (γ_end − γ_start)·‖dp_d/dγ‖ [m] (exact)."""
        a = check_finite("gamma_start", gamma_start)
        b = check_finite("gamma_end", gamma_end)
        return (b - a) * self._speed

    def curvature(self, gamma):
        """κ = 0 for a straight line; overridden by curved paths of constant speed."""
        g = _gamma_array("gamma", gamma)
        return 0.0 if g.ndim == 0 else np.zeros(g.shape)

    def lookahead(self, gamma, distance):
        """γ + distance / ‖dp_d/dγ‖ (exact); see :meth:`Path.lookahead`."""
        if _scalar(gamma) and _scalar(distance):
            return gamma + distance / self._speed
        g = _gamma_array("gamma", gamma)
        d = _gamma_array("distance", distance)
        out = g + d / self._speed
        return float(out) if out.ndim == 0 else out


# ------------------------------------------------------------------------------------ the paths

@dataclass(frozen=True)
class Slope(_ConstantSpeedPath):
    """The paper's straight "slope" path, p_d(γ) = (γ/κ1, γ/κ2) (Sec. 8, after eq. 58).

    Defaults κ1 = −1, κ2 = 2 are the paper's Sec. 8 values: the line through the origin with direction
    (−1, 0.5), i.e. y = −x/2, travelled towards −x. γ is not arc length: one unit of γ is
    ‖(1/κ1, 1/κ2)‖ m (√1.25 ≈ 1.118 m for the defaults).

    Attributes:
        kappa_1: κ1, slope parameter w.r.t. x [unit γ per m]; finite and non-zero.
        kappa_2: κ2, slope parameter w.r.t. y [unit γ per m]; finite and non-zero.
    """

    kappa_1: float = param(-1.0, "1/m", "slope parameter w.r.t. x, p_xd = γ/κ1 (non-zero)", eq="Sec. 8")
    kappa_2: float = param(2.0, "1/m", "slope parameter w.r.t. y, p_yd = γ/κ2 (non-zero)", eq="Sec. 8")

    name = "slope"
    c_kernel = "slope"

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("kappa_1", "kappa_2"):
            if getattr(self, name) == 0.0:
                raise ParameterError(self.qualified(name), getattr(self, name), "a finite non-zero number")

    @cached_property
    def _direction(self) -> np.ndarray:
        """dp_d/dγ = (1/κ1, 1/κ2)."""
        return np.array([1.0 / self.kappa_1, 1.0 / self.kappa_2])

    @cached_property
    def _speed(self) -> float:
        return float(np.hypot(1.0 / self.kappa_1, 1.0 / self.kappa_2))

    def point(self, gamma) -> np.ndarray:
        """p_d(γ) = (γ/κ1, γ/κ2) [m] (Sec. 8); shape (..., 2)."""
        if _scalar(gamma):
            return gamma * self._direction
        g = _gamma_array("gamma", gamma)
        return g[..., None] * self._direction

    def tangent(self, gamma) -> np.ndarray:
        """dp_d/dγ = (1/κ1, 1/κ2) for every γ [m per unit γ]; shape (..., 2)."""
        if _scalar(gamma):
            return self._direction.copy()
        g = _gamma_array("gamma", gamma)
        if g.ndim == 0:
            return self._direction.copy()
        return np.broadcast_to(self._direction, g.shape + (2,)).copy()

    def project(self, p, gamma_hint: float | None = None) -> float:
        """γ* = (p·d)/(d·d), d = (1/κ1, 1/κ2): the orthogonal projection on the line (unique).

        ``gamma_hint`` is validated and otherwise unused (the minimiser is unique).
        """
        p = _point2("p", p)
        _optional_finite("gamma_hint", gamma_hint)
        d = self._direction
        return float(np.dot(p, d) / np.dot(d, d))

    def describe(self) -> str:
        return (f"slope p_d(γ) = (γ/κ1, γ/κ2), κ1 = {self.kappa_1:g}, κ2 = {self.kappa_2:g} "
                f"(paper Sec. 8); direction ({1 / self.kappa_1:g}, {1 / self.kappa_2:g}) m per unit γ")


@dataclass(frozen=True)
class Straight(_ConstantSpeedPath):
    """A straight line p_d(γ) = origin + γ·unit(direction); γ is arc length [m].

    Not in the paper; the defaults (the x axis, travelled towards +x) are a neutral test case.

    Attributes:
        origin: p_d(0) [m].
        direction: direction of travel (any non-zero length; only its direction is used) [-].
    """

    origin: tuple[float, float] = param((0.0, 0.0), "m", "p_d(0)")
    direction: tuple[float, float] = param((1.0, 0.0), "-", "direction of travel (any non-zero length)")

    name = "straight"
    c_kernel = "straight"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.direction == (0.0, 0.0):
            raise ParameterError(self.qualified("direction"), self.direction, "a finite non-zero 2-vector")

    @property
    def _unit(self) -> np.ndarray:
        d = np.asarray(self.direction)
        return d / np.linalg.norm(d)

    @cached_property
    def _speed(self) -> float:
        return 1.0

    def point(self, gamma) -> np.ndarray:
        """p_d(γ) = origin + γ·û [m]; shape (..., 2)."""
        g = _gamma_array("gamma", gamma)
        return np.asarray(self.origin) + g[..., None] * self._unit

    def tangent(self, gamma) -> np.ndarray:
        """dp_d/dγ = û (unit length) for every γ [-]; shape (..., 2)."""
        g = _gamma_array("gamma", gamma)
        return np.broadcast_to(self._unit, g.shape + (2,)).copy()

    def project(self, p, gamma_hint: float | None = None) -> float:
        """γ* = (p − origin)·û (unique); ``gamma_hint`` is validated and otherwise unused."""
        p = _point2("p", p)
        _optional_finite("gamma_hint", gamma_hint)
        return float(np.dot(p - np.asarray(self.origin), self._unit))

    def describe(self) -> str:
        u = self._unit
        return (f"straight p_d(γ) = ({self.origin[0]:g}, {self.origin[1]:g}) + γ·({u[0]:.6g}, {u[1]:.6g}),"
                f" γ = arc length [m]")


@dataclass(frozen=True)
class Circle(_ConstantSpeedPath):
    """A circle travelled counter-clockwise, p_d(γ) = c + r(cos(γ/r), sin(γ/r)); γ is arc length [m].

    Not in the paper; the defaults (r = 2 m about the origin) are a test case for a curved path of
    constant curvature 1/r. γ is unbounded: γ and γ + 2πr k name the same point. The left normal
    points to the centre, so the cross-track error is e = r − ‖p − c‖ (> 0 inside the circle).

    Attributes:
        center: c, the centre [m].
        radius: r > 0 [m].
    """

    center: tuple[float, float] = param((0.0, 0.0), "m", "the centre c")
    radius: float = param(2.0, "m", "the radius r", gt=0.0)

    name = "circle"
    c_kernel = "circle"

    @cached_property
    def _speed(self) -> float:
        return 1.0

    def point(self, gamma) -> np.ndarray:
        """p_d(γ) = c + r(cos(γ/r), sin(γ/r)) [m]; shape (..., 2)."""
        if _scalar(gamma):
            r, (cx, cy) = self.radius, self.center
            return np.array((cx + r * math.cos(gamma / r), cy + r * math.sin(gamma / r)))
        g = _gamma_array("gamma", gamma) / self.radius
        return np.asarray(self.center) + self.radius * _stack(np.cos(g), np.sin(g))

    def tangent(self, gamma) -> np.ndarray:
        """dp_d/dγ = (−sin(γ/r), cos(γ/r)) (unit length) [-]; shape (..., 2)."""
        if _scalar(gamma):
            u = gamma / self.radius
            return np.array((-math.sin(u), math.cos(u)))
        g = _gamma_array("gamma", gamma) / self.radius
        return _stack(-np.sin(g), np.cos(g))

    def curvature(self, gamma):
        """κ = 1/r (counter-clockwise: the path turns left) [1/m]."""
        g = _gamma_array("gamma", gamma)
        return 1.0 / self.radius if g.ndim == 0 else np.full(g.shape, 1.0 / self.radius)

    def project(self, p, gamma_hint: float | None = None) -> float:
        """γ* = r·φ, φ the polar angle of p − c, unwrapped to lie nearest gamma_hint.

        Without a hint γ* ∈ [−πr, πr); with a hint, γ* ∈ [hint − πr, hint + πr), so that successive
        projections along a trajectory continue counting revolutions instead of jumping by 2πr.
        The centre itself is equidistant from every point: it returns ``gamma_hint``, or 0 without one.
        """
        p = _point2("p", p)
        hint = _optional_finite("gamma_hint", gamma_hint)
        dx, dy = p - np.asarray(self.center)
        if dx == 0.0 and dy == 0.0:
            return 0.0 if hint is None else hint
        phi = math.atan2(dy, dx)
        ref = 0.0 if hint is None else hint
        return ref + self.radius * _wrap_pi(phi - ref / self.radius)

    def describe(self) -> str:
        return (f"circle p_d(γ) = ({self.center[0]:g}, {self.center[1]:g}) + {self.radius:g}"
                f"·(cos(γ/{self.radius:g}), sin(γ/{self.radius:g})), counter-clockwise, γ = arc length [m]")


@dataclass(frozen=True)
class Sine(Path):
    """A sine along x, p_d(γ) = (γ, A sin(2πγ/λ)); γ is the x coordinate [m], not arc length.

    Not in the paper; the defaults (A = 0.5 m, λ = 4 m, so the sharpest bend has radius
    λ²/(4π²A) ≈ 0.81 m) are a test case with varying curvature of both signs. A = 0 is the x axis.

    Arc length is an incomplete elliptic integral of the second kind: with a = A k, k = 2π/λ and
    m = a²/(1 + a²), s(γ) = ∫_0^γ sqrt(1 + a² cos² kx) dx = sqrt(1 + a²) E(kγ | m) / k, evaluated in
    closed form (``scipy.special.ellipeinc``; the C kernel uses Carlson's R_F and R_D). :meth:`lookahead`
    inverts it by safeguarded Newton iterations. :meth:`project` is incremental: from the previous γ* it
    takes Newton steps on the distance's derivative, and accepts the critical point when p is closer
    to it than the path's reach (then it is provably the global minimiser); otherwise it searches
    globally. See there.

    Attributes:
        amplitude: A ≥ 0 [m].
        wavelength: λ > 0 [m].
    """

    amplitude: float = param(0.5, "m", "A", ge=0.0)
    wavelength: float = param(4.0, "m", "λ", gt=0.0)

    name = "sine"
    c_kernel = "sine"

    # samples per wavelength of the global search in project(), times max(1, A k)
    _SAMPLES_PER_WAVELENGTH = 64
    _MAX_SAMPLES = 2_000_000
    # (A k)² from which the sine has double normals shorter than its bends (see _reach)
    _DOUBLE_NORMAL_A2 = 4.5

    @cached_property
    def _k(self) -> float:
        """Wavenumber k = 2π/λ [rad/m]."""
        return 2.0 * math.pi / self.wavelength

    def point(self, gamma) -> np.ndarray:
        """p_d(γ) = (γ, A sin(kγ)), k = 2π/λ [m]; shape (..., 2)."""
        if _scalar(gamma):
            return np.array((gamma, self.amplitude * math.sin(self._k * gamma)))
        g = _gamma_array("gamma", gamma)
        return _stack(g, self.amplitude * np.sin(self._k * g))

    def tangent(self, gamma) -> np.ndarray:
        """dp_d/dγ = (1, A k cos(kγ)) [-]; shape (..., 2). Never zero (x component 1)."""
        if _scalar(gamma):
            return np.array((1.0, self.amplitude * self._k * math.cos(self._k * gamma)))
        g = _gamma_array("gamma", gamma)
        return _stack(np.ones_like(g), self.amplitude * self._k * np.cos(self._k * g))

    def curvature(self, gamma):
        """κ(γ) = y'' / (1 + y'²)^(3/2), y' = A k cos kγ, y'' = −A k² sin kγ [1/m]."""
        g = _gamma_array("gamma", gamma)
        a, k = self.amplitude, self._k
        y1, y2 = a * k * np.cos(k * g), -a * k * k * np.sin(k * g)
        out = y2 / (1.0 + y1 * y1) ** 1.5
        return float(out) if np.ndim(out) == 0 else out

    # -- arc length
    def _speed(self, g: float) -> float:
        s = self.amplitude * self._k * math.cos(self._k * g)
        return math.sqrt(1.0 + s * s)

    @cached_property
    def _elliptic(self) -> tuple[float, float]:
        """(sqrt(1 + a²) / k, m = a² / (1 + a²)) of s(γ) = sqrt(1 + a²) E(kγ | m) / k."""
        a2 = (self.amplitude * self._k) ** 2
        return math.sqrt(1.0 + a2) / self._k, a2 / (1.0 + a2)

    def _s(self, g: float) -> float:
        """s(γ), the arc length from γ = 0 [m] (signed)."""
        scale, m = self._elliptic
        return scale * float(ellipeinc(self._k * g, m))

    def arc_length(self, gamma_start: float, gamma_end: float) -> float:
        """Signed arc length s(γ_end) − s(γ_start) [m], in closed form (see the class docstring)."""
        a = check_finite("gamma_start", gamma_start)
        b = check_finite("gamma_end", gamma_end)
        if self.amplitude == 0.0:
            return b - a
        return self._s(b) - self._s(a)

    def _lookahead_one(self, gamma: float, distance: float) -> float:
        """The γ' with s(γ') = s(γ) + distance: Newton's method on s, kept inside the bracket that the
        arc speed's bounds 1 <= ‖dp_d/dγ‖ <= sqrt(1 + a²) give, to ~1e-15 relative."""
        if distance == 0.0 or self.amplitude == 0.0:
            return gamma + distance
        target = self._s(gamma) + distance
        speed_max = math.hypot(1.0, self.amplitude * self._k)
        lo, hi = sorted((gamma + distance / speed_max, gamma + distance))
        g = gamma + distance / self._speed(gamma)
        g = min(max(g, lo), hi)
        for _ in range(60):
            f = self._s(g) - target
            if f > 0.0:
                hi = min(hi, g)
            elif f < 0.0:
                lo = max(lo, g)
            else:
                return g
            step = f / self._speed(g)
            new = g - step
            if not lo <= new <= hi:        # Newton left the bracket: bisect instead
                new = 0.5 * (lo + hi)
            if abs(new - g) <= 4e-16 * max(1.0, abs(g)):
                return new
            g = new
        return g

    def lookahead(self, gamma, distance):
        """γ' with arc_length(γ, γ') = distance (see :meth:`_lookahead_one`); see :meth:`Path.lookahead`."""
        g = _gamma_array("gamma", gamma)
        d = _gamma_array("distance", distance)
        if g.ndim == 0 and d.ndim == 0:
            return self._lookahead_one(float(g), float(d))
        g, d = np.broadcast_arrays(g, d)
        out = np.array([self._lookahead_one(float(gi), float(di)) for gi, di in zip(g.flat, d.flat)])
        return out.reshape(g.shape)

    # -- projection
    def _half_grad(self, g, x: float, y: float):
        """½ d/dγ ‖p_d(γ) − p‖² = (p_d − p)·dp_d/dγ = (γ − x) + A k cos(kγ)(A sin(kγ) − y)."""
        a, k = self.amplitude, self._k
        return (g - x) + a * k * np.cos(k * g) * (a * np.sin(k * g) - y)

    def _dist2(self, g, x: float, y: float):
        if type(g) is float:
            return (g - x) ** 2 + (self.amplitude * math.sin(self._k * g) - y) ** 2
        return (g - x) ** 2 + (self.amplitude * np.sin(self._k * g) - y) ** 2

    @cached_property
    def _reach(self) -> float:
        """The reach of the curve [m]: every point closer to it than this has a unique closest point,
        the foot of the normal through it. For a² = (A k)² below about 4.6 the sine has no double
        normal (the condition sin(2v)/(2v) = −1/a² has no root), so its reach is its smallest radius of
        curvature 1/(A k²). Above that (``_DOUBLE_NORMAL_A2``) the fast path is not used (0)."""
        a, k = self.amplitude, self._k
        if a == 0.0:
            return math.inf
        if (a * k) ** 2 >= self._DOUBLE_NORMAL_A2:
            return 0.0
        return 1.0 / (a * k * k)

    def _newton(self, g: float, x: float, y: float, lo: float = -math.inf, hi: float = math.inf
                ) -> float | None:
        """A root of the distance's derivative by Newton steps from g (within [lo, hi], bisecting when a
        step leaves it, if the bracket is finite); None if the curvature of the distance is not positive
        along the way without a bracket."""
        bracketed = math.isfinite(lo) and math.isfinite(hi)
        a, k = self.amplitude, self._k
        ak, ak2, cos, sin = a * k, a * k * k, math.cos, math.sin
        for _ in range(100):
            # _half_grad and ½ d²/dγ² ‖p_d(γ) − p‖² = ‖dp_d/dγ‖² + (p_d − p)·d²p_d/dγ² at a scalar, inlined
            c, s = cos(k * g), sin(k * g)
            f = (g - x) + ak * c * (a * s - y)
            if bracketed:
                if f > 0.0:
                    hi = g
                elif f < 0.0:
                    lo = g
                else:
                    return g
            h = 1.0 + (ak * c) ** 2 - (a * s - y) * ak2 * s
            new = g - f / h if h > 0.0 else math.nan
            if not lo <= new <= hi:
                if not bracketed:
                    return None
                new = 0.5 * (lo + hi)
            if abs(new - g) <= 4e-16 * max(1.0, abs(g)):
                return new
            g = new
        return g if bracketed else None

    def project(self, p, gamma_hint: float | None = None) -> float:
        """γ* minimising (γ − x)² + (A sin kγ − y)² over all γ, p = (x, y).

        Method
        ------
        1. Incremental (with ``gamma_hint``): Newton steps on the derivative of the distance from the
           hint. If they converge to γc and ‖p − p_d(γc)‖ is below the curve's reach (:attr:`_reach`),
           γc is the global minimiser (p lies on the normal at γc, closer than the reach), and it is
           returned. This is the common case along a trajectory.
        2. Global otherwise. Rigorous window: every path point is at least |γ − x| away from p, and the
           path point at γ = x is r0 = |A sin(kx) − y| away (or the incremental candidate, if closer), so
           the global minimiser lies within that distance of x. The derivative of the distance is
           sampled in the window with spacing λ / (64 max(1, A k)), at least 9 and at most 2e6 samples
           (so for points farther than 1e6 spacings from the path, 62 km for the defaults, the grid
           gets coarser); every cell where it changes sign from − to + is solved by safeguarded Newton
           (bisection where a step leaves the cell) to ~1e-15. The candidate with the smallest distance
           wins; ``gamma_hint`` only breaks ties between candidates equally distant to within 1e-12
           (relative), taking the one nearest the hint (without a hint: the smallest γ).

        Limits: the result is the global minimiser to ~1e-12 in γ whenever it is well conditioned.
        It is ill-conditioned for points near the evolute (centre-of-curvature curve) on the concave
        side of a bend, where two local minima have almost equal distance, or a minimum and a maximum
        merge; there the returned γ* is still a point of (nearly) minimal distance, but γ* itself can
        jump between the competing branches as p moves.
        """
        p = _point2("p", p)
        hint = _optional_finite("gamma_hint", gamma_hint)
        x, y = float(p[0]), float(p[1])
        a, k = self.amplitude, self._k
        if a == 0.0:
            return x
        candidates = [x]
        r0 = abs(a * math.sin(k * x) - y)
        if r0 == 0.0:
            return x
        if hint is not None:
            g = self._newton(hint, x, y)
            if g is not None:
                d2 = float(self._dist2(g, x, y))
                if d2 < (self._reach * (1.0 - 1e-9)) ** 2:
                    return g
                candidates.append(g)
                r0 = min(r0, math.sqrt(d2))
        lo, hi = x - r0, x + r0
        spacing = self.wavelength / (self._SAMPLES_PER_WAVELENGTH * max(1.0, a * k))
        n = min(self._MAX_SAMPLES, max(9, math.ceil((hi - lo) / spacing) + 1))
        grid = np.linspace(lo, hi, n)
        grad = self._half_grad(grid, x, y)
        for i in np.flatnonzero((grad[:-1] <= 0.0) & (grad[1:] >= 0.0)).tolist():
            a_i, b_i = float(grid[i]), float(grid[i + 1])
            candidates.append(self._newton(0.5 * (a_i + b_i), x, y, a_i, b_i))
        values = [float(self._dist2(g, x, y)) for g in candidates]
        best = min(values)
        tied = [g for g, v in zip(candidates, values) if v <= best + 1e-12 * max(best, 1e-300)]
        if hint is None:
            return float(min(tied))
        return float(min(tied, key=lambda g: abs(g - hint)))

    def describe(self) -> str:
        return (f"sine p_d(γ) = (γ, {self.amplitude:g}·sin(2πγ/{self.wavelength:g})), "
                f"γ = x [m]")


# -------------------------------------------------------------------------------------- registry

for _cls in (Slope, Straight, Circle, Sine):
    register(_cls)

PATHS = registry_view("path")
"""Path name → class of the registered paths (a live read-only view of the registry)."""


def make_path(name: str, **kwargs) -> Path:
    """Build a registered path by name (``controllers.parts.make_part("path", name, ...)``).

    Parameters
    ----------
    name : str
        One of the registered paths: "slope" (the paper's Sec. 8 path, the default scenario),
        "straight", "circle", "sine", and any registered by a plugin.
    **kwargs
        Its parameters (e.g. ``kappa_1=-1.0`` for "slope", ``radius=2.0`` for "circle").

    Raises
    ------
    ParameterError
        ``ParameterError("path", name, ...)`` for an unknown name; ``path.<key>`` for an unknown
        keyword or a bad value, with the accepted names or range.
    """
    return make_part("path", name, **kwargs)
