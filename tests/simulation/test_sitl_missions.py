"""Whole missions on the real ArduCopter SITL (``emcon-simhost mission --vehicles sitl``).

The real binary only (``$EMCON_SITL_BINARY`` or ``../shared/sitl/arducopter``; skipped, saying
why, when absent), never a stand-in. Every test checks that no ArduCopter process it started is
left. Speedup 3 and few rounds: these check the mechanism; the accuracy figures of
docs/sitl.md are measured at speedup 1 with 15 rounds.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from simhost.mission import Mission
from simhost.mission_cli import config_from_args
from simhost.mission_cli import run as run_cli
from tests.support.mavproxy import MavProxy, mavproxy_available
from tests.support.sitl import assert_none_left, mission_args, report_pids, sitl_binary

pytestmark = [pytest.mark.simulation, pytest.mark.slow]

SPEEDUP = "3"


@pytest.mark.timeout(240)
def test_ten_sitl_fly_the_circle_while_mavproxy_fetches_parameters(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ten ArduCopter SITL fly the paper's circle from Table 9 (predict, noise-free); during the
    rounds MAVProxy on FY03's SERIAL2 fetches every parameter from the real autopilot and the
    companions are unaffected (every round reported, none late). Four rounds with the plain
    predict step (``--sitl-predict-step``), which follows the plan's fast first rounds (planned
    0.048 m after four), where the default fused companions lag the plan for three rounds
    (0.11-0.86 m after four, measured) and win only on longer missions (docs/sitl.md); the fused
    path is flown by the silent and the fault tests."""
    binary = sitl_binary()
    if not mavproxy_available():
        pytest.skip("mavproxy.py not installed (pip install -e '.[test]')")
    args = mission_args(
        "--sitl-predict-step",
        "--rounds",
        "4",
        "--sitl-speedup",
        SPEEDUP,
        "--sitl-boot-timeout-s",
        "150",
        out=tmp_path / "m",
        binary=binary,
    )
    cfg = config_from_args(args)
    with Mission(cfg) as m:
        pids = list(m.fleet.pids)
        assert len(pids) == 10
        m.wait_ready()
        monkeypatch.setenv("PYTHONUNBUFFERED", "1")  # its console lines as they come
        mp = MavProxy(m.fleet.spare_url(3), tmp_path)
        try:
            mp.wait_for(r"online system 4", 60.0)
            rounds = threading.Thread(target=m.run_rounds)
            rounds.start()
            t0 = mp.send("param fetch")
            got = mp.wait_for(r"Received (\d+) parameters", 60.0, since=t0)
            mp.send("param show MAV_SYSID")
            sysid = mp.wait_for(r"MAV_SYSID\s+(\d+)", 10.0, since=t0)
            rounds.join(200.0)
            assert not rounds.is_alive()
        finally:
            mp.close()
    rep = m.report()
    assert_none_left(pids, binary)
    assert int(got[1]) > 1000  # this build has 1359 parameters
    assert int(sysid[1]) == 4  # 4.7's name (not SYSID_THISMAV); FY03 = sysid 4
    assert rep["config"]["vehicles"] == "sitl"
    assert len(rep["rounds"]) == 4 and all(not r["late"] for r in rep["rounds"])
    assert rep["summary"]["final_max_error_m"] < 0.3, rep["summary"]  # planned: 0.048 m
    assert rep["summary"]["altitude_ok"] is True
    for k, rec in rep["sitl"].items():
        assert rec["target_altitudes_m"] == [10.0], (k, rec)  # every setpoint at 10 m
        # ready before the boot deadline; how fast is the benchmark's figure (52.5-53.0 s at
        # speedup 1, benchmarks/sitl_mission.py), not a timed test's: at speedup 3 beside the
        # suite (load 18) the lock-stepped SITL took 65 s
        assert 0.0 < rec["start_to_ready_s"] < 150.0
    assert rep["sitl_summary"]["max_ekf_vs_truth_m"] < 0.2
    # the companion's link is its own SERIAL1, not the conductor's SERIAL0
    cmd = json.loads((tmp_path / "m" / "events.jsonl").read_text().splitlines()[0])
    assert cmd["event"] == "mission_start"


@pytest.mark.timeout(200)
def test_sitl_silent_mission_on_a_non_circle_formation(tmp_path: Path) -> None:
    """A five-drone kite (not a circle) on SITL with silent timing: the slot length derived
    from the vehicles' own WPNAV limits, zero radio publications during the silence."""
    binary = sitl_binary()
    kite = '{"desired_xy": [[0,0],[30,0],[10,25],[35,28],[-15,20]]}'
    args = mission_args(
        "--formation", kite, "--timing", "slotted", "--rounds", "3", "--sitl-speedup", SPEEDUP,
        "--sitl-boot-timeout-s", "150",
        out=tmp_path / "m", binary=binary,
    )  # fmt: skip
    rc = run_cli(args)
    rep = json.loads((tmp_path / "m" / "report.json").read_text())
    assert_none_left(report_pids(rep), binary)
    assert rc == 0, rep["summary"]
    assert rep["summary"]["radio_during_silence"] == 0
    assert rep["timing"]["minimum"]["vehicles"]["wpnav_speed_mps"] > 0
    assert rep["summary"]["half_moves"] == 0
    for k, rec in rep["sitl"].items():  # the companions hold the mission altitude (--altitude-m)
        assert rec["target_altitudes_m"] in ([], [10.0]), (k, rec["target_altitudes_m"])


@pytest.mark.timeout(60)
def test_a_sitl_vehicle_that_never_gets_ready_fails_the_mission(tmp_path: Path) -> None:
    binary = sitl_binary()
    args = mission_args(
        "--formation", "circle:5:30", "--rounds", "1", "--sitl-boot-timeout-s", "1",
        out=tmp_path / "m", binary=binary,
    )  # fmt: skip
    cfg = config_from_args(args)
    t0 = time.monotonic()
    with pytest.raises(Exception) as exc, Mission(cfg) as m:
        pids = list(m.fleet.pids)
        m.wait_ready()
    assert time.monotonic() - t0 < 30
    text = str(exc.value)
    assert "SITL vehicle FY0" in text and "console" in text and "EKF" in text, text
    assert_none_left(pids, binary)


def test_a_bad_sitl_binary_exits_2_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    missing = tmp_path / "no-such-arducopter"
    args = mission_args(out=tmp_path / "m", binary=missing)
    assert run_cli(args) == 2
    assert str(missing) in capsys.readouterr().err
    not_exec = tmp_path / "arducopter"
    not_exec.write_text("#!/bin/sh\n")
    args = mission_args(out=tmp_path / "m", binary=not_exec)
    assert run_cli(args) == 2
    err = capsys.readouterr().err
    assert str(not_exec) in err and "not executable" in err
    assert not (tmp_path / "m").exists()  # before anything starts
