"""Setpoint round trip through real MAVLink TCP: MavlinkLink.send_position_target -> the simulated
vehicle applied it (SimVehicle.wait_for_target returns). This is the probe-mode inner step.

    .venv/bin/python benchmarks/setpoint_latency.py [--drones 10] [--setpoints 2000] [--signing]

Prints p50/p99/max latency and the aggregate setpoint rate, for one drone alone and for all
drones at once (one thread per companion link, one I/O thread for the whole fleet).
"""

from __future__ import annotations

import argparse
import hashlib
import threading
import time

import numpy as np

from protocol.mavlink import MavlinkLink
from simhost.vehicle import Fleet
from tests.support.ports import free_base_port


def _drive(link: MavlinkLink, vehicle, n: int, out: list[float]) -> None:  # type: ignore[no-untyped-def]
    for i in range(n):
        t0 = time.perf_counter()
        sent = link.send_position_target(0.001 * i, 0.5, -10.0)
        if not vehicle.wait_for_target(sent, 2.0):
            raise RuntimeError(f"vehicle {vehicle.drone_id} never applied {sent}")
        out.append(time.perf_counter() - t0)


def _report(label: str, lat_s: list[float], wall_s: float) -> None:
    ms = np.asarray(lat_s) * 1e3
    print(
        f"{label:<28} n={len(ms):6d}  p50={np.percentile(ms, 50):.3f} ms  "
        f"p99={np.percentile(ms, 99):.3f} ms  max={ms.max():.3f} ms  "
        f"rate={len(ms) / wall_s:8.0f} setpoints/s"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, default=10)
    ap.add_argument("--setpoints", type=int, default=2000, help="per drone")
    ap.add_argument("--signing", action="store_true")
    args = ap.parse_args()
    key = hashlib.sha256(b"bench").digest() if args.signing else None
    origins = [(100.0 * k, 0.0) for k in range(args.drones)]
    with Fleet(origins, base_port=free_base_port(args.drones), signing_key=key) as fleet:
        gcs_links, comps = [], []
        for k in range(args.drones):
            gcs = MavlinkLink(fleet.url(k), source_system=255, source_component=190,
                              is_gcs=True, signing_key=key)  # fmt: skip
            comp = MavlinkLink(fleet.url(k), source_system=k + 1, signing_key=key)
            gcs.start()
            comp.start()
            gcs.wait_vehicle(3.0)
            assert (gcs.set_mode("GUIDED"), gcs.arm(), gcs.takeoff(10.0)) == (0, 0, 0)
            comp.wait_vehicle(3.0)
            gcs_links.append(gcs)
            comps.append(comp)
        print(f"threads alive: {threading.active_count()} ({args.drones} vehicles, 1 fleet loop, "
              f"2 links x 2 threads per drone)")  # fmt: skip
        one: list[float] = []
        t = time.perf_counter()
        _drive(comps[0], fleet[0], args.setpoints, one)
        _report("1 drone, sequential", one, time.perf_counter() - t)
        results: list[list[float]] = [[] for _ in comps]
        threads = [
            threading.Thread(target=_drive, args=(c, fleet[k], args.setpoints, results[k]))
            for k, c in enumerate(comps)
        ]
        t = time.perf_counter()
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        _report(
            f"{args.drones} drones concurrently",
            [x for r in results for x in r],
            time.perf_counter() - t,
        )
        print(f"signing: {'on' if key else 'off'}; fleet loop errors: {fleet.loop.errors}")
        for link in comps + gcs_links:
            link.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
