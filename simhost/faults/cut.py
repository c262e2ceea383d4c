"""``--cut-mavlink K@R``: before round R, close every MAVLink connection of vehicle K.

:meth:`simhost.vehicle.VehicleServer.disconnect_clients` drops the companion's and the ground
station's links; both reconnect by themselves. The mission waits (10 s at most) until the
vehicle gets a setpoint again and records how long that took.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from simhost.evidence import live_equals_plan
from simhost.faults.base import (
    Evidence,
    FaultContext,
    RowKind,
)
from simhost.faults.spec import DroneRoundFault

if TYPE_CHECKING:
    from simhost.evidence import CaseRun


@dataclass
class CutMavlink(DroneRoundFault):
    option: ClassVar[str] = "--cut-mavlink"
    help: ClassVar[str] = "close vehicle K's MAVLink connections before round ROUND"
    plan_key: ClassVar[str] = "cuts"
    rows: ClassVar[dict[str, RowKind]] = {
        "mavlink_cut": RowKind("flight-controller link cut (all TCP connections closed)"),
    }

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        server = ctx.fleet.servers[self.uav]
        v = ctx.fleet.vehicles[self.uav]
        before = int(v.counters.get("setpoints_received", 0))
        t0 = time.monotonic()
        t_unix = time.time()
        dropped = server.disconnect_clients()
        resumed = ctx.wait(lambda: int(v.counters.get("setpoints_received", 0)) > before, 10.0)
        ctx.record(
            "cut_mavlink",
            uav=self.uav,
            round=self.round,
            connections_closed=dropped,
            t_unix=t_unix,
            setpoint_stream_resumed=resumed,
            resumed_after_s=round(time.monotonic() - t0, 3) if resumed else None,
            target_after=list(v.target_ned) if v.target_ned is not None else None,
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        evs = run.fault_events("cut_mavlink")
        checks["cut happened"] = bool(evs) and all(e["connections_closed"] >= 1 for e in evs)
        checks["companion resumed streaming its target"] = all(
            e["setpoint_stream_resumed"] for e in evs
        )
        checks["live = plan every round"] = live_equals_plan(run.rep)
        happened = "; ".join(
            f"FY{e['uav']:02d}: {e['connections_closed']} connections closed, stream resumed "
            f"after {e['resumed_after_s']} s"
            for e in evs
        )
        return Evidence(happened, len(evs), 0)
