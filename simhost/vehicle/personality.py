"""Autopilot personalities of the simulated vehicles: what makes a vehicle ArduCopter (or PX4).

A :class:`Personality` is stateless configuration plus pure rules, shared by every vehicle of a
fleet: the mode table, which mode follows position targets, the arming and takeoff rules, how
DO_SET_MODE and NAV_TAKEOFF parameters are read, the HEARTBEAT fields, the streamed messages
and their default rates, and the preparation sequence a ground station runs before a mission
(:meth:`Personality.prepare_steps`). :class:`~simhost.vehicle.kinematics.SimVehicle` applies the
rules under its lock; :class:`~simhost.vehicle.server.VehicleServer` asks it how to decode
commands and what to stream. Adding an autopilot = one subclass in its own module plus one line
in :mod:`simhost.vehicle.registry`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from protocol import mavlink as mav
from simhost.vehicle.messages import CAPABILITIES

if TYPE_CHECKING:
    from protocol.mavlink import MavlinkLink


@dataclass(frozen=True)
class PrepareStep:
    """One step of a ground station's preparation of a vehicle.

    ``run(link)`` performs it on the GCS :class:`~protocol.mavlink.MavlinkLink` and returns the
    COMMAND_ACK result (0 = accepted; TimeoutError without an ack); ``what`` names it in the
    error when the vehicle refuses (``vehicle FY03 refused arm: COMMAND_ACK 4``).
    """

    what: str
    run: Callable[[MavlinkLink], int]


class Personality(ABC):
    """How one autopilot behaves towards MAVLink clients. Subclasses set the class attributes
    and the abstract rules; the defaults are MAVLink ``common`` behaviour."""

    #: registry key (``emcon-companion --autopilot`` uses the same names)
    name: ClassVar[str]
    #: HEARTBEAT.type and HEARTBEAT.autopilot
    mav_type: ClassVar[int]
    mav_autopilot: ClassVar[int]
    #: mode name -> custom_mode
    modes: ClassVar[Mapping[str, int]]
    #: the mode a vehicle boots in
    initial_mode: ClassVar[str]
    #: message id -> default rate (Hz; 0: only on request). Every id here can be set by
    #: SET_MESSAGE_INTERVAL; REQUEST_MESSAGE may also ask for AUTOPILOT_VERSION.
    stream_rates_hz: ClassVar[Mapping[int, float]]
    #: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM id -> message ids); empty: ignored
    data_stream_groups: ClassVar[Mapping[int, tuple[int, ...]]] = {}
    #: AUTOPILOT_VERSION fields
    capabilities: ClassVar[int] = CAPABILITIES
    flight_sw_version: ClassVar[int] = 0

    @property
    def initial_custom_mode(self) -> int:
        return self.modes[self.initial_mode]

    # ---- modes and HEARTBEAT ------------------------------------------------------------------
    @abstractmethod
    def mode_name(self, custom_mode: int) -> str:
        """The readable name of ``custom_mode``."""

    @abstractmethod
    def follows_targets(self, custom_mode: int) -> bool:
        """Whether SET_POSITION_TARGET_LOCAL_NED steers the vehicle in this mode (switching to
        a mode that does not makes a moving vehicle hold where it is)."""

    def accepts_target(self, custom_mode: int, armed: bool) -> bool:
        """Whether a position target received now is applied (else silently ignored)."""
        return armed and self.follows_targets(custom_mode)

    @abstractmethod
    def base_mode(self, custom_mode: int, armed: bool) -> int:
        """HEARTBEAT.base_mode for this state."""

    def system_status(self, flying: bool) -> int:
        """HEARTBEAT.system_status: ACTIVE flying, STANDBY on the ground."""
        return mav.MAV_STATE_ACTIVE if flying else mav.MAV_STATE_STANDBY

    # ---- rules (a MAV_RESULT each) --------------------------------------------------------------
    def check_mode(self, custom_mode: int) -> int:
        """May the vehicle switch to ``custom_mode``? (unknown numbers FAILED)"""
        known = custom_mode in self.modes.values()
        return mav.MAV_RESULT_ACCEPTED if known else mav.MAV_RESULT_FAILED

    def check_arm(self, *, airborne: bool, force: bool) -> int:
        """May the vehicle arm? (the simulated pre-arm checks always pass)"""
        return mav.MAV_RESULT_ACCEPTED

    @abstractmethod
    def check_disarm(self, *, airborne: bool, force: bool) -> int:
        """May the vehicle disarm? ``airborne``: more than 0.1 m above its start."""

    @abstractmethod
    def check_takeoff(
        self, *, armed: bool, custom_mode: int, altitude_m: float, max_altitude_m: float
    ) -> int:
        """May the vehicle take off to ``altitude_m`` above its start now?"""

    # ---- command parameters -------------------------------------------------------------------
    def mode_of_command(self, params: Sequence[float]) -> int | None:
        """custom_mode of a DO_SET_MODE (param1 base mode, param2.. custom mode), or None when
        the command does not ask for a custom mode (DENIED)."""
        if not int(params[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return int(params[1])

    @abstractmethod
    def takeoff_altitude_m(self, params: Sequence[float], home_alt_amsl_m: float) -> float:
        """The altitude above the start point a NAV_TAKEOFF (params 1..7) asks for."""

    # ---- the ground station's side ------------------------------------------------------------
    @abstractmethod
    def prepare_steps(self, altitude_m: float, timeout_s: float) -> list[PrepareStep]:
        """What a ground station sends, in order, to get a vehicle of this autopilot airborne at
        ``altitude_m`` and following position targets (each step waits up to ``timeout_s``)."""


def finite_altitude(altitude_m: float, max_altitude_m: float) -> bool:
    """``0 < altitude_m <= max_altitude_m`` and finite."""
    return math.isfinite(altitude_m) and 0 < altitude_m <= max_altitude_m


__all__ = ["Personality", "PrepareStep", "finite_altitude"]
