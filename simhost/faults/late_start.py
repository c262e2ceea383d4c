"""``--start-late K@SLOT`` (silent missions): companion K starts only when slot SLOT begins.

It is not started with the others, so it never gets the pre-mission brief: it is started with
``--mission DIR/mission.json`` and joins the schedule at the slot its clock says is current (a
companion needs a second or more to start, so it misses SLOT and perhaps a few more). The slots
it missed are logged by it (``slot_missed``) and named by the report
(``summary.slots_missed``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.evidence import CONVERGED_M, silent_checks
from simhost.faults.base import (
    Evidence,
    Fault,
    FaultContext,
    FaultSpecError,
    MissionSettings,
    RowKind,
)
from simhost.faults.spec import check_drone_round, parse_at

if TYPE_CHECKING:
    from simhost.evidence import CaseRun


@dataclass
class LateStart(Fault):
    uav: int
    round: int

    option: ClassVar[str] = "--start-late"
    metavar: ClassVar[str] = "K@SLOT"
    help: ClassVar[str] = (
        "silent missions: start companion K only when slot SLOT begins (it reads the mission "
        "file and joins at the current slot)"
    )
    repeatable: ClassVar[bool] = True
    plan_key: ClassVar[str] = "late_starts"
    timings: ClassVar[frozenset[str]] = frozenset({"slotted"})
    rows: ClassVar[dict[str, RowKind]] = {
        "late_start": RowKind(
            "silent mission: a companion started 5 slots late (joins at the current slot)",
            final_as_undisturbed=False,
            timing="slotted",
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> LateStart:
        k, r, opt = parse_at(cls.option, str(text))
        if opt is not None:
            raise FaultSpecError(f"{cls.option}: expected K@SLOT, got {text!r}")
        return cls(k, r)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, n_drones, n_rounds)
        if not cfg.companions.spawn:
            raise FaultSpecError(f"{self.option} needs companions started by the mission")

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
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        plan = rep.get("faults", {}).get("plan", {}).get(cls.plan_key, [])
        missed = rep.get("summary", {}).get("slots_missed", {})
        lines = []
        for f in plan:
            k, r = int(f["uav"]), int(f["round"])
            gone = missed.get(str(k), [])
            joined = min((s for s in range(len(rep["rounds"])) if s not in gone), default=None)
            checks[f"the report names FY{k:02d}'s missed slots (0..{r - 1} at least)"] = gone[
                :r
            ] == list(range(r))
            checks[f"FY{k:02d} joined and reported every slot after"] = joined is not None and (
                gone == list(range(joined))
            )
            lines.append(f"FY{k:02d} started at slot {r}, missed slots {gone}, joined at {joined}")
        final = rep.get("summary", {}).get("final_max_error_m")
        checks["the mission converged"] = final is not None and final <= CONVERGED_M
        half = silent_checks(rep, checks)
        return Evidence("; ".join(lines) + f"; final max error {final:.2e} m", len(plan), half)
