"""Real ArduCopter SITL vehicles for a mission (``emcon-simhost mission --vehicles sitl``).

* :mod:`.backend`: :class:`VehicleBackend`, the small interface a mission needs of any fleet of
  real autopilot processes (ArduCopter SITL here; PX4 SITL would be a second implementation).
* :mod:`.process`: one ``arducopter`` process (binary, directory, ports, console, pid).
* :mod:`.geodesy`: latitude/longitude against the formation frame, ArduPilot's flat earth.
* :mod:`.vehicle`: :class:`SitlVehicle`, truth (SIMSTATE), estimate (LOCAL_POSITION_NED),
  settling, overshoot.
* :mod:`.fleet`: :class:`SitlFleet`, the processes, their preparation, links, records, close.

See docs/sitl.md.
"""

from __future__ import annotations

from simhost.sitl.fleet import SitlFleet, SitlNotReady
from simhost.sitl.process import ENV_BINARY, SitlBinaryError, default_defaults, resolve_binary

__all__ = [
    "ENV_BINARY",
    "SitlBinaryError",
    "SitlFleet",
    "SitlNotReady",
    "default_defaults",
    "resolve_binary",
]
