"""Autopilot personalities of the companion (pure): :class:`Autopilot` (base) and one subclass
per autopilot; ``AUTOPILOTS`` names them for ``emcon-companion --autopilot``.

The simulated vehicles have the matching personalities in :mod:`simhost.vehicle` (same names).
"""

from __future__ import annotations

from companion.autopilot.ardupilot import ArduPilot
from companion.autopilot.base import NED, Autopilot

AUTOPILOTS: dict[str, type[Autopilot]] = {
    ArduPilot.name: ArduPilot,
}
DEFAULT_AUTOPILOT = ArduPilot.name


def get_autopilot(name: str = DEFAULT_AUTOPILOT) -> Autopilot:
    """A new autopilot object by registry name; ValueError naming the known ones."""
    try:
        cls = AUTOPILOTS[name]
    except KeyError:
        raise ValueError(f"unknown autopilot {name!r}; known: {sorted(AUTOPILOTS)}") from None
    return cls()


__all__ = ["AUTOPILOTS", "DEFAULT_AUTOPILOT", "NED", "ArduPilot", "Autopilot", "get_autopilot"]
