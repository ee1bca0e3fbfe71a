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
from scipy.integrate import quad
from scipy.optimize import brentq, minimize_scalar

from snake_mj.params import ParameterError, check_finite, check_int, check_nonnegative, check_positive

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


def _pair_field(name: str, value) -> tuple[float, float]:
    """A dataclass field holding a finite 2-vector, stored as a hashable tuple of floats."""
    arr = _point2(name, value)
    return (float(arr[0]), float(arr[1]))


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

class Path(ABC):
    """A planar desired path p_d(γ) (eq. 56), travelled in the direction of increasing γ.

    Subclasses implement :meth:`point`, :meth:`tangent`, :meth:`project`, :meth:`arc_length` and
    :meth:`lookahead`; the rest (:meth:`cross_track`, :meth:`normal`, :meth:`polyline`, ...) is shared.
    """

    name: str = "path"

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

    def lookahead(self, gamma, distance):
        """γ + distance / ‖dp_d/dγ‖ (exact); see :meth:`Path.lookahead`."""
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

    kappa_1: float = -1.0
    kappa_2: float = 2.0

    name = "slope"

    def __post_init__(self) -> None:
        for name in ("kappa_1", "kappa_2"):
            value = getattr(self, name)
            x = check_finite(name, value)
            if x == 0.0:
                raise ParameterError(name, value, "a finite non-zero number")
            object.__setattr__(self, name, x)

    @cached_property
    def _direction(self) -> np.ndarray:
        """dp_d/dγ = (1/κ1, 1/κ2)."""
        return np.array([1.0 / self.kappa_1, 1.0 / self.kappa_2])

    @cached_property
    def _speed(self) -> float:
        return float(np.hypot(1.0 / self.kappa_1, 1.0 / self.kappa_2))

    def point(self, gamma) -> np.ndarray:
        """p_d(γ) = (γ/κ1, γ/κ2) [m] (Sec. 8); shape (..., 2)."""
        g = _gamma_array("gamma", gamma)
        return g[..., None] * self._direction

    def tangent(self, gamma) -> np.ndarray:
        """dp_d/dγ = (1/κ1, 1/κ2) for every γ [m per unit γ]; shape (..., 2)."""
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

    origin: tuple[float, float] = (0.0, 0.0)
    direction: tuple[float, float] = (1.0, 0.0)

    name = "straight"

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", _pair_field("origin", self.origin))
        direction = _pair_field("direction", self.direction)
        if direction == (0.0, 0.0):
            raise ParameterError("direction", self.direction, "a finite non-zero 2-vector")
        object.__setattr__(self, "direction", direction)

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

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 2.0

    name = "circle"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _pair_field("center", self.center))
        object.__setattr__(self, "radius", check_positive("radius", self.radius))

    @cached_property
    def _speed(self) -> float:
        return 1.0

    def point(self, gamma) -> np.ndarray:
        """p_d(γ) = c + r(cos(γ/r), sin(γ/r)) [m]; shape (..., 2)."""
        g = _gamma_array("gamma", gamma) / self.radius
        return np.asarray(self.center) + self.radius * _stack(np.cos(g), np.sin(g))

    def tangent(self, gamma) -> np.ndarray:
        """dp_d/dγ = (−sin(γ/r), cos(γ/r)) (unit length) [-]; shape (..., 2)."""
        g = _gamma_array("gamma", gamma) / self.radius
        return _stack(-np.sin(g), np.cos(g))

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

    Arc length has no closed form (an elliptic integral); :meth:`arc_length` and :meth:`lookahead`
    integrate ‖dp_d/dγ‖ numerically (adaptive Gauss-Kronrod, tolerance ~1e-13 m per half period).
    :meth:`project` is numeric too; see there for what it does and its limits.

    Attributes:
        amplitude: A ≥ 0 [m].
        wavelength: λ > 0 [m].
    """

    amplitude: float = 0.5
    wavelength: float = 4.0

    name = "sine"

    # samples per wavelength of the coarse search in project(), times max(1, A k)
    _SAMPLES_PER_WAVELENGTH = 64
    _MAX_SAMPLES = 2_000_000

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", check_nonnegative("amplitude", self.amplitude))
        object.__setattr__(self, "wavelength", check_positive("wavelength", self.wavelength))

    @property
    def _k(self) -> float:
        """Wavenumber k = 2π/λ [rad/m]."""
        return 2.0 * math.pi / self.wavelength

    def point(self, gamma) -> np.ndarray:
        """p_d(γ) = (γ, A sin(kγ)), k = 2π/λ [m]; shape (..., 2)."""
        g = _gamma_array("gamma", gamma)
        return _stack(g, self.amplitude * np.sin(self._k * g))

    def tangent(self, gamma) -> np.ndarray:
        """dp_d/dγ = (1, A k cos(kγ)) [-]; shape (..., 2). Never zero (x component 1)."""
        g = _gamma_array("gamma", gamma)
        return _stack(np.ones_like(g), self.amplitude * self._k * np.cos(self._k * g))

    # -- arc length
    def _speed(self, g: float) -> float:
        s = self.amplitude * self._k * math.cos(self._k * g)
        return math.sqrt(1.0 + s * s)

    def _quad(self, a: float, b: float) -> float:
        """∫_a^b ‖dp_d/dγ‖ dγ for |b − a| ≤ about half a period."""
        if a == b:
            return 0.0
        value, _ = quad(self._speed, a, b, epsabs=1e-14, epsrel=1e-13, limit=200)
        return value

    @cached_property
    def _half_period_length(self) -> float:
        """Arc length of half a wavelength (the arc speed has period λ/2) [m]."""
        return self._quad(0.0, 0.5 * self.wavelength)

    def arc_length(self, gamma_start: float, gamma_end: float) -> float:
        """Signed arc length ∫ sqrt(1 + (A k cos kγ)²) dγ [m], numerically.

        Whole half-periods are counted with their (once integrated) length; the remainder is one
        adaptive quadrature, so the error stays ~1e-13 m per half period travelled.
        """
        a = check_finite("gamma_start", gamma_start)
        b = check_finite("gamma_end", gamma_end)
        if b < a:
            return -self.arc_length(b, a)
        half = 0.5 * self.wavelength
        n_half = math.floor((b - a) / half)
        return n_half * self._half_period_length + self._quad(a + n_half * half, b)

    def _lookahead_one(self, gamma: float, distance: float) -> float:
        if distance == 0.0 or self.amplitude == 0.0:
            return gamma + distance
        sign = 1.0 if distance > 0.0 else -1.0
        s = abs(distance)
        half = 0.5 * self.wavelength
        n_half = math.floor(s / self._half_period_length)
        rest = s - n_half * self._half_period_length
        g0 = gamma + sign * n_half * half
        if rest <= 0.0:
            return g0
        # 1 <= arc speed <= sqrt(1 + (A k)^2): the γ-advance u solving arc(g0, g0 ± u) = rest is
        # bracketed by [rest / speed_max, rest]; the arc length is strictly increasing in u.
        speed_max = math.hypot(1.0, self.amplitude * self._k)

        def residual(u: float) -> float:
            return (self._quad(g0, g0 + u) if sign > 0 else self._quad(g0 - u, g0)) - rest

        lo, hi = rest / speed_max, rest
        lo *= 1.0 - 1e-12
        hi *= 1.0 + 1e-12
        if residual(lo) >= 0.0:
            return g0 + sign * lo
        if residual(hi) <= 0.0:
            return g0 + sign * hi
        u = brentq(residual, lo, hi, xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=200)
        return g0 + sign * u

    def lookahead(self, gamma, distance):
        """γ' with arc_length(γ, γ') = distance, by root finding on the numerical arc length.

        Whole half-periods are skipped exactly; the rest is solved by Brent's method on
        u ↦ ∫_{γ0}^{γ0+u} ‖dp_d/dγ‖ dγ − rest, bracketed by the speed bounds 1 ≤ ‖dp_d/dγ‖ ≤
        sqrt(1 + (A k)²). Accuracy ~1e-12 m in arc length. See :meth:`Path.lookahead`.
        """
        g = _gamma_array("gamma", gamma)
        d = _gamma_array("distance", distance)
        g, d = np.broadcast_arrays(g, d)
        out = np.array([self._lookahead_one(float(gi), float(di)) for gi, di in zip(g.flat, d.flat)])
        out = out.reshape(g.shape)
        return float(out) if out.ndim == 0 else out

    # -- projection
    def _half_grad(self, g, x: float, y: float):
        """½ d/dγ ‖p_d(γ) − p‖² = (p_d − p)·dp_d/dγ = (γ − x) + A k cos(kγ)(A sin(kγ) − y)."""
        a, k = self.amplitude, self._k
        return (g - x) + a * k * np.cos(k * g) * (a * np.sin(k * g) - y)

    def _half_hess(self, g: float, x: float, y: float) -> float:
        """½ d²/dγ² ‖p_d(γ) − p‖² = ‖dp_d/dγ‖² + (p_d − p)·d²p_d/dγ²."""
        a, k = self.amplitude, self._k
        c, s = math.cos(k * g), math.sin(k * g)
        return 1.0 + (a * k * c) ** 2 - (a * s - y) * a * k * k * s

    def _dist2(self, g, x: float, y: float):
        return (g - x) ** 2 + (self.amplitude * np.sin(self._k * g) - y) ** 2

    def _refine(self, a: float, b: float, x: float, y: float) -> float:
        """A local minimiser of the squared distance in [a, b] (a grid cell or two)."""
        fa, fb = self._half_grad(a, x, y), self._half_grad(b, x, y)
        if fa <= 0.0 <= fb:
            # the derivative changes sign from − to +: a minimum inside; solve it to machine precision
            return brentq(self._half_grad, a, b, args=(x, y), xtol=1e-15,
                          rtol=4 * np.finfo(float).eps, maxiter=200)
        # no clean bracket (the minimum is at a cell edge, or a min/max pair shares the cell):
        # bounded Brent on the distance, then Newton on the derivative where it is convex
        g = minimize_scalar(self._dist2, bounds=(a, b), args=(x, y), method="bounded",
                            options={"xatol": 1e-12}).x
        for _ in range(4):
            h = self._half_hess(g, x, y)
            if h <= 0.0:
                break
            step = self._half_grad(g, x, y) / h
            if not a <= g - step <= b:
                break
            g -= step
        return float(g)

    def project(self, p, gamma_hint: float | None = None) -> float:
        """γ* minimising (γ − x)² + (A sin kγ − y)² over all γ, p = (x, y).

        Method
        ------
        1. Rigorous window: the path point at γ = x is at distance r0 = |A sin(kx) − y| from p, and
           any path point is at least |γ − x| away from p, so the global minimiser lies in
           [x − r0, x + r0]. (If r0 = 0, p is on the path and γ* = x.)
        2. Coarse search: the squared distance and its derivative are sampled in the window with
           spacing λ / (64 max(1, A k)) and at least 9 samples; at most 2e6 samples, so for points
           farther than 1e6 spacings from the path (62 km for the defaults) the grid gets coarser.
        3. Refinement: every cell where the derivative changes sign from − to + is solved with
           Brent's root finder on the derivative (to ~1e-15 in γ); every sampled local minimum of the
           distance is also refined (bounded Brent + Newton). The candidate with the smallest distance
           wins; ``gamma_hint`` only breaks ties between candidates equally distant to within
           1e-12 (relative), taking the one nearest the hint (without a hint: the smallest γ).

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
        r0 = abs(a * math.sin(k * x) - y)
        if r0 == 0.0:
            return x
        lo, hi = x - r0, x + r0
        spacing = self.wavelength / (self._SAMPLES_PER_WAVELENGTH * max(1.0, a * k))
        n = min(self._MAX_SAMPLES, max(9, math.ceil((hi - lo) / spacing) + 1))
        grid = np.linspace(lo, hi, n)
        d2 = self._dist2(grid, x, y)
        grad = self._half_grad(grid, x, y)

        cells = set(np.flatnonzero((grad[:-1] <= 0.0) & (grad[1:] >= 0.0)).tolist())
        interior = np.flatnonzero((d2[1:-1] <= d2[:-2]) & (d2[1:-1] <= d2[2:])) + 1
        candidates = [self._refine(grid[i], grid[i + 1], x, y) for i in sorted(cells)]
        candidates += [self._refine(grid[i - 1], grid[i + 1], x, y) for i in interior.tolist()]
        # the window's ends are never better than γ = x (distance >= r0), which is always a candidate
        candidates.append(x)

        values = np.array([self._dist2(g, x, y) for g in candidates])
        best = values.min()
        tied = [g for g, v in zip(candidates, values) if v <= best + 1e-12 * max(best, 1e-300)]
        if hint is None:
            return float(min(tied))
        return float(min(tied, key=lambda g: abs(g - hint)))

    def describe(self) -> str:
        return (f"sine p_d(γ) = (γ, {self.amplitude:g}·sin(2πγ/{self.wavelength:g})), "
                f"γ = x [m]")


# -------------------------------------------------------------------------------------- registry

PATHS: MappingProxyType[str, type[Path]] = MappingProxyType({
    "slope": Slope,
    "straight": Straight,
    "circle": Circle,
    "sine": Sine,
})
"""Path name → class, for configuration and the command line."""


def make_path(name: str, **kwargs) -> Path:
    """Build a path by name.

    Parameters
    ----------
    name : str
        One of "slope" (the paper's Sec. 8 path, the default scenario), "straight", "circle", "sine".
    **kwargs
        Fields of that class (e.g. ``kappa_1=-1.0`` for "slope", ``radius=2.0`` for "circle").

    Raises
    ------
    ParameterError
        ``ParameterError("path", name, ...)`` for an unknown name; for an unknown keyword, the keyword
        with the accepted field names; for a bad value, the field with its accepted range.
    """
    cls = PATHS.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ParameterError("path", name, "one of " + ", ".join(PATHS))
    accepted = tuple(cls.__dataclass_fields__)
    for key, value in kwargs.items():
        if key not in accepted:
            raise ParameterError(key, value, f"a parameter of the {name} path: one of {', '.join(accepted)}")
    return cls(**kwargs)
