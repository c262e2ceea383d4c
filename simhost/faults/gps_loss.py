"""``--gps-loss K@ROUND``: before round ROUND, vehicle K's simulated GPS stops for the rest of
the mission, by the simulator's own parameter (PARAM_SET, confirmed): ArduPilot's
``SIM_GPS1_ENABLE 0`` (``--vehicles sitl``), PX4's ``SIM_GPS_USED 0`` (``--vehicles px4-sitl``:
SIH's GPS, ``sensor_gps_sim``, reports no fix below 4 satellites). Real autopilots only.

What PX4 does is measured in docs/sitl.md (the GPS fix lost, EKF2 dead-reckons, the commander's
failsafe leaves OFFBOARD); the row checks the parameter was confirmed, the vehicle left its
offboard mode by itself and the companion reported it.

What ArduCopter does (measured, docs/sitl.md): EKF3 dead-reckons, loses absolute horizontal
position after a few seconds (EKF_STATUS_REPORT flags), and its EKF failsafe (``FS_EKF_ACTION``
1) switches to LAND; the companion sees the mode, stops sending and reports ``failsafe``
naming it. The drone leaves the formation (exempt from the altitude check from ROUND on).
Row ``gps_loss``: parameter confirmed, what the EKF and the mode did, the companion's report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.spec import check_drone_round, need_sitl, parse_at
from simhost.faults.vehicle_ops import wait_companion
from simhost.sitl.params import set_params

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings

#: the simulator's parameter that stops the GPS, by backend (value 0; PX4's is an INT32)
GPS_OFF = {"sitl": ("SIM_GPS1_ENABLE", 9), "px4-sitl": ("SIM_GPS_USED", 6)}
WATCH_S = 60.0  # simulated seconds to watch the EKF and the mode after the loss (measured:
# "EKF variance", "EKF Failsafe: changed to LAND Mode" 43 s after SIM_GPS1_ENABLE 0)


def _s(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f} s"


@dataclass
class GpsLoss(Fault):
    uav: int
    round: int

    option: ClassVar[str] = "--gps-loss"
    metavar: ClassVar[str] = "K@ROUND"
    help: ClassVar[str] = (
        "SITL: vehicle K's GPS stops before ROUND (ArduPilot SIM_GPS1_ENABLE 0, PX4 SIM_GPS_USED 0)"
    )
    repeatable: ClassVar[bool] = True
    sitl_only: ClassVar[bool] = True  # config key only when given (simhost.faults.config_values)
    plan_key: ClassVar[str] = "gps_loss"
    rows: ClassVar[dict[str, RowKind]] = {
        "gps_loss": RowKind(
            "SITL GPS loss (SIM_GPS1_ENABLE / SIM_GPS_USED 0): the autopilot's failsafe, the "
            "companion stops",
            final_as_undisturbed=False,
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> GpsLoss:
        k, r, opt = parse_at(cls.option, str(text))
        if opt is not None:
            raise FaultSpecError(f"{cls.option}: expected K@ROUND, got {text!r}")
        return cls(k, r)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        need_sitl(self.option, cfg)
        check_drone_round(self, n_drones, n_rounds)

    def altitude_exempt(self) -> dict[int, int]:
        return {self.uav: self.round}

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        v = ctx.fleet[self.uav]
        link = ctx.conductor.gcs_link(self.uav)
        backend = "px4-sitl" if getattr(ctx.fleet, "name", "") == "px4-sitl" else "sitl"
        param, ptype = GPS_OFF[backend]
        offboard = ctx.fleet.personality.offboard_mode  # GUIDED / OFFBOARD
        lost_fn = getattr(v, "gps_lost", None) or (lambda: not v.ekf_ready())
        t0 = time.monotonic()
        err = None
        try:
            set_params(link, self.uav, {param: 0.0}, param_type=ptype)
        except RuntimeError as exc:
            err = str(exc)
        speed = ctx.fleet.speedup
        lost_s: float | None = None
        mode_s: float | None = None

        def watch() -> bool:  # EKF without absolute position, and the failsafe's mode
            nonlocal lost_s, mode_s
            now = (time.monotonic() - t0) * speed
            if lost_s is None and lost_fn():
                lost_s = now
            if mode_s is None and link.state is not None and link.state.mode != offboard:
                mode_s = now
            return mode_s is not None

        ctx.wait(watch, WATCH_S / speed + 30.0)  # a loaded machine runs the simulation slower
        mode = link.state.mode if link.state is not None else None
        saw, _saw_s, state, detail = wait_companion(
            ctx, self.uav, lambda s, _d: s == "failsafe", 5.0
        )
        ctx.record(
            "gps_loss",
            uav=self.uav,
            round=r,
            param=param,
            offboard_mode=offboard,
            error=err,
            ekf_lost_abs_position_after_s=lost_s,
            ekf_flags=getattr(v, "ekf_flags", None),
            mode=mode,
            mode_after_s=mode_s,
            statustext=list(v.statustext)[-5:],
            companion_saw=saw,
            companion_state=state,
            companion_detail=detail,
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        evs = run.fault_events("gps_loss")
        checks["the GPS parameter (SIM_GPS1_ENABLE / SIM_GPS_USED) 0 confirmed"] = bool(
            evs
        ) and all(e["error"] is None for e in evs)
        checks["failsafe: the vehicle left its offboard mode by itself"] = all(
            e["mode"] not in (None, e.get("offboard_mode", "GUIDED")) for e in evs
        )
        # ArduCopter's EKF failsafe is LAND (the companion's failsafe); PX4's commander chose
        # ALTCTL (a manual mode: the companion reports it left OFFBOARD, naming the mode)
        checks["companion reported it (failsafe, or left its offboard mode naming the mode)"] = all(
            e["companion_saw"]
            or (
                e["companion_state"] == "waiting_guided"
                and f"for {e['mode']}" in (e["companion_detail"] or "")
            )
            for e in evs
        )
        happened = "; ".join(
            f"FY{e['uav']:02d} GPS off ({e.get('param', 'SIM_GPS1_ENABLE')} 0) before round "
            f"{e['round']}: position (EKF flags / GPS fix) lost after "
            f"{_s(e['ekf_lost_abs_position_after_s'])}, {e['mode']} after "
            f"{_s(e['mode_after_s'])} (simulated; STATUSTEXT {'; '.join(e['statustext'][-2:])}); "
            f"companion {e['companion_state']}: {e['companion_detail']}"
            for e in evs
        )
        return Evidence(happened, len(evs), 0)
