"""Obstacles in the plane: pegs, generated peg fields, walls and channels, and their contact parameters.

Not in the paper (its snake moves on open ground); this is the obstacle-aided locomotion of Transeth et
al. (T-RO 2008) and Liljebäck et al. (ICRA 2009, T-RO 2010): static obstacles the links push against.

Every obstacle is a static MuJoCo capsule of the world body (``snake_mj.model.build_spec``), capsules
because MJX can also collide them with the links' capsules:

* a **peg** (``Peg(x, y, radius)``) is a vertical capsule through the plane z = 0 of the snake: in the
  plane, a disc of ``radius`` about (x, y);
* a **wall** (``Wall(x0, y0, x1, y1, thickness)``) is a horizontal capsule in the plane: the points at
  most thickness / 2 from the segment (a stadium, with round ends);
* a **channel** (``Channel(x0, y0, x1, y1, width, thickness)``) is two walls parallel to the segment,
  ``width`` apart between their inner faces;
* a **lattice** (``Lattice(kind, spacing, radius, area, offset)``) is the pegs of a square or hexagonal
  lattice with centre spacing ``spacing`` whose centres lie in ``area`` = (x_min, y_min, x_max, y_max),
  the lattice's origin at (x_min, y_min) + ``offset``; a hexagonal lattice has rows ``spacing`` sqrt(3)/2
  apart, every other row shifted by spacing / 2;
* a **random field** (``RandomField(density, radius, seed, min_gap, area)``) is round(density * area)
  pegs with centres uniform in ``area`` (numpy's ``default_rng(seed)``, dart throwing), no two closer
  than ``min_gap`` between their surfaces; a field that cannot be placed is a ParameterError.

The obstacles of a layout are numbered 1, 2, ... in this order: the explicit pegs, each lattice's pegs,
each random field's pegs, the walls, then each channel's two walls (left of its direction first). That
number is the obstacle id of the contact signals (0: no contact) and the MuJoCo geom ``obstacle_<id>``.

Contacts (``Contact``): links touch obstacles and not each other (link geoms contype 1, conaffinity 0;
obstacles contype 0, conaffinity 1) unless ``self_collision`` is set (then links also collide with
links, except with the adjacent ones, which MuJoCo filters as parent and child). Obstacles never collide
with each other. ``Obstacles()`` (none) leaves the model exactly as without this module: contacts stay
disabled, and every result is bit for bit that of a model built without obstacles.

A layout is refused with a ParameterError naming the field, before anything runs, when a number is not
finite or out of range, when it has more than ``snake_mj.limits.OBSTACLES_MAX`` obstacles, or
(``check_start``) when an obstacle overlaps the snake's initial body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from snake_mj.params import ParameterError, SnakeParams, check_finite, check_int, check_nonnegative, check_positive

__all__ = ["Channel", "Contact", "Lattice", "LATTICE_KINDS", "Obstacles", "Peg", "RandomField", "Wall",
           "capsules_overlap", "check_start", "link_segments", "segment_distance"]

LATTICE_KINDS = ("hex", "square")


def _finite_tuple(name: str, value, size: int) -> tuple[float, ...]:
    try:
        items = tuple(value)
    except TypeError:
        raise ParameterError(name, value, f"{size} finite numbers") from None
    if len(items) != size:
        raise ParameterError(name, value, f"{size} finite numbers")
    return tuple(check_finite(name, v) for v in items)


def _area(name: str, value) -> tuple[float, float, float, float]:
    area = _finite_tuple(name, value, 4)
    if not (area[2] > area[0] and area[3] > area[1]):
        raise ParameterError(name, value, "(x_min, y_min, x_max, y_max) with x_max > x_min and y_max > y_min [m]")
    return area


@dataclass(frozen=True)
class Contact:
    """Contact parameters of the links with the obstacles (the same on both geoms of a contact, so that
    MuJoCo's mixing of two geoms' parameters changes nothing).

    Attributes:
        mu: Coulomb friction coefficient between a link and an obstacle [-]; 0: frictionless (the
            contact is then along its normal only, MuJoCo condim 1, whatever ``condim`` says).
        condim: MuJoCo contact dimensionality when mu > 0: 1 (frictionless) or 3 (sliding friction).
        solref: MuJoCo's (timeconst [s], dampratio [-]) of the contact's spring-damper; (0.005, 1) keeps
            the penetration below 1 mm at the default parameters (tested).
        solimp: MuJoCo's (dmin, dmax, width [m], midpoint, power) impedance; MuJoCo's default.
        margin: distance at which a contact becomes active [m] (MuJoCo geom margin, on the obstacles).
    """

    mu: float = 0.0
    condim: int = 3
    solref: tuple = (0.005, 1.0)
    solimp: tuple = (0.9, 0.95, 0.001, 0.5, 2.0)
    margin: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "mu", check_nonnegative("obstacles.contact.mu", self.mu))
        condim = check_int("obstacles.contact.condim", self.condim, 1, 3)
        if condim == 2:
            raise ParameterError("obstacles.contact.condim", self.condim, "1 (frictionless) or 3 (sliding friction)")
        object.__setattr__(self, "condim", condim)
        solref = _finite_tuple("obstacles.contact.solref", self.solref, 2)
        if not (solref[0] > 0 and solref[1] > 0):
            raise ParameterError("obstacles.contact.solref", self.solref, "(timeconst > 0 [s], dampratio > 0)")
        object.__setattr__(self, "solref", solref)
        solimp = _finite_tuple("obstacles.contact.solimp", self.solimp, 5)
        if not (0 < solimp[0] <= solimp[1] < 1 and solimp[2] > 0 and 0 <= solimp[3] <= 1 and solimp[4] >= 1):
            raise ParameterError("obstacles.contact.solimp", self.solimp,
                                 "(dmin, dmax, width, midpoint, power) with 0 < dmin <= dmax < 1, width > 0, "
                                 "0 <= midpoint <= 1, power >= 1")
        object.__setattr__(self, "solimp", solimp)
        object.__setattr__(self, "margin", check_nonnegative("obstacles.contact.margin", self.margin))

    @property
    def effective_condim(self) -> int:
        """The condim the model uses: 1 when mu = 0, else ``condim``."""
        return 1 if self.mu == 0.0 else self.condim


@dataclass(frozen=True)
class Peg:
    """A round peg: centre (x, y) [m], radius [m]."""

    x: float
    y: float
    radius: float

    def __post_init__(self) -> None:
        for name in ("x", "y"):
            object.__setattr__(self, name, check_finite(f"obstacles.pegs.{name}", getattr(self, name)))
        object.__setattr__(self, "radius", check_positive("obstacles.pegs.radius", self.radius))


@dataclass(frozen=True)
class Wall:
    """A straight wall from (x0, y0) to (x1, y1) [m] (its centre line), ``thickness`` [m], round ends."""

    x0: float
    y0: float
    x1: float
    y1: float
    thickness: float

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "x1", "y1"):
            object.__setattr__(self, name, check_finite(f"obstacles.walls.{name}", getattr(self, name)))
        object.__setattr__(self, "thickness", check_positive("obstacles.walls.thickness", self.thickness))
        if self.x0 == self.x1 and self.y0 == self.y1:
            raise ParameterError("obstacles.walls", (self.x0, self.y0, self.x1, self.y1, self.thickness),
                                 "a wall with two distinct end points (a round obstacle is a peg)")


@dataclass(frozen=True)
class Channel:
    """Two walls of ``thickness`` [m] parallel to the centre line (x0, y0) -> (x1, y1) [m], ``width`` [m]
    apart between their inner faces."""

    x0: float
    y0: float
    x1: float
    y1: float
    width: float
    thickness: float

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "x1", "y1"):
            object.__setattr__(self, name, check_finite(f"obstacles.channels.{name}", getattr(self, name)))
        for name in ("width", "thickness"):
            object.__setattr__(self, name, check_positive(f"obstacles.channels.{name}", getattr(self, name)))
        if self.x0 == self.x1 and self.y0 == self.y1:
            raise ParameterError("obstacles.channels", (self.x0, self.y0, self.x1, self.y1),
                                 "a channel with two distinct end points")

    def walls(self) -> tuple[Wall, Wall]:
        """The left wall (seen along x0 -> x1), then the right one."""
        d = np.array([self.x1 - self.x0, self.y1 - self.y0])
        n = np.array([-d[1], d[0]]) / np.hypot(*d)
        s = 0.5 * (self.width + self.thickness)
        return tuple(Wall(self.x0 + side * s * n[0], self.y0 + side * s * n[1], self.x1 + side * s * n[0],
                          self.y1 + side * s * n[1], self.thickness) for side in (1.0, -1.0))


@dataclass(frozen=True)
class Lattice:
    """Pegs of radius ``radius`` [m] at the nodes of a ``kind`` ("hex" or "square") lattice of centre
    spacing ``spacing`` [m] inside ``area`` (x_min, y_min, x_max, y_max) [m], origin at the area's corner
    plus ``offset`` (dx, dy) [m]."""

    kind: str = "hex"
    spacing: float = 0.25
    radius: float = 0.02
    area: tuple = (-2.0, -2.0, 2.0, 2.0)
    offset: tuple = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in LATTICE_KINDS:
            raise ParameterError("obstacles.lattices.kind", self.kind, f"one of {', '.join(LATTICE_KINDS)}")
        object.__setattr__(self, "spacing", check_positive("obstacles.lattices.spacing", self.spacing))
        object.__setattr__(self, "radius", check_positive("obstacles.lattices.radius", self.radius))
        if not 2 * self.radius < self.spacing:
            raise ParameterError("obstacles.lattices.radius", self.radius,
                                 f"a radius below half the spacing ({self.spacing:g} m): pegs must not touch")
        object.__setattr__(self, "area", _area("obstacles.lattices.area", self.area))
        object.__setattr__(self, "offset", _finite_tuple("obstacles.lattices.offset", self.offset, 2))

    def count_bound(self) -> int:
        """An upper bound on the number of pegs, without placing them (for the limit check)."""
        x0, y0, x1, y1 = self.area
        dy = self.spacing * (math.sqrt(3) / 2 if self.kind == "hex" else 1.0)
        return (int((x1 - x0) / self.spacing) + 2) * (int((y1 - y0) / dy) + 2)

    def centres(self) -> np.ndarray:
        """(n, 2) centres, row by row from y_min, each row from x_min."""
        x0, y0, x1, y1 = self.area
        s = self.spacing
        dy = s * (math.sqrt(3) / 2 if self.kind == "hex" else 1.0)
        ox, oy = self.offset
        j0, j1 = math.ceil((y0 - (y0 + oy)) / dy - 1e-12), math.floor((y1 - (y0 + oy)) / dy + 1e-12)
        out = []
        for j in range(j0, j1 + 1):
            y = y0 + oy + j * dy
            shift = 0.5 * s if (self.kind == "hex" and j % 2) else 0.0
            bx = x0 + ox + shift
            i0, i1 = math.ceil((x0 - bx) / s - 1e-12), math.floor((x1 - bx) / s + 1e-12)
            out.extend((bx + i * s, y) for i in range(i0, i1 + 1))
        return np.array(out, float).reshape(-1, 2)


@dataclass(frozen=True)
class RandomField:
    """round(``density`` * area) pegs of radius ``radius`` [m], centres uniform in ``area`` (x_min, y_min,
    x_max, y_max) [m] from ``numpy.random.default_rng(seed)``, surfaces at least ``min_gap`` [m] apart.
    ``density`` in pegs per square metre."""

    density: float = 10.0
    radius: float = 0.02
    seed: int = 0
    min_gap: float = 0.05
    area: tuple = (-2.0, -2.0, 2.0, 2.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "density", check_nonnegative("obstacles.random.density", self.density))
        object.__setattr__(self, "radius", check_positive("obstacles.random.radius", self.radius))
        object.__setattr__(self, "seed", check_int("obstacles.random.seed", self.seed, 0))
        object.__setattr__(self, "min_gap", check_nonnegative("obstacles.random.min_gap", self.min_gap))
        object.__setattr__(self, "area", _area("obstacles.random.area", self.area))

    def count(self) -> int:
        x0, y0, x1, y1 = self.area
        return int(round(self.density * (x1 - x0) * (y1 - y0)))

    def centres(self) -> np.ndarray:
        """(n, 2) centres in the order they were drawn; ParameterError if the gap leaves no room."""
        n = self.count()
        x0, y0, x1, y1 = self.area
        d = 2 * self.radius + self.min_gap        # least distance between centres
        rng = np.random.default_rng(self.seed)
        cell = d / math.sqrt(2)                   # at most one centre per cell
        grid: dict[tuple[int, int], int] = {}
        out = np.empty((n, 2))
        placed, tries, budget = 0, 0, 100 * n + 1000
        reach = 2                                 # cells within d of a cell of side d / sqrt(2)
        while placed < n:
            if tries >= budget:
                raise ParameterError("obstacles.random.density", self.density,
                                     f"a density whose pegs fit with the gap: placed {placed} of {n} pegs "
                                     f"{self.min_gap:g} m apart in {budget} draws (seed {self.seed})")
            tries += 1
            p = rng.uniform((x0, y0), (x1, y1))
            ci, cj = int((p[0] - x0) // cell), int((p[1] - y0) // cell)
            ok = True
            for a in range(ci - reach, ci + reach + 1):
                for b in range(cj - reach, cj + reach + 1):
                    k = grid.get((a, b))
                    if k is not None and (out[k, 0] - p[0]) ** 2 + (out[k, 1] - p[1]) ** 2 < d * d:
                        ok = False
                        break
                if not ok:
                    break
            if ok:
                grid[(ci, cj)] = placed
                out[placed] = p
                placed += 1
        return out


def _items(name: str, value, cls, rows: bool):
    """A tuple of ``cls`` from instances, mappings, or (for ``rows``) rows of numbers ([x, y, r])."""
    if value is None:
        return ()
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
        raise ParameterError(f"obstacles.{name}", value, f"a list of {cls.__name__.lower()}s")
    out = []
    for item in value:
        if isinstance(item, cls):
            out.append(item)
        elif isinstance(item, dict):
            known = {f.name for f in fields(cls)}
            unknown = sorted(set(item) - known)
            if unknown:
                raise ParameterError(f"obstacles.{name}.{unknown[0]}", item[unknown[0]],
                                     f"a field of {cls.__name__}: {', '.join(f.name for f in fields(cls))}")
            try:
                out.append(cls(**item))
            except TypeError as exc:
                raise ParameterError(f"obstacles.{name}", item, f"{cls.__name__} fields ({exc})") from None
        elif rows and not isinstance(item, (str, bytes)) and hasattr(item, "__len__"):
            if len(item) != len(fields(cls)):
                raise ParameterError(f"obstacles.{name}", list(item),
                                     f"rows of {len(fields(cls))} numbers [{', '.join(f.name for f in fields(cls))}]")
            out.append(cls(*item))
        else:
            raise ParameterError(f"obstacles.{name}", item, f"a {cls.__name__} (a table"
                                 + (" or a row of numbers)" if rows else ")"))
    return tuple(out)


@dataclass(frozen=True)
class Obstacles:
    """The obstacles of a run (see the module docstring); ``Obstacles()``: none.

    Attributes:
        pegs: explicit pegs (``Peg``, or rows [x, y, radius]).
        lattices: lattice fields (``Lattice``).
        random: random fields (``RandomField``).
        walls: walls (``Wall``, or rows [x0, y0, x1, y1, thickness]).
        channels: channels (``Channel``, or rows [x0, y0, x1, y1, width, thickness]).
        contact: the contact parameters (``Contact``).
        self_collision: links also collide with (non-adjacent) links.
        peg_height: half-height of the pegs' vertical capsules [m] (their cross-section in the plane is
            the disc whatever this is; only the drawing shows it).
        sleep: let MuJoCo skip the static obstacles' poses (its sleeping, with the snake set never to
            sleep; ``snake_mj.model``): the same trajectory, bit for bit, at less cost. False: off.
    """

    pegs: tuple = ()
    lattices: tuple = ()
    random: tuple = ()
    walls: tuple = ()
    channels: tuple = ()
    contact: Contact = field(default_factory=Contact)
    self_collision: bool = False
    peg_height: float = 0.05
    sleep: bool = True

    def __post_init__(self) -> None:
        from snake_mj.limits import OBSTACLES_MAX

        object.__setattr__(self, "pegs", _items("pegs", self.pegs, Peg, rows=True))
        object.__setattr__(self, "lattices", _items("lattices", self.lattices, Lattice, rows=False))
        object.__setattr__(self, "random", _items("random", self.random, RandomField, rows=False))
        object.__setattr__(self, "walls", _items("walls", self.walls, Wall, rows=True))
        object.__setattr__(self, "channels", _items("channels", self.channels, Channel, rows=True))
        contact = self.contact
        if isinstance(contact, dict):
            try:
                contact = Contact(**contact)
            except TypeError as exc:
                raise ParameterError("obstacles.contact", self.contact,
                                     f"a table of mu, condim, solref, solimp, margin ({exc})") from None
        if not isinstance(contact, Contact):
            raise ParameterError("obstacles.contact", contact, "a Contact (a table of mu, condim, solref, "
                                 "solimp, margin)")
        object.__setattr__(self, "contact", contact)
        if not isinstance(self.self_collision, (bool, np.bool_)):
            raise ParameterError("obstacles.self_collision", self.self_collision, "true or false")
        object.__setattr__(self, "self_collision", bool(self.self_collision))
        if not isinstance(self.sleep, (bool, np.bool_)):
            raise ParameterError("obstacles.sleep", self.sleep, "true or false")
        object.__setattr__(self, "sleep", bool(self.sleep))
        object.__setattr__(self, "peg_height", check_positive("obstacles.peg_height", self.peg_height))
        bound = (len(self.pegs) + sum(f.count_bound() for f in self.lattices) + sum(f.count() for f in self.random)
                 + len(self.walls) + 2 * len(self.channels))
        if bound > OBSTACLES_MAX:
            raise ParameterError("obstacles", f"{bound} obstacles", f"at most {OBSTACLES_MAX} obstacles "
                                 "(snake_mj.limits.OBSTACLES_MAX)")
        # the layout, computed once (a random field is placed here, so a bad one fails here)
        discs = [np.array([[p.x, p.y, p.radius] for p in self.pegs]).reshape(-1, 3)]
        for f in self.lattices + self.random:
            c = f.centres()
            discs.append(np.column_stack([c, np.full(len(c), f.radius)]))
        walls = self.walls + tuple(w for c in self.channels for w in c.walls())
        segs = np.array([[w.x0, w.y0, w.x1, w.y1, 0.5 * w.thickness] for w in walls]).reshape(-1, 5)
        pegs = np.concatenate(discs)
        layout = np.concatenate([np.column_stack([pegs[:, :2], pegs[:, :2], pegs[:, 2:]]), segs])
        layout.setflags(write=False)
        object.__setattr__(self, "_layout", layout)
        object.__setattr__(self, "_n_pegs", len(pegs))

    def __bool__(self) -> bool:
        return len(self) > 0

    def __len__(self) -> int:
        return len(self._layout)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Obstacles):
            return NotImplemented
        return all(getattr(self, f.name) == getattr(other, f.name) for f in fields(self))

    def __hash__(self) -> int:
        return hash(tuple(getattr(self, f.name) for f in fields(self)))

    @property
    def capsules(self) -> np.ndarray:
        """(n, 5) rows [x0, y0, x1, y1, r] of every obstacle in id order (a peg: x0 = x1, y0 = y1, its
        radius): in the plane, the points within r of the segment. Read-only."""
        return self._layout

    @property
    def n_pegs(self) -> int:
        """The first ``n_pegs`` obstacles are pegs, the rest walls."""
        return self._n_pegs

    def to_dict(self) -> dict:
        """Plain values (TOML-friendly); ``Obstacles.from_dict`` reads it back."""
        out = {}
        for name, cls in (("pegs", Peg), ("walls", Wall), ("channels", Channel)):
            if getattr(self, name):
                out[name] = [[getattr(item, f.name) for f in fields(cls)] for item in getattr(self, name)]
        for name in ("lattices", "random"):
            if getattr(self, name):
                out[name] = [{f.name: (list(v) if isinstance(v := getattr(item, f.name), tuple) else v)
                              for f in fields(item)} for item in getattr(self, name)]
        default = Contact()
        contact = {f.name: (list(v) if isinstance(v := getattr(self.contact, f.name), tuple) else v)
                   for f in fields(Contact) if getattr(self.contact, f.name) != getattr(default, f.name)}
        if contact:
            out["contact"] = contact
        if self.self_collision:
            out["self_collision"] = True
        if self.peg_height != Obstacles.peg_height:
            out["peg_height"] = self.peg_height
        if not self.sleep:
            out["sleep"] = False
        return out

    @classmethod
    def from_dict(cls, values) -> Obstacles:
        """From a mapping of the attributes (a TOML ``[obstacles]`` table): ``pegs = [[x, y, r], ...]``,
        ``walls = [[x0, y0, x1, y1, thickness], ...]``, ``channels = [[x0, y0, x1, y1, width,
        thickness], ...]``, ``[[obstacles.lattices]]`` / ``[[obstacles.random]]`` tables (a single table is
        taken as a list of one), ``[obstacles.contact]`` with mu, condim, solref, solimp, margin."""
        if isinstance(values, Obstacles):
            return values
        if not isinstance(values, dict):
            raise ParameterError("obstacles", values, "a table of pegs, lattices, random, walls, channels, "
                                 "contact, self_collision, peg_height, sleep")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ParameterError(f"obstacles.{unknown[0]}", values[unknown[0]],
                                 "a key of [obstacles]: " + ", ".join(sorted(known)))
        values = dict(values)
        for name in ("lattices", "random"):
            if isinstance(values.get(name), dict):
                values[name] = [values[name]]
        return cls(**values)


# -- plane geometry, for the start check (pure numpy; MuJoCo collides the real geoms) --------------------
def segment_distance(a0, a1, b0, b1) -> np.ndarray:
    """Least distance between the plane segments a0-a1 and b0-b1 (arrays (..., 2), broadcast); a
    segment may be a point (a0 = a1)."""
    a0, a1, b0, b1 = (np.asarray(v, float) for v in (a0, a1, b0, b1))

    def point_segment(p, s0, s1):
        d = s1 - s0
        dd = np.sum(d * d, axis=-1)
        t = np.where(dd > 0, np.sum((p - s0) * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0)
        t = np.clip(t, 0.0, 1.0)
        return np.linalg.norm(p - (s0 + t[..., None] * d), axis=-1)

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    da, db = a1 - a0, b1 - b0
    # proper crossings have distance 0
    c1, c2 = cross(da, b0 - a0), cross(da, b1 - a0)
    c3, c4 = cross(db, a0 - b0), cross(db, a1 - b0)
    crossing = (c1 * c2 < 0) & (c3 * c4 < 0)
    ends = np.minimum(np.minimum(point_segment(a0, b0, b1), point_segment(a1, b0, b1)),
                      np.minimum(point_segment(b0, a0, a1), point_segment(b1, a0, a1)))
    return np.where(crossing, 0.0, ends)


def link_segments(params: SnakeParams, state) -> tuple[np.ndarray, np.ndarray]:
    """(rear ends, front ends) of links 1..N, each (N, 2), for the state (eqs. 3-7)."""
    from snake_mj.state import link_angles, link_positions

    theta = link_angles(state.heading, state.joint_angles)
    centres = link_positions(state.cm, theta, params.link_half_length)
    e = params.link_half_length * np.column_stack([np.cos(theta), np.sin(theta)])
    return centres - e, centres + e


def capsules_overlap(params: SnakeParams, state, obstacles: Obstacles) -> list[tuple[int, int, float]]:
    """(link i, obstacle id, depth [m]) of every link that overlaps an obstacle at ``state``."""
    if not obstacles:
        return []
    rear, front = link_segments(params, state)
    caps = obstacles.capsules
    # only the obstacles whose bounding box comes near the body's (the rest cannot touch it)
    ends = np.concatenate([rear, front])
    reach = params.link_radius + caps[:, 4]
    lo, hi = ends.min(axis=0), ends.max(axis=0)
    near = np.flatnonzero((np.minimum(caps[:, 0], caps[:, 2]) - reach <= hi[0])
                          & (np.maximum(caps[:, 0], caps[:, 2]) + reach >= lo[0])
                          & (np.minimum(caps[:, 1], caps[:, 3]) - reach <= hi[1])
                          & (np.maximum(caps[:, 1], caps[:, 3]) + reach >= lo[1]))
    c = caps[near]
    dist = segment_distance(rear[:, None, :], front[:, None, :], c[None, :, 0:2], c[None, :, 2:4])
    depth = params.link_radius + c[None, :, 4] - dist
    links, ids = np.nonzero(depth > 0.0)
    return [(int(i) + 1, int(near[k]) + 1, float(depth[i, k])) for i, k in zip(links, ids)]


def check_start(params: SnakeParams, state, obstacles: Obstacles, name: str = "obstacles") -> None:
    """ParameterError naming the first overlaps when the snake's body at ``state`` overlaps an obstacle."""
    hits = capsules_overlap(params, state, obstacles)
    if hits:
        listed = "; ".join(f"link {i} overlaps obstacle {k} by {1e3 * depth:.3g} mm" for i, k, depth in hits[:3])
        raise ParameterError(name, f"{len(hits)} overlap(s) with the initial body ({listed})",
                             "a layout clear of the snake's initial body (move the start or the obstacles)")
