"""The ArduCopter personality of the simulated vehicles (ArduCopter 4.5 SITL as measured, see
``../shared/notes/mavlink.md``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import simhost.vehicle.autoflight as autoflight
from protocol import mavlink as mav
from protocol.autopilot_modes import (
    COPTER_MODES,
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    copter_mode_name,
)
from simhost.vehicle.params import ARDUCOPTER_PARAMS, ParamDef
from simhost.vehicle.personality import Personality, PrepareStep, RuledVehicle, finite_altitude

_GUIDED = COPTER_MODES["GUIDED"]
#: modes whose HEARTBEAT carries MAV_MODE_FLAG_GUIDED_ENABLED (ArduCopter's ``mode.h`` auto modes)
_AUTOPILOT_MODES = frozenset(
    COPTER_MODES[m] for m in ("AUTO", "GUIDED", "RTL", "LAND", "SMART_RTL")
)
_AUTO, _RTL, _LAND = COPTER_MODES["AUTO"], COPTER_MODES["RTL"], COPTER_MODES["LAND"]
_EXTENDED_STATUS, _POSITION, _EXTRA1, _EXTRA2, _EXTRA3, _ALL = 2, 6, 10, 11, 12, 0


class ArduCopter(Personality):
    """ArduCopter: custom modes from ``mode.h``, position targets only armed in GUIDED, takeoff
    only armed in GUIDED, no disarming in flight without force, HEARTBEAT type 2 autopilot 3,
    base_mode 81 disarmed / 217 armed in GUIDED; the GCS sets GUIDED, arms, takes off."""

    name: ClassVar[str] = "ardupilot"
    mav_type: ClassVar[int] = mav.MAV_TYPE_QUADROTOR
    mav_autopilot: ClassVar[int] = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    modes: ClassVar[dict[str, int]] = COPTER_MODES
    initial_mode: ClassVar[str] = "STABILIZE"
    stream_rates_hz: ClassVar[dict[int, float]] = {
        mav.MSG_ID_HEARTBEAT: 1.0,
        mav.MSG_ID_SYS_STATUS: 1.0,
        mav.MSG_ID_EXTENDED_SYS_STATE: 1.0,
        mav.MSG_ID_LOCAL_POSITION_NED: 4.0,
        mav.MSG_ID_GLOBAL_POSITION_INT: 4.0,
        mav.MSG_ID_ATTITUDE: 4.0,
        mav.MSG_ID_HOME_POSITION: 1.0,
        mav.MSG_ID_POSITION_TARGET_LOCAL_NED: 0.0,  # only on request, as ArduCopter
        mav.MSG_ID_GPS_RAW_INT: 2.0,
        mav.MSG_ID_VFR_HUD: 4.0,
        mav.MSG_ID_BATTERY_STATUS: 1.0,
        mav.MSG_ID_SYSTEM_TIME: 1.0,
    }
    # ArduCopter's GCS_MAVLink_Copter stream groups (the messages this simulation sends)
    data_stream_groups: ClassVar[dict[int, tuple[int, ...]]] = {
        _EXTENDED_STATUS: (
            mav.MSG_ID_SYS_STATUS,
            mav.MSG_ID_EXTENDED_SYS_STATE,
            mav.MSG_ID_GPS_RAW_INT,
        ),
        _POSITION: (mav.MSG_ID_GLOBAL_POSITION_INT, mav.MSG_ID_LOCAL_POSITION_NED),
        _EXTRA1: (mav.MSG_ID_ATTITUDE,),
        _EXTRA2: (mav.MSG_ID_VFR_HUD,),
        _EXTRA3: (mav.MSG_ID_BATTERY_STATUS, mav.MSG_ID_SYSTEM_TIME),
        _ALL: (
            mav.MSG_ID_SYS_STATUS,
            mav.MSG_ID_EXTENDED_SYS_STATE,
            mav.MSG_ID_GPS_RAW_INT,
            mav.MSG_ID_GLOBAL_POSITION_INT,
            mav.MSG_ID_LOCAL_POSITION_NED,
            mav.MSG_ID_ATTITUDE,
            mav.MSG_ID_VFR_HUD,
            mav.MSG_ID_BATTERY_STATUS,
            mav.MSG_ID_SYSTEM_TIME,
        ),
    }
    parameters: ClassVar[tuple[ParamDef, ...]] = ARDUCOPTER_PARAMS
    flight_sw_version: ClassVar[int] = 0x04050000  # 4.5.0
    offboard_mode: ClassVar[str] = "GUIDED"
    hold_mode: ClassVar[str] = "LOITER"
    rtl_mode: ClassVar[str] = "RTL"
    land_mode: ClassVar[str] = "LAND"

    def mode_name(self, custom_mode: int) -> str:
        return copter_mode_name(custom_mode)

    def follows_targets(self, custom_mode: int) -> bool:
        return custom_mode == _GUIDED

    def base_mode(self, custom_mode: int, armed: bool) -> int:
        bm = (
            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if custom_mode in _AUTOPILOT_MODES:
            bm |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if armed:
            bm |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return bm

    def landed_state(self, flying: bool, custom_mode: int) -> int:
        if not flying:
            return MAV_LANDED_STATE_ON_GROUND
        return MAV_LANDED_STATE_LANDING if custom_mode == _LAND else MAV_LANDED_STATE_IN_AIR

    def check_mode_change(self, v: RuledVehicle, custom_mode: int, now_s: float) -> int:
        if custom_mode == _AUTO:  # no mission can be uploaded (mission_protocol)
            v.say(mav.MAV_SEVERITY_WARNING, "Mode change to AUTO failed: no mission")
            return mav.MAV_RESULT_FAILED
        return self.check_mode(custom_mode)

    def check_takeoff_flying(self) -> int:
        return mav.MAV_RESULT_FAILED  # Mode::do_user_takeoff: not landed

    def on_tick(self, v: RuledVehicle, now_s: float) -> None:
        mode = v.custom_mode
        if mode in (_RTL, _LAND):
            kind = autoflight.RTL if mode == _RTL else autoflight.LAND
            autoflight.step(v, kind, now_s, autoflight.copter_profile(v))
        elif "af_kind" in v.autopilot_state:
            autoflight.stop(v)

    def check_disarm(self, *, airborne: bool, force: bool) -> int:
        if airborne and not force:
            return mav.MAV_RESULT_FAILED  # ArduCopter refuses to disarm in flight
        return mav.MAV_RESULT_ACCEPTED

    def check_takeoff(
        self, *, armed: bool, custom_mode: int, altitude_m: float, max_altitude_m: float
    ) -> int:
        if not (armed and custom_mode == _GUIDED):
            return mav.MAV_RESULT_FAILED
        if not finite_altitude(altitude_m, max_altitude_m):
            return mav.MAV_RESULT_FAILED
        return mav.MAV_RESULT_ACCEPTED

    def takeoff_altitude_m(self, params: Sequence[float], home_alt_amsl_m: float) -> float:
        return params[6]  # param7: altitude above home

    def mode_params(self, name: str) -> tuple[int, int | None]:
        try:
            return COPTER_MODES[name.upper()], None
        except KeyError:
            raise ValueError(
                f"unknown ArduCopter mode {name!r}; known: {sorted(COPTER_MODES)}"
            ) from None

    def prepare_steps(self, altitude_m: float, timeout_s: float) -> list[PrepareStep]:
        return [
            PrepareStep("GUIDED", lambda link: link.set_mode("GUIDED", timeout_s=timeout_s)),
            PrepareStep("arm", lambda link: link.arm(timeout_s=timeout_s)),
            PrepareStep("takeoff", lambda link: link.takeoff(altitude_m, timeout_s=timeout_s)),
        ]


__all__ = ["ArduCopter"]
