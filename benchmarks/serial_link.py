"""The companion on the real ArduCopter SITL over a serial link (a socat pty pair) and over TCP:
the same rounds from the same start, and the pty pulled away mid-run.

    .venv/bin/python benchmarks/serial_link.py [--rounds 4] [--speedup 3] [--pull-s 3]

One SITL instance (``tests/support/ardusitl.py``; $EMCON_SITL_BINARY or
``../shared/sitl/arducopter``), SERIAL1 on the pty (the companion's ``serial:PTY:921600``),
SERIAL2 on TCP. Prints, per link: the final error (the vehicle's EKF position to its desired
place, settled), each round's report time (announcement to the companion's round report) and
settle time; then for the pull: the outage the companion logged, the time from the pty's return
to the link restored and to the vehicle ready again, the rounds skipped (re-announced) and lost,
how far the vehicle drifted meanwhile, and the companion's counters. Then the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.support.ardusitl import skip_reason
from tests.support.sitl_rounds import SitlRig, distance


def _fmt(xs: list[float]) -> str:
    return " ".join(f"{x:.3f}" for x in xs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--speedup", type=float, default=3.0)
    ap.add_argument("--pull-s", type=float, default=3.0)
    a = ap.parse_args()
    why = skip_reason(socat=True)
    if why:
        print(f"serial_link: {why}", file=sys.stderr)
        return 2
    rig = SitlRig(speedup=a.speedup)
    try:
        t = rig.take_off()
        print(
            f"SITL speedup {a.speedup:g}: EKF ready, GUIDED, armed, at 10 m {t:.1f} s after start"
        )
        results = {}
        for name, url in (("tcp", rig.tcp_url), ("serial", rig.serial_url)):
            rig.fly_to_start()
            c = rig.start_companion(url)
            t0 = time.monotonic()
            rig.wait_ready()
            ready_s = time.monotonic() - t0
            f = rig.fly_rounds(a.rounds)
            c.stop()
            results[name] = f
            s = f.summary()
            print(
                f"{name:6s} {url}: companion ready {ready_s:.1f} s; final error "
                f"{s['final_error_m']:.4f} m; round report s [{_fmt(s['report_s'])}] "
                f"(mean {statistics.mean(s['report_s']):.3f}); settle s "
                f"[{' '.join(f'{x:.2f}' for x in s['settle_s'])}]; errors after each round m "
                f"[{_fmt([r.error_after_m for r in f.rounds])}]"
            )
        diffs = [
            distance(x.target_ned, y.target_ned)
            for x, y in zip(results["tcp"].rounds, results["serial"].rounds, strict=True)
        ]
        print(f"serial vs tcp: target difference per round m [{_fmt(diffs)}]")

        # the pty pulled away mid-run
        rig.fly_to_start()
        c = rig.start_companion(rig.serial_url)
        rig.wait_ready()
        before = rig.fly_rounds(2)
        hold = before.rounds[-1].target_ned
        drift: list[float] = []
        mark: dict[str, float] = {}

        def pull() -> None:
            rig.pty.pull()
            mark["pulled"] = time.monotonic()
            while time.monotonic() - mark["pulled"] < a.pull_s:
                n, e, _ = rig.gcs.position_ned()
                drift.append(distance((n, e), hold))
                time.sleep(0.1)
            rig.pty.plug()
            mark["plugged"] = time.monotonic()

        th = threading.Thread(target=pull)
        th.start()
        time.sleep(0.5)
        after = rig.fly_rounds(a.rounds, round_timeout_s=30.0)
        th.join()
        alive = c.proc.poll() is None
        st = rig.last_status()
        c.stop()
        restored = c.events("mavlink_link_restored")
        lost = c.events("mavlink_link_lost")
        ready_after = [
            e for e in c.events("vehicle_ready") if e["t"] > (restored[0]["t"] if restored else 0)
        ]
        plugged_unix = time.time() - (time.monotonic() - mark["plugged"])
        to_link = (restored[0]["t"] - plugged_unix) if restored else float("nan")
        to_ready = (ready_after[0]["t"] - plugged_unix) if ready_after else float("nan")
        resumed = bool(ready_after and "resumed_target_ned" in ready_after[0])
        print(
            f"pull {a.pull_s:g} s: companion alive {alive}; link lost {len(lost)}x, restored "
            f"{len(restored)}x, logged outage "
            f"{restored[0]['outage_s'] if restored else None} s; pty back -> link restored "
            f"{to_link:.2f} s; -> vehicle ready {to_ready:.2f} s (target resumed: {resumed})"
        )
        skipped = sum(r.resent for r in after.rounds)
        not_done = [r.round for r in after.rounds if r.state != "done"]
        print(
            f"rounds after the pull: {len(after.rounds)} flown, {len(not_done)} lost, "
            f"{skipped} announcement(s) skipped while the link was down (re-sent); "
            f"round report s [{_fmt([r.report_s for r in after.rounds])}]; final error "
            f"{after.final_error_m:.4f} m; vehicle drift during the outage max "
            f"{max(drift) if drift else float('nan'):.3f} m"
        )
        counters = {
            k: v
            for k, v in (st.counters if st else {}).items()
            if k.startswith("mavlink") or k.startswith("rounds") or k == "stale_targets_dropped"
        }
        print(f"counters: {json.dumps(counters)}")

        # SIGTERM: the vehicle holds; a restart takes up the mission where the vehicle is
        c = rig.start_companion(rig.serial_url)
        rig.wait_ready()
        last = rig.fly_rounds(1).rounds[-1].target_ned
        t0 = time.monotonic()
        code = c.stop()
        stop_s = time.monotonic() - t0
        held: list[float] = []
        modes = set()
        while time.monotonic() - t0 < 5.0:
            st = rig.gcs.link.state
            modes.add(st.mode if st else None)
            n, e, _ = rig.gcs.position_ned()
            held.append(distance((n, e), last))
            time.sleep(0.1)
        c2 = rig.start_companion(rig.serial_url)
        t1 = time.monotonic()
        rig.wait_ready()
        ready_s = time.monotonic() - t1
        rest = rig.fly_rounds(2)
        c2.stop()
        jump = distance(rest.rounds[0].target_ned, last)
        print(
            f"SIGTERM: exit {code} in {stop_s:.2f} s; the next 5 s (x{a.speedup:g} simulated) "
            f"mode {sorted(m for m in modes if m)}, drift from the last target max "
            f"{max(held):.3f} m; restart: ready {ready_s:.1f} s, first target {jump:.3f} m from "
            f"the last one, final error {rest.final_error_m:.4f} m"
        )
    finally:
        rig.close()
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
