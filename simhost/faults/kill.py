"""``--kill-companion K@R[:restart]``: SIGKILL companion K just before round R is announced.

With ``restart`` a new companion K is started at once, and after round R the mission waits until
it is alive, ready and subscribed before round R + 1 (it misses round R and rejoins at the next
one). Without, the companion stays dead: the conductor lists it as ``absent`` in every round it
would have listened in, and ``report.faults.never_back`` names it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.evidence import FLOAT32_M, PX4_NO_JUMP_M, at_most_one_action, receiver_in
from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind
from simhost.faults.spec import check_drone_round, parse_at

if TYPE_CHECKING:
    from simhost.evidence import CaseRun
    from simhost.faults.base import MissionSettings


@dataclass
class KillCompanion(Fault):
    uav: int
    round: int
    restart: bool

    option: ClassVar[str] = "--kill-companion"
    metavar: ClassVar[str] = "K@ROUND[:restart]"
    help: ClassVar[str] = (
        "SIGKILL companion K before round ROUND (0-based); restart: start it again"
    )
    repeatable: ClassVar[bool] = True
    plan_key: ClassVar[str] = "kills"
    rows: ClassVar[dict[str, RowKind]] = {
        "kill_restart": RowKind("companion SIGKILLed and restarted"),
        "kill_never_back": RowKind(
            "companion SIGKILLed, never restarted", final_as_undisturbed=False
        ),
    }

    @classmethod
    def parse(cls, text: Any) -> KillCompanion:
        k, r, opt = parse_at(cls.option, str(text))
        if opt not in (None, "restart"):
            raise FaultSpecError(f"{cls.option}: option must be 'restart', got {opt!r}")
        return cls(k, r, opt == "restart")

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, n_drones, n_rounds)
        if not cfg.companions.spawn:
            raise FaultSpecError(f"{self.option} needs companions started by the mission")

    def __post_init__(self) -> None:
        self._killed_at: float | None = None  # set while a restarted companion is awaited

    def install(self, ctx: FaultContext) -> None:
        self._killed_at = None

    def before_round(self, r: int, ctx: FaultContext) -> None:
        if r != self.round:
            return
        if ctx.companions is None:
            raise FaultSpecError(f"{self.option} needs companions started by the mission")
        t0 = time.monotonic()
        pid = ctx.companions.kill(self.uav)
        down = ctx.wait(lambda: self.uav not in ctx.conductor.alive, 5.0)
        rec: dict[str, Any] = {
            "uav": self.uav,
            "round": self.round,
            "pid": pid,
            "restart": self.restart,
            "seen_down_s": round(time.monotonic() - t0, 3) if down else None,
        }
        if self.restart:
            rec["new_pid"] = ctx.companions.spawn(self.uav)
            self._killed_at = t0
        else:
            ctx.never_back.add(self.uav)
            rec["position_ned"] = _finite_ned(ctx.fleet.vehicles[self.uav].position_ned)
        ctx.record("kill_companion", **rec)

    def after_round(self, r: int, ctx: FaultContext) -> None:
        """After the kill round: wait until the restarted companion is back for the next. After
        every round from a kill for good on: where the orphaned vehicle thinks it is
        (``position_ned``: the EKF's on SITL, what its autopilot holds)."""
        if not self.restart and r >= self.round:
            ned = _finite_ned(ctx.fleet.vehicles[self.uav].position_ned)
            ctx.record("orphan_position", uav=self.uav, round=r, position_ned=ned)
        if r != self.round or self._killed_at is None or r + 1 >= ctx.n_rounds:
            return
        k, t0, self._killed_at = self.uav, self._killed_at, None
        missing = ctx.conductor.wait_companions([k], ctx.ready_timeout_s)
        not_ready = ctx.conductor.wait_companions_ready([k], ctx.ready_timeout_s)
        unmatched = ctx.sensor.wait_subscribers([k], ctx.ready_timeout_s)
        ctx.record(
            "companion_rejoined",
            uav=k,
            before_round=r + 1,
            back=not (missing or not_ready or unmatched),
            restart_to_ready_s=round(time.monotonic() - t0, 3),
        )

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        if row == "kill_restart":
            kills = [e for e in run.fault_events("kill_companion") if e["restart"]]
            back = run.fault_events("companion_rejoined")
            checks["killed and restarted"] = bool(kills) and len(back) == len(kills)
            checks["rejoined at the next round"] = all(e["back"] for e in back)
            absent_rounds = {(k, r["round"]) for r in rep["rounds"] for k in r.get("absent", [])}
            checks["absent only in the kill round"] = absent_rounds == {
                (e["uav"], e["round"]) for e in kills if receiver_in(rep, e["uav"], e["round"])
            }
            multi, _ = at_most_one_action(run)
            checks["at most one action per (uav, round)"] = multi == 0
            happened = "; ".join(
                f"FY{e['uav']:02d} killed before round {e['round']}, back and ready after "
                f"{b['restart_to_ready_s']} s, reported from round {b['before_round']}"
                for e, b in zip(kills, back, strict=False)
            )
            return Evidence(happened, len(kills), multi)
        kills = [e for e in run.fault_events("kill_companion") if not e["restart"]]
        gone = {e["uav"] for e in kills}
        absent = set(rep["summary"].get("companions_absent", []))
        checks["killed"] = bool(kills)
        checks["the report names the absent companion"] = absent == gone and bool(gone)
        vehicles = (rep.get("config") or {}).get("vehicles")
        moved = ""
        if vehicles == "px4-sitl":
            # real PX4: the dead companion's setpoints stop, so PX4's own offboard-loss failsafe
            # (COM_OF_LOSS_T, then COM_OBL_RC_ACT, which the fleet sets to 5, Hold) takes the
            # vehicle, which holds where it was (with PX4's default 0, Position mode without RC,
            # it descended and landed: docs/sitl.md)
            modes = {e["uav"]: (rep.get("sitl") or {}).get(str(e["uav"]), {}).get("modes", [])
                     for e in kills}  # fmt: skip
            checks[
                "PX4's offboard-loss failsafe took the orphaned vehicle (OFFBOARD, then Hold)"
            ] = all("AUTO.LOITER" in m[4:] or "POSCTL" in m[4:] for m in modes.values())
            # PX4 holds its own estimate: the EKF position against where the EKF was at the kill
            # (the other PX4 rows' no-jump bound). The truth moves by the estimate's error
            # besides, which nothing on board sees: reported, not bounded (two instants of it were
            # 1.02 m, and once in CI more than 1.5 m, apart). A return home would be tens of
            # metres; the altitude check rules out landing
            held = _orphan_ekf_moved_m(run, kills)
            checks[f"it holds where it was (EKF within {PX4_NO_JUMP_M:g} m of it at the kill)"] = (
                bool(held) and max(held) <= PX4_NO_JUMP_M
            )
            drift = _orphan_drift_m(rep, kills)
            moved = (
                f"; orphaned vehicle moved at most {max(held, default=math.nan):.2f} m (EKF), "
                f"{max(drift, default=math.nan):.2f} m (truth, from the round before the kill)"
            )
            alt, tol = rep.get("config", {}).get("altitude_m"), rep.get("altitude_tolerance_m", 0.6)
            low = [
                r["live_alt_m"][e["uav"]]
                for e in kills
                for r in rep["rounds"]
                if r["round"] >= e["round"] and r.get("live_alt_m") and alt is not None
                and abs(r["live_alt_m"][e["uav"]] - alt) > tol
            ]  # fmt: skip
            checks[f"and at the mission altitude (EKF within {tol:g} m: not landing)"] = not low
        elif vehicles == "sitl":
            # real ArduCopter never matches the plan to float32; what matters there is what
            # GUID_TIMEOUT does: it concerns velocity/attitude targets, a position target is held
            drift = _orphan_drift_m(rep, kills)
            checks["the orphaned vehicle holds its last target (within 0.15 m)"] = (
                max(drift, default=0.0) <= 0.15
            )
        else:
            checks["the others follow the plan until the kill"] = all(
                r["max_live_vs_planned_m"] <= FLOAT32_M
                for r in rep["rounds"]
                if r["round"] < min(e["round"] for e in kills)
            )
        happened = "; ".join(
            f"FY{e['uav']:02d} killed before round {e['round']}; mission finished "
            f"{rep['summary']['rounds_completed']} rounds, companions_absent "
            f"{rep['summary']['companions_absent']}"
            for e in kills
        )
        return Evidence(happened + moved, len(kills), 0)


def _finite_ned(ned: Any) -> list[float] | None:
    """``position_ned`` as a list, None while unknown (NaN before the first estimate)."""
    import numpy as np

    a = np.asarray(ned, dtype=float)
    return a.tolist() if a.shape == (3,) and np.isfinite(a).all() else None


def _orphan_ekf_moved_m(run: CaseRun, kills: list[dict[str, Any]]) -> list[float]:
    """How far each killed companion's vehicle's own position (``orphan_position`` records:
    the EKF's on SITL) is, horizontally, after each round from the kill on, from where it was at
    the kill; empty when either was unknown."""
    import numpy as np

    at_kill = {e["uav"]: e.get("position_ned") for e in kills}
    return [
        float(np.hypot(*(np.asarray(o["position_ned"][:2]) - np.asarray(at_kill[o["uav"]][:2]))))
        for o in run.fault_events("orphan_position")
        if at_kill.get(o["uav"]) is not None and o["position_ned"] is not None
    ]


def _orphan_drift_m(rep: dict[str, Any], kills: list[dict[str, Any]]) -> list[float]:
    """How far each killed companion's vehicle is (truth), in every round from its kill on, from
    where it was the round before the kill."""
    import numpy as np

    return [
        float(np.hypot(*(np.asarray(r["live_xy"][e["uav"]]) - np.asarray(
            rep["rounds"][max(e["round"] - 1, 0)]["live_xy"][e["uav"]]))))
        for e in kills
        for r in rep["rounds"]
        if r["round"] >= e["round"]
    ]  # fmt: skip
