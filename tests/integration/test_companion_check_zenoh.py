"""``emcon-companion check`` with a secure Zenoh config: the credentials accepted by the router
(``zenoh ok``), a wrong password refused within the item's time limit (``zenoh FAIL``), where the
daemon itself would wait for the router forever."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from protocol.zenoh_security import secure_mission_configs
from tests.support.ports import free_port

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]


def _check(zenoh_config: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "companion.cli",
            "check",
            "--uav",
            "3",
            "--run",
            "secure",
            "--mavlink",
            f"tcp:127.0.0.1:{free_port()}",  # nothing there: only the zenoh row matters
            "--zenoh-config",
            str(zenoh_config),
            "--item-timeout-s",
            "1.5",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )


def _row(out: str, item: str) -> str:
    return next(line for line in out.splitlines() if line.startswith(item + " "))


@pytest.mark.timeout(90)
def test_check_accepts_and_refuses_credentials(tmp_path: Path) -> None:
    cfgs = secure_mission_configs(
        "secure", 5, tmp_path, listen_endpoint=f"tcp/127.0.0.1:{free_port()}"
    )
    router = zenoh.open(zenoh.Config.from_file(str(cfgs.router_config)))
    try:
        good = _check(cfgs.companion_configs[3])
        assert good.returncode == 1  # the flight controller is absent
        assert "ok" in _row(good.stdout, "zenoh").split()[1]
        assert "credentials accepted" in _row(good.stdout, "zenoh")
        bad_cfg = json.loads(cfgs.companion_configs[3].read_text())
        bad_cfg["transport"]["auth"]["usrpwd"]["password"] = "wrong-password"
        bad_path = tmp_path / "companion-3-wrong.json5"
        bad_path.write_text(json.dumps(bad_cfg))
        bad = _check(bad_path)
        assert bad.returncode == 1
        zrow = _row(bad.stdout, "zenoh")
        assert "FAIL" in zrow and "credentials refused" in zrow, bad.stdout
        assert "zenoh" in bad.stdout.splitlines()[-1]
    finally:
        router.close()
