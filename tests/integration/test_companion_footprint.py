"""What a companion process loads: its start-up path imports none of the simhost's heavy
libraries (matplotlib, scipy: the identification modules that need scipy load on first use), nor
any simhost module, so fifty companions on one machine stay small (figures in docs/deploy.md,
measured by ``benchmarks/live_scale.py``)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.integration

PROBE = """
import json, sys
import companion.cli
from companion.cli import build_parser, config_from_args
args = build_parser().parse_args(["--uav", "7", "--mavlink", "tcp:127.0.0.1:1",
    "--zenoh-connect", "tcp/127.0.0.1:1", "--run", "r", "--formation", "circle:50:200"])
config_from_args(args)
print(json.dumps(sorted({m.split(".")[0] for m in sys.modules})))
"""


def test_companion_start_up_imports_no_heavy_library() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=60, check=True
    )
    top = set(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert {"companion", "protocol", "numpy", "zenoh", "pymavlink"} <= top
    assert not top & {"matplotlib", "scipy", "simhost", "pandas", "PIL"}, top
