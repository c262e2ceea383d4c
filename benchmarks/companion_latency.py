"""Companion latency: observation published on Zenoh -> SET_POSITION_TARGET_LOCAL_NED applied by
the vehicle on the MAVLink side, predict mode, over >= 1000 rounds.

Everything is real and on loopback: a Python Zenoh router session, an ArduCopter-like
``simhost.vehicle.VehicleServer`` on TCP, and ``emcon-companion`` as a child process. Each round
announces itself, waits for the companion's ``busy`` status, then publishes the observation (taken
with the emitters randomly displaced by up to ``--jitter-m``, so every round asks for a new
target) and times until the vehicle holds a new target.

Two clocks stop: ``applied``, when the vehicle's MAVLink server thread applies the new target (the
target received on the MAVLink side: the figure of merit), and ``seen``, when the benchmark's
main thread, waiting on the vehicle, wakes up (adds that thread's wake-up, which on a loaded
machine is itself a scheduling delay of the measuring process).

    .venv/bin/python benchmarks/companion_latency.py [--rounds 1000] [--hide-ids]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol import keys, zenoh_session
from protocol.geometry import PAPER_FORMATION as F
from protocol.messages import (
    Bearing,
    BearingObservation,
    CompanionStatus,
    RoundAnnouncement,
    decode,
    encode,
)
from simhost.sensor import SensorModel
from simhost.vehicle import SimVehicle, VehicleServer
from tests.support.ports import free_port

RUN = "bench"
UAV = 3
SETS = [(0, 1, 5), (0, 1, 4, 7), (0, 1, 6), (0, 1, 2, 8), (0, 1, 9)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=1000)
    ap.add_argument("--hide-ids", action="store_true", help="withhold emitter numbers")
    ap.add_argument("--jitter-m", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()

    router_ep = zenoh_session.tcp_endpoint(free_port())
    router = zenoh_session.open_router(router_ep)
    client = zenoh_session.open_client(router_ep)
    v = SimVehicle(UAV, F.desired_xy(UAV) + np.array([3.0, -2.0]), altitude_m=10.0)
    v.set_mode(4)
    v.arm()
    applied: list[tuple[float, tuple[float, float, float] | None]] = []
    apply_target = v.apply_target

    def timed_apply(*args: object, **kw: object) -> str:
        outcome = apply_target(*args, **kw)  # type: ignore[arg-type]
        applied.append((time.perf_counter(), v.target_ned))
        return outcome

    v.apply_target = timed_apply  # type: ignore[method-assign]
    srv = VehicleServer(v, free_port())
    srv.start()
    statuses: list[CompanionStatus] = []
    cond = threading.Condition()

    def on_status(sample: zenoh.Sample) -> None:
        st = decode(sample.payload.to_bytes(), CompanionStatus)
        with cond:
            statuses.append(st)
            cond.notify_all()

    def wait_status(pred, timeout_s: float = 10.0) -> CompanionStatus:
        with cond:
            ok = cond.wait_for(lambda: statuses and pred(statuses[-1]), timeout_s)
            if not ok:
                raise TimeoutError(f"status not reached; last {statuses[-1] if statuses else None}")
            return statuses[-1]

    sub = client.declare_subscriber(keys.status_key(RUN, UAV), on_status)
    round_pub = client.declare_publisher(keys.round_key(RUN))
    obs_pub = client.declare_publisher(keys.bearings_key(RUN, UAV))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "companion.cli",
            "--uav",
            str(UAV),
            "--mavlink",
            f"tcp:127.0.0.1:{srv.port}",
            "--zenoh-connect",
            router_ep,
            "--run",
            RUN,
            "--explore",
            "predict",
            "--log-level",
            "warning",
        ],
        stderr=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])},
    )
    rng = np.random.default_rng(a.seed)
    model = SensorModel(seed=a.seed, hide_emitter_ids=a.hide_ids)
    lat: list[float] = []
    lat_seen: list[float] = []
    held: list[str] = []
    try:
        wait_status(lambda s: s.state == "idle", 20.0)
        while not (round_pub.matching_status.matching and obs_pub.matching_status.matching):
            time.sleep(0.01)
        for r in range(a.rounds):
            emitters = SETS[r % len(SETS)]
            ann = RoundAnnouncement(RUN, r, emitters, (UAV,), "predict", r, 5.0)
            round_pub.put(encode(ann))
            wait_status(lambda s, r=r: s.round == r and s.state == "busy")
            tracks = model.tracks(r, emitters)
            em = {k: F.desired_xy(k) + rng.uniform(-a.jitter_m, a.jitter_m, 2) for k in emitters}
            em[0] = F.desired_xy(0)
            readings = model.observe(UAV, v.position_xy, em, tracks)
            obs = BearingObservation(
                UAV,
                r,
                0,
                float(r),
                tuple(Bearing(x.track, x.emitter, x.bearing_rad) for x in readings),
            )
            payload = encode(obs)
            prev = v.target_ned
            t0 = time.perf_counter()
            obs_pub.put(payload)
            moved = v.wait_until(lambda veh, prev=prev: veh.target_ned != prev, 0.5)
            t1 = time.perf_counter()
            st = wait_status(lambda s, r=r: s.round == r and s.state != "busy")
            if moved:
                # the first application of the new target after the put (the companion also
                # re-sends its current target at 4 Hz)
                t_app = next(t for t, tgt in applied if t >= t0 and tgt != prev)
                lat.append(t_app - t0)
                lat_seen.append(t1 - t0)
            else:
                held.append(st.state)
            applied.clear()
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
        sub.undeclare()
        client.close()
        router.close()
        srv.close()
    ms = np.array(lat) * 1e3
    seen = np.array(lat_seen) * 1e3
    print(
        f"companion latency, predict mode, ids {'withheld' if a.hide_ids else 'given'}, "
        f"{len(ms)} rounds: observation put -> target applied by the vehicle"
    )
    for name, x in (("applied", ms), ("seen   ", seen)):
        print(
            f"  {name} p50 {np.percentile(x, 50):.3f} ms   p90 {np.percentile(x, 90):.3f} ms   "
            f"p99 {np.percentile(x, 99):.3f} ms   max {x.max():.3f} ms   mean {x.mean():.3f} ms"
        )
    if held:
        print(f"  rounds without a new target: {len(held)} ({sorted(set(held))})")
    print(f"  target p99 < 5 ms (applied): {'met' if np.percentile(ms, 99) < 5.0 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
