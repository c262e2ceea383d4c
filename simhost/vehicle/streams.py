"""Per-connection stream rates (:class:`StreamSchedule`): every client of a vehicle has its own.

ArduPilot keeps the stream rates per MAVLink channel (``SRn_*``): a ground station's
REQUEST_DATA_STREAM or SET_MESSAGE_INTERVAL changes the rates of the link it came on, never the
companion computer's. A :class:`~simhost.vehicle.server.VehicleServer` keeps one schedule per
client (TCP connection or the GCS UDP endpoint), all starting from the personality's defaults.
"""

from __future__ import annotations

import math
from collections.abc import Mapping


def interval_of(rate_hz: float) -> float:
    """Seconds between two messages at ``rate_hz`` (0 or less: never)."""
    return 1.0 / rate_hz if rate_hz > 0 else math.inf


class StreamSchedule:
    """Rates and due times of the streamed messages of one connection."""

    def __init__(self, default_rates_hz: Mapping[int, float]) -> None:
        self._defaults = dict(default_rates_hz)
        self.intervals: dict[int, float] = {k: interval_of(v) for k, v in self._defaults.items()}
        self._next_due: dict[int, float] = {}

    def streams(self, msg_id: int) -> bool:
        return msg_id in self._defaults

    def set_rate(self, msg_id: int, rate_hz: float | None) -> bool:
        """Set a stream's rate (None: the default; 0: stop). False for a message not streamed."""
        if msg_id not in self._defaults:
            return False
        if rate_hz is None:
            rate_hz = self._defaults[msg_id]
        self.intervals[msg_id] = interval_of(rate_hz)
        self._next_due[msg_id] = 0.0
        return True

    def rate_hz(self, msg_id: int) -> float:
        interval = self.intervals.get(msg_id, math.inf)
        return 0.0 if not math.isfinite(interval) else 1.0 / interval

    def due(self, msg_id: int, now: float) -> bool:
        """Whether ``msg_id`` is due now; if so its next time is scheduled (keeping the cadence;
        after a pause, or the first time, restarting from now)."""
        interval = self.intervals.get(msg_id, math.inf)
        if not math.isfinite(interval):
            return False
        due = self._next_due.get(msg_id, 0.0)
        if now < due:
            return False
        self._next_due[msg_id] = due + interval if now - due < interval else now + interval
        return True


__all__ = ["StreamSchedule", "interval_of"]
