"""The real PX4 SITL (SIH) build for tests: where it is, and that none of ours is left.

Tests look at ``$EMCON_PX4_DIR``, then ``../shared/px4/`` from the project root (a folder holding
``bin/px4`` and ``etc/``), and skip, saying why, when neither is there (docs/sitl.md says how to
build one).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "px4"


def px4_dir() -> Path:
    """The PX4 folder, or ``pytest.skip`` naming the places looked at."""
    env = os.environ.get("EMCON_PX4_DIR")
    for d in ([Path(env)] if env else []) + [SHARED]:
        px4 = d / "bin" / "px4"
        if px4.is_file() and os.access(px4, os.X_OK) and (d / "etc").is_dir():
            return d.resolve()
    pytest.skip(
        f"no PX4 SITL build: $EMCON_PX4_DIR={env!r}, {SHARED} absent (a folder with bin/px4 and "
        "etc/; build one: docs/sitl.md)"
    )


def running_px4(pid: int) -> bool:
    """True if ``pid`` is still a live PX4 process (not a reused pid)."""
    try:
        exe = os.readlink(f"/proc/{pid}/exe")
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    if stat.split(") ", 1)[-1].startswith("Z"):
        return False
    return Path(exe).name == "px4"


def assert_none_left(rep: dict[str, Any]) -> None:
    """No PX4 process of the report's fleet alive, no /tmp/px4-* file of its instances."""
    recs = (rep.get("sitl") or {}).values()
    left = [int(r["pid"]) for r in recs if r.get("pid") and running_px4(int(r["pid"]))]
    assert not left, f"PX4 processes left behind: {left}"
    files = [
        p
        for r in recs
        for p in (
            f"/tmp/px4-sock-{r['instance']}",
            f"/tmp/px4_lock-{r['instance']}",
            f"/tmp/px4-emcon-claim-{r['instance']}",
        )
        if os.path.exists(p)
    ]
    assert not files, f"PX4 files left behind: {files}"
