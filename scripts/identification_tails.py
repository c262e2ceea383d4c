"""How often is a noisy identification wrong? Rare-event check behind docs/localization.md.

A wrong answer needs the true labelling to fail its own test:

* all-angles: the disk χ² of the true labelling (``disk_min_chi2``) above the chi2(m + 1)
  ``1 - significance`` quantile;
* hierarchical, one unknown emitter: its angle outside the true emitter's widened Table 8
  interval (with more unknown emitters the other tracks' tests come on top).

So each row draws ``--cases`` seeded cases (receivers uniform within the disk, Gaussian noise on
every bearing), computes that statistic for all of them at once, and runs the identifier only
where the truth fails, counting what it then answers. Prints one markdown row per case.

    .venv/bin/python scripts/identification_tails.py [--cases 1000000] [--noise-deg 2]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.stats import chi2

from companion.localization import identify, identify_by_consistency
from companion.localization.consistency import DEFAULT_SIGNIFICANCE
from companion.localization.hierarchical import N_SIGMA, cached_intervals
from companion.localization.identification import disk_min_chi2
from companion.localization.locate import linear_start
from protocol.geometry import PAPER_FORMATION

CHUNK = 20000
SCENARIOS = ((20.0, 20.0), (2.0, 2.0), (2.0, 5.0))  # (receivers within, deviation assumed) m


def _draw(
    rng: np.random.Generator, n: int, m: int, within_m: float, sigma: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Receivers ``y`` (n,), unknown emitters ``xs`` (n, m), bearings to FY00 ``b0`` (n,) and to
    FY01 then ``xs`` ``b`` (n, m + 1)."""
    pos = PAPER_FORMATION.all_desired_xy()
    y = rng.integers(2, 10, n)
    xs = np.stack([rng.permutation([k for k in range(2, 10) if k != yy])[:m] for yy in y])
    r, t = within_m * np.sqrt(rng.uniform(size=n)), rng.uniform(0, 2 * np.pi, n)
    p = pos[y] + np.stack([r * np.cos(t), r * np.sin(t)], -1)
    ids = np.concatenate([np.ones((n, 1), int), xs], axis=1)
    d = pos[ids] - p[:, None]
    b = np.arctan2(d[..., 1], d[..., 0]) + rng.normal(0, sigma, (n, m + 1))
    b0 = np.arctan2(-p[:, 1], -p[:, 0]) + rng.normal(0, sigma, n)
    return y, xs, b0, b


def all_angles_row(
    rng: np.random.Generator, cases: int, m: int, within_m: float, dev_m: float, sigma: float
) -> tuple[int, int, int]:
    """(truth rejected, identified among those, wrong among those)."""
    pos = PAPER_FORMATION.all_desired_xy()
    q = chi2.ppf(1.0 - DEFAULT_SIGNIFICANCE, m + 1)
    rejected = identified = wrong = 0
    for _ in range(cases // CHUNK):
        y, xs, b0, b = _draw(rng, CHUNK, m, within_m, sigma)
        al = np.mod(b - b0[:, None], 2 * np.pi)
        em = pos[np.concatenate([np.ones((CHUNK, 1), int), xs], axis=1)]
        stat = np.empty(CHUNK)
        for yy in range(2, 10):
            s = y == yy
            start = linear_start(pos[0], em[s], al[s])[0]
            stat[s] = disk_min_chi2(pos[0], em[s], al[s], start, pos[yy], dev_m, sigma)
        for i in np.nonzero(stat > q)[0]:
            rejected += 1
            tracks = {j: float(b[i, 1 + j]) for j in range(m)}
            res = identify_by_consistency(
                int(y[i]), float(b0[i]), float(b[i, 0]), tracks, deviation_m=dev_m,
                noise_std_rad=sigma,
            )  # fmt: skip
            if res.status == "identified":
                identified += 1
                wrong += any(xs[i, t] != k for t, k in res.labels)
    return rejected, identified, wrong


def hierarchical_row(
    rng: np.random.Generator, cases: int, within_m: float, dev_m: float, sigma: float
) -> tuple[int, int, int]:
    """One unknown emitter: (angle outside its widened interval, identified, wrong)."""
    iv = cached_intervals(PAPER_FORMATION, dev_m)
    tol = 1e-9 + N_SIGMA * math.sqrt(2.0) * sigma

    def col(name: str) -> np.ndarray:
        return np.array([0.0] + [getattr(iv.interval(k), name) for k in range(1, 9)])

    lo, hi, nominal = col("lo_rad"), col("hi_rad"), col("nominal_rad")
    missed = identified = wrong = 0
    for _ in range(cases // CHUNK):
        y, xs, b0, b = _draw(rng, CHUNK, 1, within_m, sigma)
        k = (xs[:, 0] - y) % 9
        a = np.mod(b[:, 1] - b0, 2 * np.pi)
        a = nominal[k] + np.mod(a - nominal[k] + np.pi, 2 * np.pi) - np.pi
        for i in np.nonzero((a < lo[k] - tol) | (a > hi[k] + tol))[0]:
            missed += 1
            res = identify(
                int(y[i]), float(b0[i]), float(b[i, 0]), {0: float(b[i, 1])}, deviation_m=dev_m,
                noise_std_rad=sigma,
            )  # fmt: skip
            if res.status == "identified":
                identified += 1
                wrong += res.labels[0][1] != xs[i, 0]
    return missed, identified, wrong


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=1_000_000, help="cases per row")
    ap.add_argument("--noise-deg", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=20251216)
    args = ap.parse_args()
    sigma = math.radians(args.noise_deg)
    t0 = time.perf_counter()
    print(
        f"{args.cases} cases per row, bearing noise {args.noise_deg:g} deg, significance "
        f"{DEFAULT_SIGNIFICANCE:g} (interval z {N_SIGMA:.2f})\n\n"
        "| receivers within (m) | deviation assumed (m) | method | unknown emitters | "
        "truth fails its test | then identified | wrong |\n|---|---|---|---|---|---|---|"
    )
    for within_m, dev_m in SCENARIOS:
        rng = np.random.default_rng([args.seed, int(within_m), int(dev_m)])
        for m in (1, 2, 3):
            r = all_angles_row(rng, args.cases, m, within_m, dev_m, sigma)
            print(f"| {within_m:g} | {dev_m:g} | all-angles | {m} | {r[0]} | {r[1]} | {r[2]} |")
        r = hierarchical_row(rng, args.cases, within_m, dev_m, sigma)
        print(f"| {within_m:g} | {dev_m:g} | hierarchical | 1 | {r[0]} | {r[1]} | {r[2]} |")
    print(f"\nelapsed {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
