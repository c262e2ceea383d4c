"""Benchmark: GA-IADNS plan time and memory against the formation size.

For each formation (``circle:N:R`` with N = 10, 20, 50, 100, 200 and R = max(100, 2N) m, then the
shipped ``docs/formations/*.json``), plans with the paper's GA parameters (S = 20, G = 20,
N_adj = 30) from ``random:0.1:<seed>`` and prints the median wall time over ``--runs`` runs
(each from a cold gene table, as a fresh ``emcon-simhost plan`` process would have), the peak
traced memory of one more run (tracemalloc), the final max error and the receiver-rounds held
for a degenerate fix. The machine's load average is printed before and after: on a shared
machine compare timings only at a low load.

    .venv/bin/python benchmarks/scale.py [--explore predict|probe] [--runs 3] [--seed 0]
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
    args = ap.parse_args()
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
