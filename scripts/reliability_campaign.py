"""Run the reliability campaign and write its table into ``docs/reliability.md``.

Every case is a live ``emcon-simhost mission`` (ten companion processes, real Zenoh and MAVLink
on loopback) with seeded fault options; see :mod:`simhost.faults` and :mod:`simhost.reliability`.

    .venv/bin/python scripts/reliability_campaign.py            # full campaign (seeds 3, 1, 6)
    .venv/bin/python scripts/reliability_campaign.py --quick    # the fast half (as in CI)
    .venv/bin/python scripts/reliability_campaign.py --quick --no-write --out /tmp/rc
    .venv/bin/python scripts/reliability_campaign.py --silent   # the timing faults (silent)
    .venv/bin/python scripts/reliability_campaign.py --px4 ../shared/px4   # PX4 SITL, one mission

The table goes between ``<!-- campaign:begin -->`` and ``<!-- campaign:end -->`` in the document
(``--doc``; with ``--silent``, between ``<!-- silent-campaign:begin -->`` and its end marker;
``--sitl`` and ``--px4`` likewise ``sitl-campaign`` and ``px4-campaign``);
every row, with every check, is also written to ``OUT/campaign.json`` (``silent-campaign.json``).
Exit code 0 when every row passed, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

from simhost.reliability import (
    full_cases,
    markdown_table,
    px4_combined_case,
    quick_cases,
    run_case,
    silent_cases,
    sitl_cases,
)

BEGIN, END = "<!-- campaign:begin -->", "<!-- campaign:end -->"
SILENT_BEGIN, SILENT_END = "<!-- silent-campaign:begin -->", "<!-- silent-campaign:end -->"
SITL_BEGIN, SITL_END = "<!-- sitl-campaign:begin -->", "<!-- sitl-campaign:end -->"
PX4_BEGIN, PX4_END = "<!-- px4-campaign:begin -->", "<!-- px4-campaign:end -->"


def write_table(doc: Path, text: str, begin: str = BEGIN, end: str = END) -> None:
    body = doc.read_text() if doc.exists() else f"# Reliability\n\n{begin}\n{end}\n"
    if begin not in body or end not in body:
        body += f"\n{begin}\n{end}\n"
    head, rest = body.split(begin, 1)
    _, tail = rest.split(end, 1)
    doc.write_text(f"{head}{begin}\n{text}\n{end}{tail}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="only the fast half (one seed, short)")
    p.add_argument(
        "--silent", action="store_true", help="only the silent missions' timing faults (seed 3)"
    )
    p.add_argument(
        "--sitl",
        metavar="BINARY",
        help="only the faults on real ArduCopter SITL, flown by BINARY (docs/sitl.md)",
    )
    p.add_argument(
        "--px4",
        metavar="DIR",
        help="only the faults on real PX4 SITL (SIH) from the build in DIR, one mission",
    )
    p.add_argument("--seeds", default="3,1,6", help="seeds of the full campaign [3,1,6]")
    p.add_argument("--out", default="out/reliability", help="mission outputs [out/reliability]")
    p.add_argument("--doc", default="docs/reliability.md", help="document to write the table in")
    p.add_argument("--no-write", action="store_true", help="print the table only")
    args = p.parse_args(argv)
    seeds = tuple(int(s) for s in args.seeds.split(","))
    if args.silent:
        seeds = (3,)  # the silent cases' drones and slots fit seed 3's schedule
        cases = silent_cases(seeds[0])
    elif args.sitl:
        seeds = (3,)
        cases = sitl_cases(args.sitl, seeds[0])
    elif args.px4:
        seeds = (3,)
        cases = [px4_combined_case(args.px4, seeds[0])]
    else:
        cases = quick_cases(seeds[0]) if args.quick else full_cases(seeds)
    out = Path(args.out)
    rows = []
    t0 = time.monotonic()
    for case in cases:
        t = time.monotonic()
        run = run_case(case, out / case.name)
        rows.extend(run.rows)
        verdict = "pass" if all(r["passed"] for r in run.rows) else "FAIL"
        print(f"{case.name:28s} {verdict}  {time.monotonic() - t:6.1f} s", flush=True)
        for r in run.rows:
            if not r["passed"]:
                failed = [k for k, ok in r["checks"].items() if not ok]
                print(f"    {r['row']}: failed {failed}", flush=True)
    wall = time.monotonic() - t0
    table = markdown_table(rows, "half moves") if args.silent else markdown_table(rows)
    cmd = "scripts/reliability_campaign.py" + (
        " --quick"
        if args.quick
        else " --silent"
        if args.silent
        else " --sitl BINARY"
        if args.sitl
        else " --px4 DIR"
        if args.px4
        else ""
    )
    stamp = (
        f"Made by `.venv/bin/python {cmd}` ({len(cases)} missions, {wall:.0f} s wall, "
        f"seeds {','.join(map(str, seeds[:1] if args.quick or args.silent else seeds))}, "
        f"{platform.machine()}, Python {platform.python_version()})."
    )
    text = f"{stamp}\n\n{table}"
    print(text)
    name = (
        "silent-campaign.json"
        if args.silent
        else "sitl-campaign.json"
        if args.sitl
        else "px4-campaign.json"
        if args.px4
        else "campaign.json"
    )
    (out / name).write_text(json.dumps(rows, indent=1, default=str))
    if not args.no_write:
        if args.silent:
            write_table(Path(args.doc), text, SILENT_BEGIN, SILENT_END)
        elif args.sitl:
            write_table(Path(args.doc), text, SITL_BEGIN, SITL_END)
        elif args.px4:
            write_table(Path(args.doc), text, PX4_BEGIN, PX4_END)
        else:
            write_table(Path(args.doc), text)
    return 0 if all(r["passed"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
