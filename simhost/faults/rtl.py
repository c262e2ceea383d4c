"""``--rtl K@R``: before round R the ground station sends vehicle K home (ArduCopter RTL, PX4
AUTO.RTL) and leaves it there for the rest of the mission.

The companion must stop (no setpoint from it in ``mission.tlog`` once it saw the mode) and say so:
state ``failsafe`` with a detail naming the mode, and ``failsafe`` as its report of every later
round in which it receives, so the conductor waits for nobody. The drone leaves the formation,
so the others no longer match the undisturbed plan; it is exempt from the altitude check from
round R on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from protocol import mavlink as mav
from protocol.ids import sysid_of
from simhost.evidence import tlog_companion_setpoints
from simhost.faults.base import (
    Evidence,
    FaultContext,
    RowKind,
)
from simhost.faults.spec import DroneRoundFault
from simhost.faults.vehicle_ops import command_mode, wait_companion

if TYPE_CHECKING:
    from simhost.evidence import CaseRun

STOP_SLACK_S = 0.25  # a setpoint already on its way when the companion saw the mode


@dataclass
class RtlMidMission(DroneRoundFault):
    option: ClassVar[str] = "--rtl"
    help: ClassVar[str] = "send vehicle K home (RTL / AUTO.RTL) before round ROUND"
    plan_key: ClassVar[str] = "rtl"
    rows: ClassVar[dict[str, RowKind]] = {
        "rtl": RowKind(
            "RTL mid-mission (the companion stops and reports failsafe)",
            final_as_undisturbed=False,
        ),
    }

    def altitude_exempt(self) -> dict[int, int]:
        return {self.uav: self.round}

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        p = ctx.fleet.personality
        t_unix = time.time()
        result = command_mode(ctx, self.uav, p.rtl_mode)
        # the wait's own start: the command's acknowledgement took its time (0.3 s and more at
        # load 17), and a setpoint sent meanwhile came before the companion saw the mode
        t_wait_unix = time.time()
        saw, saw_s, state, detail = wait_companion(
            ctx, self.uav, lambda s, _d: s == "failsafe", 3.0
        )
        ctx.record(
            "rtl",
            uav=self.uav,
            round=self.round,
            mode=p.rtl_mode,
            t_unix=t_unix,
            accepted=result == mav.MAV_RESULT_ACCEPTED,
            companion_saw=saw,
            companion_saw_after_s=saw_s,
            t_unix_seen=t_wait_unix + saw_s,
            companion_state=state,
            companion_detail=detail,
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        evs = run.fault_events("rtl")
        checks["RTL accepted"] = bool(evs) and all(e["accepted"] for e in evs)
        checks["companion reported failsafe naming the mode"] = all(
            e["companion_saw"] and e["mode"] in (e["companion_detail"] or "") for e in evs
        )
        setpoints = tlog_companion_setpoints(run.out)
        late = 0
        for e in evs:
            sysid = sysid_of(e["uav"])
            late += sum(
                1 for t, s, _ in setpoints if s == sysid and t > e["t_unix_seen"] + STOP_SLACK_S
            )
        checks["no setpoint from the companion after it saw the mode"] = late == 0
        later = [
            (r["states"].get(str(e["uav"])), r["round"])
            for e in evs
            for r in rep.get("rounds", [])
            if r["round"] >= e["round"] and e["uav"] in r["receivers"]
        ]
        checks["every later round it receives in reported failsafe"] = all(
            s == "failsafe" for s, _ in later
        )
        happened = "; ".join(
            f"FY{e['uav']:02d} {e['mode']} before round {e['round']}: companion reported "
            f"failsafe after {e['companion_saw_after_s']} s, {late} setpoints after, "
            f"{len(later)} later rounds reported failsafe"
            for e in evs
        )
        return Evidence(happened, len(evs), late)
