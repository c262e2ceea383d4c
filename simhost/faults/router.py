"""``--restart-router R[:DOWN_S]``: SIGKILL the Zenoh router before round R, restart it.

The mission runs ``emcon-simhost router`` as its own child process
(:class:`simhost.router.RouterProcess`, on ``--zenoh-listen``) and connects as a client; before
round R the router is SIGKILLed, left down ``DOWN_S`` seconds (default 1), and started again on
the same endpoint. Companions and the simhost reconnect by themselves; the mission waits until
every companion's token and subscriptions are back.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.spec import check_drone_round

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings


@dataclass
class RestartRouter(Fault):
    round: int
    down_s: float = 1.0

    option: ClassVar[str] = "--restart-router"
    metavar: ClassVar[str] = "ROUND[:DOWN_S]"
    help: ClassVar[str] = (
        "run emcon-simhost router as a child process and SIGKILL/restart it before ROUND"
    )
    plan_key: ClassVar[str] = "router_restart"
    needs_router_process: ClassVar[bool] = True
    rows: ClassVar[dict[str, RowKind]] = {
        "router_restart": RowKind("Zenoh router process SIGKILLed, down 1 s, restarted"),
    }

    @classmethod
    def parse(cls, text: Any) -> RestartRouter:
        r, _, down = str(text).strip().partition(":")
        try:
            fault = cls(int(r), float(down) if down else 1.0)
        except ValueError as exc:
            raise FaultSpecError(f"{cls.option}: expected ROUND[:DOWN_S], got {text!r}") from exc
        if not (math.isfinite(fault.down_s) and 0 <= fault.down_s <= 60):
            raise FaultSpecError(f"{cls.option}: DOWN_S must be in [0, 60], got {fault.down_s}")
        return fault

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, None, n_rounds)
        if cfg.network.router:
            raise FaultSpecError(f"{self.option} runs its own router: do not pass --router")

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        if ctx.router is None:
            raise FaultSpecError(f"{self.option} needs the mission to run the router process")
        t0 = time.monotonic()
        ctx.router.kill()
        all_ids = ctx.present()
        seen_down = ctx.wait(lambda: not (set(all_ids) & ctx.conductor.alive), 5.0)
        time.sleep(self.down_s)
        t1 = time.monotonic()
        ctx.router.start()
        missing = ctx.conductor.wait_companions(all_ids, ctx.ready_timeout_s)
        unmatched = ctx.sensor.wait_subscribers(
            ctx.present(ctx.formation.non_reference_ids), ctx.ready_timeout_s
        )
        round_pub = ctx.conductor.wait_round_publisher(ctx.ready_timeout_s)
        ctx.record(
            "restart_router",
            round=self.round,
            down_s=round(t1 - t0, 3),
            companions_seen_down=seen_down,
            reconnected=not missing and not unmatched and round_pub,
            missing=missing,
            reconnect_s=round(time.monotonic() - t1, 3),
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        evs = run.fault_events("restart_router")
        checks["router restarted"] = bool(evs)
        checks["everyone reconnected by themselves"] = all(e["reconnected"] for e in evs)
        happened = "; ".join(
            f"router down {e['down_s']} s before round {e['round']}; all companions back "
            f"{e['reconnect_s']} s after its restart"
            for e in evs
        )
        return Evidence(happened, len(evs), 0)
