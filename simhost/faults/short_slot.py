"""``--short-slot K@SLOT[:LEFT_S]`` (silent missions): slot SLOT is too short for drone K's move.

Drone K's own sensor gives its first fix of slot SLOT only ``LEFT_S`` (0.05 s) before K's move
deadline (a sensor publish filter holds back every earlier observation of that slot): less than
a move needs (seeing it settled alone takes 0.15 s). The companion must hold, report the slot
``held_late`` without sending the target (no half move), and catch up in its next receive slot.
"""

from __future__ import annotations

import json
import re
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.evidence import CONVERGED_M, next_receive_slot, position_in, silent_checks
from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.spec import check_drone_round

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings
    from simhost.sensor_service import PutFn

_SPEC = re.compile(r"^(\d+)@(\d+)(?::(\d+(?:\.\d*)?))?$")


@dataclass
class ShortSlot(Fault):
    uav: int
    round: int
    left_s: float = 0.05

    option: ClassVar[str] = "--short-slot"
    metavar: ClassVar[str] = "K@SLOT[:LEFT_S]"
    help: ClassVar[str] = (
        "silent missions: drone K's first fix of slot SLOT comes only LEFT_S (0.05) s before "
        "its move deadline, too late for the move"
    )
    repeatable: ClassVar[bool] = True
    plan_key: ClassVar[str] = "short_slots"
    timings: ClassVar[frozenset[str]] = frozenset({"slotted"})
    rows: ClassVar[dict[str, RowKind]] = {
        "short_slot": RowKind(
            "silent mission: a slot too short for a drone's move (its fix 0.05 s before the "
            "deadline)",
            final_as_undisturbed=False,
            timing="slotted",
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> ShortSlot:
        m = _SPEC.match(str(text).strip())
        if not m:
            raise FaultSpecError(f"{cls.option}: expected K@SLOT[:LEFT_S], got {text!r}")
        left = float(m.group(3)) if m.group(3) else 0.05
        return cls(int(m.group(1)), int(m.group(2)), left)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, n_drones, n_rounds)
        if self.uav in cfg.formation.references:
            raise FaultSpecError(f"{self.option} {self.text}: FY0{self.uav} never receives")

    def __post_init__(self) -> None:
        self.withheld = 0
        self._ctx: FaultContext | None = None
        self._lock = threading.Lock()

    def install(self, ctx: FaultContext) -> None:
        self.withheld = 0
        self._ctx = ctx
        ctx.sensor.add_publish_filter(self.filter_bearings)

    def filter_bearings(self, k: int, payload: bytes, put: PutFn) -> None:
        """Hold back drone K's observations of the slot until ``LEFT_S`` before its deadline."""
        ctx = self._ctx
        if k == self.uav and ctx is not None and ctx.timing is not None:
            try:
                rnd = int(json.loads(bytes(payload))["round"])
            except (ValueError, KeyError, TypeError):
                rnd = -1
            if rnd == self.round and time.time() < ctx.timing.deadline_s(rnd) - self.left_s:
                with self._lock:
                    self.withheld += 1
                return
        put(payload)

    def counters(self) -> dict[str, int]:
        return {f"short_slot_withheld_{self.uav}_{self.round}": self.withheld}

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        plan = rep.get("faults", {}).get("plan", {}).get(cls.plan_key, [])
        lines = []
        for f in plan:
            k, r = int(f["uav"]), int(f["round"])
            state = rep["rounds"][r]["states"].get(str(k))
            checks[f"FY{k:02d} held slot {r} (held_late)"] = state == "held_late"
            before = position_in(rep, r - 1, k)
            after = position_in(rep, r, k)
            checks[f"FY{k:02d} did not move in slot {r}"] = before == after
            nxt = next_receive_slot(rep, k, r)
            caught = nxt is not None and rep["rounds"][nxt]["states"].get(str(k)) == "done"
            checks[f"FY{k:02d} caught up in its next receive slot"] = caught
            lines.append(f"FY{k:02d} held slot {r} ({state}), moved again in slot {nxt}")
        final = rep.get("summary", {}).get("final_max_error_m")
        checks["the mission converged"] = final is not None and final <= CONVERGED_M
        half = silent_checks(rep, checks)
        return Evidence("; ".join(lines) + f"; final max error {final:.2e} m", len(plan), half)
