"""``--gps-loss K@ROUND``: before round ROUND, vehicle K's simulated GPS stops
(``SIM_GPS1_ENABLE 0`` by PARAM_SET, confirmed) for the rest of the mission. ``--vehicles sitl``
only.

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
    help: ClassVar[str] = "SITL: vehicle K's GPS stops before ROUND (SIM_GPS1_ENABLE 0)"
    repeatable: ClassVar[bool] = True
    sitl_only: ClassVar[bool] = True  # config key only when given (simhost.faults.config_values)
    plan_key: ClassVar[str] = "gps_loss"
    rows: ClassVar[dict[str, RowKind]] = {
        "gps_loss": RowKind(
            "SITL GPS loss (SIM_GPS1_ENABLE 0): EKF failsafe, the companion stops",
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
        t0 = time.monotonic()
        err = None
        try:
            set_params(link, self.uav, {"SIM_GPS1_ENABLE": 0.0})
        except RuntimeError as exc:
            err = str(exc)
        speed = ctx.fleet.speedup
        lost_s: float | None = None
        mode_s: float | None = None

        def watch() -> bool:  # EKF without absolute position, and the failsafe's mode
            nonlocal lost_s, mode_s
            now = (time.monotonic() - t0) * speed
            if lost_s is None and not v.ekf_ready():
                lost_s = now
            if mode_s is None and link.state is not None and link.state.mode != "GUIDED":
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
            error=err,
            ekf_lost_abs_position_after_s=lost_s,
            ekf_flags=v.ekf_flags,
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
        checks["SIM_GPS1_ENABLE 0 confirmed"] = bool(evs) and all(e["error"] is None for e in evs)
        checks["EKF failsafe: the vehicle left GUIDED by itself"] = all(
            e["mode"] not in (None, "GUIDED") for e in evs
        )
        checks["companion reported failsafe"] = all(e["companion_saw"] for e in evs)
        happened = "; ".join(
            f"FY{e['uav']:02d} GPS off before round {e['round']}: EKF flags without absolute "
            f"position after {_s(e['ekf_lost_abs_position_after_s'])}, {e['mode']} after "
            f"{_s(e['mode_after_s'])} (simulated; STATUSTEXT {'; '.join(e['statustext'][-2:])}); "
            f"companion {e['companion_state']}: {e['companion_detail']}"
            for e in evs
        )
        return Evidence(happened, len(evs), 0)
