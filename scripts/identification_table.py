"""Identification rates of both methods: 1, 2, 3 unknown emitters, noise-free and noisy.

Seeded. Receivers uniform within a disk around their places, unknown emitters a random distinct
choice, tracks shuffled, a random body-frame heading, Gaussian noise of the stated std on every
bearing (the identifiers are told that std). Two cases:

* start of a mission: receivers within 20 m, deviation assumed 20 m (the paper's);
* later in a mission: receivers within 2 m of their places, deviation assumed 2 m and 5 m (what a
  converged companion can assume).

Noise-free rows use ``--cases`` cases, noisy rows ``--noisy-cases`` (enough to see rare wrong
answers). Writes the markdown tables into docs/localization.md between the markers.

    .venv/bin/python scripts/identification_table.py [--cases 1000] [--noisy-cases 2000] \
        [--no-write]
"""

from __future__ import annotations

import argparse
import math
import re
import time
from collections import Counter
from pathlib import Path

import numpy as np

from companion.localization import identify, identify_by_consistency
from protocol.geometry import PAPER_FORMATION, direction_rad

DOC = Path(__file__).resolve().parents[1] / "docs" / "localization.md"
BEGIN, END = "<!-- identification-table:begin -->", "<!-- identification-table:end -->"
NOISE_DEG = (0.0, 0.1, 0.5, 1.0, 2.0)
LATER_NOISE_DEG = (0.0, 0.5, 1.0, 2.0)
METHODS = (("hierarchical", identify), ("all-angles", identify_by_consistency))
#: Partly labelled results (counted as ambiguous) with a wrong label among those given.
PARTLY_WRONG: Counter = Counter()


def rows_for(
    noise_deg: float,
    m: int,
    cases: int,
    rng: np.random.Generator,
    within_m: float,
    deviation_m: float,
    lead: str,
) -> list[str]:
    """Table rows (one per method) for ``cases`` seeded cases; ``lead`` starts each row."""
    f = PAPER_FORMATION
    sigma = math.radians(noise_deg)
    counts = {name: Counter() for name, _ in METHODS}
    errs: dict[str, list[float]] = {name: [] for name, _ in METHODS}
    for _ in range(cases):
        y = int(rng.integers(2, 10))
        pool = [k for k in range(2, 10) if k != y]
        xs = [int(v) for v in rng.choice(pool, m, replace=False)]
        r, t = within_m * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        p = f.desired_xy(y) + r * np.array([math.cos(t), math.sin(t)])
        heading = rng.uniform(0, 2 * math.pi)

        def b(
            k: int,
            p: np.ndarray = p,
            heading: float = heading,
            rng: np.random.Generator = rng,
            sigma: float = sigma,
        ) -> float:
            return float(direction_rad(p, f.desired_xy(k))) - heading + rng.normal(0, sigma)

        b0, b1 = b(0), b(1)
        tracks = {int(tr): b(x) for tr, x in zip(rng.permutation(10)[:m], xs, strict=True)}
        truth = dict(zip(tracks, xs, strict=True))
        for name, method in METHODS:
            res = method(y, b0, b1, tracks, deviation_m=deviation_m, noise_std_rad=sigma)
            if res.status == "identified" and res.unresolved:
                # some tracks left unlabelled: the companion holds (``perceive`` raises Ambiguous)
                counts[name]["ambiguous"] += 1
                if any(truth[tr] != k for tr, k in res.labels):
                    PARTLY_WRONG[name] += 1
            elif res.status == "identified":
                ok = all(truth[tr] == k for tr, k in res.labels)
                counts[name]["correct" if ok else "wrong"] += 1
                if ok:
                    errs[name].append(math.dist(res.position_xy, p))
            else:
                counts[name][res.status] += 1
    out = []
    for name, _ in METHODS:
        c = counts[name]
        e = np.array(errs[name]) if errs[name] else np.array([math.nan])
        out.append(
            f"| {lead}{m} | {name} | "
            f"{100 * c['correct'] / cases:.2f} | {100 * c['ambiguous'] / cases:.2f} | "
            f"{100 * c['inconsistent'] / cases:.2f} | {100 * c['wrong'] / cases:.2f} | "
            f"{np.median(e):.2g} | {np.percentile(e, 95):.2g} |"
        )
    return out


def run(cases: int, noisy_cases: int = 2000, seed: int = 20251106) -> tuple[str, float]:
    t0 = time.perf_counter()
    start = []
    for noise_deg in NOISE_DEG:
        n = cases if noise_deg == 0.0 else noisy_cases
        for m in (1, 2, 3):
            rng = np.random.default_rng([seed, m, int(noise_deg * 10)])
            start += rows_for(noise_deg, m, n, rng, 20.0, 20.0, f"{noise_deg:g} | ")
    later = []
    for deviation_m in (2.0, 5.0):
        for noise_deg in LATER_NOISE_DEG:
            n = cases if noise_deg == 0.0 else noisy_cases
            for m in (1, 2, 3):
                rng = np.random.default_rng([seed, m, int(noise_deg * 10), 20, int(deviation_m)])
                lead = f"{deviation_m:g} | {noise_deg:g} | "
                later += rows_for(noise_deg, m, n, rng, 2.0, deviation_m, lead)
    elapsed = time.perf_counter() - t0
    cols = (
        "| method | correct % | ambiguous % | none fits % | wrong % | fix error median (m) | "
        "fix error p95 (m) |\n"
    )
    rule = "|---|---|---|---|---|---|---|---|---|"
    table = (
        f"Seeded, {cases} cases per noise-free row and {noisy_cases} per noisy row; noise is the "
        "std of each bearing.\n\n"
        "**Start of a mission:** receivers uniform within 20 m of their places, deviation "
        "assumed 20 m.\n\n"
        "| bearing noise (deg) | unknown emitters " + cols + rule + "\n" + "\n".join(start) + "\n\n"
        "**Later in a mission:** receivers uniform within 2 m of their places, deviation assumed "
        "2 m or 5 m.\n\n"
        "| deviation assumed (m) | bearing noise (deg) | unknown emitters "
        + cols
        + rule
        + "---|\n"
        + "\n".join(later)
        + "\n"
    )
    return table, elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=1000, help="cases per noise-free row")
    ap.add_argument("--noisy-cases", type=int, default=2000, help="cases per noisy row")
    ap.add_argument("--seed", type=int, default=20251106)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    table, elapsed = run(args.cases, args.noisy_cases, args.seed)
    print(table)
    print(f"elapsed {elapsed:.1f} s; wrong labels in partly labelled results: {dict(PARTLY_WRONG)}")
    if not args.no_write and DOC.exists():
        text = DOC.read_text()
        if BEGIN in text and END in text:
            note = f"_Made by `scripts/identification_table.py` in {elapsed:.0f} s._"
            block = f"{BEGIN}\n{table}\n{note}\n{END}"
            DOC.write_text(
                re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), block, text, flags=re.S)
            )
            print(f"wrote {DOC}")


if __name__ == "__main__":
    main()
