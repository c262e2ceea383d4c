"""``--mode-change K@R[:MODE]``: before round R a pilot (the ground station) switches vehicle K to
MODE (default the personality's hold mode: ArduCopter LOITER, PX4 AUTO.LOITER), holds it 1 s,
and switches back to the offboard mode (GUIDED / OFFBOARD; PX4 accepts OFFBOARD again only once
the companion's pre-offboard setpoints stream, so it is asked again every 0.25 s).

The companion must hand over cleanly: stop its targets, report ``waiting_guided`` saying the
vehicle left its offboard mode, keep its state, and resume where the vehicle is (no jump). The
vehicle's position is compared before, during and after; the mission must still equal its plan.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from protocol import mavlink as mav
from simhost.evidence import no_jump_m, plan_check
from simhost.faults.base import Evidence, Fault, FaultContext, MissionSettings, RowKind
from simhost.faults.spec import check_drone_round
from simhost.faults.vehicle_ops import (
    command_mode,
    companion_ready,
    moved_m,
    parse_at_value,
    reengage,
    wait_companion,
)

if TYPE_CHECKING:
    from simhost.evidence import CaseRun

HOLD_S = 1.0


@dataclass
class ModeChange(Fault):
    uav: int
    round: int
    mode: str | None  # None: the personality's hold mode

    option: ClassVar[str] = "--mode-change"
    metavar: ClassVar[str] = "K@ROUND[:MODE]"
    help: ClassVar[str] = (
        "switch vehicle K to MODE (default LOITER / AUTO.LOITER) for 1 s before round ROUND, "
        "then back to GUIDED / OFFBOARD"
    )
    repeatable: ClassVar[bool] = True
    plan_key: ClassVar[str] = "mode_changes"
    rows: ClassVar[dict[str, RowKind]] = {
        "mode_change": RowKind("a pilot switches a vehicle to LOITER for 1 s and back"),
    }

    @classmethod
    def parse(cls, text: Any) -> ModeChange:
        k, r, mode = parse_at_value(cls.option, str(text))
        return cls(k, r, mode.upper() if mode else None)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, n_drones, n_rounds)
        if self.mode is not None:
            cfg.fleet.personality().mode_params(self.mode)  # ValueError naming the known modes

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        p = ctx.fleet.personality
        v = ctx.fleet.vehicles[self.uav]
        mode = self.mode or p.hold_mode
        before = v.position_ned.copy()
        t_unix = time.time()
        result = command_mode(ctx, self.uav, mode)
        saw, saw_s, state, detail = wait_companion(
            ctx, self.uav, lambda s, _d: s == "waiting_guided", 3.0
        )
        time.sleep(HOLD_S)
        during = v.position_ned.copy()
        back, back_s = reengage(ctx, self.uav, ctx.ready_timeout_s)
        resumed, resumed_s, state_after, _ = wait_companion(
            ctx, self.uav, companion_ready, ctx.ready_timeout_s
        )
        ctx.record(
            "mode_change",
            uav=self.uav,
            round=self.round,
            mode=mode,
            t_unix=t_unix,
            accepted=result == mav.MAV_RESULT_ACCEPTED,
            companion_saw=saw,
            companion_saw_after_s=saw_s,
            companion_state=state,
            companion_detail=detail,
            back_to=p.offboard_mode,
            back_accepted=back == mav.MAV_RESULT_ACCEPTED,
            back_after_s=back_s,
            companion_resumed=resumed,
            companion_resumed_after_s=resumed_s,
            companion_state_after=state_after,
            moved_during_m=moved_m(before, during),
            moved_m=moved_m(before, v.position_ned),
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        evs = run.fault_events("mode_change")
        checks["mode changed and back"] = bool(evs) and all(
            e["accepted"] and e["back_accepted"] for e in evs
        )
        checks["companion reported the hand-over"] = all(
            e["companion_saw"] and e["mode"] in (e["companion_detail"] or "") for e in evs
        )
        checks["companion resumed"] = all(e["companion_resumed"] for e in evs)
        jump = no_jump_m(run.rep)
        checks[f"no jump (moved <= {jump:g} m)"] = all(e["moved_m"] <= jump for e in evs)
        plan_check(run.rep, checks)
        happened = "; ".join(
            f"FY{e['uav']:02d} {e['mode']}: companion saw it after {e['companion_saw_after_s']} s "
            f"({e['companion_state']}), {e['back_to']} accepted after {e['back_after_s']} s, "
            f"resumed after {e['companion_resumed_after_s']} s, moved {e['moved_m']:.1e} m"
            for e in evs
        )
        return Evidence(happened, len(evs), sum(e["moved_m"] > jump for e in evs))
