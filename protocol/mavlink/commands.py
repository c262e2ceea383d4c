"""COMMAND_LONG helpers of a client link (set a mode, arm, disarm, take off, set a message
interval), written over :meth:`CommandHelpers.command_long`, which
:class:`~protocol.mavlink.client.MavlinkLink` implements (send, wait for the COMMAND_ACK)."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

from protocol.autopilot_modes import COPTER_MODES
from protocol.mavlink.constants import (
    ARM_FORCE_MAGIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
)


class CommandHelpers(ABC):
    """Named commands; each returns the COMMAND_ACK result (TimeoutError without an ack)."""

    @abstractmethod
    def command_long(
        self,
        command: int,
        *params: float,
        timeout_s: float = 2.0,
        target_component: int | None = None,
    ) -> int:
        """Send COMMAND_LONG and return the COMMAND_ACK result; TimeoutError without an ack."""

    def set_mode(self, mode: str, timeout_s: float = 2.0) -> int:
        """DO_SET_MODE (176) with param1 = 1 (custom mode) and param2 = the ArduCopter number."""
        try:
            number = COPTER_MODES[mode.upper()]
        except KeyError as exc:
            raise ValueError(
                f"unknown ArduCopter mode {mode!r}; known: {sorted(COPTER_MODES)}"
            ) from exc
        return self.set_custom_mode(number, timeout_s=timeout_s)

    def set_custom_mode(
        self, main_mode: int, sub_mode: int | None = None, *, timeout_s: float = 2.0
    ) -> int:
        """DO_SET_MODE (176): param1 = 1 (custom mode), param2 = ``main_mode`` (ArduPilot: the
        mode number; PX4: the main mode), param3 = ``sub_mode`` when given (PX4's sub mode)."""
        params = [float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main_mode)]
        if sub_mode is not None:
            params.append(float(sub_mode))
        return self.command_long(MAV_CMD_DO_SET_MODE, *params, timeout_s=timeout_s)

    def arm(self, timeout_s: float = 2.0, *, force: bool = False) -> int:
        return self.command_long(
            MAV_CMD_COMPONENT_ARM_DISARM,
            1.0,
            ARM_FORCE_MAGIC if force else 0.0,
            timeout_s=timeout_s,
        )

    def disarm(self, timeout_s: float = 2.0, *, force: bool = False) -> int:
        return self.command_long(
            MAV_CMD_COMPONENT_ARM_DISARM,
            0.0,
            ARM_FORCE_MAGIC if force else 0.0,
            timeout_s=timeout_s,
        )

    def takeoff(self, altitude_m: float, timeout_s: float = 2.0) -> int:
        if not (math.isfinite(altitude_m) and 0 < altitude_m < 10_000):
            raise ValueError(f"takeoff altitude_m must be in (0, 10000), got {altitude_m!r}")
        return self.command_long(
            MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, float(altitude_m), timeout_s=timeout_s
        )

    def request_message_interval(
        self, message_id: int, interval_us: int, timeout_s: float = 2.0
    ) -> int:
        return self.command_long(
            MAV_CMD_SET_MESSAGE_INTERVAL, float(message_id), float(interval_us), timeout_s=timeout_s
        )


__all__ = ["CommandHelpers"]
