"""``--start-late K@SLOT`` (silent missions): companion K starts only when slot SLOT begins.

It is not started with the others, so it never gets the pre-mission brief: it is started with
``--mission DIR/mission.json`` and joins the schedule at the slot its clock says is current (a
companion needs a second or more to start, so it misses SLOT and perhaps a few more). The slots
it missed are logged by it (``slot_missed``) and named by the report
(``summary.slots_missed``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from simhost.faults.base import FaultContext, FaultSpecError, RowKind
from simhost.faults.slot_companion import SlotCompanionFault


@dataclass
class LateStart(SlotCompanionFault):
    option: ClassVar[str] = "--start-late"
    help: ClassVar[str] = (
        "silent missions: start companion K only when slot SLOT begins (it reads the mission "
        "file and joins at the current slot)"
    )
    plan_key: ClassVar[str] = "late_starts"
    rows: ClassVar[dict[str, RowKind]] = {
        "late_start": RowKind(
            "silent mission: a companion started 5 slots late (joins at the current slot)",
            final_as_undisturbed=False,
            timing="slotted",
        ),
    }

    def defers_spawn(self, k: int) -> bool:
        return k == self.uav

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        if ctx.companions is None:
            raise FaultSpecError(f"{self.option} needs companions started by the mission")
        pid = ctx.companions.spawn(self.uav)
        ctx.record("late_start", uav=self.uav, round=self.round, pid=pid)

    @classmethod
    def slot_checks(
        cls, k: int, r: int, gone: list[int], rep: dict[str, Any], checks: dict[str, bool]
    ) -> str:
        joined = min((s for s in range(len(rep["rounds"])) if s not in gone), default=None)
        checks[f"the report names FY{k:02d}'s missed slots (0..{r - 1} at least)"] = gone[
            :r
        ] == list(range(r))
        checks[f"FY{k:02d} joined and reported every slot after"] = joined is not None and (
            gone == list(range(joined))
        )
        return f"FY{k:02d} started at slot {r}, missed slots {gone}, joined at {joined}"
