"""The small interface a mission needs of a fleet of real autopilot processes.

Two implementations: :class:`simhost.sitl.fleet.SitlFleet` (ArduCopter SITL, ``--vehicles
sitl``) and :class:`simhost.px4sitl.fleet.Px4Fleet` (PX4 SITL/SIH, ``--vehicles px4-sitl``).
The mission reaches a backend's own start and preparation through :func:`mission_hooks` (a
module with ``start_fleet(mission)`` and ``prepare_fleet(mission)``).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class VehicleBackend(Protocol):
    name: str  # "sitl", "px4-sitl"
    personality: Any  # simhost.vehicle personality of the autopilot (its modes)
    vehicles: list[Any]  # conductor and sensor vehicles (truth, estimate, settling)

    def start(self) -> None: ...

    def prepare(self, altitude_m: float, *, events: Any = None) -> None:
        """Every vehicle ready, armed, at the altitude (and in its offboard mode)."""

    def truth_xy(self) -> np.ndarray: ...

    def gcs_links(self) -> dict[int, Any]:
        """The ground station's links (the conductor adopts them; faults use them)."""

    def companion_url(self, k: int) -> str: ...

    def records(self) -> dict[str, dict[str, Any]]:
        """Per vehicle, for the report's ``sitl`` entry."""

    @property
    def pids(self) -> list[int]: ...

    def close(self) -> None: ...

    def __len__(self) -> int: ...

    def __iter__(self) -> Iterator[Any]: ...


def mission_hooks(real: Any) -> Any:
    """The module with ``start_fleet`` / ``prepare_fleet`` of a mission's real-autopilot config
    (``cfg.fleet.sitl``): its own ``mission_hooks()``, else ArduCopter's."""
    hooks = getattr(real, "mission_hooks", None)
    if hooks is not None:
        return hooks()
    from simhost.sitl import mission

    return mission
