"""Benchmark: CPU and memory of a fleet of real ArduCopter SITL during a whole mission.

Runs ``emcon-simhost mission --vehicles sitl`` as a child process (any extra mission options
after ``--``) and samples, every ``--period-s``, every process below it from ``/proc``: the
ArduCopter SITL processes, the companions and the simhost itself. Prints, per group, the mean
and peak CPU (percent of one core, summed over the group) and the peak resident memory (summed
and per process), the mission's own summary line, and the load average before and after.

    .venv/bin/python benchmarks/sitl_mission.py [--binary PATH] [--speedup 1] [--rounds 15]
        [-- --formation circle:10:100 ...]

The binary: ``--binary``, else ``$EMCON_SITL_BINARY``, else ``../shared/sitl/arducopter``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from proc_tree import GroupSampler

ROOT = Path(__file__).resolve().parents[1]


def _group(exe: str, cmd: list[bytes]) -> str:
    if "arducopter" in exe:
        return "arducopter"
    return "companion" if b"companion.cli" in cmd else "other"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binary", default=None)
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--period-s", type=float, default=1.0)
    ap.add_argument("mission_args", nargs="*")
    a = ap.parse_args(argv)
    binary = (
        a.binary
        or os.environ.get("EMCON_SITL_BINARY")
        or str(ROOT.parent / "shared" / "sitl" / "arducopter")
    )
    sys.path.insert(0, str(ROOT))
    from simhost.ports import free_base_port, free_port

    out = Path(tempfile.mkdtemp(prefix="sitl-bench-"))
    cmd = [
        sys.executable, "-m", "simhost.cli", "mission", "--vehicles", "sitl",
        "--sitl-binary", binary, "--sitl-speedup", f"{a.speedup:g}", "--rounds", str(a.rounds),
        "--base-port", str(free_base_port(16)), "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}",
        "--out", str(out), "--quiet", *a.mission_args,
    ]  # fmt: skip
    print("load average before:", " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print("command:", " ".join(cmd[2:]))
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    sampler = GroupSampler(proc.pid, ("arducopter", "companion", "simhost"), _group)
    while proc.poll() is None:
        time.sleep(a.period_s)
        sampler.sample(time.monotonic())
    stdout = proc.stdout.read() if proc.stdout else ""
    wall = time.monotonic() - t0
    print(f"mission exit code {proc.returncode}, wall {wall:.1f} s, out {out}")
    print("mission:", stdout.strip().splitlines()[-1] if stdout.strip() else "(no output)")
    for line in sampler.lines():
        print(line)
    print("load average after:", " ".join(f"{x:.2f}" for x in os.getloadavg()))
    return proc.returncode


if __name__ == "__main__":
    raise SystemExit(main())
