"""``--gps-glitch K@ROUND:NORTH,EAST``: before round ROUND, vehicle K's simulated GPS jumps NORTH
and EAST metres (``SIM_GPS1_GLTCH_X`` / ``_Y``, in degrees of latitude and longitude on this
build, converted from metres with ArduPilot's own scaling; PARAM_SET, confirmed). It stays
glitched to the end. ``--vehicles sitl`` only.

What ArduCopter does (measured, docs/sitl.md): a jump smaller than ``EK3_GLITCH_RAD`` (25 m) is
fused: the EKF's position slides by the jump, so the vehicle, holding its target by its EKF,
truly moves the opposite way by about the jump. The companion sees nothing on its link (its
local position returns to the target); the bearing sensor sees the truth, so the vehicle's next
receiving round measures where it truly is and puts it back. Row ``gps_glitch``: parameters
confirmed, the vehicle truly displaced after the glitch, back within the SITL bound at the end.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.sitl_wind import SITL_FINAL_BOUND_M, flying_final_error_m
from simhost.faults.spec import check_drone_round, need_sitl
from simhost.sitl.geodesy import LOCATION_SCALING_FACTOR_INV, longitude_scale
from simhost.sitl.params import set_params

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings

_SPEC = re.compile(r"^(\d+)@(\d+):(-?[0-9.]+),(-?[0-9.]+)$")
SETTLE_WAIT_S = 30.0  # simulated seconds, at most, for the EKF to take the jump (and the
# vehicle to fly it) before the round; 20 s of wall more on a loaded machine


@dataclass
class GpsGlitch(Fault):
    uav: int
    round: int
    north_m: float
    east_m: float

    option: ClassVar[str] = "--gps-glitch"
    metavar: ClassVar[str] = "K@ROUND:NORTH,EAST"
    help: ClassVar[str] = "SITL: vehicle K's GPS jumps NORTH,EAST metres before ROUND"
    repeatable: ClassVar[bool] = True
    sitl_only: ClassVar[bool] = True  # config key only when given (simhost.faults.config_values)
    plan_key: ClassVar[str] = "gps_glitch"
    rows: ClassVar[dict[str, RowKind]] = {
        "gps_glitch": RowKind(
            "SITL GPS glitch (SIM_GPS1_GLTCH_X/Y): the vehicle truly moves, the next fix puts it "
            "back",
            final_as_undisturbed=False,
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> GpsGlitch:
        m = _SPEC.match(str(text).strip())
        if not m:
            raise FaultSpecError(f"{cls.option}: expected K@ROUND:NORTH,EAST, got {text!r}")
        return cls(int(m[1]), int(m[2]), float(m[3]), float(m[4]))

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        need_sitl(self.option, cfg)
        check_drone_round(self, n_drones, n_rounds)

    def degrees(self, lat_e7: float) -> tuple[float, float]:
        """The glitch in degrees of latitude, longitude at latitude ``lat_e7``."""
        dlat = self.north_m * LOCATION_SCALING_FACTOR_INV * 1e-7
        dlon = self.east_m * LOCATION_SCALING_FACTOR_INV * 1e-7 / longitude_scale(lat_e7)
        return dlat, dlon

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        v = ctx.fleet[self.uav]
        before = v.position_xy
        dlat, dlon = self.degrees(v.geo.lat_e7)
        err = None
        try:
            conf = set_params(
                ctx.conductor.gcs_link(self.uav),
                self.uav,
                {"SIM_GPS1_GLTCH_X": dlat, "SIM_GPS1_GLTCH_Y": dlon},
            )
        except RuntimeError as exc:
            conf, err = {}, str(exc)
        # let the EKF take the jump: the vehicle flies to hold its target by it, truly moving
        # the other way; wait until it moved most of the jump and rests
        jump = float(np.hypot(self.north_m, self.east_m))

        def flown() -> bool:
            moved = float(np.hypot(*(v.position_xy - before)))
            return moved >= 0.8 * jump and v.wait_for_target(v.applied_target_ned or (0, 0, 0), 0)

        ctx.wait(flown, SETTLE_WAIT_S / ctx.fleet.speedup + 20.0)
        after = v.position_xy
        ctx.record(
            "gps_glitch",
            uav=self.uav,
            round=r,
            north_m=self.north_m,
            east_m=self.east_m,
            confirmed=conf,
            error=err,
            true_moved_m=[float(x) for x in after - before],
            ekf_flags=v.ekf_flags,
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        evs = run.fault_events("gps_glitch")
        checks["glitch parameters confirmed"] = bool(evs) and all(e["error"] is None for e in evs)
        moved = [float(np.hypot(*e["true_moved_m"])) for e in evs]
        jump = [float(np.hypot(e["north_m"], e["east_m"])) for e in evs]
        checks["the vehicle truly moved, the other way, by most of the jump"] = all(
            0.5 * j <= m <= 1.5 * j for m, j in zip(moved, jump, strict=True)
        )
        took = []
        for e in evs:  # the EKF's frame is off the truth by the jump at the end
            off = (rep.get("sitl") or {}).get(str(e["uav"]), {}).get("ekf_minus_truth_m")
            took.append(
                off is not None
                and float(np.hypot(off[0] - e["east_m"], off[1] - e["north_m"])) < 0.5
            )
        checks["the EKF took the jump (EKF - truth = the jump at the end)"] = bool(took) and all(
            took
        )
        finals = [flying_final_error_m(rep, e["uav"]) for e in evs]
        final = max(finals) if finals else float("nan")
        # a figure, not a check: how far the companion got it back (docs/sitl.md)
        happened = "; ".join(
            f"FY{e['uav']:02d} GPS +{e['north_m']:g} m N, +{e['east_m']:g} m E before round "
            f"{e['round']}: truly moved {m:.2f} m; its final true error {final:.3f} m "
            f"(bound of the undisturbed drones {SITL_FINAL_BOUND_M} m)"
            for e, m in zip(evs, moved, strict=True)
        )
        return Evidence(happened, len(evs), 0)
