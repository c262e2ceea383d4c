"""The parameters of the real ArduCopter SITL that docs/companion.md names, read from the
vehicle (PARAM_REQUEST_LIST on SERIAL0), not from memory.

    .venv/bin/python scripts/sitl_params.py [--all]

Starts one SITL instance (tests/support/ardusitl.py; $EMCON_SITL_BINARY or
../shared/sitl/arducopter) in a temporary directory, fetches every parameter and prints the
count and the companion's: SERIALn_PROTOCOL / SERIALn_BAUD, MAV_SYSID (and whether
SYSID_THISMAV still exists), the stream-rate parameters (MAVn_* in 4.7, SRn_* before), GCS
failsafe and GUIDED timeout. ``--all`` prints every name and value.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol.mavlink import MavlinkLink
from tests.support.ardusitl import Sitl, skip_reason

SHOWN = re.compile(
    r"^(SERIAL\d_(PROTOCOL|BAUD)|MAV_SYSID|SYSID_THISMAV|MAV\d_\w+|SR\d_\w+|MAV_GCS_SYSID|"
    r"FS_GCS_ENABLE|GUID_TIMEOUT|BRD_SER\d_RTSCTS)$"
)


def fetch(url: str, timeout_s: float = 60.0) -> dict[str, float]:
    params: dict[str, float] = {}
    total: list[int] = []
    done = threading.Event()

    def on(msg: Any) -> None:
        if msg.get_type() != "PARAM_VALUE":
            return
        params[str(msg.param_id)] = float(msg.param_value)
        total[:] = [int(msg.param_count)]
        if len(params) >= total[0]:
            done.set()

    link = MavlinkLink(url, source_system=255, source_component=190, is_gcs=True)
    link.add_listener(on)
    link.start()
    try:
        st = link.wait_vehicle(30.0)
        link.send_bytes(
            link.encoder.pack(
                "param_request_list", target_system=st.sysid, target_component=st.compid
            )
        )
        deadline = time.monotonic() + timeout_s
        while not done.wait(0.5) and time.monotonic() < deadline:
            pass
    finally:
        link.close()
    return params


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--all", action="store_true")
    a = ap.parse_args()
    why = skip_reason()
    if why:
        print(f"sitl_params: {why}", file=sys.stderr)
        return 2
    sitl = Sitl(Path(tempfile.mkdtemp(prefix="emcon-params-")), speedup=3.0)
    try:
        params = fetch(sitl.serial0)
    finally:
        sitl.close()
    print(f"{len(params)} parameters")
    for name in sorted(params):
        if a.all or SHOWN.match(name):
            print(f"{name} {params[name]:g}")
    for name in ("SYSID_THISMAV", "SR0_POSITION", "SR1_POSITION", "BRD_SER1_RTSCTS"):
        if name not in params:
            print(f"{name}: not in this firmware's list")
    return 0


if __name__ == "__main__":
    sys.exit(main())
