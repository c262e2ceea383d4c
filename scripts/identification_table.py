"""Identification rates of both methods: 1, 2, 3 unknown emitters, noise-free and noisy.

Seeded. Receivers uniform within 20 m of their places (the assumed deviation), unknown emitters a
random distinct choice, tracks shuffled, a random body-frame heading, Gaussian noise on every
bearing. Writes the markdown table into docs/localization.md between the markers.

    .venv/bin/python scripts/identification_table.py [--cases 1000] [--no-write]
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


def run(cases: int, seed: int = 20251106) -> tuple[str, float]:
    f = PAPER_FORMATION
    t0 = time.perf_counter()
    rows = []
    for noise_deg in (0.0, 0.1, 0.5):
        sigma = math.radians(noise_deg)
        for m in (1, 2, 3):
            rng = np.random.default_rng([seed, m, int(noise_deg * 10)])
            counts = {"hierarchical": Counter(), "all-angles": Counter()}
            errs = {"hierarchical": [], "all-angles": []}
            for _ in range(cases):
                y = int(rng.integers(2, 10))
                pool = [k for k in range(2, 10) if k != y]
                xs = [int(v) for v in rng.choice(pool, m, replace=False)]
                r, t = 20.0 * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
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
                for name, method in (
                    ("hierarchical", identify),
                    ("all-angles", identify_by_consistency),
                ):
                    res = method(y, b0, b1, tracks, noise_std_rad=sigma)
                    if res.status == "identified":
                        ok = all(truth[tr] == k for tr, k in res.labels)
                        counts[name]["correct" if ok else "wrong"] += 1
                        if ok:
                            errs[name].append(math.dist(res.position_xy, p))
                    else:
                        counts[name][res.status] += 1
            for name in ("hierarchical", "all-angles"):
                c = counts[name]
                e = np.array(errs[name]) if errs[name] else np.array([math.nan])
                rows.append(
                    f"| {noise_deg:g} | {m} | {name} | "
                    f"{100 * c['correct'] / cases:.2f} | {100 * c['ambiguous'] / cases:.2f} | "
                    f"{100 * c['inconsistent'] / cases:.2f} | {100 * c['wrong'] / cases:.2f} | "
                    f"{np.median(e):.2g} | {np.percentile(e, 95):.2g} |"
                )
    elapsed = time.perf_counter() - t0
    head = (
        f"Seeded, {cases} cases per row; receivers uniform within 20 m of their places, "
        "deviation assumed 20 m; noise is the std of each bearing.\n\n"
        "| bearing noise (deg) | unknown emitters | method | correct % | ambiguous % | "
        "none fits % | wrong % | fix error median (m) | fix error p95 (m) |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    return head + "\n".join(rows) + "\n", elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=1000)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    table, elapsed = run(args.cases)
    print(table)
    print(f"elapsed {elapsed:.1f} s")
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
