"""What the flight-controller faults do through the ground station and watch on the companions:
change a vehicle's mode with its personality's numbers, re-engage the offboard mode the way an
operator does (PX4 refuses OFFBOARD until the companion's setpoints stream: ask again every
0.25 s), and wait for a companion's reported state."""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from protocol import mavlink as mav
from simhost.faults.base import FaultSpecError

if TYPE_CHECKING:
    from simhost.faults.base import FaultContext

_AT_VALUE = re.compile(r"^(\d+)@(\d+)(?::([\w.]+))?$")


def parse_at_value(option: str, text: str) -> tuple[int, int, str | None]:
    """``K@ROUND[:VALUE]`` (VALUE may hold dots: ``AUTO.LOITER``, ``1.5``)."""
    m = _AT_VALUE.match(str(text).strip())
    if not m:
        raise FaultSpecError(f"{option}: expected K@ROUND[:VALUE], got {text!r}")
    return int(m.group(1)), int(m.group(2)), m.group(3)


def companion_state(ctx: FaultContext, k: int) -> tuple[str | None, str | None, int]:
    """``(state, detail, seq)`` of companion ``k``'s latest status (None, None, -1 without)."""
    st = ctx.conductor.latest.get(k)
    if st is None:
        return None, None, -1
    return st.state, st.detail, st.seq


def wait_companion(
    ctx: FaultContext, k: int, pred: Callable[[str, str | None], bool], timeout_s: float
) -> tuple[bool, float, str | None, str | None]:
    """Wait until companion ``k`` reports a state ``pred(state, detail)`` accepts;
    ``(seen, seconds, state, detail)``."""
    t0 = time.monotonic()

    def ok() -> bool:
        state, detail, _ = companion_state(ctx, k)
        return state is not None and pred(state, detail)

    seen = ctx.wait(ok, timeout_s)
    state, detail, _ = companion_state(ctx, k)
    return seen, round(time.monotonic() - t0, 3), state, detail


def companion_ready(state: str, _detail: str | None = None) -> bool:
    """The companion takes rounds again (not starting / waiting / failsafe / stopped)."""
    from simhost.conductor import NOT_READY_STATES  # lazily: the attack process has no Zenoh

    return state not in NOT_READY_STATES


def command_mode(ctx: FaultContext, k: int, name: str, timeout_s: float = 2.0) -> int:
    """Ask vehicle ``k`` for mode ``name`` (its personality's numbers) over the GCS link."""
    return ctx.fleet.personality.command_mode(ctx.conductor.gcs_link(k), name, timeout_s)


def reengage(ctx: FaultContext, k: int, timeout_s: float = 10.0) -> tuple[int, float]:
    """Switch vehicle ``k`` back to its offboard mode, asking again every 0.25 s while it answers
    TEMPORARILY_REJECTED (PX4 without a setpoint stream yet); ``(last result, seconds)``."""
    p = ctx.fleet.personality
    t0 = time.monotonic()
    while True:
        result = command_mode(ctx, k, p.offboard_mode)
        if result != mav.MAV_RESULT_TEMPORARILY_REJECTED or time.monotonic() - t0 > timeout_s:
            return result, round(time.monotonic() - t0, 3)
        time.sleep(0.25)


def moved_m(before: object, after: object) -> float:
    """Largest coordinate change between two NED positions (m)."""
    return float(max(abs(float(a) - float(b)) for a, b in zip(before, after, strict=True)))  # type: ignore[call-overload]


__all__ = [
    "command_mode",
    "companion_ready",
    "companion_state",
    "moved_m",
    "parse_at_value",
    "reengage",
    "wait_companion",
]
