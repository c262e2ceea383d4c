"""Whole silent missions (``emcon-simhost mission --timing slotted``): ten real companion
processes run the schedule on their own clocks, nothing is announced and nothing is answered.

Checks: every slot ends where the plan says (float32 resolution), every receiver reports
``done`` on its onboard status, no drone ends a slot half way, and the router-side radio tap
counts zero publications during the silence (before it: only the simhost's brief). The timing
faults run through their reliability rows (:mod:`simhost.reliability`): clock offsets of
±0.2 s at the documented minimum slot, a companion started 5 slots late, one stalled through a
slot, a slot too short for a move; below the minimum, rounds are held, never half-moved.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from protocol import keys
from simhost.evidence import CaseRun, companion_events
from simhost.reliability import SILENT_OFFSETS, Case, run_case

pytestmark = pytest.mark.simulation

FLOAT32_M = 1e-5  # float32 resolution at 100 m is about 7.6e-6 m
OFFSETS = tuple(a for o in SILENT_OFFSETS for a in ("--clock-offset", o))


def _run(out: Path, name: str, *args: str, rows: tuple[str, ...] = ()) -> CaseRun:
    run = run_case(Case(name, ("--timing", "slotted", "--seed", "3", *args), rows), out)
    assert run.report is not None, run.stderr[-3000:]
    return run


def _check_silent(run: CaseRun, n_slots: int) -> dict[str, Any]:
    """The mission ran every slot, equal to its plan, silently and without half moves."""
    rep = run.rep
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert rep["complete"] is True and len(rep["rounds"]) == n_slots
    s = rep["summary"]
    assert s["max_live_vs_planned_m"] <= FLOAT32_M
    assert s["final_live_vs_planned_m"] <= FLOAT32_M
    assert s["late_reports"] == 0 and s["missed_reports"] == 0 and s["slots_missed"] == {}
    assert s["half_moves"] == 0 and s["held_late"] == 0
    for r in rep["rounds"]:
        assert r["max_live_vs_planned_m"] <= FLOAT32_M, r["round"]
        assert set(r["states"].values()) == {"done"}, r["states"]
        assert sorted(int(k) for k in r["states"]) == r["receivers"]
        assert r["missed"] == [] and r["half_moved"] == []
    _check_radio(rep)
    assert not (run.out / "events.jsonl").read_text().count('"round_start"')  # no announcement
    return rep


def _check_radio(rep: dict[str, Any]) -> None:
    radio = rep["radio"]
    assert radio["during_silence"] == {} and radio["during_silence_total"] == 0, radio
    assert rep["summary"]["radio_during_silence"] == 0
    # before the silence: the simhost's brief, and nothing else (no token, no status, no round)
    before = radio["before_silence"]
    assert set(before) == {f"put {keys.mission_key(rep['run'])}"}, before
    assert all(int(n) > 0 for n in radio["onboard_per_uav"].values())


@pytest.mark.exclusive  # the documented minimum was measured beside 2 busy loops, not 2 missions
def test_predict_at_the_minimum_slot_with_offset_clocks_and_the_silent_acl(
    tmp_path: Path,
) -> None:
    # 12 slots: every drone with an offset clock (FY03, 05, 07, 09) listens in several
    run = _run(
        tmp_path, "silent-acl", "--secure-zenoh", "--rounds", "12", *OFFSETS, rows=("clock_offset",)
    )
    rep = _check_silent(run, 12)
    t = rep["timing"]
    assert t["slot_s"] == t["minimum"]["slot_s"] == pytest.approx(1.0) and not t["below_minimum"]
    assert rep["config"]["secure_zenoh"] is True
    row = run.rows[0]
    assert row["passed"], row["checks"]
    assert row["times"] == len(SILENT_OFFSETS)
    # the companions' own logs: the offsets were applied, every slot was taken up
    offsets = {
        k: e["clock_offset_s"]
        for k, evs in companion_events(run.out).items()
        for e in evs
        if e.get("event") == "mission"
    }
    assert offsets == {0: 0.0, 1: 0.0, 2: 0.0, 3: 0.2, 4: 0.0, 5: -0.2, 6: 0.0, 7: 0.2, 8: 0.0,
                       9: -0.2}  # fmt: skip
    brief = json.loads((run.out / "mission.json").read_text())
    assert brief["type"] == "MissionBrief" and brief["slot_s"] == t["slot_s"]
    assert brief["schedule"] == rep["plan"]["schedule"]


@pytest.mark.exclusive  # as above: a timing budget measured with the machine to itself
def test_probe_at_the_minimum_slot_with_offset_clocks(tmp_path: Path) -> None:
    run = _run(tmp_path, "silent-probe", "--explore", "probe", "--rounds", "8", *OFFSETS)
    rep = _check_silent(run, 8)
    assert rep["timing"]["slot_s"] == pytest.approx(4.0)
    probes = [int(n) for r in rep["rounds"] for n in r["probes"].values()]
    assert min(probes) > 0  # every receiver probed its own sensor, on its onboard bus
    assert sum(probes) == sum(rep["counters"]["probe_replies_per_uav"].values())


def test_predict_with_kinematic_dynamics(tmp_path: Path) -> None:
    run = _run(tmp_path, "silent-kinematic", "--dynamics", "kinematic", "--rounds", "6")
    rep = _check_silent(run, 6)
    m = rep["timing"]["minimum"]
    # the plan's longest move (m) flown at 10 m/s, 5 m/s² sets the minimum slot
    assert m["max_move_m"] > 5 and m["move_s"] > 2 and rep["timing"]["slot_s"] == m["slot_s"]
    settles = [
        e["settle_s"]
        for evs in companion_events(run.out).values()
        for e in evs
        if e.get("event") == "slot_work"
    ]
    assert max(settles) > 1.0  # the vehicles really flew: seeing them settled took seconds


# a slot just below the minimum: at load 20 a probe erred (held_error), and again at nice -10
# beside the other tests: alone
@pytest.mark.exclusive(alone=True)
@pytest.mark.parametrize(
    "args",
    [
        ("--explore", "probe", "--rounds", "3", "--slot-s", "1.2"),  # probes cut short
        ("--dynamics", "kinematic", "--rounds", "4", "--slot-s", "1.5"),  # moves too long
    ],
    ids=["probe-1.2s", "kinematic-1.5s"],
)
def test_below_the_minimum_rounds_are_held_never_half_moved(
    tmp_path: Path, args: tuple[str, ...]
) -> None:
    run = _run(tmp_path, "silent-short", *args)
    rep = run.rep
    assert rep["complete"] is True and rep["timing"]["below_minimum"] is True
    s = rep["summary"]
    assert s["held_late"] > 0  # the rounds that did not fit were held ...
    assert s["half_moves"] == 0  # ... and no drone ended a slot half way
    assert s["missed_reports"] == 0 and s["late_reports"] == 0  # and each was reported
    _check_radio(rep)
    start = rep["initial_xy"]
    for r in rep["rounds"]:
        assert set(r["states"].values()) <= {"done", "held_late"}, r["states"]
        prev = start if r["round"] == 0 else rep["rounds"][r["round"] - 1]["live_xy"]
        for k, state in r["states"].items():
            if state == "held_late":  # held: exactly where the slot began
                assert r["live_xy"][int(k)] == prev[int(k)], (r["round"], k)
    details = [
        e.get("what", "")
        for evs in companion_events(run.out).values()
        for e in evs
        if e.get("event") == "round_held_late"
    ]
    assert details and all(details)  # each hold names what did not fit


@pytest.mark.exclusive  # slots on the companions' clocks: at load 18 the late starter took two
def test_timing_faults_late_start_stall_and_short_slot(tmp_path: Path) -> None:
    run = _run(
        tmp_path,
        "silent-faults",
        "--start-late",
        "4@5",
        "--miss-slot",
        "6@8",
        "--short-slot",
        "7@10",
        rows=("late_start", "missed_slot", "short_slot"),
    )
    for row in run.rows:
        assert row["passed"], (row["row"], row["checks"], row["happened"])
    rep = run.rep
    s = rep["summary"]
    assert rep["complete"] is True and run.returncode == 3  # reports missing: exit 3
    missed = s["slots_missed"]
    # FY04 started 5 slots late: the report names slots 0..4 (and any more it needed)
    assert missed["4"][:5] == [0, 1, 2, 3, 4]
    assert missed["6"] == [8] or missed["6"] == [8, 9]  # stalled through slot 8
    assert set(missed) == {"4", "6"}
    assert rep["rounds"][10]["states"]["7"] == "held_late"
    assert s["half_moves"] == 0 and s["final_max_error_m"] < 1e-3  # within 1 mm
    _check_radio(rep)
    logs = companion_events(run.out)
    gone = [e["slots"] for e in logs[4] if e.get("event") == "slot_missed"]
    assert gone and gone[0][:5] == [0, 1, 2, 3, 4]
    assert any(e.get("event") == "mission" and e["source"] == "file" for e in logs[4])
    assert [e["slots"] for e in logs[6] if e.get("event") == "slot_missed"] == [missed["6"]]
