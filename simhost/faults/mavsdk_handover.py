"""``--mavsdk-handover K@ROUND``: before round ROUND, MAVSDK (``mavsdk`` Python, its native
core) takes real PX4 vehicle K of the running mission and gives it back. ``--vehicles px4-sitl``
only.

MAVSDK connects to the instance's spare link (:meth:`simhost.px4sitl.fleet.Px4Fleet.mavsdk_url`,
never the conductor's or the companion's), reads telemetry (its system id, flight mode, local
position against the ground station's), commands Hold (``action.hold``: AUTO.LOITER; the
companion must report the mode change and stop), flies its own OFFBOARD setpoints (a 1 m step
north and back: PX4 must apply MAVSDK's target), and stops offboard (PX4: Hold). While MAVSDK
flies, the companion's setpoints are held back at its relay (:mod:`simhost.px4sitl.tap`: the
companion pre-streams its hold point whenever its vehicle is airborne and not in OFFBOARD, and
PX4 obeys every offboard source alike, so two would fight). Then the ground station re-engages
OFFBOARD for the companion, which resumes where the vehicle held. Row ``mavsdk_handover``.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from protocol import mavlink as mav
from simhost.evidence import no_jump_m, plan_check
from simhost.faults.base import Evidence, FaultContext, FaultSpecError, RowKind
from simhost.faults.spec import DroneRoundFault
from simhost.faults.vehicle_ops import companion_ready, moved_m, reengage, wait_companion

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings

STEP_M = 1.0  # MAVSDK's step north and back
ARRIVE_M = 0.5  # the EKF this close to MAVSDK's target: flown (GPS-grade hover)
TIMEOUT_S = 120.0  # the whole hand-over


async def _handover(
    url: str, ctx: FaultContext, k: int, v: Any, tap: Any, report: dict[str, Any]
) -> None:
    """MAVSDK's part (module docstring), filling ``report`` as it goes."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError, PositionNedYaw
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    loop = asyncio.get_running_loop()

    async def until(pred: Any, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while not pred():
            if time.monotonic() > end:
                return False
            await asyncio.sleep(0.05)
        return True

    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(url)
        system = await sdk.first_autopilot(timeout_s=30.0)
        if system is None:
            report["error"] = f"MAVSDK discovered no autopilot on {url}"
            return
        report["sysid"] = int(await system.get_system_id())
        telemetry = TelemetryAsync(system)
        t0 = time.monotonic()
        pv = None
        while time.monotonic() - t0 < 10.0:
            pv = await telemetry.position_velocity_ned()
            if math.isfinite(pv.position.north_m):
                break
            await asyncio.sleep(0.1)
        if pv is not None:
            ned = np.array([pv.position.north_m, pv.position.east_m, pv.position.down_m])
            report["telemetry_ned"] = ned.round(3).tolist()
            report["telemetry_vs_ekf_m"] = round(float(np.max(np.abs(ned - v.position_ned))), 3)
        report["mode_seen"] = (await telemetry.flight_mode()).name
        yaw = math.nan
        for _ in range(30):  # the first values may be NaN
            yaw = float((await telemetry.attitude_euler()).yaw_deg)
            if math.isfinite(yaw):
                break
            await asyncio.sleep(0.1)
        yaw = yaw if math.isfinite(yaw) else 0.0
        # Hold: the companion must see it and stop
        action = ActionAsync(system)
        await action.hold()
        report["hold_accepted"] = True
        report["mode_after_hold"] = await loop.run_in_executor(
            None, lambda: v.wait(lambda: v.mode == "AUTO.LOITER", 5.0) and v.mode
        )
        saw, saw_s, state, detail = await loop.run_in_executor(
            None, wait_companion, ctx, k, lambda s, _d: s == "waiting_guided", 5.0
        )
        report.update(
            companion_saw=saw and "AUTO.LOITER" in (detail or ""),
            companion_saw_after_s=saw_s,
            companion_state=state,
            companion_detail=detail,
        )
        # MAVSDK's own OFFBOARD: the companion's setpoints held back at its relay meanwhile
        tap.inbound_filter = lambda msg: msg.get_msgId() != mav.MSG_ID_SET_POSITION_TARGET_LOCAL_NED
        home = np.array(report["companion_target_ned"], dtype=float)
        step = home + np.array([STEP_M, 0.0, 0.0])
        offboard = OffboardAsync(system)
        await offboard.set_position_ned(PositionNedYaw(*map(float, step), yaw))
        await asyncio.sleep(1.2)  # the stream runs > 1 s before OFFBOARD is asked
        started = None
        for _ in range(20):
            try:
                await offboard.start()
                started = True
                break
            except OffboardError as exc:
                started = str(exc)
                await asyncio.sleep(0.25)
        report["offboard_started"] = started is True
        report["offboard_start_answer"] = None if started is True else str(started)

        def applied(t: np.ndarray) -> bool:
            a = v.applied_target_ned
            return (
                v.mode == "OFFBOARD"
                and a is not None
                and float(np.max(np.abs(np.asarray(a) - t))) < 1e-3
            )

        def near(t: np.ndarray) -> bool:
            p = v.position_ned
            return bool(np.all(np.isfinite(p))) and math.hypot(*(p[:2] - t[:2])) < ARRIVE_M

        report["px4_applied_mavsdk_target"] = await until(lambda: applied(step), 10.0)
        report["flew_step"] = await until(lambda: near(step), 20.0)
        report["mode_under_mavsdk"] = v.mode
        report["mavsdk_telemetry_mode"] = (await telemetry.flight_mode()).name
        await offboard.set_position_ned(PositionNedYaw(*map(float, home), yaw))
        report["px4_applied_mavsdk_back"] = await until(lambda: applied(home), 10.0)
        report["flew_back"] = await until(lambda: near(home), 20.0)
        try:
            await offboard.stop()
            report["offboard_stopped"] = True
        except OffboardError as exc:
            report["offboard_stopped"] = False
            report["offboard_stop_answer"] = str(exc)
        report["mode_after_stop"] = await loop.run_in_executor(
            None, lambda: v.wait(lambda: v.mode != "OFFBOARD", 5.0) and v.mode
        )
        if report["mode_after_stop"] is False:
            report["mode_after_stop"] = v.mode
        report["mavsdk_saw_hold"] = (await telemetry.flight_mode()) == FlightMode.HOLD


@dataclass
class MavsdkHandover(DroneRoundFault):
    option: ClassVar[str] = "--mavsdk-handover"
    help: ClassVar[str] = (
        "PX4 SITL: MAVSDK takes vehicle K before ROUND (telemetry, Hold, its own OFFBOARD 1 m "
        "north and back), then the ground station gives it back to the companion"
    )
    sitl_only: ClassVar[bool] = True  # config key only when given (simhost.faults.config_values)
    plan_key: ClassVar[str] = "mavsdk_handover"
    rows: ClassVar[dict[str, RowKind]] = {
        "mavsdk_handover": RowKind(
            "MAVSDK takes a real PX4 vehicle mid-mission (telemetry, Hold, its own OFFBOARD) and "
            "hands it back"
        ),
    }

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        super().check(n_drones, n_rounds, cfg)
        sitl = getattr(cfg.fleet, "sitl", None)
        if getattr(sitl, "kind", None) != "px4-sitl":
            raise FaultSpecError(f"{self.option} drives real PX4: it needs --vehicles px4-sitl")

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        fleet, k = ctx.fleet, self.uav
        v, tap = fleet.vehicles[k], fleet.servers[k]
        before = v.position_ned.copy()
        target = v.applied_target_ned
        rec: dict[str, Any] = {
            "uav": k,
            "round": r,
            "url": fleet.mavsdk_url(k),
            "t_unix": time.time(),
            "companion_target_ned": list(target) if target is not None else before.tolist(),
        }
        t0 = time.monotonic()
        try:
            asyncio.run(asyncio.wait_for(_handover(rec["url"], ctx, k, v, tap, rec), TIMEOUT_S))
        except Exception as exc:  # recorded: the row fails naming it
            rec["error"] = f"{type(exc).__name__}: {exc}"
        finally:
            tap.inbound_filter = None
        result, back_s = reengage(ctx, k, ctx.ready_timeout_s)
        rec["reengaged"] = result == mav.MAV_RESULT_ACCEPTED
        rec["reengaged_after_s"] = back_s
        resumed, resumed_s, _, _ = wait_companion(ctx, k, companion_ready, ctx.ready_timeout_s)
        rec["companion_resumed"] = resumed
        rec["companion_resumed_after_s"] = resumed_s
        rec["moved_m"] = moved_m(before, v.position_ned)
        rec["seconds"] = round(time.monotonic() - t0, 3)
        ctx.record("mavsdk_handover", **rec)

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        evs = run.fault_events("mavsdk_handover")
        ok = bool(evs) and all("error" not in e for e in evs)
        checks["MAVSDK discovered the vehicle (its MAV_SYS_ID)"] = ok and all(
            e.get("sysid") == e["uav"] + 1 for e in evs
        )
        checks["MAVSDK telemetry agrees with the ground station's (local NED within 0.5 m)"] = (
            # 0.0 (the same message, read by both) is agreement, not a missing value
            ok and all(_at_most(e.get("telemetry_vs_ekf_m"), 0.5) for e in evs)
        )
        checks["MAVSDK saw the companion's OFFBOARD"] = all(
            e.get("mode_seen") == "OFFBOARD" for e in evs
        )
        checks["the companion reported the hand-over (left OFFBOARD for AUTO.LOITER)"] = all(
            e.get("companion_saw") for e in evs
        )
        checks["PX4 flew MAVSDK's OFFBOARD setpoints, 1 m and back"] = all(
            e.get("offboard_started")
            and e.get("px4_applied_mavsdk_target")
            and e.get("flew_step")
            and e.get("px4_applied_mavsdk_back")
            and e.get("flew_back")
            for e in evs
        )
        checks["MAVSDK's offboard stop left the vehicle in Hold"] = all(
            e.get("mode_after_stop") == "AUTO.LOITER" for e in evs
        )
        checks["OFFBOARD re-engaged and the companion resumed"] = all(
            e.get("reengaged") and e.get("companion_resumed") for e in evs
        )
        jump = no_jump_m(run.rep)
        checks[f"no jump (moved <= {jump:g} m)"] = all(
            e.get("moved_m", math.inf) <= jump for e in evs
        )
        plan_check(run.rep, checks)
        happened = "; ".join(
            f"FY{e['uav']:02d} before round {e['round']}: "
            + (
                f"MAVSDK error {e['error']}"
                if "error" in e
                else f"MAVSDK sysid {e.get('sysid')}, saw {e.get('mode_seen')}, telemetry vs "
                f"EKF {e.get('telemetry_vs_ekf_m')} m; Hold -> companion: "
                f"{e.get('companion_detail')!r}; MAVSDK OFFBOARD applied "
                f"{e.get('px4_applied_mavsdk_target')}, flew 1 m and back "
                f"{e.get('flew_step')}/{e.get('flew_back')}; stop -> {e.get('mode_after_stop')}; "
                f"re-engaged after {e.get('reengaged_after_s')} s, companion resumed after "
                f"{e.get('companion_resumed_after_s')} s; moved {e.get('moved_m', math.nan):.2f} "
                f"m; {e.get('seconds')} s in all"
            )
            for e in evs
        )
        return Evidence(happened, len(evs), sum(e.get("moved_m", math.inf) > jump for e in evs))


def _at_most(value: float | None, bound: float) -> bool:
    """``value`` is known and at most ``bound`` (None: not measured, which fails)."""
    return value is not None and value <= bound
