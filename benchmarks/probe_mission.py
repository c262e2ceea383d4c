"""Probe-mode mission timing: wall time, probe rates and where the CPU goes.

Runs ``python -m simhost.demo --explore probe`` (Table 9 start, GA-IADNS schedule, ten real
companion processes over the embedded Zenoh router and MAVLink TCP) as a child process and samples
``/proc`` every ``--sample-s``: CPU time of the simhost process per thread name (Zenoh's Rust
threads are named, Python threads show as ``python``), and of each companion. Prints the wall
time, the rounds' time, probe replies per second, and CPU per probe, split by process kind.

    .venv/bin/python benchmarks/probe_mission.py [--rounds N] [--out DIR] [-- extra mission args]

Figures depend on the machine and its load; run it on an otherwise idle machine to compare.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TICK_S = os.sysconf("SC_CLK_TCK")


def _cpu_s(stat_path: Path) -> float | None:
    """utime + stime (s) of a /proc/.../stat file, None once it is gone."""
    try:
        text = stat_path.read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / TICK_S


def _comm(path: Path) -> str:
    try:
        return path.read_text().strip()
    except OSError:
        return "?"


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            out += [int(x) for x in (task / "children").read_text().split()]
    return out


def _thread_kind(name: str) -> str:
    # zenoh/tokio name their threads (rx-0, tx-0, net-0, acc-0, app-0, ...); Python's are "python"
    return "python threads" if name.startswith("python") else f"rust {name.rstrip('0123456789-')}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=None, help="mission rounds (default 30)")
    ap.add_argument("--out", default="out/bench-probe")
    ap.add_argument("--sample-s", type=float, default=0.25)
    ap.add_argument("extra", nargs="*", help="further mission arguments (after --)")
    a = ap.parse_args()

    cmd = [sys.executable, "-m", "simhost.demo", "--explore", "probe", "--out", a.out, "--quiet"]
    if a.rounds is not None:
        cmd += ["--rounds", str(a.rounds)]
    cmd += a.extra
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    threads: dict[int, tuple[str, float]] = {}  # simhost tid -> (kind, last cpu)
    companions: dict[int, float] = {}  # pid -> last cpu
    comp_threads: dict[tuple[int, int], tuple[str, float]] = {}  # (pid, tid) -> (kind, cpu)
    while proc.poll() is None:
        for task in Path(f"/proc/{proc.pid}/task").glob("*"):
            cpu = _cpu_s(task / "stat")
            if cpu is not None:
                tid = int(task.name)
                kind = threads[tid][0] if tid in threads else _thread_kind(_comm(task / "comm"))
                threads[tid] = (kind, cpu)
        for pid in _children(proc.pid):
            cpu = _cpu_s(Path(f"/proc/{pid}/stat"))
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
            except OSError:
                continue
            if cpu is None or "companion" not in cmdline:
                continue
            companions[pid] = cpu
            for task in Path(f"/proc/{pid}/task").glob("*"):
                tcpu = _cpu_s(task / "stat")
                if tcpu is not None:
                    key = (pid, int(task.name))
                    kind = comp_threads[key][0] if key in comp_threads else None
                    kind = kind or _thread_kind(_comm(task / "comm"))
                    comp_threads[key] = (kind, tcpu)
        time.sleep(a.sample_s)
    wall_s = time.monotonic() - t0
    output = proc.stdout.read().decode(errors="replace") if proc.stdout else ""
    if proc.returncode not in (0, 3):
        print(output)
        print(f"mission failed with exit code {proc.returncode}")
        return 1
    rep = json.loads((ROOT / a.out / "report.json").read_text())
    timings = rep["timings"]
    sensor = rep["counters"]["sensor"]
    probes = int(sensor.get("probe_replies", 0))
    setpoints = sum(int(v) for v in rep["counters"]["setpoints_per_sysid"].values())
    rounds_s = float(timings["rounds_s"])
    by_kind: dict[str, float] = defaultdict(float)
    for kind, cpu in threads.values():
        by_kind[kind] += cpu
    sim_cpu = sum(by_kind.values())
    comp_cpu = sum(companions.values())
    live = rep.get("summary", {})
    print(
        f"probe mission: {len(rep['rounds'])} rounds, wall {wall_s:.1f} s "
        f"(rounds {rounds_s:.1f} s, companions up {timings.get('wait_companions_s', 0):.1f} s, "
        f"plan {timings.get('plan_s', 0):.1f} s, report {timings.get('report_s', 0):.1f} s)"
    )
    receiver_probes = sum(len(r["receivers"]) for r in rep["rounds"])
    print(
        f"  {probes} probe replies, {setpoints} setpoints: {probes / rounds_s:.0f} probes/s; "
        f"per receiver {1e3 * rounds_s * receiver_probes / max(1, probes) / len(rep['rounds']):.2f}"
        " ms per probe (round trip, receivers probing concurrently)"
    )
    per_round = [r.get("wall_s") for r in rep["rounds"] if r.get("wall_s") is not None]
    if per_round:
        print(
            f"  round wall time: min {min(per_round):.2f} s, median "
            f"{sorted(per_round)[len(per_round) // 2]:.2f} s, max {max(per_round):.2f} s"
        )
    print(
        f"  CPU (whole mission): simhost {sim_cpu:.1f} s, companions {comp_cpu:.1f} s "
        f"({comp_cpu / max(1, len(companions)):.1f} s each); per probe "
        f"{1e3 * (sim_cpu + comp_cpu) / max(1, probes):.2f} ms"
    )
    for kind, cpu in sorted(by_kind.items(), key=lambda kv: -kv[1]):
        if cpu >= 0.05:
            print(f"    simhost {kind:<22} {cpu:6.1f} s")
    comp_kind: dict[str, float] = defaultdict(float)
    for kind, cpu in comp_threads.values():
        comp_kind[kind] += cpu
    for kind, cpu in sorted(comp_kind.items(), key=lambda kv: -kv[1]):
        if cpu >= 0.05:
            print(f"    companions {kind:<19} {cpu:6.1f} s")
    print(
        f"  final max error {live.get('final_max_error_m', float('nan')):.3g} m, "
        f"max live vs planned {live.get('max_live_vs_planned_m', float('nan')):.3g} m"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
