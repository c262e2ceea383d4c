"""The reliability campaign: live missions with faults and bad input, and the checks of each.

A *case* is one ``emcon-simhost mission`` run (a child process, free ports) with fault options
(:mod:`simhost.faults`); it yields one or more *rows*, one per fault or bad input it exercises.
Each row says how many times the fault was applied and what happened: crashes, lost round
reports, moves on forged / stale / malformed input, final accuracy against the undisturbed
mission (the planner's float32 prediction of the same schedule, which an undisturbed live
mission reproduces exactly), and whether every check passed.

Used by ``scripts/reliability_campaign.py`` (writes the table into ``docs/reliability.md``) and by
``tests/simulation/test_fault_missions.py`` (the quick half, in CI).
"""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.ids import sysid_of

FLOAT32_M = 1e-5  # float32 resolution of positions near 100 m is about 7.6e-6 m

OBSERVATION_FAULTS = "loss=0.1,dup=0.1,delay=0.1,stale=0.1,reorder=0.2"


@dataclass(frozen=True)
class Case:
    name: str
    args: tuple[str, ...]
    rows: tuple[str, ...]  # row kinds evaluated on this mission
    timeout_s: float = 240.0


def quick_cases(seed: int = 3) -> list[Case]:
    """The fast half (CI): four short predict missions."""
    return [
        Case(
            f"zenoh-faults-s{seed}",
            (
                "--rounds",
                "8",
                "--seed",
                str(seed),
                "--fault-observations",
                OBSERVATION_FAULTS,
                "--fuzz-zenoh",
                "3",
                "--attack-mavlink",
                "4@3:malformed",
                "--cut-mavlink",
                "3@2",
            ),
            ("observations", "zenoh_fuzz", "mavlink_malformed", "mavlink_cut"),
        ),
        Case(
            f"signing-s{seed}",
            (
                "--rounds",
                "8",
                "--seed",
                str(seed),
                "--signing",
                "--attack-mavlink",
                "3@4:forged",
                "--attack-mavlink",
                "5@6:malformed",
                "--cut-mavlink",
                "4@5",
            ),
            ("mavlink_forged", "mavlink_malformed", "mavlink_cut"),
        ),
        Case(
            f"restarts-s{seed}",
            (
                "--seed",
                str(seed),
                "--kill-companion",
                "3@5:restart",
                "--restart-router",
                "12:1",
            ),
            ("kill_restart", "router_restart"),
        ),
        Case(
            f"never-back-s{seed}",
            ("--rounds", "8", "--seed", str(seed), "--kill-companion", "6@5"),
            ("kill_never_back",),
        ),
    ]


def full_cases(seeds: tuple[int, ...] = (3, 1, 6)) -> list[Case]:
    """The whole campaign: the quick cases on several seeds, with 30-round missions and more
    fuzzing, plus observation faults at higher rates."""
    out: list[Case] = []
    for s in seeds:
        for c in quick_cases(s):
            args = list(c.args)
            if "--rounds" in args:  # full-length missions
                i = args.index("--rounds")
                del args[i : i + 2]
            if "--fuzz-zenoh" in args:
                args[args.index("--fuzz-zenoh") + 1] = "10"
            out.append(Case(c.name, tuple(args), c.rows))
        out.append(
            Case(
                f"observations-heavy-s{s}",
                (
                    "--seed",
                    str(s),
                    "--fault-observations",
                    "loss=0.3,dup=0.3,delay=0.3,stale=0.3,reorder=0.5",
                ),
                ("observations",),
            )
        )
    return out


# ---- running one case --------------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _free_base_port(count: int = 10) -> int:
    import random

    rnd = random.Random()
    for _ in range(500):
        base = rnd.randrange(20000, 60000 - 10 * count)
        ok = True
        for i in range(count):
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                try:
                    s.bind(("127.0.0.1", base + 10 * i))
                except OSError:
                    ok = False
                    break
        if ok:
            return base
    raise RuntimeError("no free base port")


@dataclass
class CaseRun:
    case: Case
    out: Path
    returncode: int
    stdout: str
    stderr: str
    report: dict[str, Any] | None
    rows: list[dict[str, Any]] = field(default_factory=list)


def run_case(case: Case, out: Path) -> CaseRun:
    """Run the case's mission (child process) in ``out`` and evaluate its rows."""
    out.mkdir(parents=True, exist_ok=True)
    cmd = [
        sys.executable,
        "-m",
        "simhost.cli",
        "mission",
        "--quiet",
        "--out",
        str(out),
        "--run",
        case.name.replace("_", "-"),
        "--base-port",
        str(_free_base_port()),
        "--zenoh-listen",
        f"tcp/127.0.0.1:{_free_port()}",
        *case.args,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=case.timeout_s)
    rep_path = out / "report.json"
    rep = json.loads(rep_path.read_text()) if rep_path.exists() else None
    run = CaseRun(case, out, proc.returncode, proc.stdout, proc.stderr, rep)
    run.rows = [evaluate(kind, run) for kind in case.rows]
    return run


# ---- evidence from a mission's outputs ---------------------------------------------------------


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


def tlog_distinct_targets(out: Path) -> dict[int, int]:
    """Distinct usable SET_POSITION_TARGET_LOCAL_NED values sent as a companion (compid 191,
    local NED, position-only mask, finite and in range) per sysid."""
    from protocol.mavlink import read_tlog

    seen: dict[int, set[tuple[float, float, float]]] = {}
    for rec in read_tlog(out / "mission.tlog"):
        m = rec.msg
        if (
            m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
            and m.get_srcComponent() == 191
            and m.coordinate_frame == 1
            and m.type_mask == 0x0DF8
        ):
            xyz = (float(m.x), float(m.y), float(m.z))
            # usable targets only: an attacker's rejected NaN / huge ones are not actions
            if all(math.isfinite(v) and abs(v) <= 1e4 for v in xyz) and xyz[2] <= 0:
                seen.setdefault(int(m.get_srcSystem()), set()).add(xyz)
    return {s: len(v) for s, v in seen.items()}


def _fault_events(rep: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    return [e for e in rep.get("faults", {}).get("events", []) if e.get("fault") == kind]


def undisturbed_error_m(rep: dict[str, Any]) -> float:
    """Final max error of the undisturbed mission: the plan's float32 prediction."""
    from simhost.report import max_distance_m

    return float(max_distance_m(rep["planned_mission_final_xy"], rep["desired_xy"]))


# ---- one row per fault -------------------------------------------------------------------------

ROW_TITLES = {
    "observations": "bearing observations lost 10 %, duplicated, delayed, stale replays, "
    "announcement reordered",
    "zenoh_fuzz": "malformed Zenoh payloads on round, bearings and status keys",
    "mavlink_malformed": "malformed MAVLink frames and bad SET_POSITION_TARGET_LOCAL_NED "
    "(NaN, inf, huge, frames, masks) from a third process",
    "mavlink_forged": "--signing: unsigned, wrongly signed and replayed setpoints from a third "
    "process",
    "mavlink_cut": "flight-controller link cut (all TCP connections closed)",
    "kill_restart": "companion SIGKILLed and restarted",
    "kill_never_back": "companion SIGKILLed, never restarted",
    "router_restart": "Zenoh router process SIGKILLed, down 1 s, restarted",
}


def _base(run: CaseRun, kind: str) -> dict[str, Any]:
    rep = run.report or {}
    s = rep.get("summary", {})
    return {
        "case": run.case.name,
        "row": kind,
        "fault": ROW_TITLES[kind],
        "crashes": len(crashes(run)),
        "lost_reports": int(s.get("late_reports", -1)) if rep else -1,
        "rounds": f"{s.get('rounds_completed', 0)}/{len(rep.get('plan', {}).get('schedule', []))}",
        "final_error_m": s.get("final_max_error_m"),
        "undisturbed_error_m": undisturbed_error_m(rep) if rep else None,
        "wall_s": rep.get("timings", {}).get("total_s"),
        "checks": {},
    }


def _live_equals_plan(rep: dict[str, Any]) -> bool:
    return all(
        r["max_live_vs_planned_m"] is not None and r["max_live_vs_planned_m"] <= FLOAT32_M
        for r in rep["rounds"]
    )


def _at_most_one_action(run: CaseRun) -> tuple[int, int]:
    """(rounds with more than one action of one drone, total actions)."""
    acts = actions_per_round(run.out)
    return sum(1 for n in acts.values() if n > 1), sum(acts.values())


def evaluate(kind: str, run: CaseRun) -> dict[str, Any]:
    row = _base(run, kind)
    rep = run.report
    checks: dict[str, bool] = row["checks"]
    if rep is None:
        checks["mission produced a report"] = False
        row.update(times=0, happened="mission failed", bad_moves=None, passed=False)
        return row
    checks["no crash"] = row["crashes"] == 0
    checks["no lost round report"] = row["lost_reports"] == 0
    checks["all rounds run"] = rep.get("complete") is True
    final, undisturbed = row["final_error_m"], row["undisturbed_error_m"]
    inj = rep.get("faults", {}).get("injected", {})
    counters = rep["counters"]
    fn = EVALUATORS[kind]
    happened, times, bad_moves = fn(run, rep, inj, counters, checks)
    if kind not in ("kill_never_back",):
        checks["final error as undisturbed"] = (
            final is not None and final <= undisturbed + FLOAT32_M
        )
    row.update(
        times=times,
        happened=happened,
        bad_moves=bad_moves,
        passed=all(checks.values()),
    )
    return row


def _eval_observations(
    run: CaseRun,
    rep: dict[str, Any],
    inj: dict[str, Any],
    counters: dict[str, Any],
    checks: dict[str, bool],
) -> tuple[str, int, int]:
    multi, total = _at_most_one_action(run)
    checks["live = plan every round (no stale or duplicate acted on)"] = _live_equals_plan(rep)
    checks["at most one action per (uav, round)"] = multi == 0
    done = sum(1 for r in rep["rounds"] for st in r["states"].values() if st == "done")
    checks["one action per done report"] = total == done
    distinct = tlog_distinct_targets(run.out)
    checks["tlog distinct targets <= actions"] = all(
        n <= sum(v for (k, _), v in actions_per_round(run.out).items() if sysid_of(k) == s)
        for s, n in distinct.items()
    )
    comp = counters.get("companions", {})
    dropped = sum(int(c.get("duplicate", 0)) + int(c.get("stale", 0)) for c in comp.values())
    faults = {k: v for k, v in inj.items() if k.startswith(("observations_", "announcements_"))}
    faults.pop("observations_delivered", None)
    checks["faults injected"] = sum(faults.values()) > 0
    times = sum(faults.values())
    happened = (
        ", ".join(f"{k.split('_', 1)[1]} {v}" for k, v in sorted(faults.items()))
        + f"; {rep['summary'].get('resends', 0)} round re-sends; companions dropped {dropped} "
        f"duplicate/stale; {total} actions for {done} done reports"
    )
    return happened, times, multi + (0 if _live_equals_plan(rep) else 1)


def _eval_zenoh_fuzz(
    run: CaseRun,
    rep: dict[str, Any],
    inj: dict[str, Any],
    counters: dict[str, Any],
    checks: dict[str, bool],
) -> tuple[str, int, int]:
    sent_round = int(inj.get("fuzz_sent_round", 0))
    sent_status = int(inj.get("fuzz_sent_status", 0))
    rejected_status = int(counters.get("conductor", {}).get("status_rejected", 0))
    malformed: Counter[int] = Counter()
    for k, evs in companion_events(run.out).items():
        malformed[k] = sum(
            1 for e in evs if e.get("event") == "dropped" and e.get("counter") == "malformed"
        )
    want = {k: sent_round + int(inj.get(f"fuzz_sent_bearings_{k}", 0)) for k in malformed}
    checks["every status payload rejected by the conductor"] = rejected_status == sent_status > 0
    # Zenoh puts may be dropped under congestion before reaching a companion: every payload
    # that arrived must be counted malformed (none accepted, none counted twice).
    checks["round/bearings payloads counted malformed by each companion (>= 99 %)"] = all(
        0.99 * want[k] <= malformed[k] <= want[k] for k in want
    )
    checks["live = plan every round"] = _live_equals_plan(rep)
    times = sent_round + int(inj.get("fuzz_sent_bearings", 0)) + sent_status
    happened = (
        f"{sent_round} round, {inj.get('fuzz_sent_bearings', 0)} bearings, {sent_status} status "
        f"payloads; conductor rejected {rejected_status}; companions counted "
        f"{sum(malformed.values())} malformed (expected {sum(want.values())})"
    )
    return happened, times, 0 if _live_equals_plan(rep) else 1


def _eval_attack(kind: str) -> Callable[..., tuple[str, int, int]]:
    def fn(
        run: CaseRun,
        rep: dict[str, Any],
        inj: dict[str, Any],
        counters: dict[str, Any],
        checks: dict[str, bool],
    ) -> tuple[str, int, int]:
        evs = [e for e in _fault_events(rep, "attack_mavlink") if e["kind"] == kind]
        checks["attack ran"] = bool(evs)
        sent = sum(sum(e["sent"].values()) for e in evs)
        moved = sum(1 for e in evs if e["moved_m"] > 0 or not e["target_unchanged"])
        checks["every bad input counted by the vehicle"] = all(e["all_counted"] for e in evs)
        checks["the drone did not move"] = moved == 0
        checks["live = plan every round"] = _live_equals_plan(rep)
        parts = []
        for e in evs:
            parts.append(
                f"FY{e['uav']:02d}: sent {e['sent']}, counted {e['counted']}, moved "
                f"{e['moved_m']:.1e} m ({e['position_samples']} samples)"
            )
        return "; ".join(parts), sent, moved

    return fn


def _eval_cut(
    run: CaseRun,
    rep: dict[str, Any],
    inj: dict[str, Any],
    counters: dict[str, Any],
    checks: dict[str, bool],
) -> tuple[str, int, int]:
    evs = _fault_events(rep, "cut_mavlink")
    checks["cut happened"] = bool(evs) and all(e["connections_closed"] >= 1 for e in evs)
    checks["companion resumed streaming its target"] = all(
        e["setpoint_stream_resumed"] for e in evs
    )
    checks["live = plan every round"] = _live_equals_plan(rep)
    happened = "; ".join(
        f"FY{e['uav']:02d}: {e['connections_closed']} connections closed, stream resumed after "
        f"{e['resumed_after_s']} s"
        for e in evs
    )
    return happened, len(evs), 0


def _eval_kill_restart(
    run: CaseRun,
    rep: dict[str, Any],
    inj: dict[str, Any],
    counters: dict[str, Any],
    checks: dict[str, bool],
) -> tuple[str, int, int]:
    kills = [e for e in _fault_events(rep, "kill_companion") if e["restart"]]
    back = _fault_events(rep, "companion_rejoined")
    checks["killed and restarted"] = bool(kills) and len(back) == len(kills)
    checks["rejoined at the next round"] = all(e["back"] for e in back)
    absent_rounds = {(k, r["round"]) for r in rep["rounds"] for k in r.get("absent", [])}
    checks["absent only in the kill round"] = absent_rounds == {
        (e["uav"], e["round"]) for e in kills if _receiver_in(rep, e["uav"], e["round"])
    }
    multi, _ = _at_most_one_action(run)
    checks["at most one action per (uav, round)"] = multi == 0
    happened = "; ".join(
        f"FY{e['uav']:02d} killed before round {e['round']}, back and ready after "
        f"{b['restart_to_ready_s']} s, reported from round {b['before_round']}"
        for e, b in zip(kills, back, strict=False)
    )
    return happened, len(kills), multi


def _receiver_in(rep: dict[str, Any], uav: int, rnd: int) -> bool:
    return any(r["round"] == rnd and uav in r["receivers"] for r in rep["rounds"])


def _eval_kill_never(
    run: CaseRun,
    rep: dict[str, Any],
    inj: dict[str, Any],
    counters: dict[str, Any],
    checks: dict[str, bool],
) -> tuple[str, int, int]:
    kills = [e for e in _fault_events(rep, "kill_companion") if not e["restart"]]
    gone = {e["uav"] for e in kills}
    absent = set(rep["summary"].get("companions_absent", []))
    checks["killed"] = bool(kills)
    checks["the report names the absent companion"] = absent == gone and bool(gone)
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
    return happened, len(kills), 0


def _eval_router(
    run: CaseRun,
    rep: dict[str, Any],
    inj: dict[str, Any],
    counters: dict[str, Any],
    checks: dict[str, bool],
) -> tuple[str, int, int]:
    evs = _fault_events(rep, "restart_router")
    checks["router restarted"] = bool(evs)
    checks["everyone reconnected by themselves"] = all(e["reconnected"] for e in evs)
    happened = "; ".join(
        f"router down {e['down_s']} s before round {e['round']}; all companions back "
        f"{e['reconnect_s']} s after its restart"
        for e in evs
    )
    return happened, len(evs), 0


EVALUATORS: dict[str, Callable[..., tuple[str, int, int]]] = {
    "observations": _eval_observations,
    "zenoh_fuzz": _eval_zenoh_fuzz,
    "mavlink_malformed": _eval_attack("malformed"),
    "mavlink_forged": _eval_attack("forged"),
    "mavlink_cut": _eval_cut,
    "kill_restart": _eval_kill_restart,
    "kill_never_back": _eval_kill_never,
    "router_restart": _eval_router,
}


# ---- the table -----------------------------------------------------------------------------------


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per fault kind over all cases (seeds)."""
    by: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(r["row"], []).append(r)
    out = []
    for kind in ROW_TITLES:
        rs = by.get(kind)
        if not rs:
            continue
        out.append(
            {
                "row": kind,
                "fault": ROW_TITLES[kind],
                "missions": len(rs),
                "times": sum(int(r["times"] or 0) for r in rs),
                "crashes": sum(r["crashes"] for r in rs),
                "lost_reports": sum(max(0, r["lost_reports"]) for r in rs),
                "bad_moves": sum(int(r["bad_moves"] or 0) for r in rs),
                "final_error_m": max(r["final_error_m"] or math.inf for r in rs),
                "undisturbed_error_m": max(r["undisturbed_error_m"] or 0 for r in rs),
                "passed": all(r["passed"] for r in rs),
                "happened": rs[0]["happened"],
            }
        )
    return out


def markdown_table(rows: list[dict[str, Any]]) -> str:
    agg = aggregate(rows)
    lines = [
        "| fault or bad input | missions | times | crashes | lost round reports | moves on "
        "forged/stale/malformed | final max error (undisturbed) | pass |",
        "|---|---:|---:|---:|---:|---:|---|---|",
    ]
    for a in agg:
        lines.append(
            f"| {a['fault']} | {a['missions']} | {a['times']} | {a['crashes']} | "
            f"{a['lost_reports']} | {a['bad_moves']} | {a['final_error_m']:.2e} m "
            f"({a['undisturbed_error_m']:.2e} m) | {'yes' if a['passed'] else '**NO**'} |"
        )
    lines.append("")
    lines.append("What happened (first mission of each row):")
    lines.append("")
    for a in agg:
        lines.append(f"- **{a['row']}**: {a['happened']}")
    return "\n".join(lines)
