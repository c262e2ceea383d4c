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
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

from protocol import mavlink as mav
from protocol.autopilot_modes import MAV_LANDED_STATE_IN_AIR, MAV_LANDED_STATE_ON_GROUND
from simhost.vehicle.params import ParamDef, ParamStore

if TYPE_CHECKING:
    from protocol.mavlink import MavlinkLink

#: AUTOPILOT_VERSION.capabilities of the simulated vehicles (a personality may change them).
CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)


class RuledVehicle(Protocol):
    """The vehicle as an autopilot's rules see it: what a :class:`Personality` hook (and
    :mod:`simhost.vehicle.autoflight`) may read and change, under the vehicle's lock.
    :class:`~simhost.vehicle.kinematics.SimVehicle` is one; the rules never import it."""

    #: the personality's per-vehicle memory
    autopilot_state: dict[str, float]
    params: ParamStore

    @property
    def custom_mode(self) -> int: ...

    @property
    def armed(self) -> bool: ...

    @property
    def arrived(self) -> bool: ...

    @property
    def position_ned(self) -> np.ndarray: ...

    def count(self, name: str, n: int = 1) -> None: ...

    def say(self, severity: int, text: str) -> None: ...

    def disarm(self, force: bool = False) -> int: ...

    def enter_mode_locked(self, custom_mode: int, *, hold: bool = True) -> None: ...

    def fly_locked(self, pos_ned: Sequence[float], vel_ned: Sequence[float]) -> None: ...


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
    #: the mode that follows position targets, and those a ground station (or a fault) uses to
    #: hold position, return to launch and land (names of :attr:`modes`)
    offboard_mode: ClassVar[str]
    hold_mode: ClassVar[str]
    rtl_mode: ClassVar[str]
    land_mode: ClassVar[str]
    #: COMMAND_ACK.command answering the SET_MODE message (ArduPilot: 11, the message id)
    set_mode_ack_command: ClassVar[int] = mav.MSG_ID_SET_MODE
    #: the parameter table (:mod:`simhost.vehicle.params`); empty: PARAM_* unanswered
    parameters: ClassVar[tuple[ParamDef, ...]] = ()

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

    def landed_state(self, flying: bool, custom_mode: int) -> int:
        """EXTENDED_SYS_STATE.landed_state: IN_AIR flying, ON_GROUND otherwise."""
        return MAV_LANDED_STATE_IN_AIR if flying else MAV_LANDED_STATE_ON_GROUND

    # ---- rules (a MAV_RESULT each) --------------------------------------------------------------
    def check_mode(self, custom_mode: int) -> int:
        """May the vehicle switch to ``custom_mode``? (unknown numbers FAILED)"""
        known = custom_mode in self.modes.values()
        return mav.MAV_RESULT_ACCEPTED if known else mav.MAV_RESULT_FAILED

    # ---- per-vehicle rules: called by SimVehicle under its lock, state in v.autopilot_state ---
    def check_mode_change(self, v: RuledVehicle, custom_mode: int, now_s: float) -> int:
        """May vehicle ``v`` switch to ``custom_mode`` now? (default: :meth:`check_mode`)"""
        return self.check_mode(custom_mode)

    def on_setpoint(self, v: RuledVehicle, now_s: float) -> None:
        """A SET_POSITION_TARGET_LOCAL_NED for ``v`` arrived (any mode, before it is checked)."""
        return None

    def on_takeoff(self, v: RuledVehicle) -> None:
        """``v`` accepted a NAV_TAKEOFF (its climb target is set)."""
        return None

    def on_tick(self, v: RuledVehicle, now_s: float) -> None:
        """Every loop tick (50 Hz): the autopilot's own mode changes (failsafes, end of a
        takeoff) go here, through ``v.enter_mode_locked``."""
        return None

    def check_arm(self, *, airborne: bool, force: bool) -> int:
        """May the vehicle arm? (the simulated pre-arm checks always pass)"""
        return mav.MAV_RESULT_ACCEPTED

    def check_takeoff_flying(self) -> int:
        """The answer to a NAV_TAKEOFF while the vehicle is already flying (default: the normal
        takeoff rules apply, ACCEPTED here)."""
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
    def command_params_ok(self, command: int, params: Sequence[float]) -> bool:
        """May COMMAND_LONG/INT ``command`` with these params 1..7 be handled (else DENIED)?
        ArduPilot: params 1..4 must be finite."""
        return all(math.isfinite(x) for x in params[:4])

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
    def mode_params(self, name: str) -> tuple[int, int | None]:
        """DO_SET_MODE param2 and param3 (None: not sent) selecting mode ``name``; ValueError
        naming the known modes."""

    def command_mode(self, link: MavlinkLink, name: str, timeout_s: float = 2.0) -> int:
        """Ask for mode ``name`` over a ground-station link (DO_SET_MODE); the COMMAND_ACK."""
        main, sub = self.mode_params(name)
        return link.set_custom_mode(main, sub, timeout_s=timeout_s)

    @abstractmethod
    def prepare_steps(self, altitude_m: float, timeout_s: float) -> list[PrepareStep]:
        """What a ground station sends, in order, to get a vehicle of this autopilot airborne at
        ``altitude_m`` and following position targets (each step waits up to ``timeout_s``).
        :meth:`simhost.conductor.Conductor.prepare_vehicles` runs step 1 on every vehicle,
        then step 2 on every vehicle, and so on."""


def finite_altitude(altitude_m: float, max_altitude_m: float) -> bool:
    """``0 < altitude_m <= max_altitude_m`` and finite."""
    return math.isfinite(altitude_m) and 0 < altitude_m <= max_altitude_m


__all__ = ["CAPABILITIES", "Personality", "PrepareStep", "RuledVehicle", "finite_altitude"]
