"""``make demo``: one live SITL mission with the defaults, then where the report is.

Runs ``emcon-simhost mission`` (Table 9 start, GA-IADNS schedule, ten real ``emcon-companion``
processes over the embedded Zenoh router and MAVLink TCP) and prints a progress line per round,
the wall time and the output directory. ``python -m simhost.demo --explore probe`` runs the
paper's probe mode; any other ``emcon-simhost mission`` option is passed through.

The default explore mode is ``predict`` (one observation per round, about 15 s on 2 cores);
``probe`` visits every candidate point (about 7000 setpoints and probe replies per round set).
"""

from __future__ import annotations

import argparse
import sys
import time

from protocol.geometry import PAPER_FORMATION
from simhost import mission_cli


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m simhost.demo", description=__doc__)
    mission_cli.add_arguments(parser)
    args = parser.parse_args(argv)
    if args.out == "out/mission":
        args.out = f"out/demo-{args.explore}"
    print(
        f"emcon demo: live mission, start {args.start}, {args.algorithm}, explore {args.explore}, "
        f"{PAPER_FORMATION.n_drones} companion processes; outputs in {args.out}/",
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
