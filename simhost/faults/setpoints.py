"""``--setpoint-loss K@R[:SECONDS]``: before round R vehicle K's server drops every
SET_POSITION_TARGET_LOCAL_NED for SECONDS (1.5 s by default): the companion's stream is cut on
the way (a radio drop-out of one direction), the companion does not know.

PX4 leaves OFFBOARD after the last setpoint for its offboard-loss failsafe: the built-in
personality after 0.5 s for AUTO.LOITER (Hold); real PX4 SITL after COM_OF_LOSS_T 1.0 s for
COM_OBL_RC_ACT 0, Position mode (POSCTL, measured), where the record also has
``failsafe_after_last_setpoint_s`` (from the last setpoint the relay forwarded to the mode change
on the ground station's 10 Hz HEARTBEAT). The companion must report that its vehicle
left OFFBOARD; when the cut ends the ground
station asks for OFFBOARD again (accepted once the companion's pre-offboard setpoints streamed
1 s) and the companion resumes where the vehicle held. ArduCopter holds its last position target
indefinitely: it stays in GUIDED and nothing happens. Either way the mission equals its plan.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from protocol import mavlink as mav
from simhost.evidence import no_jump_m, plan_check, real_autopilot
from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.spec import check_drone_round
from simhost.faults.vehicle_ops import (
    companion_ready,
    moved_m,
    parse_at_value,
    reengage,
    wait_companion,
)

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings

DEFAULT_S = 1.5
#: the offboard-loss failsafe within this long of the last setpoint: both the built-in
#: personality and real PX4 SITL fail over after COM_OF_LOSS_T = 1.0 s (+0.2 s for the built-in
#: one's ticks; +0.5 s on real PX4: heartbeat, scheduling under load)
LEFT_WITHIN_S = {None: 1.2, "px4-sitl": 1.5}


@dataclass
class SetpointLoss(Fault):
    uav: int
    round: int
    seconds: float

    option: ClassVar[str] = "--setpoint-loss"
    metavar: ClassVar[str] = "K@ROUND[:SECONDS]"
    help: ClassVar[str] = (
        f"drop every setpoint to vehicle K for SECONDS [{DEFAULT_S:g}] before round ROUND "
        "(PX4 leaves OFFBOARD; the ground station re-engages it)"
    )
    repeatable: ClassVar[bool] = True
    plan_key: ClassVar[str] = "setpoint_losses"
    rows: ClassVar[dict[str, RowKind]] = {
        "setpoint_loss": RowKind(
            "setpoint stream cut on the way to the vehicle (PX4 leaves OFFBOARD for its "
            "offboard-loss failsafe; ArduCopter holds)"
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> SetpointLoss:
        k, r, value = parse_at_value(cls.option, str(text))
        try:
            seconds = DEFAULT_S if value is None else float(value)
        except ValueError:
            raise FaultSpecError(f"{cls.option}: SECONDS must be a number, got {value!r}") from None
        if not 0 < seconds <= 30:
            raise FaultSpecError(f"{cls.option}: SECONDS must be in (0, 30], got {seconds!r}")
        return cls(k, r, seconds)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, n_drones, n_rounds)

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        p = ctx.fleet.personality
        server = ctx.fleet.servers[self.uav]
        v = ctx.fleet.vehicles[self.uav]
        mode0 = v.mode
        before = v.position_ned.copy()
        dropped0 = int(v.counters.get("dropped_by_filter", 0))
        t0, t_unix = time.monotonic(), time.time()
        server.inbound_filter = lambda msg: (
            msg.get_msgId() != mav.MSG_ID_SET_POSITION_TARGET_LOCAL_NED
        )
        n_modes = len(getattr(v, "mode_changes", ()))
        left = ctx.wait(lambda: v.mode != mode0, self.seconds)
        t_left = time.monotonic()
        left_after_s = round(t_left - t0, 3) if left else None
        mode_after = v.mode
        # real PX4: from the last setpoint the relay forwarded to the heartbeat with the new mode
        changes = list(getattr(v, "mode_changes", ()))[n_modes:]
        t_last = getattr(server, "last_setpoint_monotonic", None)
        failsafe_s = None
        if left and t_last is not None:
            failsafe_s = round((changes[0][0] if changes else t_left) - t_last, 3)
        saw = saw_s = state = detail = None
        if left:
            saw, saw_s, state, detail = wait_companion(
                ctx, self.uav, lambda s, _d: s == "waiting_guided", max(0.1, self.seconds)
            )
        time.sleep(max(0.0, t0 + self.seconds - time.monotonic()))
        server.inbound_filter = None
        dropped = int(v.counters.get("dropped_by_filter", 0)) - dropped0
        back = back_s = resumed = resumed_s = None
        if v.mode != p.offboard_mode:
            result, back_s = reengage(ctx, self.uav, ctx.ready_timeout_s)
            back = result == mav.MAV_RESULT_ACCEPTED
            resumed, resumed_s, _, _ = wait_companion(
                ctx, self.uav, companion_ready, ctx.ready_timeout_s
            )
        after = v.position_ned.copy()
        ctx.record(
            "setpoint_loss",
            uav=self.uav,
            round=self.round,
            seconds=self.seconds,
            autopilot=p.name,
            t_unix=t_unix,
            dropped=dropped,
            mode_before=mode0,
            left_offboard=left,
            left_after_s=left_after_s,
            failsafe_after_last_setpoint_s=failsafe_s,
            mode_after=mode_after,
            statustext=list(getattr(v, "statustext", ()))[-4:],
            companion_saw=saw,
            companion_saw_after_s=saw_s,
            companion_state=state,
            companion_detail=detail,
            reengaged=back,
            reengaged_after_s=back_s,
            companion_resumed=resumed,
            companion_resumed_after_s=resumed_s,
            moved_m=moved_m(before, after),
            moved_ned_m=[round(float(a) - float(b), 3) for a, b in zip(after, before, strict=True)],
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        evs = run.fault_events("setpoint_loss")
        checks["setpoints dropped"] = bool(evs) and all(e["dropped"] > 0 for e in evs)
        px4 = [e for e in evs if e["autopilot"] == "px4"]
        others = [e for e in evs if e["autopilot"] != "px4"]
        real = real_autopilot(run.rep)
        within = LEFT_WITHIN_S.get(real, LEFT_WITHIN_S[None])

        def after(e: dict) -> float:
            s = e.get("failsafe_after_last_setpoint_s")
            return e["left_after_s"] if s is None else s

        checks[f"PX4 left OFFBOARD within {within:g} s of the last setpoint"] = all(
            e["left_offboard"] and after(e) <= within for e in px4
        )
        checks["the companion reported it"] = all(
            e["companion_saw"] and "left OFFBOARD" in (e["companion_detail"] or "") for e in px4
        )
        checks["OFFBOARD re-engaged and the companion resumed"] = all(
            e["reengaged"] and e["companion_resumed"] for e in px4
        )
        checks["ArduCopter stayed in GUIDED"] = all(not e["left_offboard"] for e in others)
        jump = no_jump_m(run.rep)
        checks[f"no jump (moved <= {jump:g} m)"] = all(e["moved_m"] <= jump for e in evs)
        plan_check(run.rep, checks)
        happened = "; ".join(
            f"FY{e['uav']:02d} ({e['autopilot']}) {e['dropped']} setpoints dropped in "
            f"{e['seconds']} s: "
            + (
                f"left {e['mode_before']} for {e['mode_after']} {after(e)} s after the last "
                "setpoint, "
                f"companion reported it after {e['companion_saw_after_s']} s, re-engaged after "
                f"{e['reengaged_after_s']} s"
                if e["left_offboard"]
                else f"stayed in {e['mode_before']}"
            )
            + f", moved {e['moved_m']:.1e} m"
            for e in evs
        )
        return Evidence(happened, len(evs), sum(e["moved_m"] > jump for e in evs))
