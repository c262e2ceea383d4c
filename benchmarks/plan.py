"""Benchmark: the paper-parameter GA-IADNS plan on Table 9 (probe mode).

Prints the median wall time of several runs, the peak traced memory (tracemalloc) of one run, and
the time of the same plan done the straightforward way (Python loops over chromosomes, rounds,
receivers, refinements and grid points with math.atan2; no batching, no prefix cache) so the
speed-up is a ratio measured in one run. The baseline has no cache, so its cost is exactly linear
in the number of generations: it runs ``--baseline-generations`` generations (default 2) of the
same GA and is scaled to G. Its fitness on the first population is checked against the fast one.

    .venv/bin/python benchmarks/plan.py [--runs 5] [--baseline-generations 2]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
import tracemalloc

import numpy as np

from companion.peje import SearchParams
from protocol.geometry import PAPER_FORMATION
from simhost.planner import GAConfig, plan, table9_xy
from simhost.planner.encoding import gene_table
from simhost.planner.ga import Evaluator


def baseline_fitness(pop: np.ndarray, start: np.ndarray, params: SearchParams) -> np.ndarray:
    """Straightforward simulation of every chromosome: loops everywhere."""
    f = PAPER_FORMATION
    t = gene_table(f)
    des = f.all_desired_xy()
    out = np.empty(pop.shape[0])
    half_w, half_h = params.w // 2, params.h // 2
    for c in range(pop.shape[0]):
        pos = [list(p) for p in start]
        for r, code in enumerate(pop[c]):
            em = t.emitters(int(code))
            ids = [j for j in em if j != 0]
            w = [max(len(ids) - 1, 1)] + [1] * (len(ids) - 1)
            new = {}
            for k in range(2, f.n_drones):
                if k in em:
                    continue
                d_alpha = [
                    math.atan2(
                        (des[0][0] - des[k][0]) * (des[j][1] - des[k][1])
                        - (des[0][1] - des[k][1]) * (des[j][0] - des[k][0]),
                        (des[0][0] - des[k][0]) * (des[j][0] - des[k][0])
                        + (des[0][1] - des[k][1]) * (des[j][1] - des[k][1]),
                    )
                    for j in ids
                ]
                cx, cy = pos[k]
                for ki in range(params.n_inter):
                    s = params.spacing_m(ki, r)
                    best, bx, by = math.inf, cx, cy
                    for jj in range(params.h + 1):
                        for ii in range(params.w + 1):
                            px, py = cx + (ii - half_w) * s, cy + (jj - half_h) * s
                            ux, uy = pos[0][0] - px, pos[0][1] - py
                            ev = 0.0
                            for wt, j, da in zip(w, ids, d_alpha, strict=True):
                                vx, vy = pos[j][0] - px, pos[j][1] - py
                                a = math.atan2(ux * vy - uy * vx, ux * vx + uy * vy)
                                d = (a - da + math.pi) % (2 * math.pi) - math.pi
                                ev += wt * d * d
                            if ev < best:
                                best, bx, by = ev, px, py
                    cx, cy = bx, by
                new[k] = [cx, cy]
            for k, p in new.items():
                pos[k] = p
        dd = sum((pos[k][0] - des[k][0]) ** 2 + (pos[k][1] - des[k][1]) ** 2 for k in f.ids)
        out[c] = 1.0 / max(dd, 1e-30) ** 2
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--baseline-generations", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    start = table9_xy()
    params = SearchParams()
    ga = GAConfig()
    plan(start, seed=args.seed)  # warm-up (imports, caches)
    times = []
    for _ in range(args.runs):
        res = plan(start, seed=args.seed, params=params, ga=ga)
        times.append(res.elapsed_s)
    med = statistics.median(times)
    tracemalloc.start()
    plan(start, seed=args.seed)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(
        f"GA-IADNS plan, Table 9, S={ga.population} G={ga.generations} N_adj={params.n_adj} "
        f"w=h={params.w} N_inter={params.n_inter}: median {med:.3f} s over {args.runs} runs "
        f"(min {min(times):.3f}, max {max(times):.3f}); peak traced memory {peak / 1e6:.1f} MB; "
        f"max error {res.max_error_m:.3e} m"
    )
    # Baseline: the same GA (same seed, same populations) with the loop evaluator.
    rng = np.random.default_rng(args.seed)
    pop = rng.integers(0, gene_table(PAPER_FORMATION).n_codes, size=(ga.population, params.n_adj))
    fast = Evaluator(start, "probe", params, PAPER_FORMATION, False, "final").score(pop)
    t0 = time.perf_counter()
    for _ in range(args.baseline_generations):
        slow = baseline_fitness(pop, start, params)
    t_base = (time.perf_counter() - t0) / args.baseline_generations * ga.generations
    rel = float(np.max(np.abs(np.log(slow) - np.log(fast))))
    print(
        f"straightforward baseline: {t_base:.1f} s for G={ga.generations} (timed "
        f"{args.baseline_generations} generations, scaled); first-population log-fitness "
        f"max |diff| vs fast {rel:.2e}"
    )
    print(f"speed-up: {t_base / med:.0f}x")


if __name__ == "__main__":
    main()
