"""What a client knows about its vehicle (:class:`VehicleState`) and the target gate of the link.

:func:`validate_target` is the last check before a position target goes on the wire: finite and
representable as float32, returned float32-rounded (what the vehicle will receive).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from protocol.mavlink.codec import float32

_FLOAT32_MAX = 3.4028234663852886e38


@dataclass(frozen=True)
class VehicleState:
    """What a client knows about its vehicle; a snapshot, replaced on every update."""

    sysid: int
    compid: int
    armed: bool
    mode: str
    custom_mode: int
    base_mode: int
    system_status: int
    vehicle_type: int
    autopilot: int
    position_ned: tuple[float, float, float] | None = None
    velocity_ned: tuple[float, float, float] | None = None
    connected: bool = True
    last_heartbeat_monotonic_s: float = 0.0

    @property
    def guided(self) -> bool:
        return self.mode in ("GUIDED", "OFFBOARD")


class InvalidTarget(ValueError):
    """A position target that must never reach a flight controller (NaN, inf, float32 overflow)."""

    def __init__(self, name: str, value: object, why: str) -> None:
        self.name = name
        self.value = value
        super().__init__(f"refusing position target: {name}={value!r} {why}")


def validate_target(north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
    """The float32-rounded target, or :class:`InvalidTarget` naming the bad component."""
    out = []
    for name, v in (("north_m", north_m), ("east_m", east_m), ("down_m", down_m)):
        try:
            fv = float(v)
        except (TypeError, ValueError) as exc:
            raise InvalidTarget(name, v, "is not a number") from exc
        if not math.isfinite(fv):
            raise InvalidTarget(name, v, "is not finite")
        if abs(fv) > _FLOAT32_MAX:
            raise InvalidTarget(name, v, "overflows float32")
        f32 = float32(fv)
        if not math.isfinite(f32):
            raise InvalidTarget(name, v, "overflows float32")
        out.append(f32)
    return (out[0], out[1], out[2])


__all__ = ["InvalidTarget", "VehicleState", "validate_target"]
