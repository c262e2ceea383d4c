"""The mission tlog read by pymavlink's mavlogdump.py and by emcon-inspect (file and live link)."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest

from protocol import mavlink as mav
from protocol.geometry import PAPER_FORMATION
from simhost.vehicle import Fleet
from tests.support.ports import free_base_port

pytestmark = pytest.mark.integration

BIN = Path(sys.executable).parent
N_DRONES = 3
OFFSET_XY = (1.0, -2.0)  # each vehicle starts this far from its desired place


def inspect_cmd(*args: str) -> list[str]:
    exe = BIN / "emcon-inspect"
    if exe.exists():
        return [str(exe), *args]
    return [sys.executable, "-m", "protocol.inspect_cli", *args]


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, object]]:
    """A small live session recorded to a tlog: 3 vehicles, companions sending targets."""
    tmp = tmp_path_factory.mktemp("inspect")
    tlog_path = tmp / "mission.tlog"
    desired = [PAPER_FORMATION.desired_xy(k) for k in range(N_DRONES)]
    origins = [(float(d[0]) + OFFSET_XY[0], float(d[1]) + OFFSET_XY[1]) for d in desired]
    tlog = mav.TlogWriter(tlog_path)
    fleet = Fleet(origins, base_port=free_base_port(N_DRONES), tlog=tlog)
    fleet.start()
    links: list[mav.MavlinkLink] = []
    try:
        for k in range(N_DRONES):
            gcs = mav.MavlinkLink(fleet.url(k), source_system=255, source_component=190,
                                  is_gcs=True)  # fmt: skip
            comp = mav.MavlinkLink(fleet.url(k), source_system=k + 1)
            links += [gcs, comp]
            gcs.start()
            comp.start()
            gcs.wait_vehicle(3.0)
            assert (gcs.set_mode("GUIDED"), gcs.arm(), gcs.takeoff(10.0)) == (0, 0, 0)
            comp.wait_vehicle(3.0)
            for i in range(5 + 7 * k):  # different counts per drone
                sent = comp.send_position_target(0.5 * i, 0.25 * i, -10.0)
                assert fleet[k].wait_for_target(sent, 2.0)
            # finally the desired place: local = desired - origin = -OFFSET_XY
            sent = comp.send_position_target(-OFFSET_XY[1], -OFFSET_XY[0], -10.0)
            assert fleet[k].wait_for_target(sent, 2.0)
        # one NaN target sent raw to FY01: recorded, counted, ignored by the vehicle
        links[3].send_bytes(
            links[3].encoder.set_position_target_local_ned(2, 1, (math.nan, 0.0, -10.0))
        )
        deadline_counts = [6 + 7 * k + (1 if k == 1 else 0) for k in range(N_DRONES)]
        for k in range(N_DRONES):
            assert fleet[k].wait_until(
                lambda v, n=deadline_counts[k]: v.counters["setpoints_received"] >= n, 3.0
            )
    finally:
        for link in links:
            link.close()
        counters = {v.sysid: v.counters for v in fleet.vehicles}
        fleet.close()
        tlog.close()
    origins_path = tmp / "report.json"
    origins_path.write_text(
        json.dumps({"initial_xy": origins, "desired_xy": [list(map(float, d)) for d in desired]})
    )
    yield {"tlog": tlog_path, "counters": counters, "origins": origins_path, "tmp": tmp}


def test_mavlogdump_counts_match_vehicle_counters(mission: dict[str, object]) -> None:
    out = subprocess.run(
        [sys.executable, str(BIN / "mavlogdump.py"), "--types", "SET_POSITION_TARGET_LOCAL_NED",
         "--show-source", str(mission["tlog"])],
        capture_output=True, text=True, timeout=60, check=True,
    ).stdout  # fmt: skip
    per_sysid = Counter(int(m) for m in re.findall(r"srcSystem=(\d+)", out))
    counters = mission["counters"]
    assert isinstance(counters, dict)
    expected = {s: c["setpoints_received"] for s, c in counters.items()}
    assert dict(per_sysid) == expected
    assert expected == {1: 6, 2: 14, 3: 20}


def test_inspect_summary_matches(mission: dict[str, object]) -> None:
    res = subprocess.run(inspect_cmd(str(mission["tlog"])), capture_output=True, text=True,
                         timeout=60)  # fmt: skip
    assert res.returncode == 0, res.stderr
    rows = re.findall(r"^(\d+)\s+(\d+)\s+(\w+)\s+(\d+)\s", res.stdout, flags=re.M)
    table = {(int(s), int(c), t): int(n) for s, c, t, n in rows}
    counters = mission["counters"]
    assert isinstance(counters, dict)
    for sysid, c in counters.items():
        assert table[(sysid, 191, "SET_POSITION_TARGET_LOCAL_NED")] == c["setpoints_received"]
        assert table[(sysid, 1, "HEARTBEAT")] >= 1  # the vehicle
        assert table[(sysid, 191, "HEARTBEAT")] >= 1  # its companion
        assert table[(255, 190, "COMMAND_LONG")] >= 3 * N_DRONES  # the GCS: mode, arm, takeoff
    assert "distances unknown: pass --origins" in res.stdout


def test_inspect_target_distances_with_origins(mission: dict[str, object]) -> None:
    res = subprocess.run(
        inspect_cmd(str(mission["tlog"]), "--type", "SET_POSITION_TARGET_LOCAL_NED",
                    "--origins", str(mission["origins"])),
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("FY0")]
    assert len(lines) == N_DRONES
    for ln in lines:
        cols = ln.split()
        drone = int(cols[0][2:])
        last_dist = float(cols[-2])
        nonfinite = int(cols[4])
        assert nonfinite == (1 if drone == 1 else 0)
        if drone != 1:
            assert last_dist < 1e-5  # the last target is the desired place
    assert "HEARTBEAT" not in res.stdout  # --type filter


def test_inspect_json_filters(mission: dict[str, object]) -> None:
    res = subprocess.run(
        inspect_cmd(str(mission["tlog"]), "--json", "--sysid", "2",
                    "--type", "set_position_target_local_ned"),
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    objs = [json.loads(line) for line in res.stdout.splitlines()]
    assert len(objs) == 14
    assert {(o["sysid"], o["compid"], o["type"]) for o in objs} == {
        (2, 191, "SET_POSITION_TARGET_LOCAL_NED")
    }
    assert objs[-1]["fields"]["x"] == "nan"
    assert objs[0]["fields"]["type_mask"] == 0x0DF8


def test_inspect_refuses_a_file_that_is_not_a_tlog(tmp_path: Path) -> None:
    bogus = tmp_path / "report.md"
    bogus.write_text("# Mission report\n\nnothing binary here\n")
    res = subprocess.run(inspect_cmd(str(bogus)), capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert "not a MAVLink .tlog" in res.stderr
    missing = subprocess.run(inspect_cmd(str(tmp_path / "nope.tlog")), capture_output=True,
                             text=True, timeout=60)  # fmt: skip
    assert missing.returncode == 2 and "no such file" in missing.stderr
    follow = subprocess.run(inspect_cmd(str(bogus), "--follow"), capture_output=True, text=True,
                            timeout=60)  # fmt: skip
    assert follow.returncode == 2 and "--follow needs a live link" in follow.stderr


def test_inspect_live_tcp_link() -> None:
    fleet = Fleet([(0.0, 0.0), (10.0, 0.0)], base_port=free_base_port(2))
    fleet.start()
    try:
        res = subprocess.run(inspect_cmd(fleet.url(1), "--duration", "1.5"), capture_output=True,
                             text=True, timeout=60)  # fmt: skip
        follow = subprocess.run(
            inspect_cmd(fleet.url(0), "--follow", "--duration", "1.2", "--type", "HEARTBEAT"),
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    finally:
        fleet.close()
    assert res.returncode == 0, res.stderr
    assert re.search(r"^2\s+1\s+HEARTBEAT\s+[1-3]\s", res.stdout, flags=re.M), res.stdout
    assert re.search(r"^2\s+1\s+LOCAL_POSITION_NED\s+\d+", res.stdout, flags=re.M)
    assert follow.returncode == 0, follow.stderr
    hb_lines = [ln for ln in follow.stdout.splitlines() if " HEARTBEAT " in ln]
    assert 1 <= len(hb_lines) <= 3 and all("  1/1" in ln for ln in hb_lines)
