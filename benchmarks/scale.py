"""Benchmark: GA-IADNS plan time and memory against the formation size.

For each formation (``circle:N:R`` with N = 10, 20, 50, 100, 200 and R = max(100, 2N) m, then the
shipped ``docs/formations/*.json``), plans with the paper's GA parameters (S = 20, G = 20,
N_adj = 30) from ``random:0.1:<seed>`` and prints the median wall time over ``--runs`` runs
(each from a cold gene table, as a fresh ``emcon-simhost plan`` process would have), the peak
traced memory of one more run (tracemalloc), the final max error and the receiver-rounds held
for a degenerate fix. The machine's load average is printed before and after: on a shared
machine compare timings only at a low load.

``--live`` then runs live missions (``benchmarks/live_scale.py``) of ``circle:N:max(100, 4N)``
for N in ``--live-sizes`` (10, 20, 50), each with N real companion processes, and prints per N
the wall time, vehicle preparation and companion start-up, the mean and largest round wall time,
the total CPU time (mission and every child) and the memory of each companion (RSS and PSS) and
of the simhost.

    .venv/bin/python benchmarks/scale.py [--explore predict|probe] [--runs 3] [--seed 0]
    .venv/bin/python benchmarks/scale.py --live [--live-sizes 10 20 50] [--live-rounds 30]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import tracemalloc
from pathlib import Path

from companion.peje import conditioning, predict
from protocol.formation_spec import parse_formation
from simhost.planner import encoding, plan, start_positions

DOCS = Path(__file__).resolve().parents[1] / "docs" / "formations"
SIZES = (10, 20, 50, 100, 200)


def _cold() -> None:
    """Forget every per-formation cache, so each run pays for its tables."""
    encoding._TABLES.clear()
    conditioning._amplification.cache_clear()
    predict._desired_geometry.cache_clear()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--explore", choices=("predict", "probe"), default="predict")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    ap.add_argument("--live", action="store_true", help="also run live missions (live_scale)")
    ap.add_argument("--live-only", action="store_true", help="only the live missions")
    ap.add_argument("--live-sizes", type=int, nargs="*", default=[10, 20, 50])
    ap.add_argument("--live-rounds", type=int, default=30)
    ap.add_argument("--live-seed", type=int, default=2, help="start and planner seed (live)")
    args = ap.parse_args()
    if not args.live_only:
        plan_table(args)
    if args.live or args.live_only:
        import live_scale

        sizes = [str(n) for n in args.live_sizes]
        live_scale.main(
            ["--sizes", *sizes, "--rounds", str(args.live_rounds), "--seed", str(args.live_seed)]
        )


def plan_table(args: argparse.Namespace) -> None:
    specs = [f"circle:{n}:{max(100, 2 * n)}" for n in args.sizes]
    specs += [str(p) for p in sorted(DOCS.glob("*.json"))]
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    plan(start_positions("table9"), explore=args.explore, seed=args.seed)  # warm-up (imports)
    print(
        f"{'formation':28s} {'N':>4s} {'codes':>6s} {'median s':>9s} {'min s':>7s} "
        f"{'peak MB':>8s} {'max error m':>12s} {'held':>5s}"
    )
    for spec in specs:
        f = parse_formation(spec)
        start = start_positions(f"random:0.1:{args.seed}", f)
        times = []
        for _ in range(args.runs):
            _cold()
            t0 = time.perf_counter()
            res = plan(start, explore=args.explore, seed=args.seed, formation=f)
            times.append(time.perf_counter() - t0)
        _cold()
        tracemalloc.start()
        plan(start, explore=args.explore, seed=args.seed, formation=f)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        table = encoding.gene_table(f)
        held = int(table.held_rows(table.codes(res.schedule)).sum())
        name = spec if spec.startswith("circle") else Path(spec).stem
        print(
            f"{name:28s} {f.n_drones:4d} {table.n_codes:6d} {statistics.median(times):9.3f} "
            f"{min(times):7.3f} {peak / 1e6:8.1f} {res.max_error_m:12.3e} {held:5d}"
        )
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
