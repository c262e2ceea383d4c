"""Hold trim: make the autopilot's own position estimate sit on the intended point.

A real ArduCopter holding a GUIDED position target rests a little off it by its own estimate:
measured on ArduCopter 4.7 SITL, LOCAL_POSITION_NED settles 1.5-2.5 cm from the target (its
EKF velocity reads ~2 cm/s at rest and the position loop, P = 1/s, balances that bias with a
~2 cm offset), steadily, for every vehicle. The companion's rounds assume the vehicle is where
it was sent; for FY00 and FY01, which never receive (they are the references), nothing else
would ever remove that offset, and every receiver's fix inherits it.

:class:`HoldTrim` watches the estimate while the vehicle rests and moves the *streamed* target by
the mean residual (gain :data:`GAIN`, dead band :data:`DEADBAND_M`, at most :data:`MAX_TRIM_M`,
one step per :data:`INTERVAL_S`), so the estimate converges onto the intended point. The round
logic keeps the intended point (what it reports and measures from); only the wire carries the
trim. Off unless asked (``emcon-companion --hold-trim``; SITL missions pass it): the built-in
vehicles hold their targets exactly and never see it.

Pure: times are given, nothing is imported from clocks or transports.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

GAIN = 0.5
DEADBAND_M = 0.008
MAX_TRIM_M = 0.10
INTERVAL_S = 4.0  # wall seconds between steps (the controller answers over several seconds)
WINDOW_S = 1.0  # the residual is the mean over this window, every sample at rest
REST_SPEED_M_S = 0.04
MIN_SAMPLES = 5


@dataclass
class HoldTrim:
    trim: tuple[float, float] = (0.0, 0.0)  # (east, north) added to the intended point
    steps: int = 0
    _samples: deque[tuple[float, float, float, float]] = field(default_factory=deque)
    _last_step_s: float = -math.inf

    def observe(self, t_s: float, east_m: float, north_m: float, speed_m_s: float) -> None:
        self._samples.append((t_s, east_m, north_m, speed_m_s))
        while self._samples and self._samples[0][0] < t_s - WINDOW_S:
            self._samples.popleft()

    def reset_window(self) -> None:
        """A new target was sent: the samples so far show the move, not the rest."""
        self._samples.clear()

    def step(self, t_s: float, intended: tuple[float, float]) -> tuple[float, float] | None:
        """The new trim when one is due, else None."""
        if t_s - self._last_step_s < INTERVAL_S or len(self._samples) < MIN_SAMPLES:
            return None
        if any(s[3] >= REST_SPEED_M_S for s in self._samples):
            return None
        n = len(self._samples)
        ee = intended[0] - sum(s[1] for s in self._samples) / n
        en = intended[1] - sum(s[2] for s in self._samples) / n
        if math.hypot(ee, en) < DEADBAND_M or math.hypot(ee, en) > 3 * MAX_TRIM_M:
            return None  # on the point already, or not resting near it (a move, a pilot)
        te, tn = self.trim[0] + GAIN * ee, self.trim[1] + GAIN * en
        r = math.hypot(te, tn)
        if r > MAX_TRIM_M:
            te, tn = te * MAX_TRIM_M / r, tn * MAX_TRIM_M / r
        self.trim = (te, tn)
        self.steps += 1
        self._last_step_s = t_s
        self._samples.clear()
        return self.trim
