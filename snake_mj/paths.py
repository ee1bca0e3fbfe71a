"""The desired paths; they live in ``controllers.paths`` (pure geometry, parts of kind "path").

Kept so that ``from snake_mj.paths import Slope`` goes on working; see ``controllers.paths``.
"""

from snake_mj.controllers.paths import PATHS, Circle, Path, Sine, Slope, Straight, make_path  # noqa: F401
from snake_mj.controllers.waypoints import Waypoints  # noqa: F401

__all__ = ["Path", "Slope", "Straight", "Circle", "Sine", "Waypoints", "PATHS", "make_path"]
