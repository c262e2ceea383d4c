"""The reliability campaign: live missions with faults and bad input, and the checks of each.

A *case* is one ``emcon-simhost mission`` run (a child process, free ports) with fault options
(:mod:`simhost.faults`); it yields one or more *rows*, one per fault or bad input it exercises.
Each row kind belongs to one fault class (``Fault.rows``), whose ``evaluate`` makes the row's
checks from the mission's outputs (:mod:`simhost.evidence`); the checks common to every row (no
crash, no lost report, all rounds run, final error as undisturbed) are made here.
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
import subprocess
import sys
from pathlib import Path
from typing import Any

from simhost.evidence import (
    FLOAT32_M,
    Case,
    CaseRun,
    actions_per_round,
    companion_events,
    crashes,
    real_autopilot,
    tlog_distinct_targets,
    undisturbed_error_m,
)
from simhost.faults import row_kinds
from simhost.ports import free_base_port, free_port

__all__ = [
    "FLOAT32_M",
    "ROW_TITLES",
    "Case",
    "CaseRun",
    "actions_per_round",
    "aggregate",
    "autopilot_cases",
    "companion_events",
    "crashes",
    "evaluate",
    "full_cases",
    "markdown_table",
    "px4_combined_case",
    "quick_cases",
    "run_case",
    "silent_cases",
    "sitl_cases",
    "sitl_combined_case",
    "tlog_distinct_targets",
    "undisturbed_error_m",
]

OBSERVATION_FAULTS = "loss=0.1,dup=0.1,delay=0.1,stale=0.1,reorder=0.2"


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


SILENT_OFFSETS = ("3:0.2", "5:-0.2", "7:0.2", "9:-0.2")


def silent_cases(seed: int = 3) -> list[Case]:
    """Silent missions (``--timing slotted``, the slot at its documented minimum) with the
    timing faults. The drones and slots fit seed 3's schedule (FY07 listens in slot 10)."""
    silent = ("--timing", "slotted", "--seed", str(seed))
    offsets = tuple(a for o in SILENT_OFFSETS for a in ("--clock-offset", o))
    return [
        Case(f"silent-offsets-s{seed}", (*silent, *offsets), ("clock_offset",)),
        Case(
            f"silent-probe-offsets-s{seed}",
            (*silent, "--explore", "probe", "--rounds", "8", *offsets),
            ("clock_offset",),
        ),
        Case(
            f"silent-timing-s{seed}",
            (*silent, "--start-late", "4@5", "--miss-slot", "6@8", "--short-slot", "7@10"),
            ("late_start", "missed_slot", "short_slot"),
        ),
    ]


def autopilot_cases(seed: int = 3) -> list[Case]:
    """The flight-controller faults on both autopilot personalities: six short missions (boot
    order on both dynamics, a ground station's stream requests, a pilot's LOITER and back, a
    setpoint stream cut, RTL). ``tests/simulation/test_autopilot_missions.py`` runs them."""
    base = f"--seed {seed} --rounds"
    boot = "--boot-order companions-first"
    fc_ardupilot = (
        f"{base} 8 {boot} --gcs-streams 3@2:stop --gcs-streams 5@3:slow --mode-change 4@4 "
        "--setpoint-loss 6@5"
    )
    fc_px4 = (
        f"{base} 8 --autopilot px4 {boot} --setpoint-loss 3@2 --mode-change 4@4 "
        "--gcs-streams 5@5:interval --gcs-streams 6@6"
    )
    rows = ("boot_order", "gcs_streams", "mode_change", "setpoint_loss")
    return [
        Case(f"fc-ardupilot-s{seed}", tuple(fc_ardupilot.split()), rows),
        Case(f"fc-px4-s{seed}", tuple(fc_px4.split()), rows),
        Case(
            f"boot-kinematic-ardupilot-s{seed}",
            tuple(f"{base} 5 --dynamics kinematic {boot}".split()),
            ("boot_order",),
        ),
        Case(
            f"boot-kinematic-px4-s{seed}",
            tuple(f"{base} 5 --dynamics kinematic --autopilot px4 {boot}".split()),
            ("boot_order",),
        ),
        Case(f"rtl-ardupilot-s{seed}", tuple(f"{base} 8 --rtl 6@4".split()), ("rtl",)),
        Case(f"rtl-px4-s{seed}", tuple(f"{base} 8 --autopilot px4 --rtl 6@4".split()), ("rtl",)),
    ]


def full_cases(seeds: tuple[int, ...] = (3, 1, 6)) -> list[Case]:
    """The whole campaign: the quick cases on several seeds, with 30-round missions and more
    fuzzing, plus observation faults at higher rates, plus the flight-controller faults. (The
    silent missions' timing faults are :func:`silent_cases`, a table of their own.)"""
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
        for c in autopilot_cases(s):
            args = list(c.args)
            if c.name.startswith(("fc-", "rtl-")):  # full-length missions (not kinematic)
                i = args.index("--rounds")
                del args[i : i + 2]
            out.append(Case(c.name, tuple(args), c.rows, n_drones=c.n_drones))
    return out


# ---- running one case --------------------------------------------------------------------------


def sitl_cases(binary: str, seed: int = 3, speedup: float = 3.0) -> list[Case]:
    """The faults on real ArduCopter SITL (``--vehicles sitl``, docs/sitl.md): wind, a GPS
    glitch, a GPS loss, a companion killed for good (what ArduCopter's GUID_TIMEOUT does with
    a position target: nothing, it holds), RTL from the ground station. Six drones on a 40 m
    circle from a random start, 6 rounds, at ``speedup``. ``tests/simulation/test_sitl_faults.py``
    runs them."""
    base = (
        f"--vehicles sitl --sitl-binary {binary} --sitl-speedup {speedup:g} --seed {seed} "
        "--sitl-boot-timeout-s 150 "
        "--formation circle:6:40 --start random:0.1:3 --rounds 6"
    )
    t = 300.0
    return [
        Case(
            f"sitl-wind-s{seed}", tuple(f"{base} --sitl-wind 5:45:1@2".split()), ("sitl_wind",), t
        ),
        Case(
            f"sitl-gps-glitch-s{seed}",
            tuple(f"{base} --gps-glitch 3@2:2,1".split()),
            ("gps_glitch",),
            t,
        ),
        Case(f"sitl-gps-loss-s{seed}", tuple(f"{base} --gps-loss 4@2".split()), ("gps_loss",), t),
        Case(
            f"sitl-kill-s{seed}",
            tuple(f"{base} --kill-companion 2@2".split()),
            ("kill_never_back",),
            t,
        ),
        Case(f"sitl-rtl-s{seed}", tuple(f"{base} --rtl 5@3".split()), ("rtl",), t),
    ]


def sitl_combined_case(binary: str, seed: int = 3, speedup: float = 3.0) -> Case:
    """Every SITL fault in one mission (the test suite's budget: one fleet): wind from round 1,
    FY03's GPS glitch before round 1, FY04's GPS lost before round 2, FY02's companion killed
    before round 2, FY05 sent home before round 3; six drones, five rounds."""
    args = (
        f"--vehicles sitl --sitl-binary {binary} --sitl-speedup {speedup:g} --seed {seed} "
        "--sitl-boot-timeout-s 150 "
        "--formation circle:6:40 --start random:0.1:3 --rounds 5 --sitl-wind 3:45:0.5@1 "
        "--gps-glitch 3@1:2,1 --gps-loss 4@2 --kill-companion 2@2 --rtl 5@3"
    )
    rows = ("sitl_wind", "gps_glitch", "gps_loss", "kill_never_back", "rtl")
    return Case(f"sitl-faults-s{seed}", tuple(args.split()), rows, 300.0)


def px4_combined_case(px4_dir: str, seed: int = 3) -> Case:
    """The faults the PX4 way, in one mission on real PX4 SITL (SIH) (``--vehicles px4-sitl``;
    the suite's budget: one fleet): six drones on ``circle:6:60`` from a random start, predict,
    five rounds (seed 3's schedule: receivers FY04, FY05 | FY02-04 | FY02, FY04, FY05 | FY02-04
    | FY02, FY03, FY05). Before round 1 FY03's setpoints are cut for 4 s (PX4's offboard-loss
    failsafe) and a ground station switches FY04 to HOLD for 1 s and back; before round 2
    MAVSDK takes FY04 and gives it back; before round 3 FY02's companion is killed for good
    (PX4's failsafe holds it); before round 4 a ground station sends FY03 home (RTL) and FY04's
    GPS is lost (SIM_GPS_USED 0; FY04 only emits in round 4: a receiver whose PX4 failsafe is a
    manual mode reports nothing, docs/sitl.md)."""
    args = (
        f"--vehicles px4-sitl --px4-dir {px4_dir} --seed {seed} --formation circle:6:60 "
        "--start random:0.1:3 --explore predict --rounds 5 --setpoint-loss 3@1:4 "
        "--mode-change 4@1 --mavsdk-handover 4@2 --kill-companion 2@3 --gps-loss 4@4 --rtl 3@4"
    )
    rows = ("setpoint_loss", "mode_change", "mavsdk_handover", "kill_never_back", "gps_loss", "rtl")
    return Case(f"px4-faults-s{seed}", tuple(args.split()), rows, 420.0)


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
        str(free_base_port(case.n_drones)),
        "--zenoh-listen",
        f"tcp/127.0.0.1:{free_port()}",
        *case.args,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=case.timeout_s)
    rep_path = out / "report.json"
    rep = json.loads(rep_path.read_text()) if rep_path.exists() else None
    run = CaseRun(case, out, proc.returncode, proc.stdout, proc.stderr, rep)
    run.rows = [evaluate(kind, run) for kind in case.rows]
    return run


# ---- one row per fault -------------------------------------------------------------------------

# The table's order; rows of faults added later follow in registry order.
_TABLE_ORDER = (
    "observations",
    "zenoh_fuzz",
    "mavlink_malformed",
    "mavlink_forged",
    "mavlink_cut",
    "kill_restart",
    "kill_never_back",
    "router_restart",
    "clock_offset",
    "short_slot",
    "late_start",
    "missed_slot",
    "boot_order",
    "gcs_streams",
    "mode_change",
    "setpoint_loss",
    "mavsdk_handover",
    "rtl",
)
_ROWS = row_kinds()
ROW_TITLES: dict[str, str] = {
    row: _ROWS[row][1].title
    for row in sorted(
        _ROWS, key=lambda r: _TABLE_ORDER.index(r) if r in _TABLE_ORDER else len(_TABLE_ORDER)
    )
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


def evaluate(kind: str, run: CaseRun) -> dict[str, Any]:
    """One row: the common checks, then the checks of the fault the row belongs to."""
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
    checks["every vehicle at the mission altitude"] = (
        rep.get("summary", {}).get("altitude_ok") is not False
    )
    final, undisturbed = row["final_error_m"], row["undisturbed_error_m"]
    fault, row_kind = _ROWS[kind]
    happened, times, bad_moves = fault.evaluate(kind, run, checks)
    if row_kind.final_as_undisturbed and not real_autopilot(rep):
        # (a real autopilot never reproduces the float32 plan: its rows check their vehicle)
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
                "final_error_m": max(
                    math.inf if r["final_error_m"] is None else r["final_error_m"] for r in rs
                ),
                "undisturbed_error_m": max(r["undisturbed_error_m"] or 0 for r in rs),
                "passed": all(r["passed"] for r in rs),
                "happened": rs[0]["happened"],
            }
        )
    return out


def markdown_table(
    rows: list[dict[str, Any]], moves: str = "moves on forged/stale/malformed"
) -> str:
    """The campaign's table; ``moves`` titles the bad-moves column (silent rows: half moves)."""
    agg = aggregate(rows)
    lines = [
        "| fault or bad input | missions | times | crashes | lost round reports | "
        f"{moves} | final max error (undisturbed) | pass |",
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
