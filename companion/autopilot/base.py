"""The companion's view of one autopilot: its modes, when targets may be sent, which altitude
to hold, and whether setpoints must stream before the offboard mode (pure; no I/O, no clock).

An :class:`Autopilot` is stateless; :class:`companion.fc.FlightController` and the daemon ask it
every decision that differs between autopilots. Adding one = a subclass in its own module of
this package plus one line in ``AUTOPILOTS`` (:mod:`companion.autopilot`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import ClassVar

NED = tuple[float, float, float]


class Autopilot(ABC):
    """One autopilot as the companion sees it; subclasses set the class attributes."""

    #: registry key (``emcon-companion --autopilot NAME``)
    name: ClassVar[str]
    #: HEARTBEAT.autopilot of this autopilot's vehicles (MAV_AUTOPILOT)
    mav_autopilot: ClassVar[int]
    #: the mode in which the vehicle follows the companion's targets (named in the reasons)
    offboard_mode: ClassVar[str]
    #: decoded mode names (``VehicleState.mode``) in which targets may be sent
    target_modes: ClassVar[frozenset[str]]
    #: modes in which the vehicle returns or lands on its own (RTL, LAND, failsafes): the
    #: companion stops and reports ``failsafe`` while the vehicle is in one
    stop_modes: ClassVar[frozenset[str]] = frozenset()
    #: the rate the current target is re-sent at, unless configured (``--stream-rate-hz``)
    stream_rate_hz: ClassVar[float] = 4.0
    #: mode name -> custom_mode
    modes: ClassVar[Mapping[str, int]]
    #: False: stream targets only once ready (ArduCopter holds its position by itself).
    #: True: stream a setpoint at the vehicle's position before the switch to the offboard mode
    #: (PX4 refuses OFFBOARD without a setpoint stream), see :meth:`pre_offboard_target`.
    streams_before_offboard: ClassVar[bool] = False
    #: True: the ground is HOME_POSITION.z, not the local origin (PX4: its origin is the EKF's,
    #: about 2 m below the ground), see :class:`~companion.autopilot.altitude.AltitudeRule`
    ground_from_home: ClassVar[bool] = False

    # ---- modes --------------------------------------------------------------------------------
    def mode_number(self, name: str) -> int:
        """custom_mode of mode ``name`` (any case); ValueError naming the known modes."""
        try:
            return self.modes[name.upper()]
        except KeyError:
            raise ValueError(
                f"unknown {self.name} mode {name!r}; known: {sorted(self.modes)}"
            ) from None

    @abstractmethod
    def mode_name(self, base_mode: int, custom_mode: int) -> str:
        """The readable mode name of HEARTBEAT fields of this autopilot."""

    # ---- decisions ------------------------------------------------------------------------------
    def readiness(
        self, connected: bool, armed: bool, mode: str | None, has_position: bool
    ) -> tuple[str, str | None]:
        """``(state, why)``: "idle" when targets may be sent (armed in a target mode with a
        position), ``failsafe`` while the vehicle is in one of :attr:`stop_modes`, else
        ``waiting_vehicle`` / ``waiting_guided`` and the reason. (The altitude rule,
        :class:`companion.autopilot.altitude.AltitudeRule`, adds its own conditions.)"""
        want = self.offboard_mode
        if not connected:
            return "waiting_vehicle", "no heartbeat from the vehicle"
        if mode in self.stop_modes:
            return (
                "failsafe",
                f"vehicle in {mode} (returning or landing by itself): targets stopped until it "
                f"is armed in {want} again",
            )
        if mode not in self.target_modes:
            return "waiting_guided", f"vehicle in mode {mode}, targets are sent only in {want}"
        if not armed:
            return (
                "waiting_guided",
                f"vehicle disarmed, targets are sent only while armed in {want}",
            )
        if not has_position:
            return "waiting_vehicle", "no LOCAL_POSITION_NED from the vehicle yet"
        return "idle", None

    def hold_down_m(self, altitude_m: float | None, ready_down_m: float) -> float:
        """The NED down (m) to hold: ``-altitude_m`` when the hold altitude is known (configured,
        announced or settled, :class:`~companion.autopilot.altitude.AltitudeRule`), else
        ``ready_down_m`` (the vehicle's own down)."""
        if altitude_m is not None:
            return -altitude_m
        return ready_down_m

    def pre_offboard_target(self, position_ned: NED | None, altitude_m: float | None) -> NED | None:
        """The setpoint to stream while waiting for the offboard mode, or None for none.

        With :attr:`streams_before_offboard` it is the vehicle's position at the hold altitude
        (``altitude_m``, :meth:`hold_down_m`); otherwise (ArduCopter) None.
        """
        if not self.streams_before_offboard or position_ned is None:
            return None
        n, e, d = (float(v) for v in position_ned)
        if not all(math.isfinite(v) for v in (n, e, d)):
            return None
        return (n, e, self.hold_down_m(altitude_m, d))


__all__ = ["NED", "Autopilot"]
