"""The real ArduCopter SITL binary for tests: where it is, and that none of ours is left.

Tests look at ``$EMCON_SITL_BINARY``, then ``../shared/sitl/arducopter`` from the project root,
and skip, saying why, when neither is there (docs/sitl.md says how to build one).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "sitl" / "arducopter"


def sitl_binary() -> Path:
    """The binary, or ``pytest.skip`` naming both places looked at."""
    env = os.environ.get("EMCON_SITL_BINARY")
    for p in ([Path(env)] if env else []) + [SHARED]:
        if p.is_file() and os.access(p, os.X_OK):
            return p.resolve()
    pytest.skip(
        f"no ArduCopter SITL binary: $EMCON_SITL_BINARY={env!r}, {SHARED} absent "
        "(build one: docs/sitl.md)"
    )


def running(pid: int, binary: Path) -> bool:
    """True if ``pid`` is still an ArduCopter process of ``binary`` (not a reused pid)."""
    try:
        exe = os.readlink(f"/proc/{pid}/exe")
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    if stat.split(") ", 1)[-1].startswith("Z"):
        return False
    return Path(exe).name == binary.name


def assert_none_left(pids: list[int], binary: Path) -> None:
    left = [p for p in pids if running(p, binary)]
    assert not left, f"ArduCopter SITL processes left behind: {left}"


def mission_args(*extra: str, out: Path, binary: Path) -> argparse.Namespace:
    from simhost.mission_cli import add_arguments
    from simhost.ports import free_base_port, free_port

    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(
        [
            "--vehicles",
            "sitl",
            "--sitl-binary",
            str(binary),
            "--base-port",
            str(free_base_port(16)),
            "--zenoh-listen",
            f"tcp/127.0.0.1:{free_port()}",
            "--out",
            str(out),
            "--quiet",
            *extra,
        ]
    )


def report_pids(rep: dict[str, Any]) -> list[int]:
    return [int(r["pid"]) for r in (rep.get("sitl") or {}).values() if r.get("pid")]
