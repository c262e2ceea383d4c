"""``--sitl-wind SPEED[:DIR[:TURB]]@ROUND``: from round ROUND on, ArduPilot's simulator blows a
wind of SPEED m/s from DIR degrees (default 0, north) with turbulence TURB m/s (default 0) on
every SITL vehicle (``SIM_WIND_SPD``, ``SIM_WIND_DIR``, ``SIM_WIND_TURB`` by PARAM_SET on the
ground station's link, each confirmed by PARAM_VALUE). ``--vehicles sitl`` only.

What it shows: the position controller leans into the wind; the truth leaves the target while the
gust builds, overshoots grow, and the companions correct from where the vehicles truly are in the
next rounds. Row ``sitl_wind``: every parameter confirmed, every round complete, the final true
error within the SITL bound.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.spec import check_drone_round, need_sitl
from simhost.sitl.params import set_params

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings

_SPEC = re.compile(r"^([0-9.]+)(?::([0-9.]+))?(?::([0-9.]+))?@(\d+)$")
#: final max true error a SITL row accepts (docs/sitl.md: 0.07-0.11 m undisturbed, 10 drones)
SITL_FINAL_BOUND_M = 0.25


def flying_final_error_m(rep: dict[str, Any], only: int | None = None) -> float:
    """Final max true error of the drones still flying the formation (not sent home or landed
    by a fault, companion not killed for good); of drone ``only`` alone when given."""
    import numpy as np

    live = np.asarray(rep["live_final_xy"], dtype=float)
    des = np.asarray(rep["desired_xy"], dtype=float)
    gone = {int(k) for k in (rep.get("altitude_exempt") or {})}
    gone |= set((rep.get("faults") or {}).get("never_back") or [])
    # and every drone another fault acted on (a glitched GPS, a killed companion)
    gone |= {int(e["uav"]) for e in (rep.get("faults") or {}).get("events", []) if "uav" in e}
    ids = [only] if only is not None else [k for k in range(len(des)) if k not in gone]
    return float(max(np.hypot(*(live[k] - des[k])) for k in ids))


@dataclass
class SitlWind(Fault):
    speed_mps: float
    direction_deg: float
    turbulence_mps: float
    round: int

    option: ClassVar[str] = "--sitl-wind"
    metavar: ClassVar[str] = "SPEED[:DIR[:TURB]]@ROUND"
    help: ClassVar[str] = "SITL: wind of SPEED m/s from DIR deg (turbulence TURB m/s) from ROUND"
    sitl_only: ClassVar[bool] = True  # config key only when given (simhost.faults.config_values)
    plan_key: ClassVar[str] = "sitl_wind"
    rows: ClassVar[dict[str, RowKind]] = {
        "sitl_wind": RowKind("SITL wind (SIM_WIND_SPD/DIR/TURB)", final_as_undisturbed=False),
    }

    @property
    def uav(self) -> int:
        return 0  # every vehicle; check_drone_round checks the round only

    @classmethod
    def parse(cls, text: Any) -> SitlWind:
        m = _SPEC.match(str(text).strip())
        if not m:
            raise FaultSpecError(f"{cls.option}: expected SPEED[:DIR[:TURB]]@ROUND, got {text!r}")
        spd, d, turb, r = m.groups()
        return cls(float(spd), float(d or 0.0), float(turb or 0.0), int(r))

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        need_sitl(self.option, cfg)
        check_drone_round(self, None, n_rounds)
        if not 0 <= self.speed_mps <= 20:
            raise FaultSpecError(f"{self.option}: speed {self.speed_mps} outside 0..20 m/s")

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        values = {
            "SIM_WIND_SPD": self.speed_mps,
            "SIM_WIND_DIR": self.direction_deg,
            "SIM_WIND_TURB": self.turbulence_mps,
        }
        confirmed = {}
        for k in range(ctx.n_drones):
            try:
                confirmed[str(k)] = set_params(ctx.conductor.gcs_link(k), k, values)
            except RuntimeError as exc:
                confirmed[str(k)] = {"error": str(exc)}
        ctx.record("sitl_wind", round=r, values=values, confirmed=confirmed)

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        evs = run.fault_events("sitl_wind")
        ok = bool(evs) and all("error" not in c for e in evs for c in e["confirmed"].values())
        checks["every vehicle confirmed the wind parameters"] = ok
        final = flying_final_error_m(rep)
        checks[f"final true error <= {SITL_FINAL_BOUND_M} m"] = final <= SITL_FINAL_BOUND_M
        s = rep.get("sitl_summary") or {}
        happened = "; ".join(
            f"wind {e['values']['SIM_WIND_SPD']:g} m/s from {e['values']['SIM_WIND_DIR']:g} deg "
            f"(turbulence {e['values']['SIM_WIND_TURB']:g}) before round {e['round']} on "
            f"{len(e['confirmed'])} vehicles: final {final:.3f} m, largest overshoot "
            f"{s.get('max_overshoot_m', 0):.2f} m"
            for e in evs
        )
        return Evidence(happened, len(evs), 0)
