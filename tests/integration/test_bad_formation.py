"""A bad formation file gets the same clear error from every command line (the entry named,
exit status 2) and nothing starts: no router, no vehicle, no child process, no output directory.

``emcon-simhost mission`` is run twice: as a child process (exit status, message, no output
directory, no companion log) and in this process with the functions that would open the Zenoh
router, start the vehicles' servers or spawn a process replaced by ones that fail the test if
called. ``emcon-companion``, ``emcon-inspect`` and ``emcon-simhost reproduce`` / ``plan`` are run
as child processes.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.integration

BAD: dict[str, tuple[str, str]] = {
    # name: (file content, what the error must say)
    "duplicate": (
        '{"desired_xy": [[0, 0], [20, 0], [40, 5], [40, 5.0], [10, 17]]}',
        "desired_xy[3]",
    ),
    "not-a-number": ('{"desired_xy": [[0, 0], [20, 0], [40, "x"], [10, 17]]}', "desired_xy[2]"),
    "unknown-key": ('{"desired_xy": [[0, 0], [20, 0], [40, 5], [10, 17]], "radius": 3}', "radius"),
    "malformed": ('{"desired_xy": [[0, 0], [20, 0],\n [40, 5] [10, 17]]}', "line 2"),
    "on-one-line": (
        '{"desired_xy": [[0, 0], [20, 0], [40, 0], [60, 0], [80, 0]]}',
        "desired_xy[2]",
    ),
    "fy01-off-axis": ('{"desired_xy": [[0, 0], [20, 1], [40, 5], [10, 17]]}', "desired_xy[1]"),
}


@pytest.fixture(params=sorted(BAD))
def bad_file(request: pytest.FixtureRequest, tmp_path: Path) -> tuple[Path, str]:
    text, entry = BAD[request.param]
    p = tmp_path / f"{request.param}.json"
    p.write_text(text)
    return p, entry


def _run(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=timeout_s
    )


def test_mission_refuses_a_bad_formation_before_starting_anything(
    bad_file: tuple[Path, str], tmp_path: Path
) -> None:
    path, entry = bad_file
    out = tmp_path / "out"
    proc = _run(
        "-m",
        "simhost.cli",
        "mission",
        "--formation",
        str(path),
        "--out",
        str(out),
        "--base-port",
        str(free_base_port(10)),
        "--zenoh-listen",
        f"tcp/127.0.0.1:{free_port()}",
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert entry in proc.stderr and str(path) in proc.stderr, proc.stderr
    assert not out.exists()  # no event log, no tlog, no companion log: nothing ran
    assert "planned" not in proc.stdout


def test_mission_in_process_opens_nothing(
    bad_file: tuple[Path, str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import protocol.zenoh_session
    import simhost.vehicle
    from simhost.cli import main as simhost_main

    calls: list[str] = []

    def forbidden(what: str) -> Any:
        def f(*a: object, **k: object) -> None:
            calls.append(what)
            raise AssertionError(f"{what} called for a bad formation")

        return f

    monkeypatch.setattr(subprocess, "Popen", forbidden("subprocess.Popen"))
    monkeypatch.setattr(protocol.zenoh_session, "open_session", forbidden("zenoh open"))
    monkeypatch.setattr(simhost.vehicle.Fleet, "start", forbidden("Fleet.start"))
    monkeypatch.setattr(simhost.vehicle.Fleet, "__init__", forbidden("Fleet()"))
    path, entry = bad_file
    out = tmp_path / "out"
    rc = simhost_main(["mission", "--formation", str(path), "--out", str(out), "--quiet"])
    assert rc == 2 and calls == [] and not out.exists()
    assert entry in capsys.readouterr().err


def test_bad_start_file_is_refused_before_starting_anything(tmp_path: Path) -> None:
    start = tmp_path / "start.json"
    start.write_text(json.dumps({"xy": [[0, 0], [100, 0], [1, 2]]}))  # 3 rows for 10 drones
    out = tmp_path / "out"
    proc = _run("-m", "simhost.cli", "mission", "--start", str(start), "--out", str(out))
    assert proc.returncode == 2 and "xy" in proc.stderr and str(start) in proc.stderr
    assert not out.exists()


def test_companion_refuses_a_bad_formation(bad_file: tuple[Path, str]) -> None:
    path, entry = bad_file
    proc = _run(
        "-m",
        "companion.cli",
        "--uav",
        "2",
        "--mavlink",
        f"tcp:127.0.0.1:{free_port()}",
        "--zenoh-connect",
        f"tcp/127.0.0.1:{free_port()}",
        "--run",
        "bad",
        "--formation",
        str(path),
    )
    assert proc.returncode == 2
    assert entry in proc.stderr and str(path) in proc.stderr
    logged = [json.loads(line) for line in proc.stderr.splitlines() if line.startswith("{")]
    assert [e["event"] for e in logged] == ["bad_arguments"]  # never "starting"


def test_inspect_and_reproduce_and_plan_refuse_a_bad_formation(
    bad_file: tuple[Path, str], tmp_path: Path
) -> None:
    path, entry = bad_file
    tlog = tmp_path / "none.tlog"
    proc = _run("-m", "protocol.inspect_cli", str(tlog), "--formation", str(path))
    assert proc.returncode == 2 and entry in proc.stderr and "--formation" in proc.stderr
    out = tmp_path / "repro"
    proc = _run(
        "-m", "simhost.cli", "reproduce", "--quick", "--out", str(out), "--formation", str(path)
    )
    assert proc.returncode == 2 and entry in proc.stderr and not out.exists()
    proc = _run("-m", "simhost.cli", "plan", "--formation", str(path), "-G", "1", "-S", "4")
    assert proc.returncode == 2 and entry in proc.stderr


def test_companion_circle_aliases_still_work() -> None:
    from companion.cli import build_parser, config_from_args
    from protocol.formation_spec import parse_formation

    base = ["--uav", "3", "--mavlink", "tcp:127.0.0.1:1", "--zenoh-connect", "tcp/h:1"]
    a = build_parser().parse_args([*base, "--run", "r", "--formation-radius-m", "150"])
    assert config_from_args(a).formation == parse_formation("circle:10:150")
    a = build_parser().parse_args([*base, "--run", "r", "--n-circle", "24"])
    assert config_from_args(a).formation == parse_formation("circle:25:100")
    a = build_parser().parse_args([*base, "--run", "r", "--formation", "circle:50:200"])
    cfg = config_from_args(a)
    assert cfg.formation == parse_formation("circle:50:200") and cfg.max_offset_m == 80.0
    both = [*base, "--run", "r", "--formation", "circle:10:100", "--n-circle", "9"]
    with pytest.raises(ValueError, match="not both"):
        config_from_args(build_parser().parse_args(both))
