"""A run's samples: one table whose columns are the signals of ``snake_mj.signals.SIGNALS``.

``Trajectory`` is what ``snake_mj.simulate`` returns. Row k holds the state at the k-th kept control
instant t_k and what the controller computed from it (the torques are applied on [t_k, t_{k+1})); each
signal is an attribute (``traj.cm`` (T, 2), ``traj.heading`` (T,), ``traj.joint_angles`` (T, N-1), ...),
a read-only view of the table. Internal controller signals are NaN where the controller does not define
them. The attributes, their units and equations are listed by ``snake_mj.signals.SIGNALS`` (and in the
class docstring, generated from it).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from snake_mj import signals
from snake_mj.state import link_positions

__all__ = ["SampleTable", "Trajectory"]


@functools.lru_cache(maxsize=64)
def _width(n_links: int) -> int:
    return signals.SIGNALS.size(n_links)


@functools.lru_cache(maxsize=64)
def _offsets(n_links: int) -> dict:
    return signals.SIGNALS.offsets(n_links)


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
        if table.ndim != 2 or table.shape[1] != _width(self.n_links):
            raise ValueError(f"table: expected shape (T, {_width(self.n_links)}) for "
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
        lo, hi = _offsets(self.n_links)[name]
        return self.table[:, lo] if signals.SIGNALS[name].width == "1" else self.table[:, lo:hi]

    def link_positions(self, half_length: float) -> np.ndarray:
        """Link CM positions (T, N, 2) (eqs. 3, 6)."""
        return link_positions(self.cm, self.link_angles, half_length)

    def columns(self) -> dict[str, np.ndarray]:
        """The samples as flat named columns (T,) each: a signal of one column by its name (``t``,
        ``heading``, ...), a planar vector as ``<name>_x``, ``<name>_y`` (``cm_x``), one per joint or link as
        ``<name>_<i>`` with i from 1 (``joint_angles_1`` is q_1)."""
        out = {}
        for s in signals.SIGNALS:
            values = self.signal(s.name)
            if values.ndim == 1:
                out[s.name] = values
            else:
                names = ("x", "y") if s.width == "2" else range(1, values.shape[1] + 1)
                for i, label in enumerate(names):
                    out[f"{s.name}_{label}"] = values[:, i]
        return out

    def to_arrow(self):
        """The samples as a ``pyarrow.Table``: one float64 column per signal, named as the attribute, a
        fixed-size list per sample for the signals of several columns (``cm``: 2, ``joint_angles``: N-1);
        each field's metadata holds its ``unit`` and ``doc``, the schema's the run's ``status``,
        ``message``, ``n_links`` and ``controller_backend``."""
        import pyarrow as pa

        arrays, fields = [], []
        for s in signals.SIGNALS:
            values = np.ascontiguousarray(self.signal(s.name), dtype=np.float64)
            meta = {"unit": s.unit, "doc": s.doc + (f" ({s.eq})" if s.eq else "")}
            if values.ndim == 1:
                array = pa.array(values, type=pa.float64())
            else:
                array = pa.FixedSizeListArray.from_arrays(pa.array(values.ravel(), type=pa.float64()),
                                                          values.shape[1])
            arrays.append(array)
            fields.append(pa.field(s.name, array.type, metadata=meta))
        schema = pa.schema(fields, metadata={"status": self.status, "message": self.message,
                                             "n_links": str(self.n_links),
                                             "controller_backend": self.controller_backend})
        return pa.Table.from_arrays(arrays, schema=schema)

    def to_pandas(self):
        """The samples as a ``pandas.DataFrame`` of the flat ``columns()`` (``cm_x``, ``joint_angles_1``,
        ...), indexed by nothing but the row; ``attrs`` holds the run's status, message, N and backend.
        pandas is not a dependency of snake-mj: ImportError naming it when it is not installed."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Trajectory.to_pandas() needs pandas, which snake-mj does not install: "
                              "pip install pandas (or use to_arrow())") from None
        frame = pd.DataFrame(self.columns())
        frame.attrs.update(status=self.status, message=self.message, n_links=self.n_links,
                           controller_backend=self.controller_backend)
        return frame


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
