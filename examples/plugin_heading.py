"""A heading law of one's own, as a plugin: one class, registered, selectable from the command line.

    python -m snake_mj.run --plugin examples/plugin_heading.py --heading-law proportional --heading.k 0.8

(a file path, from any directory; an importable module name works the same way, e.g.
``--plugin examples.plugin_heading`` from the repository root, and ``plugins = ["examples/plugin_heading.py"]``
does it from a TOML scenario). The law has no C kernel,
so the stack runs in C and calls it back once per control period ("mixed controller" in the summary).
"""

from dataclasses import dataclass

from snake_mj.controllers import HeadingLaw, Offset, param, register


@register
@dataclass(frozen=True)
class Proportional(HeadingLaw):
    """phi0 = -sat(k theta~, phi0_max): the saturated PD without its derivative term, in Python."""

    name = "proportional"
    k: float = param(0.5, "rad/rad", "gain on the heading error", gt=0.0)
    phi0_max: float = param(0.7, "rad", "saturation of |phi0|", gt=0.0)

    def __call__(self, ctx, mem=None) -> Offset:
        demand = self.k * ctx.heading_error
        return Offset(-max(-self.phi0_max, min(self.phi0_max, demand)), phi0_demanded=-demand)
