"""Evidence from a finished mission's outputs, for the reliability checks of each fault.

A :class:`Case` is one mission of the campaign (:mod:`simhost.reliability`) to run, a
:class:`CaseRun` one that ran: its output directory, exit code, captured output and
``report.json``. The helpers read what the mission left there: every companion's JSON log lines,
the targets each companion sent per round, crash evidence, the distinct usable targets in
``mission.tlog``, the fault records.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.formation_spec import parse_formation
from protocol.geometry import PAPER_FORMATION, Formation
from protocol.ids import COMPANION_COMPID

FLOAT32_M = 1e-5  # float32 resolution of positions near 100 m is about 7.6e-6 m
#: how far a real PX4 SITL (SIH) vehicle's own position (EKF) may move across a fault and still be
#: "no jump": Hold and the hand-overs hold the estimate loosely. Measured (largest coordinate,
#: docs/sitl.md): a 4 s setpoint cut 0.25-0.85 m on an idle machine (six runs) and 1.008 and 1.557
#: m under the suite's load; a ground station's HOLD 0.20-0.58 m, MAVSDK's hand-over 0.21-0.56 m,
#: a dead companion's Hold 0.04-0.84 m. A jump (a stale or zeroed target) is tens of metres
PX4_NO_JUMP_M = 2.5


def real_autopilot(rep: dict[str, Any]) -> str | None:
    """``"sitl"`` (ArduCopter) or ``"px4-sitl"`` when the mission flew a real autopilot, else
    None: the built-in vehicles reproduce the plan to float32, real ones do not."""
    v = (rep.get("config") or {}).get("vehicles")
    return v if v in ("sitl", "px4-sitl") else None


def plan_check(rep: dict[str, Any], checks: dict[str, bool]) -> None:
    """ "live = plan every round" on the built-in vehicles; a real autopilot never reproduces the
    ideal plan (it flies), so there the check is that every round completed (rows check their
    own vehicle's move)."""
    if real_autopilot(rep):
        checks["real autopilot: every round completed"] = rep.get("complete") is True
    else:
        checks["live = plan every round"] = live_equals_plan(rep)


def no_jump_m(rep: dict[str, Any]) -> float:
    """The largest move across a fault that is not a jump: float32 on the built-in vehicles,
    :data:`PX4_NO_JUMP_M` on real PX4, 0.15 m on real ArduCopter (its centimetre hold)."""
    return {"px4-sitl": PX4_NO_JUMP_M, "sitl": 0.15}.get(real_autopilot(rep) or "", FLOAT32_M)


@dataclass(frozen=True)
class Case:
    """One mission of the campaign: its name, ``emcon-simhost mission`` arguments and the
    reliability rows evaluated on it."""

    name: str
    args: tuple[str, ...]
    rows: tuple[str, ...]  # row kinds evaluated on this mission
    timeout_s: float = 240.0

    @property
    def n_drones(self) -> int:
        """The mission's formation size (its vehicle ports): that of ``--formation`` in
        ``args``, else the paper's ten."""
        return case_formation(self.args).n_drones


def case_formation(args: tuple[str, ...]) -> Formation:
    """The formation a case's mission flies (``--formation SPEC`` or ``--formation=SPEC``)."""
    for i, a in enumerate(args):
        if a == "--formation" and i + 1 < len(args):
            return parse_formation(args[i + 1])
        if a.startswith("--formation="):
            return parse_formation(a.split("=", 1)[1])
    return PAPER_FORMATION


@dataclass
class CaseRun:
    case: Case
    out: Path
    returncode: int
    stdout: str
    stderr: str
    report: dict[str, Any] | None
    rows: list[dict[str, Any]] = field(default_factory=list)

    @property
    def rep(self) -> dict[str, Any]:
        return self.report or {}

    @property
    def injected(self) -> dict[str, Any]:
        """``report.faults.injected``: injection counts of every fault."""
        return dict(self.rep.get("faults", {}).get("injected", {}))

    @property
    def counters(self) -> dict[str, Any]:
        return dict(self.rep.get("counters", {}))

    def fault_events(self, kind: str) -> list[dict[str, Any]]:
        """``report.faults.events`` records of one fault (``"kill_companion"``, ...)."""
        return [e for e in self.rep.get("faults", {}).get("events", []) if e.get("fault") == kind]


def companion_events(out: Path) -> dict[int, list[dict[str, Any]]]:
    """Every JSON log line of every ``companion-K.log`` (restarted companions append)."""
    events: dict[int, list[dict[str, Any]]] = {}
    for path in sorted(out.glob("companion-*.log")):
        k = int(path.stem.split("-")[1])
        rows = []
        for line in path.read_text(errors="replace").splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                rows.append({"event": "non_json_line", "text": line[:300]})
        events[k] = rows
    return events


def actions_per_round(out: Path) -> Counter[tuple[int, int]]:
    """How many targets each companion sent per round (``target_sent`` log lines)."""
    c: Counter[tuple[int, int]] = Counter()
    for k, evs in companion_events(out).items():
        for e in evs:
            if e.get("event") == "target_sent":
                c[(k, int(e["round"]))] += 1
    return c


def crashes(run: CaseRun) -> list[str]:
    """Crash evidence: the mission failed, a traceback or an internal error in a companion."""
    found = []
    if run.returncode not in (0, 3) or run.report is None:
        found.append(f"mission exit {run.returncode}: {run.stderr[-500:]}")
    if "Traceback" in run.stderr:
        found.append("traceback in the mission's stderr")
    for k, evs in companion_events(run.out).items():
        for e in evs:
            if e.get("event") == "internal_error" or "Traceback" in e.get("text", ""):
                found.append(f"companion {k}: {e}")
    return found


def _companion_setpoints(out: Path) -> Iterator[tuple[float, Any, float | None]]:
    """``(unix time, message, home z)`` of every SET_POSITION_TARGET_LOCAL_NED a companion
    (:data:`~protocol.ids.COMPANION_COMPID`) sent, in ``mission.tlog``; home z is the sending
    vehicle's latest HOME_POSITION.z before it (None before any)."""
    from protocol.mavlink import read_tlog

    home: dict[int, float] = {}
    for rec in read_tlog(out / "mission.tlog"):
        m = rec.msg
        kind, companion = m.get_type(), m.get_srcComponent() == COMPANION_COMPID
        if kind == "HOME_POSITION" and not companion:
            home[int(m.get_srcSystem())] = float(m.z)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED" and companion:
            yield rec.t_s, m, home.get(int(m.get_srcSystem()))


def tlog_distinct_targets(out: Path) -> dict[int, int]:
    """Distinct usable SET_POSITION_TARGET_LOCAL_NED values sent as a companion (local NED,
    position-only mask, finite and in range) per sysid."""
    seen: dict[int, set[tuple[float, float, float]]] = {}
    for _, m, _ in _companion_setpoints(out):
        if m.coordinate_frame == 1 and m.type_mask == 0x0DF8:
            xyz = (float(m.x), float(m.y), float(m.z))
            # usable targets only: an attacker's rejected NaN / huge ones are not actions
            if all(math.isfinite(v) and abs(v) <= 1e4 for v in xyz) and xyz[2] <= 0:
                seen.setdefault(int(m.get_srcSystem()), set()).add(xyz)
    return {s: len(v) for s, v in seen.items()}


def tlog_companion_setpoints(out: Path) -> list[tuple[float, int, tuple[float, float, float]]]:
    """Every SET_POSITION_TARGET_LOCAL_NED a companion sent, as ``(unix time, sysid, (x, y,
    z))`` from ``mission.tlog``."""
    return [
        (t, int(m.get_srcSystem()), (float(m.x), float(m.y), float(m.z)))
        for t, m, _ in _companion_setpoints(out)
    ]


def tlog_setpoint_heights_m(out: Path) -> list[tuple[float, int, float | None]]:
    """Every companion setpoint of ``mission.tlog`` as ``(unix time, sysid, height above home)``:
    home is the vehicle's latest HOME_POSITION.z in the log before the setpoint (None before
    any). PX4 moves home on the way (at arming, with EKF2's height, again after a landing:
    0.51 -> 0.01 m measured after an RTL), and the companion holds its altitude above the home
    the vehicle reports, so that is the ground each setpoint is judged against."""
    return [
        (t, int(m.get_srcSystem()), None if ground is None else ground - float(m.z))
        for t, m, ground in _companion_setpoints(out)
    ]


def target_altitudes(out: Path) -> tuple[float, float] | None:
    """(lowest, highest) altitude (-z) of every companion setpoint in ``mission.tlog``."""
    zs = [xyz[2] for _, _, xyz in tlog_companion_setpoints(out)]
    return (-max(zs), -min(zs)) if zs else None


def undisturbed_error_m(rep: dict[str, Any]) -> float:
    """Final max error of the undisturbed mission: the plan's float32 prediction."""
    from simhost.report import max_distance_m

    return float(max_distance_m(rep["planned_mission_final_xy"], rep["desired_xy"]))


def live_equals_plan(rep: dict[str, Any]) -> bool:
    """Every round ended where the planner predicted (within float32 resolution)."""
    return all(
        r["max_live_vs_planned_m"] is not None and r["max_live_vs_planned_m"] <= FLOAT32_M
        for r in rep["rounds"]
    )


def at_most_one_action(run: CaseRun) -> tuple[int, int]:
    """(rounds with more than one action of one drone, total actions)."""
    acts = actions_per_round(run.out)
    return sum(1 for n in acts.values() if n > 1), sum(acts.values())


def receiver_in(rep: dict[str, Any], uav: int, rnd: int) -> bool:
    """Drone ``uav`` listened in round ``rnd``."""
    return any(r["round"] == rnd and uav in r["receivers"] for r in rep["rounds"])


# ---- silent missions ---------------------------------------------------------------------------

CONVERGED_M = 1.0e-3
"""A disturbed silent mission has converged when every drone ends within 1 mm of its desired
place (the planner's ``round_within_1mm``)."""


def silent_checks(rep: dict[str, Any], checks: dict[str, bool]) -> int:
    """The checks of every silent-mission row: no drone moved half way in a slot, nothing
    crossed the radio during the silence. Returns the half moves (the row's bad moves)."""
    s = rep.get("summary", {})
    half = int(s.get("half_moves", -1))
    checks["no half move (every slot ends at its start or at the reported target)"] = half == 0
    checks["nothing on the radio during the silence"] = s.get("radio_during_silence") == 0
    return max(half, 0)


def position_in(rep: dict[str, Any], rnd: int, uav: int) -> list[float]:
    """Drone ``uav``'s true position after round (slot) ``rnd`` (-1: the start)."""
    if rnd < 0:
        return list(rep["initial_xy"][uav])
    return list(rep["rounds"][rnd]["live_xy"][uav])


def next_receive_slot(rep: dict[str, Any], uav: int, after: int) -> int | None:
    """The first round after ``after`` in which ``uav`` listens."""
    for r in rep["rounds"][after + 1 :]:
        if uav in r["receivers"]:
            return int(r["round"])
    return None
