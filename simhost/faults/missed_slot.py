"""``--miss-slot K@SLOT`` (silent missions): companion K stalls through slot SLOT.

Just before slot SLOT begins (``simhost.silent.HOOK_LEAD_S``, after K's last deadline) the
companion process is stopped (SIGSTOP: no thread of it runs, as in a frozen onboard computer),
and continued once the slot has ended. It must not act on anything of the slot it slept through
(its queued observations are stale), name the slot it missed (``slot_missed`` log line,
``slots_missed`` counter) and take up the slot its clock says is current.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from simhost.faults.base import FaultContext, RowKind
from simhost.faults.slot_companion import SlotCompanionFault


@dataclass
class MissedSlot(SlotCompanionFault):
    option: ClassVar[str] = "--miss-slot"
    help: ClassVar[str] = (
        "silent missions: companion K stalls (SIGSTOP) through slot SLOT, then goes on"
    )
    plan_key: ClassVar[str] = "missed_slots"
    rows: ClassVar[dict[str, RowKind]] = {
        "missed_slot": RowKind(
            "silent mission: a companion stalled through one slot (SIGSTOP)",
            final_as_undisturbed=False,
            timing="slotted",
        ),
    }

    def __post_init__(self) -> None:
        self._ctx: FaultContext | None = None
        self._paused = False

    def install(self, ctx: FaultContext) -> None:
        self._ctx = ctx
        self._paused = False

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round or ctx.companions is None:
            return
        pid = ctx.companions.pause(self.uav)
        self._paused = pid is not None
        ctx.record("companion_stalled", uav=self.uav, round=self.round, pid=pid)

    def after_round(self, r: int, ctx: FaultContext) -> None:
        if r == self.round:
            self._resume(ctx)

    def _resume(self, ctx: FaultContext) -> None:
        if self._paused and ctx.companions is not None:
            self._paused = False
            pid = ctx.companions.resume(self.uav)
            ctx.record("companion_resumed", uav=self.uav, round=self.round, pid=pid)

    def close(self) -> None:
        if self._ctx is not None:
            self._resume(self._ctx)

    @classmethod
    def slot_checks(
        cls, k: int, r: int, gone: list[int], rep: dict[str, Any], checks: dict[str, bool]
    ) -> str:
        checks[f"the report names slot {r} missed by FY{k:02d}"] = r in gone
        checks[f"FY{k:02d} missed no slot but {r} (and at most the next)"] = set(gone) <= {
            r,
            r + 1,
        }
        return f"FY{k:02d} stalled through slot {r}; slots missed {gone}"
