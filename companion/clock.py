"""Injected clock for the companion's adapters (the pure core never reads time)."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def monotonic(self) -> float: ...
    def wall(self) -> float: ...


class SystemClock:
    """``time.monotonic`` for intervals and timeouts, ``time.time`` for timestamps."""

    def monotonic(self) -> float:
        return time.monotonic()

    def wall(self) -> float:
        return time.time()


class OffsetClock:
    """A clock whose wall time reads ``offset_s`` seconds off ``base``'s (``monotonic`` is
    unchanged: intervals stay exact). It stands for a companion whose time source is wrong by
    ``offset_s``: ``emcon-companion --clock-offset-s`` (the simhost's ``--clock-offset`` fault)."""

    def __init__(self, offset_s: float, base: Clock | None = None) -> None:
        self.offset_s = float(offset_s)
        self._base: Clock = base if base is not None else SystemClock()

    def monotonic(self) -> float:
        return self._base.monotonic()

    def wall(self) -> float:
        return self._base.wall() + self.offset_s
