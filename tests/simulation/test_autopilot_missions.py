"""Whole live missions against the two autopilot personalities (``emcon-simhost mission
--autopilot ardupilot|px4``, ten real companion processes, real Zenoh and MAVLink on loopback),
each row checked as in ``docs/reliability.md`` (:func:`simhost.reliability.autopilot_cases`):

* companions started and connected before the vehicles take off, instant and kinematic dynamics,
  both personalities: every vehicle holds the mission altitude within 0.1 m after every round,
  and every companion setpoint in ``mission.tlog`` is at the mission altitude (none below the
  2 m floor);
* a ground station stopping (REQUEST_DATA_STREAM), slowing (all streams 1 Hz) or re-timing
  (SET_MESSAGE_INTERVAL) a vehicle's position stream: back at 10 Hz within 1 s;
* a pilot's LOITER for 1 s and back; a setpoint stream cut (PX4 leaves OFFBOARD and its companion
  reports it; ArduCopter holds): the mission still equals its plan;
* RTL mid-mission: the companion stops and reports ``failsafe``;
* a PX4 30-round mission equals its plan (float32), and a mission whose companions hold the
  wrong altitude fails (exit code 3, the summary names the drone).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from simhost.evidence import FLOAT32_M, target_altitudes
from simhost.reliability import Case, autopilot_cases, run_case
from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.simulation

CASES = {c.name.rsplit("-s", 1)[0]: c for c in autopilot_cases(3)}


def _run_case(case: Case, tmp_path: Path) -> dict[str, Any]:
    run = run_case(case, tmp_path / case.name)
    assert run.report is not None, f"no report: {run.returncode}\n{run.stderr[-3000:]}"
    failed = {r["row"]: [k for k, ok in r["checks"].items() if not ok] for r in run.rows}
    assert all(r["passed"] for r in run.rows), f"failed checks: {failed}\n{run.rows}"
    for r in run.rows:
        assert r["crashes"] == 0 and r["lost_reports"] == 0, r
    return {"run": run, "rep": run.report, "rows": {r["row"]: r for r in run.rows}}


def _mission(out: Path, *extra: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable, "-m", "simhost.cli", "mission", "--quiet", "--out", str(out),
        "--base-port", str(free_base_port(10)), "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}",
        "--seed", "3", *extra,
    ]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)


def _check_altitude(res: dict[str, Any]) -> None:
    rep = res["rep"]
    assert rep["mission_altitude_m"] == 10.0
    assert rep["summary"]["altitude_ok"] is True
    assert rep["summary"]["max_altitude_error_m"] <= 0.1
    for r in rep["rounds"]:
        assert all(abs(a - 10.0) <= 0.1 for a in r["live_alt_m"]), r["round"]
    assert target_altitudes(res["run"].out) == (10.0, 10.0)  # every tlog z is -10 (float32)


@pytest.mark.exclusive  # PX4's offboard loss timed against COM_OF_LOSS_T (1.0 s, + 0.2 s)
@pytest.mark.parametrize("name", ["fc-ardupilot", "fc-px4"])
def test_boot_order_stream_requests_mode_change_and_setpoint_loss(
    name: str, tmp_path: Path
) -> None:
    res = _run_case(CASES[name], tmp_path)
    _check_altitude(res)
    rep = res["rep"]
    assert max(r["max_live_vs_planned_m"] for r in rep["rounds"]) <= FLOAT32_M
    events = {e["fault"]: e for e in rep["faults"]["events"]}
    boot = events["boot_order"]
    assert boot["companions_up"] and boot["vehicles_landed_disarmed"]
    assert set(boot["states"].values()) == {"waiting_guided"}
    for e in rep["faults"]["events"]:
        if e["fault"] == "gcs_streams":
            # kept (no gap over 1 s) or back within 1 s: the row's own check (simhost/faults/
            # streams.py); a stream that never stopped has no "return" to time, and a gap at
            # the very end of the watch (load 19) made restored_after_s None
            restored = e["restored_after_s"]
            assert e["max_gap_s"] <= 1.0 or (restored is not None and restored <= 1.0), e
    loss = events["setpoint_loss"]
    if name == "fc-px4":  # PX4 left OFFBOARD for Hold and the companion said so
        assert loss["left_offboard"] and loss["mode_after"] == "AUTO.LOITER"
        assert loss["left_after_s"] <= 1.2  # COM_OF_LOSS_T 1.0 s (+0.2 s)
        assert "left OFFBOARD for AUTO.LOITER" in loss["companion_detail"]
        assert loss["reengaged"] and loss["companion_resumed"]
        vehicle = rep["counters"]["vehicles"][str(loss["uav"])]
        assert vehicle["offboard_lost"] == 1
    else:  # ArduCopter holds its last position target
        assert not loss["left_offboard"] and loss["dropped"] > 0
    change = events["mode_change"]
    assert change["companion_saw"] and change["moved_m"] <= FLOAT32_M


@pytest.mark.parametrize("name", ["boot-kinematic-ardupilot", "boot-kinematic-px4"])
def test_boot_order_kinematic_holds_the_mission_altitude(name: str, tmp_path: Path) -> None:
    res = _run_case(CASES[name], tmp_path)
    _check_altitude(res)


@pytest.mark.parametrize("name", ["rtl-ardupilot", "rtl-px4"])
def test_rtl_stops_the_companion_and_it_says_so(name: str, tmp_path: Path) -> None:
    res = _run_case(CASES[name], tmp_path)
    rep = res["rep"]
    rtl = next(e for e in rep["faults"]["events"] if e["fault"] == "rtl")
    assert rtl["companion_state"] == "failsafe" and rtl["mode"] in rtl["companion_detail"]
    assert rep["altitude_exempt"] == {"6": 4}
    log = (res["run"].out / "companion-6.log").read_text()
    assert '"event": "vehicle_failsafe"' in log or '"event":"vehicle_failsafe"' in log


def test_a_vehicle_that_loses_offboard_before_the_first_round_is_engaged_again(
    tmp_path: Path,
) -> None:
    # FY01 leaves OFFBOARD for Hold right after the ground station engaged it: its companion
    # waits (waiting_guided), and the mission asks for OFFBOARD again instead of timing out
    cmd = [
        sys.executable, "-m", "tests.support.offboard_lost_at_start", "mission", "--quiet",
        "--out", str(tmp_path), "--base-port", str(free_base_port(10)),
        "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}", "--seed", "3", "--rounds", "4",
        "--autopilot", "px4",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120.0)
    assert proc.returncode == 0, f"{proc.stdout}\n{proc.stderr[-3000:]}"
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    again = [e for e in events if e["event"] == "offboard_reengaged"]
    assert again and {e["uav"] for e in again} == {1}, again
    assert again[-1]["mode_before"] == "AUTO.LOITER" and again[-1]["result"] == 0
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["complete"] is True and len(rep["rounds"]) == 4
    assert all(r["max_live_vs_planned_m"] <= FLOAT32_M for r in rep["rounds"])


def test_px4_mission_equals_its_plan(tmp_path: Path) -> None:
    proc = _mission(tmp_path, "--autopilot", "px4")
    assert proc.returncode == 0, f"{proc.stdout}\n{proc.stderr[-3000:]}"
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["config"]["autopilot"] == "px4" and rep["complete"] is True
    assert len(rep["rounds"]) == 30 and rep["summary"]["late_reports"] == 0
    for r in rep["rounds"]:
        assert r["max_live_vs_planned_m"] <= FLOAT32_M, r["round"]
        assert set(r["states"].values()) <= {"done"}, r["states"]
    assert rep["summary"]["altitude_ok"] is True
    assert rep["summary"]["final_live_vs_planned_m"] <= FLOAT32_M
    vehicles = rep["counters"]["vehicles"]
    assert all(c.get("offboard_lost", 0) == 0 for c in vehicles.values())


def test_a_wrong_altitude_fails_the_mission(tmp_path: Path) -> None:
    proc = _mission(tmp_path, "--rounds", "3", "--companion-arg=--altitude-m=7")
    assert proc.returncode == 3, f"{proc.stdout}\n{proc.stderr[-3000:]}"
    assert "wrong altitude: FY0" in proc.stderr and "the mission altitude is 10 m" in proc.stderr
    rep = json.loads((tmp_path / "report.json").read_text())
    s = rep["summary"]
    assert s["altitude_ok"] is False and s["max_altitude_error_m"] == pytest.approx(3.0)
    assert rep["complete"] is True  # every round ran and every report came: only altitude
    assert s["max_live_vs_planned_m"] <= FLOAT32_M  # x/y still equal the plan
    assert "altitude: FAILED" in (tmp_path / "report.md").read_text()
