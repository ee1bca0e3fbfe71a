"""The parts a researcher brings: Python only, no C kernel. They make the "mixed" rows of the bench.

* ``UserSaturatedPD``: the stock saturated PD heading law (``controllers.heading.SaturatedHeadingPD``)
  written from scratch as a plain ``HeadingLaw``, the way a user writes a first law. It computes the same
  numbers as the stock law, so its runs must equal the stock C runs (the bench checks that too).
* ``python_form(path)``: the same stock path as a subclass that declares no kernel, so the C stack calls
  its Python implementation back (``snake_mj.ccontrol``: a subclass is not given its parent's kernel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from snake_mj.controllers import HeadingLaw, Offset, param


@dataclass(frozen=True)
class UserSaturatedPD(HeadingLaw):
    """phi0 = -sat(k_p theta~ - k_d theta_bar', phi0_max), in Python (not registered: given as an object)."""

    name = "bench_user_pd"
    k_p: float = param(0.6, "rad/rad", "gain on the heading error", gt=0.0)
    k_d: float = param(0.0, "s", "gain on -theta_bar'", ge=0.0)
    phi0_max: float = param(math.pi / 4, "rad", "saturation of |phi0|", gt=0.0)

    def __call__(self, ctx, mem=None) -> Offset:
        demand = self.k_p * ctx.heading_error - self.k_d * ctx.heading_rate
        return Offset(-min(max(demand, -self.phi0_max), self.phi0_max), phi0_demanded=-demand)


_PYTHON_FORMS: dict[type, type] = {}


def python_form(path):
    """``path`` (a stock path) as an instance of a subclass without a C kernel, same parameters."""
    cls = type(path)
    sub = _PYTHON_FORMS.get(cls)
    if sub is None:
        sub = dataclass(frozen=True)(type(f"Python{cls.__name__}", (cls,), {
            "__doc__": f"{cls.__name__} without its C kernel: the C stack calls its Python form back.",
            "__module__": __name__}))
        _PYTHON_FORMS[cls] = sub
    return sub(**{k: tuple(v) if isinstance(v, list) else v for k, v in path.values().items()})
