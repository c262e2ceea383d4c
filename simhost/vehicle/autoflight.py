"""The autopilot's own flights: RTL and LAND that fly (:func:`step`).

Called by the personality's ``on_tick`` under the vehicle's lock, in either dynamics (the flight
moves the vehicle itself at the parameters' speeds, so it takes time even with ``instant``
dynamics). ArduCopter's RTL: climb to ``max(RTL_ALT, current)`` at WPNAV_SPEED_UP, fly home at
RTL_SPEED (0: WPNAV_SPEED), hover RTL_LOIT_TIME, descend (above LAND_ALT_LOW at LAND_SPEED_HIGH,
0: WPNAV_SPEED_DN; below it at LAND_SPEED) to RTL_ALT_FINAL (0: land), land and disarm. LAND:
the same descent where it is. Every phase change is said in a STATUSTEXT. The profile of each
autopilot comes from its parameters (:class:`FlightProfile`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from simhost.vehicle.personality import RuledVehicle

RTL, LAND = 1.0, 2.0
CLIMB, RETURN, LOITER, DESCEND, DONE = 0.0, 1.0, 2.0, 3.0, 4.0
_MAX_DT_S = 0.1
_INFO, _NOTICE = 6, 5


@dataclass(frozen=True)
class FlightProfile:
    """RTL / LAND in SI units."""

    rtl_alt_m: float
    rtl_final_alt_m: float
    speed_xy_mps: float
    speed_up_mps: float
    speed_down_high_mps: float
    speed_down_low_mps: float
    low_alt_m: float
    loiter_s: float


def copter_profile(v: RuledVehicle) -> FlightProfile:
    p = v.params
    dn = p.get("WPNAV_SPEED_DN", 150.0)
    high = p.get("LAND_SPEED_HIGH", 0.0)
    rtl_speed = p.get("RTL_SPEED", 0.0)
    return FlightProfile(
        rtl_alt_m=p.get("RTL_ALT", 1500.0) / 100.0,
        rtl_final_alt_m=p.get("RTL_ALT_FINAL", 0.0) / 100.0,
        speed_xy_mps=(rtl_speed if rtl_speed > 0 else p.get("WPNAV_SPEED", 1000.0)) / 100.0,
        speed_up_mps=p.get("WPNAV_SPEED_UP", 250.0) / 100.0,
        speed_down_high_mps=(high if high > 0 else dn) / 100.0,
        speed_down_low_mps=p.get("LAND_SPEED", 50.0) / 100.0,
        low_alt_m=p.get("LAND_ALT_LOW", 1000.0) / 100.0,
        loiter_s=p.get("RTL_LOIT_TIME", 5000.0) / 1000.0,
    )


def px4_profile(v: RuledVehicle) -> FlightProfile:
    p = v.params
    land = p.get("MPC_LAND_SPEED", 0.7)
    return FlightProfile(
        rtl_alt_m=p.get("RTL_RETURN_ALT", 60.0),
        rtl_final_alt_m=0.0,
        speed_xy_mps=p.get("MPC_XY_CRUISE", 5.0),
        speed_up_mps=p.get("MPC_Z_VEL_MAX_UP", 3.0),
        speed_down_high_mps=p.get("MPC_Z_VEL_MAX_DN", 1.5),
        speed_down_low_mps=land,
        low_alt_m=10.0,
        loiter_s=p.get("RTL_LAND_DELAY", 0.0),
    )


def _toward(pos: np.ndarray, goal: np.ndarray, speed: float, dt: float) -> tuple[np.ndarray, bool]:
    delta = goal - pos
    dist = float(np.linalg.norm(delta))
    step = speed * dt
    if dist <= step or dist < 1e-6:
        return goal.copy(), True
    return pos + delta / dist * step, False


def stop(v: RuledVehicle) -> None:
    """Forget a flight (the mode changed)."""
    for key in ("af_kind", "af_phase", "af_last_s", "af_until_s", "af_alt_m"):
        v.autopilot_state.pop(key, None)


def step(v: RuledVehicle, kind: float, now_s: float, profile: FlightProfile) -> None:
    """Advance an RTL (``kind`` = :data:`RTL`) or a LAND by one tick."""
    st = v.autopilot_state
    if not v.armed:
        stop(v)
        return
    pos = v.position_ned
    if st.get("af_kind") != kind:
        stop(v)
        st["af_kind"] = kind
        st["af_last_s"] = now_s
        alt = -float(pos[2])
        if kind == RTL:
            st["af_phase"] = CLIMB
            st["af_alt_m"] = max(profile.rtl_alt_m, alt) if profile.rtl_alt_m > 0 else alt
            v.say(_INFO, f"RTL: climbing to {st['af_alt_m']:.1f} m, then home")
        else:
            st["af_phase"] = DESCEND
            v.say(_INFO, "Landing")
        return
    dt = min(max(now_s - st.get("af_last_s", now_s), 0.0), _MAX_DT_S)
    st["af_last_s"] = now_s
    phase = st.get("af_phase", DESCEND)
    goal = pos.copy()
    speed = 0.0
    if phase == CLIMB:
        goal[2] = -st["af_alt_m"]
        speed = profile.speed_up_mps if goal[2] < pos[2] else profile.speed_down_high_mps
    elif phase == RETURN:
        goal[0], goal[1] = 0.0, 0.0
        speed = profile.speed_xy_mps
    elif phase == LOITER:
        if now_s >= st.get("af_until_s", now_s):
            st["af_phase"] = DESCEND
            v.say(_INFO, "RTL: descending")
        v.fly_locked(pos, np.zeros(3))
        return
    elif phase == DESCEND:
        final = profile.rtl_final_alt_m if kind == RTL else 0.0
        goal[2] = -final
        alt = -float(pos[2])
        speed = (
            profile.speed_down_high_mps if alt > profile.low_alt_m else profile.speed_down_low_mps
        )
        if alt > profile.low_alt_m and final < profile.low_alt_m:
            goal[2] = -profile.low_alt_m  # the high speed down to the low altitude, then slow
    else:
        return
    new, reached = _toward(pos, goal, speed, dt)
    vel = (new - pos) / dt if dt > 0 else np.zeros(3)
    v.fly_locked(new, vel)
    if not reached:
        return
    if phase == CLIMB:
        st["af_phase"] = RETURN
    elif phase == RETURN:
        st["af_phase"] = LOITER
        st["af_until_s"] = now_s + profile.loiter_s
        v.say(_INFO, "RTL: home reached")
    elif phase == DESCEND:
        final = profile.rtl_final_alt_m if kind == RTL else 0.0
        if -float(new[2]) > final + 1e-6:
            return  # reached the low altitude: keep descending at the low speed
        if final > 0:
            st["af_phase"] = DONE
            v.say(_INFO, f"RTL: holding at {final:.1f} m")
            return
        v.fly_locked(np.array([new[0], new[1], 0.0]), np.zeros(3))
        st["af_phase"] = DONE
        v.say(_NOTICE, "Land complete, disarming")
        v.disarm(force=True)


__all__ = [
    "LAND",
    "RTL",
    "FlightProfile",
    "copter_profile",
    "px4_profile",
    "step",
    "stop",
]
