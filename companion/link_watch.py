"""Watching the MAVLink link itself: losses and reconnections of the flight-controller link
(a serial device unplugged, a pty closed, a TCP reset), logged and counted.

:class:`LinkWatch` is polled by the worker every tick (:meth:`VehicleWatch._tick`). It logs
``mavlink_link_lost`` when the link goes down and ``mavlink_link_restored`` (with the outage in
seconds and the failed opens meanwhile) when a new connection is up, and keeps three counters in
the companion's ``counters`` (so every status carries them): ``mavlink_link_lost``,
``mavlink_link_restored``, ``mavlink_connect_failures``. A reconnection makes the companion
treat its vehicle as not ready until the vehicle's state has been read again on the new
connection (:class:`protocol.mavlink.MavlinkLink` pauses the target stream meanwhile), and
resume a target only if the vehicle is seen holding it (:func:`holds_target`).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from companion.logs import JsonLogger
    from protocol.mavlink import MavlinkLink

# A vehicle seen within this of the last target after a reconnection still holds it.
RESUME_TOLERANCE_M = 1.0


def holds_target(
    position_ned: tuple[float, float, float],
    target_ned: tuple[float, float, float],
    tolerance_m: float = RESUME_TOLERANCE_M,
) -> bool:
    """True when the vehicle (NED) is within ``tolerance_m`` of the target horizontally and
    vertically: after a reconnection the target is what the vehicle still holds, not stale."""
    dxy = math.hypot(position_ned[0] - target_ned[0], position_ned[1] - target_ned[1])
    return dxy <= tolerance_m and abs(position_ned[2] - target_ned[2]) <= tolerance_m


class LinkWatch:
    """Edges of the link's up/down state (see the module docstring)."""

    def __init__(self, link: MavlinkLink, log: JsonLogger, counters: dict[str, int]) -> None:
        self.link = link
        self.log = log
        self.counters = counters
        self._generation = 0
        self._up = False
        self._down_since_s: float | None = None
        self._failures_at_loss = 0
        self.outages_s: list[float] = []  # each outage, lost to restored (s)

    def poll(self) -> bool:
        """Log and count a change; True once per reconnection (a connection after a loss)."""
        link = self.link
        up, gen = link.connected, link.generation
        failures = int(link.counters.get("connect_failures", 0))
        if failures:
            self.counters["mavlink_connect_failures"] = failures
        if self._up and (not up or gen != self._generation):
            self._up = False
            lost = link.lost_at_monotonic_s
            self._down_since_s = lost if lost is not None else time.monotonic()
            self._failures_at_loss = failures
            self.counters["mavlink_link_lost"] = self.counters.get("mavlink_link_lost", 0) + 1
            self.log.warning(
                "mavlink_link_lost",
                url=str(link.url),
                error=link.last_error,
                losses=self.counters["mavlink_link_lost"],
            )
        if up and not self._up:
            reconnected = self._generation > 0
            self._up, self._generation = True, gen
            if not reconnected:
                self.log.info("mavlink_link_up", url=str(link.url), failed_opens=failures)
                return False
            since = self._down_since_s
            outage = None if since is None else round(time.monotonic() - since, 3)
            if outage is not None:
                self.outages_s.append(outage)
            self.counters["mavlink_link_restored"] = (
                self.counters.get("mavlink_link_restored", 0) + 1
            )
            self.log.warning(
                "mavlink_link_restored",
                url=str(link.url),
                outage_s=outage,
                failed_opens=failures - self._failures_at_loss,
                restored=self.counters["mavlink_link_restored"],
            )
            return True
        return False


__all__ = ["RESUME_TOLERANCE_M", "LinkWatch", "holds_target"]
