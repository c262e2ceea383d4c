"""The simulated vehicles' autopilot personalities by name (the names ``emcon-companion
--autopilot`` uses for the companion's side)."""

from __future__ import annotations

from simhost.vehicle.ardupilot import ArduCopter
from simhost.vehicle.personality import Personality
from simhost.vehicle.px4 import PX4

PERSONALITIES: dict[str, type[Personality]] = {
    ArduCopter.name: ArduCopter,
    PX4.name: PX4,
}
DEFAULT_PERSONALITY = ArduCopter.name


def get_personality(name: str = DEFAULT_PERSONALITY) -> Personality:
    """A new personality object by registry name; ValueError naming the known ones."""
    try:
        cls = PERSONALITIES[name]
    except KeyError:
        raise ValueError(
            f"unknown autopilot personality {name!r}; known: {sorted(PERSONALITIES)}"
        ) from None
    return cls()


__all__ = ["DEFAULT_PERSONALITY", "PERSONALITIES", "get_personality"]
