"""The mission's teardown (:class:`simhost.mission.Mission`, one ``ExitStack``) against real
parts: whether set-up fails half-way (a vehicle port taken) or the companions never come up
(ten real child processes that exit at once), every part already started is closed: the Zenoh
router's and every vehicle's port are free again, no companion process outlives the mission,
the tlog is closed and ``events.jsonl`` ends with ``mission_end``."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

import pytest

from simhost.mission import (
    CompanionsConfig,
    Mission,
    MissionConfig,
    MissionError,
    NetworkConfig,
    PlanConfig,
)
from simhost.ports import free_base_port, free_port

pytestmark = pytest.mark.integration

N = 10


def _free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _config(out: Path, zenoh_port: int, base: int, **companions: object) -> MissionConfig:
    return MissionConfig(
        network=NetworkConfig(
            run="teardown", zenoh_listen=f"tcp/127.0.0.1:{zenoh_port}", base_port=base
        ),
        companions=CompanionsConfig(**companions),  # type: ignore[arg-type]
        plan=PlanConfig(algorithm="round-robin", rounds=3),
        out_dir=str(out),
    )


def _events(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_setup_failing_half_way_closes_what_was_opened(tmp_path: Path) -> None:
    zenoh_port, base = free_port(), free_base_port(N)
    taken = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    taken.bind(("127.0.0.1", base + 10 * 3))  # FY03's vehicle port
    taken.listen(1)
    try:
        mission = Mission(_config(tmp_path, zenoh_port, base))
        with pytest.raises(OSError), mission:
            pytest.fail("set-up should have failed at the fleet")
    finally:
        taken.close()
    assert mission.session is not None and mission.fleet is not None  # got that far
    assert mission.sensor is None and mission.companions is None  # not further
    assert _free(zenoh_port), "the embedded router still listens"
    assert all(_free(base + 10 * k) for k in range(N))
    assert mission.tlog._fh is None  # closed
    events = _events(tmp_path)
    assert [e["event"] for e in events] == ["mission_start", "planned", "mission_end"]
    assert all(e["run"] == "teardown" and e["level"] == "info" for e in events)


def test_companions_that_never_come_up_end_the_mission_cleanly(tmp_path: Path) -> None:
    zenoh_port, base = free_port(), free_base_port(N)
    # the mission gives up as soon as every companion has exited (argparse: exit code 2), long
    # before this timeout, which only bounds a very loaded machine
    cfg = _config(tmp_path, zenoh_port, base, extra_args=("--no-such-flag",), timeout_s=120.0)
    with pytest.raises(MissionError, match=r"exited before they were alive \(exit codes \[2\]"):
        Mission(cfg).run()
    events = _events(tmp_path)
    pids = [e["pid"] for e in events if e["event"] == "companion_spawned"]
    assert len(pids) == N
    assert not any(_pid_alive(p) for p in pids)
    assert _free(zenoh_port) and all(_free(base + 10 * k) for k in range(N))
    assert events[-1]["event"] == "mission_end" and events[-1]["rounds"] == 0
    # each companion's stderr is in its log: argparse named the bad flag
    logs = [(tmp_path / f"companion-{k}.log").read_text() for k in range(N)]
    assert any("--no-such-flag" in text for text in logs)
