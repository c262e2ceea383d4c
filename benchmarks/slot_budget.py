"""What one silent round needs: the figures a documented minimum slot is built on.

Runs silent missions (``emcon-simhost mission --timing slotted``, ten companion processes) with
generous slots, optionally beside ``--burn N`` busy-looping processes (load on the 2 cores), and
reads every receiver's ``slot_work`` log line: how far into its slot the round started
(``started_s``: the observation's delivery and the worker's wake-up), its work (Perceive, the
explore mode with its probes, the gate, the send: ``work_s``) and the time until the move was
seen settled (``settle_s``). Prints their distributions per explore mode and the minimum slot
they imply: guard + worst clock offset + the worst (started + work) with a 25 % margin + the
move (:func:`companion.slots.slot_minimum_s`).

    .venv/bin/python benchmarks/slot_budget.py                      # predict and probe, idle
    .venv/bin/python benchmarks/slot_budget.py --burn 2 --seeds 3,1  # beside two busy loops
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.slots import (  # noqa: E402
    DEFAULT_GUARD_S,
    MAX_CLOCK_OFFSET_S,
    MoveModel,
    slot_minimum_s,
)
from simhost.ports import free_base_port, free_port  # noqa: E402

MODES = {  # mode: (slot_s, rounds)
    "predict": (2.0, 30),
    "probe": (6.0, 10),
}


def burners(n: int) -> list[subprocess.Popen[bytes]]:
    code = "while True:\n    pass\n"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]


def run_mission(explore: str, seed: int, out: Path) -> dict:
    slot_s, rounds = MODES[explore]
    cmd = [
        sys.executable,
        "-m",
        "simhost.cli",
        "mission",
        "--quiet",
        "--timing",
        "slotted",
        "--explore",
        explore,
        "--slot-s",
        str(slot_s),
        "--rounds",
        str(rounds),
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--base-port",
        str(free_base_port(10)),
        "--zenoh-listen",
        f"tcp/127.0.0.1:{free_port()}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    if proc.returncode not in (0, 3):
        raise RuntimeError(f"mission failed: {proc.stderr[-2000:]}")
    return json.loads((out / "report.json").read_text())


def slot_work(out: Path) -> list[dict]:
    rows = []
    for path in sorted(out.glob("companion-*.log")):
        for line in path.read_text(errors="replace").splitlines():
            try:
                e = json.loads(line)
            except ValueError:
                continue
            if e.get("event") == "slot_work":
                rows.append(e)
    return rows


def describe(name: str, values: list[float]) -> str:
    a = np.asarray(values, dtype=float)
    return (
        f"{name:>9s}: n {a.size:4d}  p50 {np.median(a):.4f}  p99 {np.quantile(a, 0.99):.4f}  "
        f"max {a.max():.4f} s"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--modes", default="predict,probe")
    p.add_argument("--seeds", default="3")
    p.add_argument("--burn", type=int, default=0, help="busy-looping processes beside [0]")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="slot-budget-"))
    hogs = burners(args.burn)
    try:
        for mode in args.modes.split(","):
            rows: list[dict] = []
            loads = []
            for seed in (int(s) for s in args.seeds.split(",")):
                d = out / f"{mode}-s{seed}"
                t = time.monotonic()
                rep = run_mission(mode, seed, d)
                loads.append(os.getloadavg()[0])
                rows += slot_work(d)
                s = rep["summary"]
                print(
                    f"{mode} seed {seed}: {time.monotonic() - t:.1f} s, max live-planned "
                    f"{s['max_live_vs_planned_m']}, held {s['held_late']}, half moves "
                    f"{s['half_moves']}, load avg {loads[-1]:.1f}",
                    flush=True,
                )
            start = [r["started_s"] for r in rows]
            work = [r["work_s"] for r in rows]
            settle = [r["settle_s"] for r in rows if r["settle_s"] is not None]
            total = [r["started_s"] + r["work_s"] for r in rows]
            print(f"{mode} ({len(rows)} receiver rounds, {args.burn} burners):")
            for name, v in (("started", start), ("work", work), ("settle", settle)):
                print("  " + describe(name, v))
            print("  " + describe("start+work", total))
            budget = 1.25 * max(total)
            minimum = slot_minimum_s(budget, MoveModel(kind="instant").move_s(0.0))
            print(
                f"  worst start+work x 1.25 = {budget:.3f} s; with the guard {DEFAULT_GUARD_S} s, "
                f"the offset {MAX_CLOCK_OFFSET_S} s and settling, the slot needs >= {minimum} s "
                f"(instant dynamics); worst settle seen {max(settle):.3f} s"
            )
    finally:
        for h in hogs:
            h.send_signal(signal.SIGTERM)
            h.wait(5)
    print(f"outputs in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
