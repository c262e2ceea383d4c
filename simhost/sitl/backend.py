"""The interface between a mission and a fleet of real autopilot processes.

:class:`VehicleBackend` is everything :class:`simhost.mission.Mission`, the conductor, the bearing
sensor, the faults and the report use of a real-autopilot fleet; :class:`SitlFleet`
(``simhost/sitl/fleet.py``, ArduCopter SITL) is the first implementation. A second one (PX4 SITL
with SIH, ``shared/px4/``) implements the same methods and registers in :data:`BACKENDS`:

* ``start()``: the processes (one per drone, own directory and ports) and the ground station's
  links; returns without waiting for readiness. ``close()``: every process ended by its pid,
  idempotent, on every way out.
* ``prepare(altitude_m, events=)``: every vehicle at once, as a ground station does on that
  autopilot (ArduCopter: streams, EKF absolute position, GUIDED, arm, take off; PX4: streams,
  ``HEARTBEAT`` ready, take off, hover, then OFFBOARD once the companion streams). Raises an
  error naming the drone and its console tail when one is not ready in time.
* ``gcs_links()``: ``{k: MavlinkLink}``, the ground station's own links (the conductor adopts
  them: faults change modes and parameters through them). ``companion_url(k)``: drone k's own
  link for its companion (never the conductor's). ``spare_url(k)``: a free link for a user's GCS.
* ``vehicles[k]``: a :class:`BackendVehicle`: ``position_xy`` is the **simulator's truth** in the
  formation frame (ArduPilot SIMSTATE; PX4 SIH HIL_STATE_QUATERNION), ``altitude_m`` the
  autopilot's own, ``wait_for_target(target_ned, timeout_s)`` applied and settled (documented
  thresholds), ``origin_xy`` its local NED origin in the formation frame, ``counters``.
* ``personality``: the built-in :class:`~simhost.vehicle.personality.Personality` of the same
  autopilot (mode numbers for the faults: ``rtl_mode``, ``modes``). ``speedup``: simulated
  seconds per wall second. ``pids``, ``timings``, ``records()``: the report's per-vehicle
  record (start-to-ready, EKF-vs-truth, overshoot).
* ``set_param(k, name, value)``: a simulator or autopilot parameter (the SITL faults).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np


class BackendVehicle(Protocol):
    drone_id: int
    origin_xy: np.ndarray

    @property
    def position_xy(self) -> np.ndarray: ...

    @property
    def altitude_m(self) -> float: ...

    @property
    def counters(self) -> dict[str, int]: ...

    def wait_for_target(self, target_ned: tuple[float, float, float], timeout_s: float) -> bool: ...


class VehicleBackend(Protocol):
    name: str
    personality: Any
    speedup: float
    timings: dict[int, dict[str, float]]

    @property
    def vehicles(self) -> Sequence[BackendVehicle]: ...

    @property
    def pids(self) -> list[int]: ...

    def start(self) -> None: ...

    def prepare(self, altitude_m: float, *, events: Any = None) -> None: ...

    def gcs_links(self) -> Mapping[int, Any]: ...

    def companion_url(self, k: int) -> str: ...

    def spare_url(self, k: int) -> str: ...

    def set_param(self, k: int, name: str, value: float) -> None: ...

    def records(self) -> dict[str, dict[str, Any]]: ...

    def close(self) -> None: ...
