"""``--boot-order companions-first``: the companions start, connect to their vehicles and report
before the ground station arms and takes off (the order on a real drone: the onboard computer
boots with the flight controller, long before the takeoff).

Before :meth:`simhost.conductor.Conductor.prepare_vehicles` the mission waits until every
companion is alive, connected to its (disarmed, landed) vehicle and reports ``waiting_guided``.
The row checks what used to go wrong in this order: every vehicle must hold the mission altitude
(within 0.1 m) after every round, and no companion setpoint in ``mission.tlog`` may be below the
floor or off the mission altitude (the companions used to take their altitude at the first
armed + GUIDED they saw, 0-5 m during the climb).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.evidence import live_equals_plan, target_altitudes
from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.vehicle_ops import companion_state

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings

ORDERS = ("companions-first",)
FLOOR_M = 2.0  # the companions' default --min-altitude-m


@dataclass
class BootOrder(Fault):
    order: str

    option: ClassVar[str] = "--boot-order"
    metavar: ClassVar[str] = "companions-first"
    help: ClassVar[str] = (
        "companions-first: wait until every companion is up and connected to its landed vehicle "
        "before the vehicles are armed and take off"
    )
    plan_key: ClassVar[str] = "boot_order"
    rows: ClassVar[dict[str, RowKind]] = {
        "boot_order": RowKind(
            "boot order: companions started and connected before the vehicles take off"
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> BootOrder:
        if str(text) not in ORDERS:
            raise FaultSpecError(f"{cls.option}: expected one of {ORDERS}, got {text!r}")
        return cls(str(text))

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        if not cfg.companions.spawn:
            raise FaultSpecError(f"{self.option} needs companions started by the mission")

    def before_prepare(self, ctx: FaultContext) -> None:
        t0 = time.monotonic()
        ids = ctx.present()

        def connected(k: int) -> bool:
            return (
                k in ctx.conductor.alive
                and ctx.fleet.servers[k].client_count >= 1
                and companion_state(ctx, k)[0] == "waiting_guided"
            )

        # starting ten Python processes on a loaded 2-core host has taken over 30 s
        up = ctx.wait(lambda: all(connected(k) for k in ids), 2 * ctx.ready_timeout_s)
        vehicles = [ctx.fleet.vehicles[k] for k in ids]
        ctx.record(
            "boot_order",
            order=self.order,
            companions_up=up,
            waited_s=round(time.monotonic() - t0, 3),
            states={str(k): companion_state(ctx, k)[0] for k in ids},
            vehicles_landed_disarmed=all(not v.armed and v.altitude_m == 0.0 for v in vehicles),
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        evs = run.fault_events("boot_order")
        checks["companions up and connected before the takeoff"] = bool(evs) and all(
            e["companions_up"] and e["vehicles_landed_disarmed"] for e in evs
        )
        s = rep.get("summary", {})
        checks["every vehicle within 0.1 m of the mission altitude every round"] = (
            s.get("altitude_ok") is True
        )
        alts = target_altitudes(run.out)
        mission_alt = float(rep.get("mission_altitude_m", 0.0))
        checks["no companion target below the floor"] = alts is not None and alts[0] >= FLOOR_M
        checks["every companion target at the mission altitude"] = alts is not None and (
            abs(alts[0] - mission_alt) <= 1e-5 and abs(alts[1] - mission_alt) <= 1e-5
        )
        checks["live = plan every round"] = live_equals_plan(rep)
        happened = "; ".join(
            f"{len(e['states'])} companions up and waiting {e['waited_s']} s before the takeoff"
            for e in evs
        )
        if alts is not None:
            happened += (
                f"; companion targets in the tlog at {alts[0]:g}-{alts[1]:g} m; max altitude "
                f"error {s.get('max_altitude_error_m')} m"
            )
        return Evidence(happened, len(evs), 0)
