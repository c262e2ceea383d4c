"""``--clock-offset K:SECONDS`` (silent missions): companion K's clock reads SECONDS off.

The companion is started with ``--clock-offset-s SECONDS`` (:class:`companion.clock.OffsetClock`):
every slot begins and ends that much early (positive) or late (negative) for it. Within the
guard (0.25 s by default, specified for ±0.2 s) the mission must still equal its plan: a
receiver whose clock runs ahead waits for its slot's observation, one whose clock runs behind
keeps the observation that came "early" and still settles by the true slot's end.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.evidence import companion_events, live_equals_plan, silent_checks
from simhost.faults.base import Evidence, Fault, FaultSpecError, MissionSettings, RowKind

if TYPE_CHECKING:
    from simhost.evidence import CaseRun

_SPEC = re.compile(r"^(\d+):([+-]?\d+(?:\.\d*)?(?:[eE][+-]?\d+)?)$")
MAX_OFFSET_S = 10.0


@dataclass
class ClockOffset(Fault):
    uav: int
    offset_s: float

    option: ClassVar[str] = "--clock-offset"
    metavar: ClassVar[str] = "K:SECONDS"
    help: ClassVar[str] = "silent missions: companion K's clock reads SECONDS off (e.g. 3:-0.2)"
    repeatable: ClassVar[bool] = True
    plan_key: ClassVar[str] = "clock_offsets"
    timings: ClassVar[frozenset[str]] = frozenset({"slotted"})
    rows: ClassVar[dict[str, RowKind]] = {
        "clock_offset": RowKind(
            "silent mission: companion clocks offset by up to ±0.2 s, slot at its documented "
            "minimum",
            timing="slotted",
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> ClockOffset:
        m = _SPEC.match(str(text).strip())
        if not m:
            raise FaultSpecError(f"{cls.option}: expected K:SECONDS (e.g. 3:-0.2), got {text!r}")
        offset = float(m.group(2))
        if not (math.isfinite(offset) and abs(offset) <= MAX_OFFSET_S):
            raise FaultSpecError(f"{cls.option}: |SECONDS| must be <= {MAX_OFFSET_S}, got {offset}")
        return cls(int(m.group(1)), offset)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        if not 0 <= self.uav < n_drones:
            raise FaultSpecError(f"{self.option} {self.text}: drone outside 0..{n_drones - 1}")

    def companion_args(self, k: int) -> tuple[str, ...]:
        return ("--clock-offset-s", repr(self.offset_s)) if k == self.uav else ()

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        plan = rep.get("faults", {}).get("plan", {}).get(cls.plan_key, [])
        want = {int(f["uav"]): float(f["offset_s"]) for f in plan}
        seen: dict[int, float] = {}
        for k, evs in companion_events(run.out).items():
            for e in evs:
                if e.get("event") == "mission" and k in want:
                    seen[k] = float(e.get("clock_offset_s", 0.0))
        checks["every offset applied (companion log)"] = bool(want) and seen == want
        checks["live = plan every slot"] = live_equals_plan(rep)
        states = {st for r in rep["rounds"] for st in r["states"].values()}
        checks["every receiver report done"] = states <= {"done"}
        half = silent_checks(rep, checks)
        s = rep.get("summary", {})
        happened = (
            ", ".join(f"FY{k:02d} {v:+.2f} s" for k, v in sorted(want.items()))
            + f": {s.get('rounds_completed')} slots of {rep.get('timing', {}).get('slot_s')} s, "
            f"max live-planned {s.get('max_live_vs_planned_m')} m, {s.get('held_late', 0)} held, "
            f"{s.get('radio_during_silence')} radio publications during the silence"
        )
        return Evidence(happened, len(want), half)
