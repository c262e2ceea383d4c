"""Whole live missions end to end: ``emcon-simhost mission`` as a child process, with ten real
``emcon-companion`` processes, the embedded Zenoh router and MAVLink TCP vehicles.

Checks: the live positions after every round equal the planner's float32-transport prediction
(within float32 resolution), the final deviations are within the paper's Table 11 bounds, the
report's setpoint counts equal the tlog's as read by pymavlink's ``mavlogdump.py``, the outputs
exist, and every companion process has ended.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.simulation

FLOAT32_M = 1e-5  # float32 resolution at 100 m is about 7.6e-6 m
TABLE11_MAX_RADIAL_M = 1.001e-4  # Table 11: largest |Δρ| 0.0001001 m
TABLE11_MAX_ANGULAR_DEG = 1.301e-4  # Table 11: largest |Δθ| 0.0001301°


def _run_mission(out: Path, *extra: str, timeout_s: float = 240.0) -> dict[str, Any]:
    base = free_base_port(10)
    cmd = [
        sys.executable,
        "-m",
        "simhost.cli",
        "mission",
        "--out",
        str(out),
        "--base-port",
        str(base),
        "--zenoh-listen",
        f"tcp/127.0.0.1:{free_port()}",
        "--seed",
        "3",
        # The conductor waits for every report (a condition); the round timeout only bounds a
        # dead companion's wait. Its 10 s default was a bet on the machine's speed: at load
        # 20-40 a first withheld-ids round (ten companions importing scipy at once) and a
        # 605-probe round took over 10 s, were counted late, and live left the plan. These
        # tests check live = plan, not the dead-companion timeout (tests/integration/
        # test_conductor.py does, at 1 s), so the bound is one no working round reaches.
        "--round-timeout-s",
        "120",
        "--json",
        str(out / "copy.json"),
        *extra,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    assert proc.returncode == 0, (
        f"mission failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    )
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["out"] == str(out)
    rep = json.loads((out / "report.json").read_text())
    rep["_stdout"] = proc.stdout
    return rep


def _mavlogdump_setpoints(tlog: Path) -> Counter[str]:
    script = Path(sys.executable).parent / "mavlogdump.py"
    proc = subprocess.run(
        [
            sys.executable,
            str(script),
            "--types",
            "SET_POSITION_TARGET_LOCAL_NED",
            "--format",
            "json",
            str(tlog),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    counts: Counter[str] = Counter()
    for line in proc.stdout.splitlines():
        msg = json.loads(line)
        counts[str(msg["data"]["target_system"])] += 1
    return counts


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _check_live_equals_plan(rep: dict[str, Any], rounds: int = 30) -> None:
    assert rep["complete"] is True
    assert rep["summary"]["late_reports"] == 0
    assert len(rep["rounds"]) == len(rep["plan"]["schedule"]) == rounds
    for r in rep["rounds"]:
        assert r["max_live_vs_planned_m"] <= FLOAT32_M, r["round"]
        assert set(r["states"].values()) <= {"done"}, r["states"]
    live, planned = rep["live_final_xy"], rep["planned_final_xy"]
    for (x, y), (px, py) in zip(live, planned, strict=True):
        assert math.hypot(x - px, y - py) <= FLOAT32_M


def _check_outputs(out: Path, rep: dict[str, Any]) -> None:
    for name in ("report.md", "trajectories.png", "fitness.png", "mission.tlog"):
        assert (out / name).stat().st_size > 0, name
    md = (out / "report.md").read_text()
    assert "Table 11 style" in md and "Table 12 style" in md and "| FY09 |" in md
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    kinds = Counter(e["event"] for e in events)
    assert kinds["round_start"] == kinds["round_end"] == 30
    assert kinds["companion_spawned"] == 10
    pids = [e["pid"] for e in events if e["event"] == "companion_spawned"]
    assert not any(_pid_alive(p) for p in pids), "a companion process outlived the mission"
    assert json.loads((out / "copy.json").read_text())["summary"] == rep["summary"]


@pytest.fixture(scope="module")
def predict_mission(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("predict")
    return out, _run_mission(out, "--explore", "predict")


def test_predict_mission_live_equals_plan_within_float32(
    predict_mission: tuple[Path, dict[str, Any]],
) -> None:
    _, rep = predict_mission
    _check_live_equals_plan(rep)
    s = rep["summary"]
    assert s["final_max_radial_dev_m"] <= TABLE11_MAX_RADIAL_M
    assert s["final_max_angular_dev_deg"] <= TABLE11_MAX_ANGULAR_DEG
    assert s["final_max_error_m"] <= 1e-4


def test_predict_mission_setpoints_match_tlog(predict_mission: tuple[Path, dict[str, Any]]) -> None:
    out, rep = predict_mission
    in_report = {k: v for k, v in rep["counters"]["setpoints_per_sysid"].items() if v}
    assert in_report, "no setpoint reached any vehicle"
    assert _mavlogdump_setpoints(out / "mission.tlog") == Counter(in_report)
    assert rep["counters"]["tlog_setpoints_per_sysid"] == in_report
    # FY00 and FY01 always emit: their vehicles (sysid 1, 2) never get a target.
    assert rep["counters"]["setpoints_per_sysid"]["1"] == 0
    assert rep["counters"]["setpoints_per_sysid"]["2"] == 0


def test_predict_mission_outputs(predict_mission: tuple[Path, dict[str, Any]]) -> None:
    out, rep = predict_mission
    _check_outputs(out, rep)
    assert "round 30/30" in rep["_stdout"]


def test_hidden_emitter_ids_mission_as_accurate_and_counted(
    tmp_path: Path, predict_mission: tuple[Path, dict[str, Any]]
) -> None:
    # Companions identify withheld emitters (section 4.2) and hold a round when no labelling
    # fits; the planner does not model holds, so only the end result is compared.
    rep = _run_mission(tmp_path, "--explore", "predict", "--hide-emitter-ids")
    assert rep["complete"] is True and rep["summary"]["late_reports"] == 0
    _, given = predict_mission
    s = rep["summary"]
    assert s["final_max_error_m"] <= max(given["summary"]["final_max_error_m"], FLOAT32_M)
    assert s["final_max_radial_dev_m"] <= TABLE11_MAX_RADIAL_M
    assert s["final_max_angular_dev_deg"] <= TABLE11_MAX_ANGULAR_DEG
    idents = rep["identifications"]
    assert set(idents) == {str(k) for k in range(2, 10)}
    made = sum(v["count"] for v in idents.values())
    assert made > 0
    assert sum(v["right"] for v in idents.values()) == made
    held = Counter(
        k for r in rep["rounds"] for k, st in r["states"].items() if st == "held_ambiguous"
    )
    assert {
        k: v["held_ambiguous_rounds"] for k, v in idents.items() if v["held_ambiguous_rounds"]
    } == dict(held)
    # A round that was not held labelled every withheld emitter once.
    labelled = sum(
        len([e for e in r["emitters"] if e > 1])
        for r in rep["rounds"]
        for k, st in r["states"].items()
        if st == "done"
    )
    assert made == labelled


@pytest.mark.slow
@pytest.mark.timeout(300)  # 10 probe rounds: 15 s idle (30 rounds took 58-133 s at load 8-17)
def test_probe_mission_live_equals_plan(tmp_path: Path) -> None:
    """The probe mechanism live (every candidate flown to and measured over Zenoh) equals its
    plan; ten rounds check that mechanism (the issue's "shorter missions where a mission only
    checks a mechanism") and already meet Table 11 (final 0.6 mm, seed 3)."""
    rep = _run_mission(tmp_path, "--explore", "probe", "--rounds", "10", timeout_s=240.0)
    _check_live_equals_plan(rep, rounds=10)
    assert (
        rep["summary"]["final_max_error_m"] <= 1e-3
    )  # 0.6 mm (seed 3); 30 rounds: see the next test
    probes = rep["counters"]["probe_replies_per_uav"]
    assert sum(probes.values()) > 10_000  # 15 750 with seed 3: about 200 a receiver-round
    assert rep["counters"]["sensor"].get("probe_rejected_wrong_round", 0) == 0


def test_the_30_round_probe_plan_meets_table_11() -> None:
    """The paper's probe mission (30 rounds, seed 3, float32 transport) as planned; the live
    mission equals its plan (the test above, on ten rounds), so this is its final accuracy."""
    from protocol.geometry import PAPER_FORMATION
    from simhost.planner import plan, table9_xy
    from simhost.report import deviations

    r = plan(table9_xy(), explore="probe", seed=3, float32_transport=True)
    dev = deviations(r.positions_xy[-1], PAPER_FORMATION.all_desired_xy())
    assert max(map(abs, dev["radial_m"])) <= TABLE11_MAX_RADIAL_M
    assert max(map(abs, dev["angular_deg"])) <= TABLE11_MAX_ANGULAR_DEG
