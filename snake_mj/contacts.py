"""Contacts of the links with the obstacles, as signals (``snake_mj.signals.CONTACT_SIGNALS``).

After each control period's physics steps the loop (``snake_mj.sim``) reads MuJoCo's contacts
(``data.contact``, ``mj_contactForce``) into the contact columns of the next row of the sample table and
into the controller's observation (``Observation.contacts``). They are those of the **last completed
step**: MuJoCo leaves in ``data`` the contacts and forces of the step's last forward pass (with RK4 its
fourth stage), so at control instant t_k a controller sees the contacts of the step that ended at t_k,
at most one physics step (and one integrator stage) old; at t = 0 it sees none. (With the controller in
C, which does not read them, the loop reads them only before the rows it keeps; a row kept because the
controller faulted holds the contacts read last.) Without obstacles every
contact column is zero and nothing is read.

Per link i (1 = tail): ``contact_normal`` the sum of its contacts' normal forces (>= 0, the force along
the contact normal, pushing the link out of the obstacle), ``contact_tangential`` the sum of the
magnitudes of their friction forces (0 on frictionless obstacles), ``contact_force_x``/``_y`` the total
contact force on the link in world axes, and for its strongest contact (largest normal force) its point
(``contact_point_x``/``_y``) and the obstacle's id (``contact_obstacle``, 1-based, the numbering of
``snake_mj.obstacles``; 0: no contact). ``contact_count`` counts the contacts MuJoCo reports (those
within the obstacles' margin; with margin 0 the touching ones). A link-link contact (``self_collision``)
adds its forces to both links and names no obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from snake_mj import signals

__all__ = ["ContactReader", "Contacts", "contact_block"]


def contact_block(n_links: int) -> tuple[int, int]:
    """(start, stop) of the contact columns in a row of ``SIGNALS`` (they are its last columns)."""
    off = signals.SIGNALS.offsets(n_links)
    lo, hi = off[signals.CONTACT_SIGNALS[0]][0], off[signals.CONTACT_SIGNALS[-1]][1]
    assert hi == signals.SIGNALS.size(n_links) and hi - lo == 1 + 7 * n_links
    return lo, hi


@dataclass(frozen=True, eq=False)
class Contacts:
    """The contacts a controller sees at one control instant (those of the last completed step).

    Attributes:
        count: contacts MuJoCo reports.
        normal: (N,) sum of normal forces per link [N].
        tangential: (N,) sum of friction force magnitudes per link [N].
        force: (N, 2) total contact force per link, world axes [N].
        point: (N, 2) the strongest contact's point per link [m] (0 where none).
        obstacle: (N,) the strongest contact's obstacle id per link (0: none).
    """

    count: int
    normal: np.ndarray
    tangential: np.ndarray
    force: np.ndarray
    point: np.ndarray
    obstacle: np.ndarray

    @classmethod
    def from_block(cls, block: np.ndarray, n_links: int) -> Contacts:
        """From the contact columns of one row (a copy, read-only arrays)."""
        n = n_links
        b = np.array(block, float)
        parts = [b[1 + k * n:1 + (k + 1) * n] for k in range(7)]
        force = np.column_stack(parts[2:4])
        point = np.column_stack(parts[4:6])
        obstacle = parts[6].astype(int)
        for a in (parts[0], parts[1], force, point, obstacle):
            a.setflags(write=False)
        return cls(count=int(b[0]), normal=parts[0], tangential=parts[1], force=force, point=point,
                   obstacle=obstacle)


class ContactReader:
    """Reads MuJoCo's contacts of a snake model with obstacles into the contact columns (see the module
    docstring)."""

    def __init__(self, model: mujoco.MjModel, idx):
        self.model = model
        self.n_links = n = idx.n_links
        link_of_body = {int(b): i for i, b in enumerate(idx.bodies)}
        self._link = np.full(model.ngeom, -1, dtype=int)
        self._obstacle = np.zeros(model.ngeom, dtype=int)
        for g in range(model.ngeom):
            name = model.geom(g).name
            body = int(model.geom_bodyid[g])
            if body in link_of_body:
                self._link[g] = link_of_body[body]
            elif name.startswith("obstacle_"):
                self._obstacle[g] = int(name[len("obstacle_"):])
        self._f = np.zeros(6)
        self._best = np.zeros(n)
        self._rows = {name: (1 + k * n) for k, name in enumerate(signals.CONTACT_SIGNALS[1:])}
        self._dirty = True   # out may hold contacts (cleared at the next call without any)

    def read(self, data: mujoco.MjData, out: np.ndarray) -> None:
        """Write the contact columns of ``data``'s current contacts into ``out`` (1 + 7 N doubles; a
        row this reader wrote last, or zeros)."""
        ncon = data.ncon
        if not ncon:
            if self._dirty:
                out[:] = 0.0
                self._dirty = False
            return
        out[:] = 0.0
        self._dirty = True
        m, n, f, best = self.model, self.n_links, self._f, self._best
        r = self._rows
        normal, tang, fx, fy = r["contact_normal"], r["contact_tangential"], r["contact_force_x"], r["contact_force_y"]
        px, py, ob = r["contact_point_x"], r["contact_point_y"], r["contact_obstacle"]
        best[:] = -1.0
        out[0] = ncon
        for i in range(ncon):
            c = data.contact[i]
            mujoco.mj_contactForce(m, data, i, f)
            fr = c.frame
            # the force on geom2 in world axes (the contact frame's rows: normal, then the two tangents)
            wx = fr[0] * f[0] + fr[3] * f[1] + fr[6] * f[2]
            wy = fr[1] * f[0] + fr[4] * f[1] + fr[7] * f[2]
            ft = float(np.hypot(f[1], f[2]))
            g1, g2 = int(c.geom1), int(c.geom2)
            for g, other, sign in ((g2, g1, 1.0), (g1, g2, -1.0)):
                li = self._link[g]
                if li < 0:
                    continue
                out[normal + li] += f[0]
                out[tang + li] += ft
                out[fx + li] += sign * wx
                out[fy + li] += sign * wy
                if f[0] > best[li]:
                    best[li] = f[0]
                    out[px + li], out[py + li] = c.pos[0], c.pos[1]
                    out[ob + li] = self._obstacle[other]
