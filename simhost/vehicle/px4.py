"""The PX4 personality of the simulated vehicles (PX4 v1.14 multicopter as its sources describe it:
``src/modules/commander/Commander.cpp``, ``px4_custom_mode.h``, ``mavlink_main.cpp``).

What differs from ArduCopter:

* **modes**: ``custom_mode = main << 16 | sub << 24`` (:data:`protocol.autopilot_modes.PX4_MODES`:
  MANUAL, ALTCTL, POSCTL, ACRO, OFFBOARD = main 6, STABILIZED, ..., AUTO.TAKEOFF / LOITER /
  MISSION / RTL / LAND / PRECLAND = main 4 with sub 2..9). DO_SET_MODE reads param2 as the main
  and param3 as the sub mode (AUTO with sub 0 is AUTO.MISSION). The vehicle boots in
  AUTO.LOITER ("Hold", what PX4 SITL shows with no RC).
* **OFFBOARD**: position targets steer the vehicle only in OFFBOARD, armed. The switch to OFFBOARD
  is refused (TEMPORARILY_REJECTED) unless SET_POSITION_TARGET_LOCAL_NED has been streaming above
  2 Hz (no gap over :attr:`PX4.offboard_gap_s` = 0.5 s) for :attr:`PX4.offboard_stream_min_s`
  = 1 s; once in OFFBOARD, :attr:`PX4.offboard_loss_s` = 1.0 s (``COM_OF_LOSS_T``, as real PX4
  v1.15 SIH does it: docs/sitl.md) without a setpoint is the offboard-loss failsafe: the vehicle
  switches to AUTO.LOITER (Hold, ``COM_OBL_RC_ACT`` = 5) and stops where it is (counted
  ``offboard_lost``). Real PX4 is more lenient on both sides (one fresh setpoint enables OFFBOARD;
  the loss timeout ``COM_OF_LOSS_T`` defaults to 1.0 s; its default action, Position mode, needs
  an RC stick this simulation does not have), so a companion that satisfies this personality
  satisfies PX4.
* **COMMAND_ACK** as Commander answers: a refused mode switch, arm, disarm or takeoff is
  TEMPORARILY_REJECTED (1), an unknown command UNSUPPORTED (3); the SET_MODE message is acked as
  DO_SET_MODE (176), which PX4 turns it into.
* **takeoff**: NAV_TAKEOFF (armed) switches to AUTO.TAKEOFF; param7 is an AMSL altitude (NaN: the
  default ``MIS_TAKEOFF_ALT`` = 2.5 m above home); at the altitude the vehicle switches to
  AUTO.LOITER. EXTENDED_SYS_STATE reports TAKEOFF (3) while climbing, LANDING (4) in AUTO.LAND.
* **HEARTBEAT** autopilot 12, base_mode flags as ``getMavlinkMode`` sets them (custom 1 always;
  AUTO 4 + STABILIZE 16 + GUIDED 8 in AUTO modes and OFFBOARD; MANUAL_INPUT 64 in manual modes;
  ARMED 128). Streams at PX4's "normal" MAVLink mode rates; REQUEST_DATA_STREAM is ignored.
* **preparation** (:meth:`PX4.prepare_steps`): arm, takeoff to the mission altitude (AMSL from
  HOME_POSITION), wait for AUTO.LOITER at the altitude, then ask for OFFBOARD again every 0.25 s
  while it is refused, until the companion's setpoints have streamed long enough.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar

import simhost.vehicle.autoflight as autoflight
from protocol import mavlink as mav
from protocol.autopilot_modes import (
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_LANDED_STATE_TAKEOFF,
    MAV_MODE_FLAG_AUTO_ENABLED,
    PX4_MAIN_MODE_AUTO,
    PX4_MODES,
    px4_custom_mode,
    px4_mode_name,
    px4_mode_parts,
)
from simhost.vehicle.params import PX4_PARAMS, ParamDef
from simhost.vehicle.personality import Personality, PrepareStep, RuledVehicle, finite_altitude

if TYPE_CHECKING:
    from protocol.mavlink import MavlinkLink

_OFFBOARD = PX4_MODES["OFFBOARD"]
_TAKEOFF = PX4_MODES["AUTO.TAKEOFF"]
_LOITER = PX4_MODES["AUTO.LOITER"]
_LAND = PX4_MODES["AUTO.LAND"]
_RTL = PX4_MODES["AUTO.RTL"]
_MISSION = PX4_MODES["AUTO.MISSION"]
_READY = PX4_MODES["AUTO.READY"]  # reported, never selectable ("Unsupported auto mode")
_MANUAL_INPUT = frozenset(
    PX4_MODES[m] for m in ("MANUAL", "ALTCTL", "POSCTL", "ACRO", "STABILIZED", "RATTITUDE")
)
_STABILIZED = frozenset(PX4_MODES[m] for m in ("MANUAL", "ALTCTL", "POSCTL", "STABILIZED"))
MIS_TAKEOFF_ALT_M = 2.5  # PX4's default takeoff altitude (param MIS_TAKEOFF_ALT)
_MSG_ID_HOME_POSITION = mav.MSG_ID_HOME_POSITION


class PX4(Personality):
    """PX4 multicopter (see the module docstring)."""

    name: ClassVar[str] = "px4"
    mav_type: ClassVar[int] = mav.MAV_TYPE_QUADROTOR
    mav_autopilot: ClassVar[int] = mav.MAV_AUTOPILOT_PX4
    modes: ClassVar[dict[str, int]] = PX4_MODES
    initial_mode: ClassVar[str] = "AUTO.LOITER"
    # PX4's MAVLINK_MODE_NORMAL defaults (mavlink_main.cpp)
    stream_rates_hz: ClassVar[dict[int, float]] = {
        mav.MSG_ID_HEARTBEAT: 1.0,
        mav.MSG_ID_SYS_STATUS: 1.0,
        mav.MSG_ID_EXTENDED_SYS_STATE: 1.0,
        mav.MSG_ID_LOCAL_POSITION_NED: 1.0,
        mav.MSG_ID_GLOBAL_POSITION_INT: 5.0,
        mav.MSG_ID_ATTITUDE: 15.0,
        mav.MSG_ID_HOME_POSITION: 0.5,
        mav.MSG_ID_POSITION_TARGET_LOCAL_NED: 1.5,
        mav.MSG_ID_GPS_RAW_INT: 1.0,
        mav.MSG_ID_VFR_HUD: 4.0,
        mav.MSG_ID_BATTERY_STATUS: 0.5,
        mav.MSG_ID_SYSTEM_TIME: 1.0,
    }
    data_stream_groups: ClassVar[dict[int, tuple[int, ...]]] = {}  # PX4 ignores them
    parameters: ClassVar[tuple[ParamDef, ...]] = PX4_PARAMS
    flight_sw_version: ClassVar[int] = 0x010E00FF  # 1.14.0, FIRMWARE_VERSION_TYPE_OFFICIAL
    offboard_mode: ClassVar[str] = "OFFBOARD"
    hold_mode: ClassVar[str] = "AUTO.LOITER"
    rtl_mode: ClassVar[str] = "AUTO.RTL"
    land_mode: ClassVar[str] = "AUTO.LAND"
    set_mode_ack_command: ClassVar[int] = mav.MAV_CMD_DO_SET_MODE
    #: OFFBOARD engages after setpoints streamed this long with no gap over offboard_gap_s
    offboard_stream_min_s: ClassVar[float] = 1.0
    #: a gap this long ends a setpoint stream (> 2 Hz needed to enter OFFBOARD)
    offboard_gap_s: ClassVar[float] = 0.5
    #: in OFFBOARD, this long without a setpoint triggers the failsafe (COM_OF_LOSS_T 1.0 s;
    #: real PX4 SITL measured 1.0-1.3 s from the last setpoint to Hold)
    offboard_loss_s: ClassVar[float] = 1.0
    #: the offboard-loss failsafe's mode (COM_OBL_RC_ACT 5, Hold)
    failsafe_mode: ClassVar[str] = "AUTO.LOITER"

    # ---- modes and HEARTBEAT ------------------------------------------------------------------
    def mode_name(self, custom_mode: int) -> str:
        return px4_mode_name(custom_mode)

    def follows_targets(self, custom_mode: int) -> bool:
        return custom_mode == _OFFBOARD

    def base_mode(self, custom_mode: int, armed: bool) -> int:
        bm = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        main, _ = px4_mode_parts(custom_mode)
        if main == PX4_MAIN_MODE_AUTO or custom_mode == _OFFBOARD:
            bm |= (
                MAV_MODE_FLAG_AUTO_ENABLED
                | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
                | mav.MAV_MODE_FLAG_GUIDED_ENABLED
            )
        else:
            if custom_mode in _MANUAL_INPUT:
                bm |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            if custom_mode in _STABILIZED:
                bm |= mav.MAV_MODE_FLAG_STABILIZE_ENABLED
            if custom_mode == PX4_MODES["POSCTL"]:
                bm |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if armed:
            bm |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return bm

    def landed_state(self, flying: bool, custom_mode: int) -> int:
        if not flying:
            return MAV_LANDED_STATE_ON_GROUND
        if custom_mode == _TAKEOFF:
            return MAV_LANDED_STATE_TAKEOFF
        if custom_mode == _LAND:
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_IN_AIR

    # ---- rules (Commander's answers) ------------------------------------------------------------
    def check_mode(self, custom_mode: int) -> int:
        if custom_mode in self.modes.values() and custom_mode != _READY:
            return mav.MAV_RESULT_ACCEPTED
        return mav.MAV_RESULT_TEMPORARILY_REJECTED

    def check_mode_change(self, v: RuledVehicle, custom_mode: int, now_s: float) -> int:
        result = self.check_mode(custom_mode)
        refused = custom_mode == _OFFBOARD and not self.offboard_signal(v, now_s)
        if result == mav.MAV_RESULT_ACCEPTED and refused:
            v.count("offboard_refused")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        return result

    def check_arm(self, *, airborne: bool, force: bool) -> int:
        return mav.MAV_RESULT_ACCEPTED

    def check_disarm(self, *, airborne: bool, force: bool) -> int:
        if airborne and not force:
            return mav.MAV_RESULT_TEMPORARILY_REJECTED  # "Disarming denied: not landed"
        return mav.MAV_RESULT_ACCEPTED

    def check_takeoff(
        self, *, armed: bool, custom_mode: int, altitude_m: float, max_altitude_m: float
    ) -> int:
        if not armed or not finite_altitude(altitude_m, max_altitude_m):
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        return mav.MAV_RESULT_ACCEPTED

    def command_params_ok(self, command: int, params: Sequence[float]) -> bool:
        """PX4 takes NaN for "unused" / "current" (MAVSDK sends NaN in every unused param); the
        rules below read only the params they need."""
        return True

    def mode_of_command(self, params: Sequence[float]) -> int | None:
        if not (math.isfinite(params[0]) and math.isfinite(params[1])):
            return None
        base = int(params[0])
        if base & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            main = int(params[1])
            sub = int(params[2]) if math.isfinite(params[2]) else 0
            if main == PX4_MAIN_MODE_AUTO:
                return _MISSION if sub == 0 else px4_custom_mode(main, sub)
            return px4_custom_mode(main)
        # base mode only (Commander's fallback)
        if base & MAV_MODE_FLAG_AUTO_ENABLED:
            return _MISSION
        if base & mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
            if base & mav.MAV_MODE_FLAG_GUIDED_ENABLED:
                return PX4_MODES["POSCTL"]
            if base & mav.MAV_MODE_FLAG_STABILIZE_ENABLED:
                return PX4_MODES["STABILIZED"]
            return PX4_MODES["MANUAL"]
        return None

    def takeoff_altitude_m(self, params: Sequence[float], home_alt_amsl_m: float) -> float:
        amsl = params[6]
        if not math.isfinite(amsl):
            return MIS_TAKEOFF_ALT_M
        return amsl - home_alt_amsl_m  # param7 is AMSL on PX4

    # ---- OFFBOARD and the autopilot's own transitions -------------------------------------------
    def offboard_signal(self, v: RuledVehicle, now_s: float) -> bool:
        """Setpoints have streamed with no gap over :attr:`offboard_gap_s` for at least
        :attr:`offboard_stream_min_s`, the last one less than :attr:`offboard_gap_s` ago."""
        st = v.autopilot_state
        last, since = st.get("setpoint_last_s"), st.get("stream_since_s")
        if last is None or since is None:
            return False
        return now_s - last <= self.offboard_gap_s and last - since >= self.offboard_stream_min_s

    def on_setpoint(self, v: RuledVehicle, now_s: float) -> None:
        st = v.autopilot_state
        last = st.get("setpoint_last_s")
        if last is None or now_s - last > self.offboard_gap_s:
            st["stream_since_s"] = now_s
        st["setpoint_last_s"] = now_s

    def on_takeoff(self, v: RuledVehicle) -> None:
        v.enter_mode_locked(_TAKEOFF, hold=False)  # keep climbing

    def on_tick(self, v: RuledVehicle, now_s: float) -> None:
        mode = v.custom_mode
        if mode in (_RTL, _LAND):  # fly them (simhost.vehicle.autoflight)
            kind = autoflight.RTL if mode == _RTL else autoflight.LAND
            autoflight.step(v, kind, now_s, autoflight.px4_profile(v))
        elif "af_kind" in v.autopilot_state:
            autoflight.stop(v)
        if mode == _TAKEOFF and v.arrived:
            v.enter_mode_locked(_LOITER)
        elif mode == _OFFBOARD:
            last = v.autopilot_state.get("setpoint_last_s")
            if last is None or now_s - last > self.offboard_loss_s:
                v.enter_mode_locked(self.modes[self.failsafe_mode])
                v.autopilot_state["offboard_lost_at_s"] = now_s
                v.count("offboard_lost")

    # ---- the ground station's side ------------------------------------------------------------
    def mode_params(self, name: str) -> tuple[int, int | None]:
        try:
            custom = self.modes[name.upper()]
        except KeyError:
            raise ValueError(f"unknown PX4 mode {name!r}; known: {sorted(self.modes)}") from None
        main, sub = px4_mode_parts(custom)
        return main, (sub if main == PX4_MAIN_MODE_AUTO else None)

    def prepare_steps(self, altitude_m: float, timeout_s: float) -> list[PrepareStep]:
        return [
            PrepareStep("arm", lambda link: link.arm(timeout_s=timeout_s)),
            PrepareStep("takeoff", lambda link: self._takeoff(link, altitude_m, timeout_s)),
            PrepareStep("hover", lambda link: self._hover(link, altitude_m, timeout_s)),
            PrepareStep(
                "OFFBOARD (after the companion's setpoints)",
                lambda link: self._offboard(link, timeout_s),
            ),
        ]

    @staticmethod
    def _home_amsl_m(link: MavlinkLink, timeout_s: float) -> float:
        """The vehicle's home altitude (AMSL, m) from HOME_POSITION (asked for with 410)."""
        got: list[float] = []

        def on_msg(msg: object) -> None:
            if getattr(msg, "get_msgId", lambda: -1)() == _MSG_ID_HOME_POSITION:
                got.append(msg.altitude / 1000.0)  # type: ignore[attr-defined]

        link.add_listener(on_msg)
        link.command_long(mav.MAV_CMD_GET_HOME_POSITION, timeout_s=timeout_s)
        deadline = time.monotonic() + timeout_s
        while not got:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no HOME_POSITION within {timeout_s} s")
            time.sleep(0.01)
        return got[-1]

    def _takeoff(self, link: MavlinkLink, altitude_m: float, timeout_s: float) -> int:
        amsl = self._home_amsl_m(link, timeout_s) + altitude_m
        nan = math.nan
        return link.command_long(
            mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, nan, nan, amsl, timeout_s=timeout_s
        )

    @staticmethod
    def _hover(link: MavlinkLink, altitude_m: float, timeout_s: float) -> int:
        """Wait for a heartbeat newer than the takeoff saying AUTO.LOITER, at the altitude (the
        vehicle boots in AUTO.LOITER: an older heartbeat says nothing about the takeoff)."""
        t0 = time.monotonic()
        link.wait_state(
            lambda s: (
                s.mode == "AUTO.LOITER"
                and s.last_heartbeat_monotonic_s > t0
                and s.position_ned is not None
                and abs(-s.position_ned[2] - altitude_m) < 0.1
            ),
            timeout_s,
        )
        return mav.MAV_RESULT_ACCEPTED

    def _offboard(self, link: MavlinkLink, timeout_s: float) -> int:
        deadline = time.monotonic() + timeout_s
        main, _ = self.mode_params("OFFBOARD")
        while True:
            result = link.set_custom_mode(main, timeout_s=timeout_s)
            if result != mav.MAV_RESULT_TEMPORARILY_REJECTED or time.monotonic() > deadline:
                return result
            time.sleep(0.25)


__all__ = ["MIS_TAKEOFF_ALT_M", "PX4"]
