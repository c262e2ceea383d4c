"""When the companion asks its vehicle for the position stream again (pure; times passed in).

The companion asks for LOCAL_POSITION_NED at ``interval_s`` (0.1 s: 10 Hz) when it connects. A
ground station on the same vehicle may change that (ArduPilot: REQUEST_DATA_STREAM sets a
whole group's rate, also to 0; PX4 and ArduPilot: SET_MESSAGE_INTERVAL). :meth:`StreamWatch.due`
notices within 1 s and says why:

* **stopped**: no message for ``gap_factor`` (3) intervals, at least ``min_gap_s`` (0.3 s);
* **slowed**: fewer than ``min_fraction`` (70 %) of the messages asked for in the last
  ``window_s`` (1 s), judged only once a whole window has passed since the last request.

Requests are at least ``retry_s`` (0.5 s) apart, so a vehicle that ignores them is not flooded.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field


@dataclass
class StreamWatch:
    interval_s: float = 0.1
    window_s: float = 1.0
    min_fraction: float = 0.7
    gap_factor: float = 3.0
    min_gap_s: float = 0.3
    retry_s: float = 0.5
    requests: int = field(default=0, init=False)  # re-requests made (not the first request)
    _times: deque[float] = field(default_factory=deque, init=False)
    _last_request_s: float | None = field(default=None, init=False)

    def on_message(self, t_s: float) -> None:
        self._times.append(t_s)
        self._trim(t_s)

    def on_request(self, t_s: float, *, first: bool = False) -> None:
        self._last_request_s = t_s
        if not first:
            self.requests += 1

    def _trim(self, t_s: float) -> None:
        while self._times and self._times[0] < t_s - self.window_s:
            self._times.popleft()

    def rate_hz(self, t_s: float) -> float:
        """Messages per second over the last window."""
        self._trim(t_s)
        return len(self._times) / self.window_s

    def due(self, t_s: float) -> str | None:
        """Why the stream must be asked for again now (None: it is as asked, or a request was
        made less than ``retry_s`` ago). The first call only starts the clock."""
        if self._last_request_s is None:
            self._last_request_s = t_s  # the link asked when it connected
            return None
        since_request = t_s - self._last_request_s
        if since_request < self.retry_s:
            return None
        self._trim(t_s)
        ref = self._last_request_s
        if self._times:
            ref = max(ref, self._times[-1])
        gap = t_s - ref
        if gap > max(self.min_gap_s, self.gap_factor * self.interval_s):
            return f"no LOCAL_POSITION_NED for {gap:.2f} s"
        if since_request >= self.window_s:
            rate = self.rate_hz(t_s)
            want = 1.0 / self.interval_s
            if rate < self.min_fraction * want:
                return f"LOCAL_POSITION_NED at {rate:.1f} Hz, asked for {want:g} Hz"
        return None


__all__ = ["StreamWatch"]
