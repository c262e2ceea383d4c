"""Autopilot parameters of a simulated vehicle (:class:`ParamStore`) and the PARAM_* protocol.

Each vehicle has its own store, built from its personality's table (:data:`ARDUCOPTER_PARAMS`,
:data:`PX4_PARAMS`): ArduCopter 4.5 names, types and default values. A parameter the
simulation honours is *bound*: to a vehicle attribute (``WPNAV_SPEED`` cm/s is the kinematic
speed limit ``max_speed_mps``, ``WPNAV_ACCEL`` the acceleration limit), or read by the
autopilot's own flight (RTL_ALT, RTL_SPEED, RTL_LOIT_TIME, RTL_ALT_FINAL, LAND_SPEED,
LAND_SPEED_HIGH, LAND_ALT_LOW, WPNAV_SPEED_UP/DN: :mod:`simhost.vehicle.autoflight`). The
others are stored and answered, and say so in ``docs/gcs.md``.

Protocol (ArduPilot's): PARAM_REQUEST_LIST answers every PARAM_VALUE (index, count);
PARAM_REQUEST_READ one, by index or by name; PARAM_SET stores the value (integer types rounded)
and answers PARAM_VALUE to every client; an unknown name gets no answer, a read-only parameter
or an unusable value answers the unchanged value. Values travel as floats
(MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

# MAV_PARAM_TYPE
INT8, INT16, INT32, REAL32 = 2, 4, 6, 9
_INTEGER_TYPES = frozenset({1, 2, 3, 4, 5, 6, 7, 8})


@dataclass(frozen=True)
class ParamDef:
    name: str
    ptype: int
    default: float
    #: a vehicle attribute the value sets (value * scale), or None
    binds: str | None = None
    scale: float = 1.0
    read_only: bool = False
    #: smallest accepted value (honoured speeds and altitudes must stay usable)
    minimum: float = -math.inf


def _p(name: str, ptype: int, default: float, **kw: Any) -> ParamDef:
    return ParamDef(name, ptype, float(default), **kw)


#: ArduCopter 4.5: the values of a SITL quad; units as ArduCopter's (cm, cm/s, ms, centidegrees)
ARDUCOPTER_PARAMS: tuple[ParamDef, ...] = (
    _p("FORMAT_VERSION", INT16, 120, read_only=True),
    _p("SYSID_THISMAV", INT16, 1, binds="sysid", read_only=True),
    _p("SYSID_MYGCS", INT16, 255),
    _p("FRAME_CLASS", INT8, 1),
    _p("FRAME_TYPE", INT8, 1),
    _p("WPNAV_SPEED", REAL32, 1000, binds="max_speed_mps", scale=0.01, minimum=20),
    _p("WPNAV_ACCEL", REAL32, 500, binds="max_accel_mps2", scale=0.01, minimum=50),
    _p("WPNAV_SPEED_UP", REAL32, 250, minimum=10),
    _p("WPNAV_SPEED_DN", REAL32, 150, minimum=10),
    _p("WPNAV_RADIUS", REAL32, 200),
    _p("WP_YAW_BEHAVIOR", INT8, 2),
    _p("LOIT_SPEED", REAL32, 1250),
    _p("GUID_TIMEOUT", REAL32, 3),
    _p("RTL_ALT", INT32, 1500, minimum=0),
    _p("RTL_ALT_FINAL", INT32, 0, minimum=0),
    _p("RTL_SPEED", INT16, 0, minimum=0),
    _p("RTL_LOIT_TIME", INT32, 5000, minimum=0),
    _p("RTL_CLIMB_MIN", INT16, 0, minimum=0),
    _p("LAND_SPEED", INT16, 50, minimum=30),
    _p("LAND_SPEED_HIGH", INT16, 0, minimum=0),
    _p("LAND_ALT_LOW", INT16, 1000, minimum=0),
    _p("PILOT_SPEED_UP", INT16, 250),
    _p("PILOT_SPEED_DN", INT16, 0),
    _p("PILOT_TKOFF_ALT", REAL32, 0),
    _p("ANGLE_MAX", INT16, 3000),
    _p("ARMING_CHECK", INT32, 1),
    _p("DISARM_DELAY", INT8, 10),
    _p("FENCE_ENABLE", INT8, 0),
    _p("FENCE_TYPE", INT8, 7),
    _p("FENCE_ACTION", INT8, 1),
    _p("FENCE_ALT_MAX", REAL32, 100),
    _p("FENCE_RADIUS", REAL32, 300),
    _p("FENCE_MARGIN", REAL32, 2),
    _p("FS_THR_ENABLE", INT8, 1),
    _p("FS_GCS_ENABLE", INT8, 0),
    _p("FS_EKF_ACTION", INT8, 1),
    _p("FS_OPTIONS", INT32, 16),
    _p("BATT_MONITOR", INT8, 4),
    _p("BATT_CAPACITY", INT32, 3300),
    _p("BATT_LOW_VOLT", REAL32, 10.5),
    _p("BATT_FS_LOW_ACT", INT8, 0),
    _p("FLTMODE_CH", INT8, 5),
    _p("FLTMODE1", INT8, 7),
    _p("FLTMODE2", INT8, 9),
    _p("FLTMODE3", INT8, 6),
    _p("FLTMODE4", INT8, 3),
    _p("FLTMODE5", INT8, 5),
    _p("FLTMODE6", INT8, 0),
    _p("GPS_TYPE", INT8, 1),
    _p("AHRS_EKF_TYPE", INT8, 3),
    _p("EK3_ENABLE", INT8, 1),
    _p("SERIAL0_PROTOCOL", INT8, 2),
    _p("SERIAL0_BAUD", INT32, 115),
    _p("MOT_SPIN_ARM", REAL32, 0.1),
    _p("MOT_SPIN_MIN", REAL32, 0.15),
    _p("SIM_SPEEDUP", REAL32, 1, read_only=True),
)

#: PX4 v1.14 multicopter (SI units); the same bindings where PX4 has the same meaning
PX4_PARAMS: tuple[ParamDef, ...] = (
    _p("MAV_SYS_ID", INT32, 1, binds="sysid", read_only=True),
    _p("MPC_XY_VEL_MAX", REAL32, 10, binds="max_speed_mps", minimum=0.5),
    _p("MPC_ACC_HOR_MAX", REAL32, 5, binds="max_accel_mps2", minimum=0.5),
    _p("MPC_XY_CRUISE", REAL32, 5),
    _p("MPC_Z_VEL_MAX_UP", REAL32, 3),
    _p("MPC_Z_VEL_MAX_DN", REAL32, 1.5),
    _p("MPC_LAND_SPEED", REAL32, 0.7, minimum=0.1),
    _p("MIS_TAKEOFF_ALT", REAL32, 2.5),
    _p("RTL_RETURN_ALT", REAL32, 60, minimum=0),
    _p("RTL_DESCEND_ALT", REAL32, 30),
    _p("RTL_LAND_DELAY", REAL32, 0),
    _p("COM_OF_LOSS_T", REAL32, 1.0),
    _p("COM_OBL_RC_ACT", INT32, 5),
    _p("NAV_DLL_ACT", INT32, 0),
    _p("GF_ACTION", INT32, 2),
)


class ParamStore:
    """One vehicle's parameters (see module doc); ``vehicle``: the object bound attributes live
    on (read at construction, written by :meth:`set`)."""

    def __init__(self, defs: Sequence[ParamDef], vehicle: Any = None) -> None:
        self._defs = list(defs)
        self._index = {d.name: i for i, d in enumerate(self._defs)}
        self._vehicle = vehicle
        self._values: dict[str, float] = {}
        for d in self._defs:
            value = d.default
            if d.binds is not None and vehicle is not None and hasattr(vehicle, d.binds):
                value = float(getattr(vehicle, d.binds)) / d.scale
            self._values[d.name] = self._typed(d, value)
        self.sets = 0

    def __len__(self) -> int:
        return len(self._defs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    @staticmethod
    def _typed(d: ParamDef, value: float) -> float:
        return float(round(value)) if d.ptype in _INTEGER_TYPES else float(value)

    def get(self, name: str, default: float | None = None) -> float:
        if name not in self._values:
            if default is None:
                raise KeyError(name)
            return default
        return self._values[name]

    def entry(self, key: int | str) -> tuple[int, ParamDef, float] | None:
        """(index, definition, value) by index or by name; None when there is none."""
        if isinstance(key, int):
            if not 0 <= key < len(self._defs):
                return None
            i = key
        else:
            got = self._index.get(key)
            if got is None:
                return None
            i = got
        d = self._defs[i]
        return i, d, self._values[d.name]

    def entries(self) -> list[tuple[int, ParamDef, float]]:
        return [(i, d, self._values[d.name]) for i, d in enumerate(self._defs)]

    def set(self, name: str, value: float) -> tuple[int, ParamDef, float] | None:
        """Store ``value`` (and apply a binding); the resulting entry, or None for an unknown
        name. A read-only parameter, a non-finite value or one below the minimum is refused:
        the entry is returned unchanged."""
        got = self.entry(name)
        if got is None:
            return None
        i, d, _ = got
        if d.read_only or not math.isfinite(value) or value < d.minimum:
            return got
        typed = self._typed(d, value)
        self._values[d.name] = typed
        self.sets += 1
        if d.binds is not None and self._vehicle is not None and d.binds != "sysid":
            setattr(self._vehicle, d.binds, typed * d.scale)
        return i, d, typed


def param_value_packet(
    encoder: Any, store: ParamStore, entry: tuple[int, ParamDef, float]
) -> bytes:
    i, d, value = entry
    return bytes(
        encoder.pack(
            "param_value",
            param_id=d.name.encode("ascii"),
            param_value=value,
            param_type=d.ptype,
            param_count=len(store),
            param_index=i,
        )
    )


__all__ = [
    "ARDUCOPTER_PARAMS",
    "PX4_PARAMS",
    "ParamDef",
    "ParamStore",
    "param_value_packet",
]
