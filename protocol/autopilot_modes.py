"""Flight-mode numbers and names of the autopilots the project speaks to (pure data, no I/O).

Shared by the MAVLink client (:mod:`protocol.mavlink`, which names the mode of every HEARTBEAT it
reads), the companion's autopilot personalities (:mod:`companion.autopilot`) and the simulated
vehicles' (:mod:`simhost.vehicle`). The numbers are MAVLink's (``common.xml``) and ArduCopter's
(``ArduCopter/mode.h``); PX4 packs its main mode into bits 16..23 of ``custom_mode``
(``px4_custom_mode.h``).
"""

from __future__ import annotations

# HEARTBEAT.autopilot (MAV_AUTOPILOT)
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12

# HEARTBEAT.base_mode flags (MAV_MODE_FLAG)
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128

#: ArduCopter custom_mode numbers (ArduCopter/mode.h).
COPTER_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "DRIFT": 11,
    "SPORT": 13,
    "FLIP": 14,
    "AUTOTUNE": 15,
    "POSHOLD": 16,
    "BRAKE": 17,
    "THROW": 18,
    "AVOID_ADSB": 19,
    "GUIDED_NOGPS": 20,
    "SMART_RTL": 21,
}
COPTER_MODE_NAMES: dict[int, str] = {v: k for k, v in COPTER_MODES.items()}

#: PX4 main modes (``custom_mode >> 16 & 0xFF``).
PX4_MAIN_MODES: dict[int, str] = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
}


def copter_mode_name(custom_mode: int) -> str:
    """The ArduCopter name of ``custom_mode`` (``MODE_<n>`` for an unknown number)."""
    return COPTER_MODE_NAMES.get(custom_mode, f"MODE_{custom_mode}")


def decode_mode_name(autopilot: int, base_mode: int, custom_mode: int) -> str:
    """A readable flight-mode name from HEARTBEAT fields (ArduCopter numbers, PX4 main modes)."""
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f"BASE_{base_mode}"
    if autopilot == MAV_AUTOPILOT_PX4:
        main = (custom_mode >> 16) & 0xFF
        return PX4_MAIN_MODES.get(main, f"PX4_{custom_mode}")
    return copter_mode_name(custom_mode)
