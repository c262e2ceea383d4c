"""``contrib/systemd/emcon-companion.service``: a non-root user, restarted on failure, the config
file, JSON lines to journald, SIGTERM to stop; ``systemd-analyze verify`` where it exists."""

from __future__ import annotations

import configparser
import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit
UNIT = Path(__file__).resolve().parents[2] / "contrib" / "systemd" / "emcon-companion.service"


def _unit() -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.optionxform = str  # type: ignore[assignment,method-assign]
    cp.read(UNIT)
    return cp


def test_the_service_unit() -> None:
    svc = _unit()["Service"]
    assert svc["User"] not in ("root", "0") and svc["Group"]
    assert "dialout" in svc["SupplementaryGroups"]
    assert svc["Restart"] == "on-failure"
    exec_start = svc["ExecStart"].split()
    assert exec_start[0].endswith("/emcon-companion")
    assert exec_start[exec_start.index("--config") + 1] == "/etc/emcon/companion.toml"
    assert exec_start[exec_start.index("--log-to") + 1] == "stdout"
    assert svc["StandardOutput"] == "journal" and svc["KillSignal"] == "SIGTERM"
    assert _unit()["Install"]["WantedBy"] == "multi-user.target"


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze here")
def test_systemd_analyze_verify(tmp_path: Path) -> None:
    res = subprocess.run(
        ["systemd-analyze", "verify", str(UNIT)], capture_output=True, text=True, cwd=tmp_path
    )
    problems = [
        line
        for line in (res.stdout + res.stderr).splitlines()
        if line.strip() and "is not executable" not in line  # /opt/emcon is not installed here
    ]
    assert not problems, problems
