"""Live missions against the formation size: wall time per round, total CPU and memory.

Used by ``benchmarks/scale.py --live`` (and runnable alone). For each N runs
``emcon-simhost mission --formation circle:N:R --start random:0.1:<seed>`` (R = max(100, 4N) m)
as a child process on free ports with N real companion processes, and samples ``/proc`` every
``--sample-s`` s: the resident set (RSS) and proportional set (PSS: shared pages divided among
the processes sharing them) of the mission process and of every companion. After the mission:
its report's timings (plan, set-up, vehicle preparation, companions ready, rounds), the mean and
largest round wall time, the CPU time of the mission and all its children
(``getrusage(RUSAGE_CHILDREN)``), and whether live equals plan.

    .venv/bin/python benchmarks/live_scale.py [--sizes 10 20 50] [--rounds 30] [--seed 2]

Figures depend on the machine's load (printed before and after); compare at a low load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from simhost.ports import free_base_port, free_port  # noqa: E402


def _kb(text: str, key: str) -> int:
    for line in text.splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    return 0


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(x) for x in (task / "children").read_text().split()]
            except OSError:
                continue
            out += kids
            todo += kids
    return out


@dataclass
class Sampler:
    """Largest RSS / PSS (kB) seen per process, sampled from ``/proc`` on a thread."""

    root_pid: int
    period_s: float = 0.5
    rss_kb: dict[int, int] = field(default_factory=dict)
    pss_kb: dict[int, int] = field(default_factory=dict)
    kind: dict[int, str] = field(default_factory=dict)
    total_pss_kb: int = 0  # largest sum over every process at one sample

    def __post_init__(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            total = 0
            for pid in [self.root_pid, *_descendants(self.root_pid)]:
                try:
                    roll = Path(f"/proc/{pid}/smaps_rollup").read_text()
                    cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
                except OSError:
                    continue
                rss, pss = _kb(roll, "Rss"), _kb(roll, "Pss")
                total += pss
                self.rss_kb[pid] = max(self.rss_kb.get(pid, 0), rss)
                self.pss_kb[pid] = max(self.pss_kb.get(pid, 0), pss)
                self.kind[pid] = "companion" if b"companion.cli" in cmd else "simhost"
            self.total_pss_kb = max(self.total_pss_kb, total)

    def of(self, kind: str) -> tuple[list[int], list[int]]:
        pids = [p for p, k in self.kind.items() if k == kind]
        return [self.rss_kb[p] for p in pids], [self.pss_kb[p] for p in pids]


def run_live(n: int, rounds: int, seed: int, out: Path, sample_s: float) -> dict[str, Any]:
    """One live mission of ``circle:n:max(100, 4n)``; its figures."""
    spec = f"circle:{n}:{max(100, 4 * n)}"
    cmd = [
        sys.executable,
        "-m",
        "simhost.cli",
        "mission",
        "--quiet",
        "--formation",
        spec,
        "--start",
        f"random:0.1:{seed}",
        "--rounds",
        str(rounds),
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--run",
        f"scale-{n}",
        "--base-port",
        str(free_base_port(n)),
        "--zenoh-listen",
        f"tcp/127.0.0.1:{free_port()}",
    ]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    sampler = Sampler(proc.pid, sample_s)
    sampler.start()
    stdout, stderr = proc.communicate(timeout=900)
    sampler.stop()
    wall_s = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    rep_path = out / "report.json"
    if proc.returncode != 0 or not rep_path.exists():
        raise RuntimeError(f"{spec}: mission exit {proc.returncode}\n{stdout!r}\n{stderr!r}")
    rep = json.loads(rep_path.read_text())
    rss_c, pss_c = sampler.of("companion")
    rss_s, _ = sampler.of("simhost")
    walls = [r["wall_s"] for r in rep["rounds"]]
    t = rep["timings"]
    return {
        "spec": spec,
        "n": n,
        "rounds": len(walls),
        "wall_s": wall_s,
        "plan_s": t.get("plan_s", 0.0),
        "setup_s": t.get("setup_s", 0.0),
        "prepare_s": t.get("prepare_vehicles_s", 0.0),
        "ready_s": t.get("wait_companions_s", 0.0),
        "rounds_s": t.get("rounds_s", 0.0),
        "round_mean_s": statistics.fmean(walls),
        "round_max_s": max(walls),
        "cpu_s": cpu_s,
        "companions_sampled": len(rss_c),
        "companion_rss_mb_median": statistics.median(rss_c) / 1024 if rss_c else 0.0,
        "companion_rss_mb_max": max(rss_c) / 1024 if rss_c else 0.0,
        "companion_pss_mb_median": statistics.median(pss_c) / 1024 if pss_c else 0.0,
        "simhost_rss_mb": max(rss_s) / 1024 if rss_s else 0.0,
        "total_pss_mb": sampler.total_pss_kb / 1024,
        "final_max_error_m": rep["summary"]["final_max_error_m"],
        "max_live_vs_planned_m": rep["summary"]["max_live_vs_planned_m"],
        "late_reports": rep["summary"]["late_reports"],
    }


HEADER = (
    f"{'formation':16s} {'rounds':>6s} {'wall s':>7s} {'prep s':>6s} {'ready s':>7s} "
    f"{'round s':>7s} {'max s':>6s} {'CPU s':>6s} {'comp RSS MB':>11s} {'comp PSS MB':>11s} "
    f"{'simhost MB':>10s} {'total PSS MB':>12s} {'final err m':>11s} {'live-plan m':>11s}"
)


def row(r: dict[str, Any]) -> str:
    return (
        f"{r['spec']:16s} {r['rounds']:6d} {r['wall_s']:7.1f} {r['prepare_s']:6.1f} "
        f"{r['ready_s']:7.1f} {r['round_mean_s']:7.3f} {r['round_max_s']:6.2f} {r['cpu_s']:6.1f} "
        f"{r['companion_rss_mb_median']:5.1f}/{r['companion_rss_mb_max']:5.1f} "
        f"{r['companion_pss_mb_median']:11.1f} {r['simhost_rss_mb']:10.1f} "
        f"{r['total_pss_mb']:12.0f} {r['final_max_error_m']:11.2e} "
        f"{r['max_live_vs_planned_m']:11.1e}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[10, 20, 50])
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--sample-s", type=float, default=0.5)
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args(argv)
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("comp RSS MB: median/largest per companion process; round s: mean round wall time")
    print(HEADER, flush=True)
    rows = []
    for n in args.sizes:
        with tempfile.TemporaryDirectory(prefix=f"scale-{n}-") as tmp:
            r = run_live(n, args.rounds, args.seed, Path(tmp), args.sample_s)
        rows.append(r)
        print(row(r), flush=True)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
