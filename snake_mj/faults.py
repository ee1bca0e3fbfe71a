"""Exceptions a controller raises to stop a run cleanly."""

from __future__ import annotations

__all__ = ["ControllerFault"]


class ControllerFault(RuntimeError):
    """A controller cannot produce a meaningful input; the simulation stops cleanly, keeping its data.

    ``details`` maps names to numbers for the diagnostic (for example t, sum_beta, phi0_demanded).
    """

    def __init__(self, message: str, **details: float):
        super().__init__(message)
        self.details = details
