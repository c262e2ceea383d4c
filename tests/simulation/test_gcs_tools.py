"""pymavlink's own tools on a clean mission's ``mission.tlog``, and a ground station on the
mission's ``--gcs-udp`` endpoint while it flies.

One short live mission (ten companions, kinematic dynamics, the paper's Table 9 start) with
``--gcs-udp`` to a port this test listens on: a pymavlink-based ground station sees all ten
vehicles there and reads a parameter of one of them (the answer comes back over UDP). Then on
the tlog: ``mavloss.py`` reports 0 % loss (every source one sequence: the conductor's link to
drone k is 255/``gcs_compid_of(k)``), ``mavsplit_sysid.py`` + ``mavtogpx.py`` give one GPX per
vehicle with its own track, ``mavflighttime.py`` finds time in the air.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from protocol import mavlink as mav
from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.simulation

N = 10
TOOLS = Path(sys.executable).parent


def _tool(name: str, *args: str, cwd: Path) -> str:
    exe = TOOLS / name
    cmd = [sys.executable, str(exe), *args] if exe.exists() else [
        sys.executable, "-m", f"pymavlink.tools.{name.removesuffix('.py')}", *args
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=cwd)
    assert proc.returncode == 0, f"{name}: {proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
    return proc.stdout


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    out = tmp_path_factory.mktemp("gcs-tools")
    udp_port = free_port()
    seen: set[int] = set()
    param: list[float] = []
    gcs = mav.MavlinkLink(f"udpin:127.0.0.1:{udp_port}", source_system=255,
                          source_component=190, is_gcs=True, request_streams=False)  # fmt: skip

    def on_msg(m: object) -> None:
        if getattr(m, "get_type", lambda: "")() == "HEARTBEAT" and m.get_srcComponent() == 1:  # type: ignore[attr-defined]
            seen.add(m.get_srcSystem())  # type: ignore[attr-defined]
        elif getattr(m, "get_type", lambda: "")() == "PARAM_VALUE" and m.get_srcSystem() == 4:  # type: ignore[attr-defined]
            param.append(float(m.param_value))  # type: ignore[attr-defined]

    gcs.add_listener(on_msg)
    gcs.start()
    cmd = [
        sys.executable, "-m", "simhost.cli", "mission", "--quiet", "--out", str(out),
        "--base-port", str(free_base_port(N)), "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}",
        "--seed", "3", "--rounds", "5", "--dynamics", "kinematic",
        "--gcs-udp", f"127.0.0.1:{udp_port}",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    asked = threading.Event()
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and proc.poll() is None:
            if len(seen) == N and not asked.is_set():
                packet = gcs.encoder.mav.param_request_read_encode(4, 1, b"WPNAV_SPEED", -1)
                gcs.send_bytes(gcs.encoder.encode(packet))
                asked.set()
            if param:
                break
            time.sleep(0.05)
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        gcs.close()
    assert proc.returncode == 0, f"{stdout}\n{stderr[-3000:]}"
    report = json.loads((out / "report.json").read_text())
    return {"out": out, "seen": seen, "param": param, "report": report}


def test_the_gcs_udp_endpoint_shows_every_vehicle_and_answers(mission: dict) -> None:
    assert mission["seen"] == set(range(1, N + 1))
    assert mission["param"] and mission["param"][0] == 1000.0  # WPNAV_SPEED of FY03
    rep = mission["report"]
    assert rep["summary"]["max_live_vs_planned_m"] <= 1e-6  # the GCS disturbed nothing


def test_mavloss_reports_no_loss(mission: dict) -> None:
    text = _tool("mavloss.py", "mission.tlog", cwd=mission["out"])
    m = re.search(r"Total: (\d+) packets, (\d+) lost ([\d.]+)%", text)
    assert m, text
    packets, lost = int(m[1]), int(m[2])
    assert packets > 2000 and lost == 0, text
    print(f"mavloss: {packets} packets, {lost} lost")


def test_mavtogpx_gives_one_track_per_vehicle(mission: dict) -> None:
    out = mission["out"]
    _tool("mavsplit_sysid.py", "mission.tlog", cwd=out)
    centres = []
    for sysid in range(1, N + 1):
        log = out / f"mission-{sysid}.tlog"
        assert log.exists(), sorted(p.name for p in out.iterdir())
        _tool("mavtogpx.py", log.name, cwd=out)
        gpx = (out / f"{log.name}.gpx").read_text()
        pts = [
            (float(a), float(b))
            for a, b in re.findall(r'<trkpt lat="([-\d.]+)" lon="([-\d.]+)"', gpx)
        ]
        assert len(pts) > 10, (sysid, len(pts))
        centres.append(np.mean(np.array(pts), axis=0))
    c = np.array(centres)
    d_deg = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1) + np.eye(N)
    assert d_deg.min() * 111_000 > 20.0  # ten distinct tracks, metres apart (circle of 100 m)


def test_mavflighttime_finds_flights(mission: dict) -> None:
    out = mission["out"]
    if not (out / "mission-1.tlog").exists():
        _tool("mavsplit_sysid.py", "mission.tlog", cwd=out)
    total_s = 0
    for sysid in range(1, N + 1):
        text = _tool("mavflighttime.py", "--groundspeed", "1", f"mission-{sysid}.tlog", cwd=out)
        m = re.search(r"Total time in air: (\d+):(\d+)", text)
        assert m, text
        total_s += int(m[1]) * 60 + int(m[2])
        if "In air at" in text:
            assert "Total distance travelled" in text
    assert total_s > 0
    print(f"mavflighttime --groundspeed 1: {total_s} s in the air over {N} vehicles")
