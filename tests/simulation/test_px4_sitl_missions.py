"""Whole missions on the real PX4 SITL (SIH) (``emcon-simhost mission --vehicles px4-sitl``).

The real build only (``$EMCON_PX4_DIR`` or ``../shared/px4/``; skipped, saying why, when
absent). PX4 listens on every interface: as root the mission runs in a private network
namespace (``--px4-netns``); elsewhere it runs on the host's loopback and the test says so.
CPU: six PX4 instances at nice 19 take about 60 % of one core together (docs/sitl.md); the
figures of docs/sitl.md come from 15-round runs of the same command.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from simhost.px4sitl.netns import unavailable as netns_unavailable
from tests.support.px4 import assert_none_left, px4_dir

pytestmark = pytest.mark.simulation


def _mission(out: Path, *extra: str, timeout_s: float) -> tuple[subprocess.CompletedProcess, dict]:
    from simhost.ports import free_port

    why = netns_unavailable()
    netns = () if why else ("--px4-netns",)
    if why:
        print(f"PX4 mission on the host's loopback, not isolated: {why}")
    cmd = [
        sys.executable, "-m", "simhost.cli", "mission",
        "--vehicles", "px4-sitl", "--px4-dir", str(px4_dir()), *netns,
        "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}",
        "--out", str(out), "--run", f"px4t{os.getpid()}", *extra,
    ]  # fmt: skip
    p = subprocess.run(["nice", "-n", "5", *cmd], capture_output=True, text=True, timeout=timeout_s)
    rep_path = out / "report.json"
    assert rep_path.is_file(), f"no report (exit {p.returncode}): {p.stderr[-3000:]}"
    return p, json.loads(rep_path.read_text())


@pytest.mark.timeout(300)
def test_six_px4_fly_predict_and_survive_an_offboard_loss(tmp_path: Path) -> None:
    """6 PX4 on circle:6:60 from a random start, predict, 3 rounds; before round 2 FY03's
    setpoints are cut on the way for 4 s: PX4's own offboard-loss failsafe (COM_OF_LOSS_T 1 s,
    then Hold) is seen by the conductor and reported by the companion, and the ground station
    re-engages OFFBOARD."""
    p, rep = _mission(
        tmp_path / "m",
        "--formation", "circle:6:60", "--explore", "predict", "--rounds", "3",
        "--setpoint-loss", "3@1:4",
        timeout_s=280,
    )  # fmt: skip
    s = rep["summary"]
    assert s["rounds_completed"] == 3, p.stderr[-2000:]
    assert rep["config"]["vehicles"] == "px4-sitl"
    px = rep["px4_summary"]
    # every setpoint PX4 applied in OFFBOARD was at the mission altitude above the ground
    assert px["setpoints_at_mission_altitude"], px["setpoint_altitudes_m"]
    assert s["altitude_ok"], s["altitude_problem"]
    for r in rep["sitl"].values():
        assert r["modes"][:4] == ["AUTO.LOITER", "AUTO.TAKEOFF", "AUTO.LOITER", "OFFBOARD"]
        assert abs(r["true_altitude_m"] - 10.0) < 1.5  # truth above the ground it booted on
    (ev,) = [e for e in rep["faults"]["events"] if e["fault"] == "setpoint_loss"]
    assert ev["dropped"] > 0
    assert ev["left_offboard"] and ev["mode_before"] == "OFFBOARD"
    assert 0.8 <= ev["left_after_s"] <= 3.0  # COM_OF_LOSS_T = 1 s, seen on the next heartbeat
    assert ev["mode_after"] == "AUTO.LOITER"  # the failsafe: Hold
    assert ev["companion_saw"] and "left OFFBOARD for AUTO.LOITER" in ev["companion_detail"]
    assert ev["reengaged"] and ev["companion_resumed"]
    assert_none_left(rep)
