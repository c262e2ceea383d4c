"""``emcon-inspect mission.tlog`` summarises a demo mission, and its setpoint counts match the
mission's ``report.json`` (the vehicles' own counters) drone by drone."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from protocol.ids import gcs_compid_of
from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.simulation


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("demo")
    cmd = [
        sys.executable,
        "-m",
        "simhost.demo",
        "--rounds",
        "8",
        "--out",
        str(out),
        "--run",
        "inspect-demo",
        "--base-port",
        str(free_base_port(10)),
        "--zenoh-listen",
        f"tcp/127.0.0.1:{free_port()}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out, json.loads((out / "report.json").read_text())


def _inspect(*args: str) -> str:
    exe = Path(sys.executable).parent / "emcon-inspect"
    proc = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _rows(text: str, header_first: str) -> list[list[str]]:
    """Whitespace-split rows of the table whose header starts with ``header_first``."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.split()[:1] == [header_first])
    rows = []
    for ln in lines[start + 2 :]:
        if not ln.strip():
            break
        rows.append(ln.split())
    return rows


def test_inspect_summary_setpoints_match_report(demo: tuple[Path, dict[str, Any]]) -> None:
    out, rep = demo
    text = _inspect(str(out / "mission.tlog"))
    summary = _rows(text, "sysid")
    types = {r[2] for r in summary}
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "COMMAND_LONG", "COMMAND_ACK"} <= types
    from_tlog = {
        r[0]: int(r[3])
        for r in summary
        if r[1] == "191" and r[2] == "SET_POSITION_TARGET_LOCAL_NED"
    }
    in_report = {k: v for k, v in rep["counters"]["setpoints_per_sysid"].items() if v}
    assert from_tlog and from_tlog == in_report
    # the ground station and the ten vehicles are all in the summary
    assert {r[0] for r in summary if r[1] == "1"} == {str(k + 1) for k in range(10)}
    # one row per conductor link: 255/gcs_compid_of(k) (one sequence each, for mavloss)
    gcs = {int(r[1]) for r in summary if r[0] == "255" and r[2] == "HEARTBEAT"}
    assert gcs == {gcs_compid_of(k) for k in range(10)}


def test_inspect_per_drone_targets_match_final_positions(
    demo: tuple[Path, dict[str, Any]],
) -> None:
    out, rep = demo
    text = _inspect(
        str(out / "mission.tlog"),
        "--type",
        "SET_POSITION_TARGET_LOCAL_NED",
        "--origins",
        str(out / "report.json"),
    )
    per_drone = _rows(text, "drone")
    counts = {r[1]: int(r[2]) for r in per_drone}
    assert counts == {k: v for k, v in rep["counters"]["setpoints_per_sysid"].items() if v}
    live, desired = rep["live_final_xy"], rep["desired_xy"]
    for r in per_drone:
        k = int(r[1]) - 1
        want = math.dist(live[k], desired[k])
        assert float(r[-2]) == pytest.approx(want, abs=1e-5), r
