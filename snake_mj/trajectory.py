"""A run's samples: one table whose columns are the signals of ``snake_mj.signals.SIGNALS``.

``Trajectory`` is what ``snake_mj.simulate`` returns. Row k holds the state at the k-th kept control
instant t_k and what the controller computed from it (the torques are applied on [t_k, t_{k+1})); each
signal is an attribute (``traj.cm`` (T, 2), ``traj.heading`` (T,), ``traj.joint_angles`` (T, N-1), ...),
a read-only view of the table. Internal controller signals are NaN where the controller does not define
them. The attributes, their units and equations are listed by ``snake_mj.signals.SIGNALS`` (and in the
class docstring, generated from it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from snake_mj import signals
from snake_mj.state import link_positions

__all__ = ["SampleTable", "Trajectory"]


class SampleTable:
    """Rows of the signal table, grown in blocks as a run goes (no preallocation of the whole run).

    ``append()`` returns the next row to fill (a view); ``rows`` counts the filled ones; ``view(lo, hi)``
    is a contiguous copy of rows lo..hi-1; ``array()`` all of them.
    """

    BLOCK = 4096

    def __init__(self, n_links: int):
        self.n_links = n_links
        self.width = signals.SIGNALS.size(n_links)
        self.offsets = signals.SIGNALS.offsets(n_links)
        self._blocks: list[np.ndarray] = []
        self.rows = 0

    def append(self) -> np.ndarray:
        """The next row (NaN-filled), counted as filled."""
        i = self.rows % self.BLOCK
        if i == 0:
            self._blocks.append(np.full((self.BLOCK, self.width), np.nan))
        self.rows += 1
        return self._blocks[-1][i]

    def drop_last(self) -> None:
        """Forget the last row (it is NaN-filled again)."""
        if self.rows:
            self.rows -= 1
            self._blocks[-1][self.rows % self.BLOCK] = np.nan

    def view(self, lo: int, hi: int) -> np.ndarray:
        """Rows lo..hi-1 as one (hi - lo, width) array (a view when they lie in one block)."""
        if hi <= lo:
            return np.empty((0, self.width))
        b0, b1 = lo // self.BLOCK, (hi - 1) // self.BLOCK
        if b0 == b1:
            return self._blocks[b0][lo % self.BLOCK:lo % self.BLOCK + hi - lo]
        return np.concatenate([self._blocks[b][max(lo - b * self.BLOCK, 0):min(hi - b * self.BLOCK, self.BLOCK)]
                               for b in range(b0, b1 + 1)])

    def array(self) -> np.ndarray:
        return self.view(0, self.rows).copy()

    def column(self, name: str, table: np.ndarray) -> np.ndarray:
        lo, hi = self.offsets[name]
        return table[:, lo] if signals.SIGNALS[name].width == "1" else table[:, lo:hi]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples of one run; see the module docstring.

    Attributes:
        table: (T, W) the samples, columns in the order of ``snake_mj.signals.SIGNALS`` (read-only).
        n_links: N.
        status: "completed", "controller_fault", "diverged", "interrupted" or "failed" (a part
            raised; only on the ``trajectory`` of the exception ``simulate`` raises).
        message: why the run stopped early ("" when completed). details: numbers of a fault.
        wall_time: seconds spent in the loop.
        controller_backend: "native" (the controller ran in C), "mixed" (in C with some parts called
            back in Python) or "python".
    """

    table: np.ndarray
    n_links: int
    status: str = "completed"
    message: str = ""
    details: dict = field(default_factory=dict)
    wall_time: float = 0.0
    controller_backend: str = "python"

    def __post_init__(self) -> None:
        table = np.asarray(self.table, dtype=float)
        if table.ndim != 2 or table.shape[1] != signals.SIGNALS.size(self.n_links):
            raise ValueError(f"table: expected shape (T, {signals.SIGNALS.size(self.n_links)}) for "
                             f"N = {self.n_links}, got {table.shape}")
        table.setflags(write=False)
        object.__setattr__(self, "table", table)

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    def __len__(self) -> int:
        return self.table.shape[0]

    def signal(self, name: str) -> np.ndarray:
        """The column(s) of signal ``name`` (T,) or (T, width)."""
        lo, hi = signals.SIGNALS.offsets(self.n_links)[name]
        return self.table[:, lo] if signals.SIGNALS[name].width == "1" else self.table[:, lo:hi]

    def link_positions(self, half_length: float) -> np.ndarray:
        """Link CM positions (T, N, 2) (eqs. 3, 6)."""
        return link_positions(self.cm, self.link_angles, half_length)


def _accessor(name: str):
    def get(self):
        return self.signal(name)
    get.__name__ = name
    s = signals.SIGNALS[name]
    get.__doc__ = f"{s.doc} [{s.unit}]" + (f" ({s.eq})" if s.eq else "")
    return property(get)


for _s in signals.SIGNALS:
    setattr(Trajectory, _s.name, _accessor(_s.name))

Trajectory.__doc__ += "\n    Signals (attributes, one column or (T, width) each):\n" + "\n".join(
    f"        {s.name}: {s.doc} [{s.unit}]" + (f" ({s.eq})" if s.eq else "") + f", width {s.width}."
    for s in signals.SIGNALS)
