#!/usr/bin/env python3
"""Figures for docs/security.md: cost and timing of Zenoh usrpwd + ACL on loopback.

    .venv/bin/python benchmarks/zenoh_security.py [--uavs 10] [--rtt 2000]

Prints, with and without the mission ACL (same router, same clients, tcp/127.0.0.1):
router open time (and for 100 companions), client open time, refused open time, time from a
companion's open to its first bearings (subscription propagated through the ACL), put->reply
round trip p50/p99, and how many of 1000 forged puts sent right after open got through.
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import tempfile
import threading
import time
from pathlib import Path

import zenoh

from protocol import keys
from protocol.zenoh_security import (
    Credentials,
    client_config,
    companion_user,
    secure_mission_configs,
    to_json5,
)

RUN = "bench"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _open_json(cfg: dict) -> zenoh.Session:
    return zenoh.open(zenoh.Config.from_json5(to_json5(cfg)))


def _configs(out: Path, n: int, secure: bool) -> tuple[dict, dict, dict[int, dict]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    c = secure_mission_configs(RUN, n, out, listen_endpoint=endpoint)
    router = json.loads(c.router_config.read_text())
    sim = json.loads(c.simhost_client_config.read_text())
    uavs = {k: json.loads(p.read_text()) for k, p in c.companion_configs.items()}
    if not secure:
        del router["access_control"]
        del router["transport"]["auth"]
        for cfg in [sim, *uavs.values()]:
            del cfg["transport"]["auth"]
    return router, sim, uavs


def _pct(values: list[float], q: float) -> float:
    values = sorted(values)
    return values[min(len(values) - 1, int(q * len(values)))]


def measure(n_uavs: int, n_rtt: int, secure: bool) -> dict[str, float]:
    out = Path(tempfile.mkdtemp(prefix="zsec-bench-"))
    router_cfg, sim_cfg, uav_cfgs = _configs(out, n_uavs, secure)
    res: dict[str, float] = {}
    t0 = time.perf_counter()
    router = _open_json(router_cfg)
    res["router_open_ms"] = (time.perf_counter() - t0) * 1e3
    sessions: list[zenoh.Session] = []
    try:
        sim = _open_json(sim_cfg)
        sessions.append(sim)
        bearings = sim.declare_publisher(keys.bearings_key(RUN, 3))
        stop = threading.Event()

        def feed() -> None:  # the sensor publishes bearings for 3 every 1 ms
            while not stop.is_set():
                bearings.put(b"b")
                time.sleep(0.001)

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        opens, first = [], []
        for _ in range(10):
            got = threading.Event()
            t0 = time.perf_counter()
            s = _open_json(uav_cfgs[3])
            t1 = time.perf_counter()
            sub = s.declare_subscriber(keys.bearings_key(RUN, 3), lambda _s, e=got: e.set())
            got.wait(5.0)
            t2 = time.perf_counter()
            opens.append((t1 - t0) * 1e3)
            first.append((t2 - t0) * 1e3)
            sub.undeclare()
            s.close()
        stop.set()
        feeder.join()
        res["client_open_ms_p50"] = statistics.median(opens)
        res["open_to_first_bearings_ms_p50"] = statistics.median(first)
        res["open_to_first_bearings_ms_max"] = max(first)

        uav3 = _open_json(uav_cfgs[3])
        sessions.append(uav3)
        status = uav3.declare_publisher(keys.status_key(RUN, 3))
        uav3.declare_subscriber(keys.bearings_key(RUN, 3), lambda s: status.put(s.payload))
        replies: list[float] = []
        done = threading.Event()
        sim.declare_subscriber(
            keys.status_key(RUN, 3), lambda s: (replies.append(time.perf_counter()), done.set())
        )
        deadline = time.monotonic() + 5
        while not status.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.005)
        rtts = []
        for _ in range(n_rtt):
            done.clear()
            t0 = time.perf_counter()
            bearings.put(b"x" * 200)
            if done.wait(1.0):
                rtts.append((replies[-1] - t0) * 1e6)
        res["rtt_us_p50"] = _pct(rtts, 0.5)
        res["rtt_us_p99"] = _pct(rtts, 0.99)
        res["rtt_lost"] = n_rtt - len(rtts)

        seen: list[str] = []
        sim.declare_subscriber(f"{keys.run_prefix(RUN)}/**", lambda s: seen.append(str(s.key_expr)))
        time.sleep(0.2)
        forger = _open_json(uav_cfgs[3])
        sessions.append(forger)
        for _ in range(1000):
            forger.put(keys.status_key(RUN, 4), b"forged")
        forger.put(keys.status_key(RUN, 3), b"marker")
        deadline = time.monotonic() + 5
        while keys.status_key(RUN, 3) not in seen and time.monotonic() < deadline:
            time.sleep(0.005)
        res["forged_delivered_of_1000"] = seen.count(keys.status_key(RUN, 4))

        if secure:
            bad = client_config(
                [router_cfg["listen"]["endpoints"][0]], Credentials(companion_user(3), "wrong")
            )
            t0 = time.perf_counter()
            try:
                sessions.append(_open_json(bad))
                res["refused_open_ms"] = float("nan")  # opened: would be a failure
            except zenoh.ZError:
                res["refused_open_ms"] = (time.perf_counter() - t0) * 1e3
    finally:
        for s in reversed(sessions):
            s.close()
        router.close()
    return res


def router_open_ms(n_uavs: int) -> float:
    out = Path(tempfile.mkdtemp(prefix="zsec-bench-"))
    router_cfg, _, _ = _configs(out, n_uavs, True)
    t0 = time.perf_counter()
    s = _open_json(router_cfg)
    dt = (time.perf_counter() - t0) * 1e3
    s.close()
    return dt


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--uavs", type=int, default=10)
    ap.add_argument("--rtt", type=int, default=2000)
    args = ap.parse_args()
    plain = measure(args.uavs, args.rtt, secure=False)
    secure = measure(args.uavs, args.rtt, secure=True)
    print(f"{'figure':36s} {'no auth/ACL':>12s} {'usrpwd+ACL':>12s}")
    for key in secure:
        print(f"{key:36s} {plain.get(key, float('nan')):12.3f} {secure[key]:12.3f}")
    for n in (10, 100, 250):
        print(f"router open with ACL for {n:3d} companions: {router_open_ms(n):8.1f} ms")


if __name__ == "__main__":
    main()
