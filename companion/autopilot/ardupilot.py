"""ArduPilot (ArduCopter) as the companion sees it: targets only armed in GUIDED, no setpoint
stream before GUIDED (ArduCopter holds a position target indefinitely), stop in RTL, LAND and
SMART_RTL."""

from __future__ import annotations

from typing import ClassVar

from companion.autopilot.base import Autopilot
from protocol.autopilot_modes import COPTER_MODES, MAV_AUTOPILOT_ARDUPILOTMEGA, decode_mode_name


class ArduPilot(Autopilot):
    name: ClassVar[str] = "ardupilot"
    mav_autopilot: ClassVar[int] = MAV_AUTOPILOT_ARDUPILOTMEGA
    offboard_mode: ClassVar[str] = "GUIDED"
    target_modes: ClassVar[frozenset[str]] = frozenset({"GUIDED"})
    stop_modes: ClassVar[frozenset[str]] = frozenset({"RTL", "LAND", "SMART_RTL"})
    modes: ClassVar[dict[str, int]] = COPTER_MODES
    streams_before_offboard: ClassVar[bool] = False

    def mode_name(self, base_mode: int, custom_mode: int) -> str:
        return decode_mode_name(MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode, custom_mode)


__all__ = ["ArduPilot"]
