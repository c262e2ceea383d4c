"""Flight-mode numbers and names of the autopilots the project speaks to (pure data, no I/O).

Shared by the MAVLink client (:mod:`protocol.mavlink`, which names the mode of every HEARTBEAT it
reads), the companion's autopilot personalities (:mod:`companion.autopilot`) and the simulated
vehicles' (:mod:`simhost.vehicle`). The numbers are MAVLink's (``common.xml``) and ArduCopter's
(``ArduCopter/mode.h``); PX4 packs its main mode into bits 16..23 of ``custom_mode`` and the
AUTO sub mode into bits 24..31 (``px4_custom_mode.h``).
"""

from __future__ import annotations

# HEARTBEAT.autopilot (MAV_AUTOPILOT)
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12

# HEARTBEAT.base_mode flags (MAV_MODE_FLAG)
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_AUTO_ENABLED = 4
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

# EXTENDED_SYS_STATE.landed_state (MAV_LANDED_STATE)
MAV_LANDED_STATE_UNDEFINED = 0
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
MAV_LANDED_STATE_TAKEOFF = 3
MAV_LANDED_STATE_LANDING = 4

#: PX4 main modes (``custom_mode >> 16 & 0xFF``, ``PX4_CUSTOM_MAIN_MODE`` of px4_custom_mode.h).
PX4_MAIN_MODES: dict[int, str] = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
    9: "SIMPLE",
    10: "TERMINATION",
}
PX4_MAIN_MODE_AUTO = 4
PX4_MAIN_MODE_OFFBOARD = 6
#: PX4 AUTO sub modes (``custom_mode >> 24``, ``PX4_CUSTOM_SUB_MODE_AUTO``).
PX4_AUTO_SUB_MODES: dict[int, str] = {
    1: "READY",
    2: "TAKEOFF",
    3: "LOITER",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    8: "FOLLOW_TARGET",
    9: "PRECLAND",
}


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """HEARTBEAT.custom_mode of a PX4 mode: ``main << 16 | sub << 24``."""
    return (main_mode & 0xFF) << 16 | (sub_mode & 0xFF) << 24


def px4_mode_parts(custom_mode: int) -> tuple[int, int]:
    """``(main mode, sub mode)`` of a PX4 custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_mode_name(custom_mode: int) -> str:
    """The PX4 name of ``custom_mode``: the main mode (``POSCTL``, ``OFFBOARD`` ...), AUTO modes
    with their sub mode (``AUTO.LOITER``, ``AUTO.RTL`` ...), ``PX4_<n>`` for unknown numbers."""
    main, sub = px4_mode_parts(custom_mode)
    name = PX4_MAIN_MODES.get(main)
    if name is None:
        return f"PX4_{custom_mode}"
    if main == PX4_MAIN_MODE_AUTO:
        sub_name = PX4_AUTO_SUB_MODES.get(sub)
        return f"AUTO.{sub_name}" if sub_name else f"AUTO.{sub}"
    return name


#: PX4 mode name -> custom_mode (every main mode; AUTO with each sub mode).
PX4_MODES: dict[str, int] = {
    **{
        name: px4_custom_mode(main)
        for main, name in PX4_MAIN_MODES.items()
        if main != PX4_MAIN_MODE_AUTO
    },
    **{
        f"AUTO.{name}": px4_custom_mode(PX4_MAIN_MODE_AUTO, sub)
        for sub, name in PX4_AUTO_SUB_MODES.items()
    },
}


def copter_mode_name(custom_mode: int) -> str:
    """The ArduCopter name of ``custom_mode`` (``MODE_<n>`` for an unknown number)."""
    return COPTER_MODE_NAMES.get(custom_mode, f"MODE_{custom_mode}")


def decode_mode_name(autopilot: int, base_mode: int, custom_mode: int) -> str:
    """A readable flight-mode name from HEARTBEAT fields (ArduCopter numbers; PX4 main modes and
    AUTO sub modes, :func:`px4_mode_name`)."""
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f"BASE_{base_mode}"
    if autopilot == MAV_AUTOPILOT_PX4:
        return px4_mode_name(custom_mode)
    return copter_mode_name(custom_mode)
