"""A whole mission with ``--secure-zenoh``: the embedded router authenticates every client and
applies the per-companion access-control list; the companions still fly the plan exactly, and a
client without credentials is refused while the mission runs."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from protocol import zenoh_session
from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.simulation


def test_secure_zenoh_mission_flies_the_plan_and_refuses_anonymous_clients(
    tmp_path: Path,
) -> None:
    out = tmp_path / "mission"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cmd = [
        sys.executable, "-m", "simhost.cli", "mission", "--secure-zenoh", "--rounds", "30",
        "--seed", "3", "--out", str(out), "--zenoh-listen", endpoint,
        "--base-port", str(free_base_port(10)), "--quiet",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        events = out / "events.jsonl"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if events.exists() and '"round_start"' in events.read_text():
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        else:
            pytest.fail("the mission never started a round")
        # anonymous and wrong-password clients, with a finite connect timeout
        for user, password in ((None, None), ("uav3", "not-the-password")):
            conf = zenoh_session.client_config(
                endpoint, user=user, password=password, extra={"connect/timeout_ms": 1000}
            )
            with pytest.raises(zenoh.ZError):
                zenoh.open(conf).close()
        _stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr.decode()[-2000:]
    rep = json.loads((out / "report.json").read_text())
    assert rep["summary"]["late_reports"] == 0
    assert rep["summary"]["rounds_completed"] == 30
    assert rep["summary"]["max_live_vs_planned_m"] <= 1e-5  # float32 resolution
    users = (out / "zenoh" / "users.txt").read_text().split()
    assert len(users) == 11  # ten companions and the simhost
    logs = [json.loads(line) for line in (out / "companion-3.log").read_text().splitlines()]
    assert any(e.get("event") == "round_report" and e.get("state") == "done" for e in logs)
