"""The telemetry a ground station wants beyond what a companion needs: GPS_RAW_INT, VFR_HUD,
BATTERY_STATUS, SYSTEM_TIME (streamed, :func:`stream`), STATUSTEXT, TIMESYNC and PING answers.

Built through the codec's generic :meth:`protocol.mavlink.MavEncoder.pack` (no pymavlink
here). The simulated GPS has a 3-D fix, 10 satellites, HDOP 1.21 (eph 121); its velocity and
course come from the vehicle's NED velocity, so ``mavflighttime`` (which counts a flight while
GPS_RAW_INT ground speed is above 3 m/s) finds an RTL's way home. The battery is a 3S pack at
12.6 V, 90 %, drawing 5 A: honest constants, no drain model.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

from protocol import mavlink as mav

if TYPE_CHECKING:
    from simhost.vehicle.kinematics import SimVehicle

GPS_FIX_3D = 3
SATELLITES = 10
EPH_CM, EPV_CM = 121, 200
BATTERY_MV, BATTERY_CA, BATTERY_PCT = 12600, 500, 90
_UINT16_MAX = 65535
_STATUSTEXT_LEN = 50


def _ground(v: SimVehicle) -> tuple[float, float, float]:
    """(ground speed m/s, course deg, climb m/s) from the NED velocity."""
    vel = v.velocity_ned
    vn, ve, vd = float(vel[0]), float(vel[1]), float(vel[2])
    speed = math.hypot(vn, ve)
    course = math.degrees(math.atan2(ve, vn)) % 360.0 if speed > 0.05 else 0.0
    return speed, course, -vd


def gps_raw_int(encoder: Any, v: SimVehicle) -> bytes:
    lat, lon, rel = v.global_position()
    speed, course, _ = _ground(v)
    return bytes(
        encoder.pack(
            "gps_raw_int",
            time_usec=int(time.time() * 1e6),
            fix_type=GPS_FIX_3D,
            lat=round(lat * 1e7),
            lon=round(lon * 1e7),
            alt=round((v.home_alt_amsl_m + rel) * 1000),
            eph=EPH_CM,
            epv=EPV_CM,
            vel=min(round(speed * 100), _UINT16_MAX - 1),
            cog=round(course * 100) % 36000,
            satellites_visible=SATELLITES,
        )
    )


def vfr_hud(encoder: Any, v: SimVehicle) -> bytes:
    speed, _, climb = _ground(v)
    return bytes(
        encoder.pack(
            "vfr_hud",
            airspeed=speed,
            groundspeed=speed,
            heading=round(math.degrees(v.yaw_rad)) % 360,
            throttle=50 if v.flying else 0,
            alt=v.home_alt_amsl_m + v.altitude_m,
            climb=climb,
        )
    )


def battery_status(encoder: Any) -> bytes:
    return bytes(
        encoder.pack(
            "battery_status",
            id=0,
            battery_function=0,
            type=1,  # MAV_BATTERY_TYPE_LIPO
            temperature=32767,  # unknown
            voltages=[BATTERY_MV] + [_UINT16_MAX] * 9,
            current_battery=BATTERY_CA,
            current_consumed=-1,
            energy_consumed=-1,
            battery_remaining=BATTERY_PCT,
        )
    )


def system_time(encoder: Any, v: SimVehicle) -> bytes:
    return bytes(
        encoder.pack(
            "system_time", time_unix_usec=int(time.time() * 1e6), time_boot_ms=v.time_boot_ms
        )
    )


def statustext(encoder: Any, severity: int, text: str) -> bytes:
    raw = text.encode("ascii", errors="replace")[:_STATUSTEXT_LEN]
    return bytes(encoder.pack("statustext", severity=severity, text=raw))


def timesync_answer(encoder: Any, ts1: int) -> bytes:
    """The answer to a TIMESYNC request (tc1 = 0): tc1 = our time (ns), ts1 echoed."""
    return bytes(encoder.pack("timesync", tc1=time.monotonic_ns(), ts1=int(ts1)))


def ping_answer(encoder: Any, msg: Any) -> bytes:
    """The answer to a PING request (target 0): same time and seq, addressed to the sender."""
    return bytes(
        encoder.pack(
            "ping",
            time_usec=int(msg.time_usec),
            seq=int(msg.seq),
            target_system=msg.get_srcSystem(),
            target_component=msg.get_srcComponent(),
        )
    )


def stream(encoder: Any, mid: int, v: SimVehicle) -> bytes | None:
    """The packet of one of this module's streamed messages, or None."""
    if mid == mav.MSG_ID_GPS_RAW_INT:
        return gps_raw_int(encoder, v)
    if mid == mav.MSG_ID_VFR_HUD:
        return vfr_hud(encoder, v)
    if mid == mav.MSG_ID_BATTERY_STATUS:
        return battery_status(encoder)
    if mid == mav.MSG_ID_SYSTEM_TIME:
        return system_time(encoder, v)
    return None


__all__ = [
    "battery_status",
    "gps_raw_int",
    "ping_answer",
    "statustext",
    "stream",
    "system_time",
    "timesync_answer",
    "vfr_hud",
]
