"""PX4 as the companion sees it: targets only armed in OFFBOARD; a setpoint at the vehicle's
position and the hold altitude streams before OFFBOARD (PX4 refuses the switch without a stream
and leaves OFFBOARD when it stops), at 10 Hz; stop in AUTO.RTL, AUTO.LAND, AUTO.PRECLAND and
TERMINATION. Mode names are :func:`protocol.autopilot_modes.px4_mode_name`'s (``AUTO.LOITER``,
``POSCTL`` ...)."""

from __future__ import annotations

from typing import ClassVar

from companion.autopilot.base import Autopilot
from protocol.autopilot_modes import MAV_AUTOPILOT_PX4, PX4_MODES, decode_mode_name


class PX4(Autopilot):
    name: ClassVar[str] = "px4"
    mav_autopilot: ClassVar[int] = MAV_AUTOPILOT_PX4
    offboard_mode: ClassVar[str] = "OFFBOARD"
    target_modes: ClassVar[frozenset[str]] = frozenset({"OFFBOARD"})
    stop_modes: ClassVar[frozenset[str]] = frozenset(
        {"AUTO.RTL", "AUTO.LAND", "AUTO.PRECLAND", "TERMINATION"}
    )
    modes: ClassVar[dict[str, int]] = PX4_MODES
    streams_before_offboard: ClassVar[bool] = True
    # > 2 Hz is PX4's minimum; 10 Hz leaves room for a late packet or a busy host
    stream_rate_hz: ClassVar[float] = 10.0
    # real PX4 (SIH, v1.15): the local origin is 1.8-2.2 m below the ground; home is on it
    ground_from_home: ClassVar[bool] = True

    def mode_name(self, base_mode: int, custom_mode: int) -> str:
        return decode_mode_name(MAV_AUTOPILOT_PX4, base_mode, custom_mode)


__all__ = ["PX4"]
