"""Benchmark: a whole mission on real PX4 SITL (SIH): CPU and memory of the fleet, and its figures.

Runs ``emcon-simhost mission --vehicles px4-sitl`` as a child process (any extra mission options
after ``--``) and samples, every ``--period-s``, every process below it from ``/proc``: the PX4
processes, the companions and the simhost itself. Prints, per group, the mean and peak CPU
(percent of one core, summed over the group) and the peak resident memory (summed and the
largest one), then the mission's figures from its report: rounds, final max true error, the
hover wander of the same run and their ratio, the setpoint altitudes above the ground (what PX4
applied in OFFBOARD, and every companion setpoint of ``mission.tlog`` against its vehicle's
HOME_POSITION.z), start-to-ready and the whole wall time, and ``uptime`` before and after.

    .venv/bin/python benchmarks/px4_mission.py [--px4-dir DIR] [--rounds 15]
        [-- --formation circle:6:60 --explore predict --noise-deg 0.5 ...]

Defaults: ``--formation circle:6:60 --start random:0.1:1 --explore predict`` (overridden by the
same options after ``--``). The PX4 folder: ``--px4-dir``, else ``$EMCON_PX4_DIR``, else
``../shared/px4``. Wrap it in ``flock /tmp/emcon-heavy.lock`` on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from proc_tree import GroupSampler

ROOT = Path(__file__).resolve().parents[1]
GROUPS = ("px4", "companion", "simhost")
DEFAULTS = ("--formation", "circle:6:60", "--start", "random:0.1:1", "--explore", "predict")


def _group(exe: str, cmd: list[bytes]) -> str:
    if exe == "px4":
        return "px4"
    # "other": nice (before it execs px4), the router, ...
    return "companion" if b"companion.cli" in cmd else "other"


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _setpoint_altitudes(out: Path, rep: dict) -> list[float]:
    """Every companion setpoint's altitude above its vehicle's home (HOME_POSITION.z - z)."""
    sys.path.insert(0, str(ROOT))
    from protocol.ids import sysid_of
    from simhost.evidence import tlog_companion_setpoints

    home = {sysid_of(int(k)): r.get("home_down_m") for k, r in (rep.get("sitl") or {}).items()}
    alts = []
    for _t, sysid, (_x, _y, z) in tlog_companion_setpoints(out):
        h = home.get(sysid)
        if h is not None:
            alts.append(round(h - z, 3))
    return alts


def _report(out: Path) -> None:
    path = out / "report.json"
    if not path.is_file():
        print("no report.json")
        return
    rep = json.loads(path.read_text())
    s, px = rep.get("summary", {}), rep.get("px4_summary", {})
    print(
        f"rounds {s.get('rounds_completed')} of {len(rep.get('plan', {}).get('schedule', []))}, "
        f"complete {rep.get('complete')}"
    )
    final, wander = px.get("final_max_error_m"), px.get("hover_wander_m")
    ratio = px.get("final_error_over_wander")
    print(
        f"final max TRUE error {final:.3f} m; hover wander (truth, 10 s hold, largest) "
        f"{wander:.3f} m; ratio {ratio:.2f}"
        if final is not None and wander
        else f"final max error {final}, hover wander {wander}"
    )
    print(
        "final max error of each vehicle's mean truth over the hold:",
        px.get("final_mean_max_error_m"),
    )
    recs = rep.get("sitl", {})
    live, desired = rep.get("live_final_xy") or [], rep.get("desired_xy") or []
    errs = [
        ((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5
        for a, b in zip(live, desired, strict=False)
    ]
    print("per-vehicle final error (truth):", ", ".join(f"{e:.3f}" for e in errs) or "-")
    print(
        "per-vehicle hover wander:",
        ", ".join(f"{r.get('hover_wander_m') or float('nan'):.3f}" for r in recs.values()),
    )
    per_round = [r.get("max_error_m") for r in rep.get("rounds", [])]
    print("max true error after each round:", ", ".join(f"{e:.3f}" for e in per_round if e))
    tl = _setpoint_altitudes(out, rep)
    print(
        f"PX4-applied OFFBOARD setpoint altitudes above home: {px.get('setpoint_altitudes_m')} "
        f"(all at the mission altitude: {px.get('setpoints_at_mission_altitude')}); companion "
        f"setpoints in mission.tlog: {len(tl)}, altitudes above home {sorted(set(tl))[:5]}"
        f"{' ...' if len(set(tl)) > 5 else ''}"
    )
    print(
        "true altitudes at the end:",
        ", ".join(f"{a:.2f}" for a in px.get("true_altitudes_m", []) if a is not None),
        "; altitude check:",
        s.get("altitude_ok"),
        s.get("altitude_problem") or "",
    )
    t = {k: rep.get("timings", {}).get(k, float("nan")) for k in ("sitl_start_to_ready_s",
         "rounds_s", "total_s")}  # fmt: skip
    print(
        f"start to all OFFBOARD {t['sitl_start_to_ready_s']:.1f} s, rounds {t['rounds_s']:.1f} "
        f"s, whole mission {t['total_s']:.1f} s"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--px4-dir", default=None)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--period-s", type=float, default=1.0)
    ap.add_argument("--out", default=None, help="mission output folder [a new temporary one]")
    ap.add_argument("mission_args", nargs="*")
    a = ap.parse_args(argv)
    px4_dir = a.px4_dir or os.environ.get("EMCON_PX4_DIR") or str(ROOT.parent / "shared" / "px4")
    sys.path.insert(0, str(ROOT))
    from simhost.ports import free_port

    given = set(a.mission_args)
    defaults = [
        x
        for i in range(0, len(DEFAULTS), 2)
        if DEFAULTS[i] not in given
        for x in DEFAULTS[i : i + 2]
    ]
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="px4-bench-"))
    cmd = [
        sys.executable, "-m", "simhost.cli", "mission", "--vehicles", "px4-sitl",
        "--px4-dir", px4_dir, "--rounds", str(a.rounds),
        "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}", "--run", f"px4b{os.getpid()}",
        "--out", str(out), *defaults, *a.mission_args,
    ]  # fmt: skip
    print("uptime before:", _uptime())
    print("command:", " ".join(cmd[2:]))
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    sampler = GroupSampler(proc.pid, GROUPS, _group)
    while proc.poll() is None:
        time.sleep(a.period_s)
        sampler.sample(time.monotonic(), wait_for="px4")
    stdout = proc.stdout.read() if proc.stdout else ""
    wall = time.monotonic() - t0
    print(f"mission exit code {proc.returncode}, wall {wall:.1f} s, out {out}")
    tail = stdout.strip().splitlines()[-3:] if stdout.strip() else ["(no output)"]
    for line in tail:
        print("mission:", line)
    for line in sampler.lines():
        print(line)
    _report(out)
    print("uptime after:", _uptime())
    left = subprocess.run(["pgrep", "-x", "px4"], capture_output=True, text=True).stdout.split()
    mine = [p for p in left if Path(f"/proc/{p}/cwd").exists() and str(out) in _cwd(p)]
    print(f"PX4 processes of this run left: {mine or 'none'}")
    return proc.returncode


def _cwd(pid: str) -> str:
    try:
        return os.readlink(f"/proc/{pid}/cwd")
    except OSError:
        return ""


if __name__ == "__main__":
    raise SystemExit(main())
