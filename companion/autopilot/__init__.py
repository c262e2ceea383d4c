"""Autopilot personalities of the companion (pure): :class:`Autopilot` (base) and one subclass
per autopilot; ``AUTOPILOTS`` names them for ``emcon-companion --autopilot`` (``auto``, the
default, picks one by the vehicle's HEARTBEAT.autopilot, :func:`autopilot_for_heartbeat`).
:class:`~companion.autopilot.altitude.AltitudeRule` decides the altitude to hold and
:class:`~companion.autopilot.streams.StreamWatch` when to ask for the position stream again.

The simulated vehicles have the matching personalities in :mod:`simhost.vehicle` (same names).
"""

from __future__ import annotations

from companion.autopilot.altitude import AltitudeRule
from companion.autopilot.ardupilot import ArduPilot
from companion.autopilot.base import NED, Autopilot
from companion.autopilot.px4 import PX4
from companion.autopilot.streams import StreamWatch

AUTOPILOTS: dict[str, type[Autopilot]] = {
    ArduPilot.name: ArduPilot,
    PX4.name: PX4,
}
AUTO = "auto"  # --autopilot auto: from the vehicle's HEARTBEAT.autopilot
DEFAULT_AUTOPILOT = AUTO


def get_autopilot(name: str = ArduPilot.name) -> Autopilot:
    """A new autopilot object by registry name; ValueError naming the known ones."""
    try:
        cls = AUTOPILOTS[name]
    except KeyError:
        raise ValueError(f"unknown autopilot {name!r}; known: {sorted(AUTOPILOTS)}") from None
    return cls()


def autopilot_for_heartbeat(mav_autopilot: int) -> Autopilot | None:
    """The autopilot whose vehicles send HEARTBEAT.autopilot ``mav_autopilot`` (3 ArduPilot,
    12 PX4), or None for another."""
    for cls in AUTOPILOTS.values():
        if cls.mav_autopilot == mav_autopilot:
            return cls()
    return None


__all__ = [
    "AUTO",
    "AUTOPILOTS",
    "DEFAULT_AUTOPILOT",
    "NED",
    "PX4",
    "AltitudeRule",
    "ArduPilot",
    "Autopilot",
    "StreamWatch",
    "autopilot_for_heartbeat",
    "get_autopilot",
]
