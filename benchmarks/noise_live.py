"""Benchmark: LIVE noisy missions (real companion processes, Zenoh, MAVLink vehicles) against
the Cramer-Rao bound: issue 10's "must show" (docs/noise.md, "Live missions").

Each case runs ``emcon-simhost mission --noise-deg S ...`` (Table 9 start, 30 rounds, the
noise-aware plan of the same seed) once per seed and reads its ``report.json``: the final max
formation error, the worst drone's bound (``"crlb"``), the consistency of the reported
estimates (``"estimation"``: mean NEES, 2-degree-of-freedom, and the share inside the 2-sigma
ellipse, over every receiver-round of the case's missions) and, with withheld emitter numbers,
the identifications made and right.

    .venv/bin/python benchmarks/noise_live.py [--seeds 11,12,13] [--cases all|quick|NAME,...]
        [--out out/noise_live] [--rounds 30] [--jobs 1] [--json FILE]

Cases: ``k1`` 0.1 deg; ``k10`` 0.1 deg, 10 snapshots; ``s1`` 1 deg; ``nees`` 0.5 deg; ``hover``
0.1 deg with ``--hover-error-m 0.05``; ``s2`` 2 deg; ``s2h`` 2 deg with ``--hide-emitter-ids``
(identification under noise); ``s05h``, ``s1h`` the same at 0.5 and 1 deg; ``probe``
probe mode at 0.1 deg. ``quick`` = k1, k10. Each mission gets its own ports (so ``--jobs 2``
can run two at once).
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Case:
    name: str
    label: str
    args: tuple[str, ...]
    target: str  # the issue's


CASES = (
    Case("k1", "0.1°, K=1", ("--noise-deg", "0.1"), "median <= 3x bound"),
    Case("k10", "0.1°, K=10", ("--noise-deg", "0.1", "--snapshots", "10"), "median <= 3x bound"),
    Case("s1", "1°, K=1", ("--noise-deg", "1"), "median <= 3x bound"),
    Case("nees", "0.5°, K=1", ("--noise-deg", "0.5"), "NEES in [1.4, 3], 2σ 76-96 %"),
    Case(
        "hover",
        "0.1°, hover 0.05 m",
        ("--noise-deg", "0.1", "--hover-error-m", "0.05"),
        "final <= 0.35 m",
    ),
    Case("s2", "2°, K=1", ("--noise-deg", "2"), "final < start every seed"),
    Case(
        "s2h",
        "2°, K=1, withheld ids",
        ("--noise-deg", "2", "--hide-emitter-ids"),
        "identification never wrong (ambiguous: hold)",
    ),
    Case(
        "s05h",
        "0.5°, K=1, withheld ids",
        ("--noise-deg", "0.5", "--hide-emitter-ids"),
        "no worse than before the fused-prior identification",
    ),
    Case(
        "s1h",
        "1°, K=1, withheld ids",
        ("--noise-deg", "1", "--hide-emitter-ids"),
        "no worse than before the fused-prior identification",
    ),
    Case("probe", "probe, 0.1°", ("--explore", "probe", "--noise-deg", "0.1"), "reported"),
)


def run_mission(case: Case, seed: int, out: Path, rounds: int, slot: int) -> dict[str, Any]:
    d = out / f"{case.name}-seed{seed}"
    cmd = [
        sys.executable,
        "-m",
        "simhost.cli",
        "mission",
        *case.args,
        "--seed",
        str(seed),
        "--rounds",
        str(rounds),
        "--out",
        str(d),
        "--quiet",
        "--run",
        f"nl{case.name}{seed}",
        "--zenoh-listen",
        f"tcp/127.0.0.1:{17600 + 7 * slot}",
        "--base-port",
        str(24000 + 200 * slot),
    ]
    t = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=3600)
    wall = time.monotonic() - t
    rep_path = d / "report.json"
    if not rep_path.exists():
        raise RuntimeError(f"{case.name} seed {seed}: no report ({proc.stderr[-2000:]})")
    rep = json.loads(rep_path.read_text())
    return {"case": case.name, "seed": seed, "wall_s": wall, "rc": proc.returncode, "report": rep}


def _start_error(rep: dict[str, Any]) -> float:
    import numpy as np

    a = np.asarray(rep["initial_xy"]) - np.asarray(rep["desired_xy"])
    return float(np.hypot(a[:, 0], a[:, 1]).max())


def summarise(case: Case, runs: list[dict[str, Any]]) -> dict[str, Any]:
    import numpy as np

    from simhost.report_noise import nees

    finals = [r["report"]["summary"]["final_max_error_m"] for r in runs]
    bound = max(r["report"]["crlb"]["worst_m"] for r in runs)
    starts = [_start_error(r["report"]) for r in runs]
    est = [e for r in runs for e in r["report"].get("estimates", [])]
    nv = np.array([nees(e) for e in est]) if est else np.zeros(0)
    idents = [v for r in runs for v in (r["report"].get("identifications") or {}).values()]
    med = statistics.median(finals)
    return {
        "case": case.name,
        "label": case.label,
        "target": case.target,
        "seeds": [r["seed"] for r in runs],
        "final_max_error_m": finals,
        "median_m": med,
        "bound_worst_m": bound,
        "ratio": med / bound if bound else None,
        "start_max_error_m": starts,
        "below_start_every_seed": all(f < s for f, s in zip(finals, starts, strict=True)),
        "receiver_rounds": len(est),
        "nees_mean": float(nv.mean()) if len(nv) else None,
        "in_2sigma": float(np.mean(nv <= 4.0)) if len(nv) else None,
        "identifications": sum(v.get("count", 0) for v in idents),
        "identifications_right": sum(v.get("right", 0) for v in idents),
        "max_live_vs_planned_m": max(
            (r["report"]["summary"].get("max_live_vs_planned_m") or 0.0) for r in runs
        ),
        "wall_s": [round(r["wall_s"], 1) for r in runs],
    }


def table(rows: list[dict[str, Any]]) -> str:
    out = [
        "| case | seeds | final max error per seed (m) | median (m) | worst drone's bound (m) "
        "| median / bound | NEES (rounds) | in 2σ | identifications right | below start "
        "| live - plan (m) |",
        "|---|---|---|---:|---:|---:|---|---:|---|---|---:|",
    ]
    for r in rows:
        nees = "-" if r["nees_mean"] is None else f"{r['nees_mean']:.2f} ({r['receiver_rounds']})"
        in2 = "-" if r["in_2sigma"] is None else f"{100 * r['in_2sigma']:.1f} %"
        ident = (
            f"{r['identifications_right']}/{r['identifications']}" if r["identifications"] else "-"
        )
        out.append(
            f"| {r['label']} | {','.join(map(str, r['seeds']))} | "
            + ", ".join(f"{v:.3g}" for v in r["final_max_error_m"])
            + f" | {r['median_m']:.3g} | {r['bound_worst_m']:.3g} | {r['ratio']:.2f} | {nees} "
            f"| {in2} | {ident} | {'yes' if r['below_start_every_seed'] else 'NO'} "
            f"| {r['max_live_vs_planned_m']:.1e} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", default="11,12,13")
    p.add_argument("--cases", default="all")
    p.add_argument("--out", default="out/noise_live")
    p.add_argument("--rounds", type=int, default=30)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--json", dest="json_path")
    a = p.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    names = {"all": [c.name for c in CASES], "quick": ["k1", "k10"]}.get(
        a.cases, a.cases.split(",")
    )
    cases = [c for c in CASES if c.name in names]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(c, s) for c in cases for s in seeds]
    slots = max(1, a.jobs)
    free: queue.Queue[int] = queue.Queue()
    for i in range(slots):
        free.put(i + 10 * (os.getpid() % 7))  # ports of their own: never two missions on one

    def one(c: Case, s: int) -> dict[str, Any]:
        slot = free.get()
        try:
            return run_mission(c, s, out, a.rounds, slot)
        finally:
            free.put(slot)

    with ThreadPoolExecutor(slots) as pool:
        futs = [pool.submit(one, c, s) for c, s in jobs]
        runs = [f.result() for f in futs]
    rows = [summarise(c, [r for r in runs if r["case"] == c.name]) for c in cases]
    print(table(rows), flush=True)
    if a.json_path:
        Path(a.json_path).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
