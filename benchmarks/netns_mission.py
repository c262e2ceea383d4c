"""Benchmark: what one-way delay and packet loss do to a live mission's round time.

The namespaced multi-host set-up of ``tests/simulation/test_multihost_netns.py`` (one network
namespace per companion computer, one for the simhost, a bridge; nftables loss in the companion
namespaces; every Zenoh and MAVLink byte between a companion and the simhost through a relay that
holds it ``delay`` ms each way), for each (delay, loss) setting in turn: a ``--no-spawn`` mission
of ``--drones`` drones, ``--rounds`` predict rounds. Prints per setting the round wall time
(mean, median, 90th percentile, largest), the rounds' total, re-sends, packets dropped and
whether live equalled plan. Needs root (``ip netns``, ``nft``).

    sudo .venv/bin/python benchmarks/netns_mission.py [--drones 10] [--rounds 20]
        [--settings 0:0 20:0 0:5 20:5]     # delay_ms:loss_percent

Figures depend on the machine's load (printed before and after).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.support import netns  # noqa: E402
from tests.support.multihost import run_namespaced_mission  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--settings", nargs="*", default=["0:0", "20:0", "0:5", "20:5"])
    args = ap.parse_args(argv)
    why = netns.unavailable()
    if why:
        print(f"cannot run: {why}", file=sys.stderr)
        return 2
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(
        f"{'delay ms':>8s} {'loss %':>6s} {'mean s':>7s} {'median s':>8s} {'p90 s':>6s} "
        f"{'max s':>6s} {'rounds s':>8s} {'resends':>7s} {'dropped':>7s} {'live=plan':>9s}"
    )
    for setting in args.settings:
        delay_ms, loss = (float(x) for x in setting.split(":"))
        with (
            netns.Hosts(args.drones, loss_percent=loss) as hosts,
            tempfile.TemporaryDirectory(prefix="netns-bench-") as tmp,
        ):
            rep = run_namespaced_mission(
                hosts, Path(tmp), delay_ms=delay_ms, rounds=args.rounds, seed=args.seed
            )
        walls = sorted(r["wall_s"] for r in rep["rounds"])
        p90 = walls[min(len(walls) - 1, int(0.9 * len(walls)))]
        same = all(r["max_live_vs_planned_m"] <= 1e-5 for r in rep["rounds"])
        print(
            f"{delay_ms:8.0f} {loss:6.0f} {statistics.fmean(walls):7.3f} "
            f"{statistics.median(walls):8.3f} {p90:6.3f} {walls[-1]:6.3f} "
            f"{rep['timings']['rounds_s']:8.2f} {rep['summary'].get('resends', 0):7d} "
            f"{sum(rep['_dropped'].values()):7d} {'yes' if same else 'NO':>9s}",
            flush=True,
        )
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
