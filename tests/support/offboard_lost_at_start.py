"""``python -m tests.support.offboard_lost_at_start mission ...``: the simhost's mission, where
the built-in PX4's vehicle FY01 leaves OFFBOARD for Hold right after the ground station's
OFFBOARD step was accepted (as PX4's offboard-loss failsafe did when its companion was starved of
the CPU before the first round: a fresh-clone ``make test``). The mode change goes over the
ground station's own link, to the vehicle; nothing in the mission is replaced."""

from __future__ import annotations

import sys
from typing import Any

from simhost.vehicle import px4

LOSES_OFFBOARD_SYSID = 2  # FY01

_offboard = px4.PX4._offboard


def _offboard_then_hold(self: px4.PX4, link: Any, timeout_s: float) -> int:
    result = _offboard(self, link, timeout_s)
    if result == 0 and link.target_system == LOSES_OFFBOARD_SYSID:
        main, sub = self.mode_params("AUTO.LOITER")
        link.set_custom_mode(main, sub, timeout_s=timeout_s)
    return result


if __name__ == "__main__":
    px4.PX4._offboard = _offboard_then_hold  # type: ignore[method-assign]
    from simhost.cli import main

    sys.exit(main())
