"""``python -m simhost.faults attack ...``: the third process of ``--attack-mavlink``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from simhost.faults.attack import KINDS, run_attack


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m simhost.faults", description="fault injection helper processes"
    )
    sub = p.add_subparsers(dest="command", required=True)
    a = sub.add_parser("attack", help="send malformed or forged MAVLink to one vehicle")
    a.add_argument("--url", required=True, help="tcp:HOST:PORT of the vehicle")
    a.add_argument("--kind", choices=KINDS, required=True)
    a.add_argument("--sysid", type=int, required=True)
    a.add_argument("--tlog", help="mission.tlog to take genuine signed packets from (replays)")
    a.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    result = run_attack(
        args.url, args.kind, args.sysid, Path(args.tlog) if args.tlog else None, args.seed
    )
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
