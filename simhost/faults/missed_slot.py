"""``--miss-slot K@SLOT`` (silent missions): companion K stalls through slot SLOT.

Just before slot SLOT begins (``simhost.silent.HOOK_LEAD_S``, after K's last deadline) the
companion process is stopped (SIGSTOP: no thread of it runs, as in a frozen onboard computer),
and continued once the slot has ended. It must not act on anything of the slot it slept through
(its queued observations are stale), name the slot it missed (``slot_missed`` log line,
``slots_missed`` counter) and take up the slot its clock says is current.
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
class MissedSlot(Fault):
    uav: int
    round: int

    option: ClassVar[str] = "--miss-slot"
    metavar: ClassVar[str] = "K@SLOT"
    help: ClassVar[str] = (
        "silent missions: companion K stalls (SIGSTOP) through slot SLOT, then goes on"
    )
    repeatable: ClassVar[bool] = True
    plan_key: ClassVar[str] = "missed_slots"
    timings: ClassVar[frozenset[str]] = frozenset({"slotted"})
    rows: ClassVar[dict[str, RowKind]] = {
        "missed_slot": RowKind(
            "silent mission: a companion stalled through one slot (SIGSTOP)",
            final_as_undisturbed=False,
            timing="slotted",
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> MissedSlot:
        k, r, opt = parse_at(cls.option, str(text))
        if opt is not None:
            raise FaultSpecError(f"{cls.option}: expected K@SLOT, got {text!r}")
        return cls(k, r)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, n_drones, n_rounds)
        if not cfg.companions.spawn:
            raise FaultSpecError(f"{self.option} needs companions started by the mission")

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
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        plan = rep.get("faults", {}).get("plan", {}).get(cls.plan_key, [])
        missed = rep.get("summary", {}).get("slots_missed", {})
        lines = []
        for f in plan:
            k, r = int(f["uav"]), int(f["round"])
            gone = missed.get(str(k), [])
            checks[f"the report names slot {r} missed by FY{k:02d}"] = r in gone
            checks[f"FY{k:02d} missed no slot but {r} (and at most the next)"] = set(gone) <= {
                r,
                r + 1,
            }
            lines.append(f"FY{k:02d} stalled through slot {r}; slots missed {gone}")
        final = rep.get("summary", {}).get("final_max_error_m")
        checks["the mission converged"] = final is not None and final <= CONVERGED_M
        half = silent_checks(rep, checks)
        return Evidence("; ".join(lines) + f"; final max error {final:.2e} m", len(plan), half)
