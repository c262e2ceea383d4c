"""``make demo``: one live SITL mission with the defaults, then where the report is.

Runs ``emcon-simhost mission`` (Table 9 start, GA-IADNS schedule, ten real ``emcon-companion``
processes over the embedded Zenoh router and MAVLink TCP) and prints a progress line per round,
the wall time and the output directory. ``python -m simhost.demo --explore probe`` runs the
paper's probe mode; any other ``emcon-simhost mission`` option is passed through
(``--formation circle:20:150`` flies twenty drones: one companion process per drone).

The default explore mode is ``predict`` (one observation per round, about 15 s on 2 cores);
``probe`` visits every candidate point (about 7000 setpoints and probe replies per round set).
"""

from __future__ import annotations

import argparse
import sys
import time

from protocol.formation_cli import formation_from_args
from protocol.formation_spec import formation_spec
from simhost import mission_cli
from simhost.planner.starts import default_start_spec


def _short(spec: str, limit: int = 60) -> str:
    return spec if len(spec) <= limit else spec[: limit - 3] + "..."


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m simhost.demo", description=__doc__)
    mission_cli.add_arguments(parser)
    args = parser.parse_args(argv)
    if args.out == "out/mission":
        args.out = f"out/demo-{args.explore}"
    try:
        formation = formation_from_args(args)
    except ValueError as exc:
        print(f"python -m simhost.demo: {exc}", file=sys.stderr)
        return 2
    start = args.start if args.start is not None else default_start_spec(formation)
    companions = (
        "no companion processes (--no-spawn)"
        if args.no_spawn
        else (f"{formation.n_drones} companion processes")
    )
    print(
        f"emcon demo: live mission, formation {_short(formation_spec(formation))}, start {start}, "
        f"{args.algorithm}, explore {args.explore}, {companions}; outputs in {args.out}/",
        flush=True,
    )
    t0 = time.monotonic()
    rc = mission_cli.run(args)
    wall_s = time.monotonic() - t0
    print(f"wall time: {wall_s:.1f} s")
    if rc in (0, 3):
        print(f"report: {args.out}/report.md (also report.json, trajectories.png, fitness.png,")
        print(f"        mission.tlog, events.jsonl, companion-K.log in {args.out}/)")
    return rc


if __name__ == "__main__":
    sys.exit(main())
