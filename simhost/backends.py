"""The real-autopilot vehicle backends a mission can fly (``--vehicles`` name -> fleet class) and
the mission glue of each: the registry above both backends (:mod:`simhost.sitl` ArduCopter,
:mod:`simhost.px4sitl` PX4), so neither backend package imports the other. The interface they
implement is :class:`simhost.sitl.backend.VehicleBackend`."""

from __future__ import annotations

from typing import Any


def backends() -> dict[str, type]:
    """``--vehicles`` name -> backend class (a second real autopilot adds one line)."""
    from simhost.px4sitl.fleet import Px4Fleet
    from simhost.sitl.fleet import SitlFleet

    return {"sitl": SitlFleet, "px4-sitl": Px4Fleet}


def mission_hooks(real: Any) -> Any:
    """The module with ``start_fleet`` / ``prepare_fleet`` of a mission's real-autopilot config
    (``cfg.fleet.sitl``): its own ``mission_hooks()`` (PX4: :mod:`simhost.px4sitl.mission`),
    else ArduCopter's :mod:`simhost.sitl.mission`."""
    hooks = getattr(real, "mission_hooks", None)
    if hooks is not None:
        return hooks()
    from simhost.sitl import mission

    return mission
