"""Probe round trip as a probing companion sees it: float32 target over MAVLink TCP, then a Zenoh
``probe`` get answered by the simhost sensor once the vehicle holds the target, then the decoded
reply's angles.

The simhost side (embedded Zenoh router, the ten-vehicle fleet, ``SensorService``) runs in this
process; each client (``companion.fc.FlightController`` + ``companion.bus.Bus``, the companion's
own adapters) is a child process, so the two sides do not share a GIL, as in a mission.

    .venv/bin/python benchmarks/probe_latency.py [--clients 1] [--probes 2000]

Prints per-probe latency percentiles, the aggregate probe rate, and CPU per probe of the simhost
process and of the clients.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

RUN = "probebench"
EMITTERS = (0, 1, 4, 7)


def thread_cpu_s() -> dict[str, float]:
    """CPU time (s) of this process's threads, summed by thread name (Zenoh's Rust threads are
    named rx-0, tx-0, net-0, ...; Python threads are all "python")."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    for task in Path("/proc/self/task").glob("*"):
        try:
            stat = (task / "stat").read_text()
            name = (task / "comm").read_text().strip().rstrip("0123456789-")
        except OSError:
            continue
        f = stat[stat.rindex(")") + 2 :].split()
        out[name] = out.get(name, 0.0) + (int(f[11]) + int(f[12])) / tick
    return out


def client(args: argparse.Namespace) -> int:
    from companion.bus import Bus
    from companion.fc import FlightController
    from companion.perceive import alpha_from_reply
    from companion.round_logic import check_probe_reply
    from protocol.messages import BearingObservation, ProbeRequest, decode

    k = args.uav
    fc = FlightController(args.mavlink, k)
    bus = Bus(RUN, k, [args.zenoh])
    bus.open()
    fc.start()
    deadline = time.monotonic() + 10.0
    while not fc.readiness().ready:
        if time.monotonic() > deadline:
            raise SystemExit(f"vehicle {k} not ready: {fc.readiness()}")
        time.sleep(0.01)
    labels = {t: e for t, e in enumerate(args.tracks)}
    emitters = tuple(e for e in EMITTERS if e != 0)
    lat: list[float] = []
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    sys.stdin.readline()  # go
    cpu0 = time.process_time()
    th0 = thread_cpu_s()
    for seq in range(1, args.probes + 1):
        t0 = time.perf_counter()
        sent = fc.send_target((0.001 * (seq % 1000), 0.5), -10.0)
        req = ProbeRequest(receiver=k, round=0, seq=seq, target_ned=sent)
        reply = decode(bus.probe(req, 2.0), BearingObservation, n_drones=10)
        if not check_probe_reply(reply, req).accept:
            raise SystemExit(f"bad reply {reply}")
        alpha_from_reply(reply, labels, emitters)
        lat.append(time.perf_counter() - t0)
    cpu = time.process_time() - cpu0
    th = {k: v - th0.get(k, 0.0) for k, v in thread_cpu_s().items()}
    print(json.dumps({"lat": lat, "cpu_s": cpu, "threads": th}))
    fc.close()
    bus.close()
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clients", type=int, default=1)
    ap.add_argument("--probes", type=int, default=2000, help="per client")
    ap.add_argument("--client", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--uav", type=int, default=2, help=argparse.SUPPRESS)
    ap.add_argument("--mavlink", help=argparse.SUPPRESS)
    ap.add_argument("--zenoh", help=argparse.SUPPRESS)
    ap.add_argument("--tracks", type=int, nargs="*", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.client:
        return client(a)

    from protocol import zenoh_session
    from protocol.geometry import PAPER_FORMATION as F
    from protocol.messages import RoundAnnouncement
    from simhost.sensor import SensorModel
    from simhost.sensor_service import SensorService
    from simhost.vehicle import Fleet
    from tests.support.ports import free_base_port, free_port

    receivers = [k for k in range(2, 10) if k not in EMITTERS][: a.clients]
    if len(receivers) < a.clients:
        raise SystemExit(f"at most {len(receivers)} clients")
    endpoint = zenoh_session.tcp_endpoint(free_port())
    router = zenoh_session.open_router(endpoint)
    fleet = Fleet([tuple(F.desired_xy(k)) for k in range(10)], base_port=free_base_port(10))
    fleet.start()
    for v in fleet:
        v.set_mode(4)
        v.arm()
        v.takeoff(10.0)
    sensor = SensorService(router, RUN, {v.drone_id: v for v in fleet}, SensorModel(seed=1))
    sensor.start()
    ann = RoundAnnouncement(RUN, 0, EMITTERS, tuple(receivers), "probe", 0, 5.0)
    tracks = sensor.begin_round(ann)
    order = [tracks.track_of(e) for e in EMITTERS]
    by_track = [0] * len(order)
    for e, t in zip(EMITTERS, order, strict=True):
        by_track[t] = e
    procs = []
    try:
        for k in receivers:
            cmd = [sys.executable, __file__, "--client", "--uav", str(k), "--probes", str(a.probes)]
            cmd += ["--mavlink", fleet.url(k), "--zenoh", endpoint, "--tracks", *map(str, by_track)]
            procs.append(
                subprocess.Popen(
                    cmd,
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])},
                )
            )
        for p in procs:
            assert p.stdout is not None
            if p.stdout.readline().strip() != b"ready":
                raise SystemExit("client did not start")
        cpu0 = resource.getrusage(resource.RUSAGE_SELF)
        th0 = thread_cpu_s()
        t0 = time.perf_counter()
        for p in procs:
            assert p.stdin is not None
            p.stdin.write(b"go\n")
            p.stdin.flush()
        results = []
        for p in procs:
            assert p.stdout is not None
            results.append(json.loads(p.stdout.readline()))
        wall = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_SELF)
        sim_threads = {k: v - th0.get(k, 0.0) for k, v in thread_cpu_s().items()}
    finally:
        for p in procs:
            p.wait(10)
        sensor.close()
        fleet.close()
        router.close()
    lat = np.array([x for r in results for x in r["lat"]]) * 1e3
    n = lat.size
    sim_cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    cli_cpu = sum(r["cpu_s"] for r in results)
    print(
        f"probe round trip, {a.clients} client(s) x {a.probes} probes: p50 "
        f"{np.percentile(lat, 50):.3f} ms  p90 {np.percentile(lat, 90):.3f} ms  p99 "
        f"{np.percentile(lat, 99):.3f} ms  max {lat.max():.3f} ms; {n / wall:.0f} probes/s"
    )
    print(f"  CPU per probe: simhost {1e3 * sim_cpu / n:.3f} ms, client {1e3 * cli_cpu / n:.3f} ms")
    cli_threads: dict[str, float] = {}
    for r in results:
        for k, v in r["threads"].items():
            cli_threads[k] = cli_threads.get(k, 0.0) + v
    for side, th in (("simhost", sim_threads), ("client", cli_threads)):
        parts = sorted(th.items(), key=lambda kv: -kv[1])
        print(
            f"  {side} threads (ms per probe): "
            + ", ".join(f"{k} {1e3 * v / n:.3f}" for k, v in parts if v > 0)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
