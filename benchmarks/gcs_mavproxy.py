"""A ground station against simhost vehicles, timed: MAVProxy 1.8.75 ``param fetch`` (its
default modules: MAVLink FTP first, NAKed, then PARAM_REQUEST_LIST) over a vehicle's TCP port
and over the fleet's GCS UDP endpoint, and an RTL from 50 m away at 10 m (kinematic dynamics,
RTL_LOIT_TIME 0, LAND_SPEED 200, WPNAV_SPEED_DN 500: climb to RTL_ALT 15 m, home at
WPNAV_SPEED 10 m/s, land, disarm).

    .venv/bin/python benchmarks/gcs_mavproxy.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simhost.ports import free_base_port, free_port
from simhost.vehicle import Fleet
from simhost.vehicle.kinematics import EARTH_RADIUS_M
from tests.support.mavproxy import MavProxy


def fetch_s(mp: MavProxy) -> float:
    t0 = mp.send("param fetch")
    mp.wait_for(r"Received \d+ parameters", 20.0, since=t0)
    return mp.matched_at - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    udp_port = free_port()
    fleet = Fleet([(0.0, 0.0), (100.0, 0.0)], base_port=free_base_port(2), dynamics="kinematic",
                  gcs_udp=("127.0.0.1", udp_port))  # fmt: skip
    fleet.start()
    tmp = Path(tempfile.mkdtemp(prefix="gcs-bench-"))
    try:
        for name, master in (("tcp", fleet.url(0)), ("udp", f"udpin:127.0.0.1:{udp_port}")):
            times = []
            for _ in range(args.repeat):
                mp = MavProxy(master, tmp)
                try:
                    mp.wait_for(r"online system 1", 10.0)
                    times.append(fetch_s(mp))
                finally:
                    mp.close()
            n = len(fleet[0].params)
            med, worst = statistics.median(times), max(times)
            print(f"param fetch over {name}: median {med:.3f} s, max {worst:.3f} s "
                  f"({args.repeat} runs, {n} params)")  # fmt: skip
        v = fleet[0]
        mp = MavProxy(fleet.url(0), tmp)
        try:
            mp.wait_for(r"online system 1", 10.0)
            fetch_s(mp)
            for cmd in ("param set RTL_LOIT_TIME 0", "param set LAND_SPEED 200",
                        "param set WPNAV_SPEED_DN 500", "mode GUIDED", "arm throttle",
                        "takeoff 10"):  # fmt: skip
                mp.send(cmd)
                time.sleep(0.3)
            while v.altitude_m < 9.99:
                time.sleep(0.05)
            lat0, lon0 = v.home_global()
            lat = lat0 + math.degrees(30.0 / EARTH_RADIUS_M)
            lon = lon0 + math.degrees(40.0 / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
            mp.send(f"guided {lat:.7f} {lon:.7f} 10")
            while math.hypot(v.position_ned[0] - 30.0, v.position_ned[1] - 40.0) > 0.05:
                time.sleep(0.05)
            t0 = mp.send("mode RTL")
            home = None
            while v.armed:
                pos = v.position_ned
                if home is None and math.hypot(pos[0], pos[1]) < 0.01:
                    home = time.monotonic() - t0
                time.sleep(0.01)
            print(f"RTL from 50 m at 10 m: home after {home:.2f} s, landed and disarmed after "
                  f"{time.monotonic() - t0:.2f} s")  # fmt: skip
        finally:
            mp.close()
    finally:
        fleet.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
