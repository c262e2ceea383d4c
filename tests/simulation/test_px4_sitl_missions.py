"""A whole mission on the real PX4 SITL (SIH) with the faults the PX4 way, as reliability rows
(``emcon-simhost mission --vehicles px4-sitl``; ``simhost.reliability.px4_combined_case``).

One mission for the suite's budget: six PX4 on ``circle:6:60`` from a random start, predict, five
rounds; FY03's setpoints cut (PX4's own offboard-loss failsafe, reported by the companion), a
ground station's HOLD and back on FY04, MAVSDK taking FY04 and giving it back, FY02's companion
killed for good, FY03 sent home (RTL), FY04's GPS lost through SIH's SIM_GPS_USED. Every
row's checks must pass; every setpoint of the companions is at the mission altitude above the
ground; no PX4 process and no ``/tmp/px4-*`` file of the mission is left.

The real build only (``$EMCON_PX4_DIR`` or ``../shared/px4/``; skipped, saying why, when
absent). PX4 listens on every interface: as root the mission runs in a private network
namespace (``--px4-netns``); elsewhere on the host's loopback, and the test says so. CPU: six
PX4 instances (the fleet's nice -10 as root, on top of the test's own) take about 60 % of one
core together (docs/sitl.md, "Measured (PX4 SITL)"); the 15-round figures
there come from ``benchmarks/px4_mission.py``.
"""

from __future__ import annotations

import glob
import os
from pathlib import Path

import pytest

from protocol.ids import sysid_of
from simhost.evidence import Case, tlog_setpoint_heights_m
from simhost.px4sitl.netns import unavailable as netns_unavailable
from simhost.reliability import px4_combined_case, run_case
from tests.support.px4 import assert_none_left, px4_dir

pytestmark = [pytest.mark.simulation, pytest.mark.slow]


def _px4_in(folder: Path) -> list[str]:
    """PX4 processes whose working directory is under ``folder`` (any left by this test)."""
    out = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            exe = os.readlink(f"/proc/{pid}/exe")
            cwd = os.readlink(f"/proc/{pid}/cwd")
        except OSError:
            continue
        if Path(exe).name == "px4" and cwd.startswith(str(folder)):
            out.append(pid)
    return out


# real-time SIH physics, EKF2 and the OFFBOARD timeouts: at load 18 a takeoff stalled at 0.08 m
# and setpoints went out before HOME_POSITION; as root the whole mission (PX4, companions,
# simhost) runs at nice -10 beside the other tests, else alone (tests/conftest.py)
@pytest.mark.exclusive
@pytest.mark.timeout(480)
def test_px4_faults_the_px4_way_are_passing_rows(tmp_path: Path) -> None:
    case = px4_combined_case(str(px4_dir()))
    why = netns_unavailable()
    if why:
        print(f"PX4 mission on the host's loopback, not isolated: {why}")
    else:
        case = Case(case.name, (*case.args, "--px4-netns"), case.rows, case.timeout_s)
    tmp_before = set(glob.glob("/tmp/px4-*")) | set(glob.glob("/tmp/px4_*"))
    run = run_case(case, tmp_path / "m")
    rep = run.report
    assert rep is not None, f"no report (exit {run.returncode}): {run.stderr[-3000:]}"
    # nothing of the mission left: its processes, its /tmp files
    assert_none_left(rep)
    assert not _px4_in(tmp_path), f"PX4 processes left behind: {_px4_in(tmp_path)}"
    tmp_after = set(glob.glob("/tmp/px4-*")) | set(glob.glob("/tmp/px4_*"))
    instances = {str(r["instance"]) for r in rep["sitl"].values()}
    new = {p for p in tmp_after - tmp_before if p.rsplit("-", 1)[-1] in instances}
    assert not new, f"/tmp files of the mission left behind: {sorted(new)}"

    assert rep["config"]["vehicles"] == "px4-sitl"
    assert rep["summary"]["rounds_completed"] == 5, run.stderr[-2000:]
    # every setpoint the companions sent (tlog, through the relays) at the mission altitude above
    # their vehicle's home as it had last reported it (HOME_POSITION.z - 10 m)
    heights = tlog_setpoint_heights_m(run.out)
    assert len(heights) > 1000 and {s for _, s, _ in heights} == {sysid_of(k) for k in range(6)}
    assert {None if h is None else round(h, 3) for _, _, h in heights} == {10.0}
    for r in rep["sitl"].values():
        assert r["modes"][:4] == ["AUTO.LOITER", "AUTO.TAKEOFF", "AUTO.LOITER", "OFFBOARD"]

    # the offboard-loss failsafe: PX4's own, timed from the last setpoint, and reported
    (ev,) = [e for e in rep["faults"]["events"] if e["fault"] == "setpoint_loss"]
    assert ev["dropped"] > 0 and ev["mode_before"] == "OFFBOARD"
    # COM_OBL_RC_ACT 0 "Position mode": measured POSCTL (seen at once with the 10 Hz HEARTBEAT)
    assert ev["mode_after"] in ("POSCTL", "AUTO.LOITER"), ev
    assert 0.8 <= ev["failsafe_after_last_setpoint_s"] <= 1.5  # COM_OF_LOSS_T = 1 s
    assert f"left OFFBOARD for {ev['mode_after']}" in ev["companion_detail"]
    # MAVSDK drove FY04 and the companion reported the mode change
    (mv,) = [e for e in rep["faults"]["events"] if e["fault"] == "mavsdk_handover"]
    assert mv["sysid"] == 5 and mv["mode_seen"] == "OFFBOARD", mv
    assert "AUTO.LOITER" in (mv["companion_detail"] or ""), mv

    failed = {r["row"]: [k for k, ok in r["checks"].items() if not ok] for r in run.rows}
    assert all(not v for v in failed.values()), (failed, [r["happened"] for r in run.rows])
