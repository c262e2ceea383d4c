"""``emcon-simhost``: the SITL host's command line.

Each subcommand lives in its own module, which exposes ``add_arguments(parser)`` and
``run(args) -> int``; this file only dispatches, so modules are imported only when used.
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "plan": ("simhost.planner.cli", "plan a schedule with GA-IADNS, GA or round-robin"),
    "reproduce": ("simhost.experiments.reproduce", "regenerate the paper's section 6 experiments"),
    "mission": ("simhost.mission_cli", "run a live SITL mission with companions"),
    "router": ("simhost.router", "run a standalone Zenoh router on loopback"),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="emcon-simhost", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    modules = {}
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # subcommand not built yet
            raise
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        modules[name] = module
    args = parser.parse_args(argv)
    return int(modules[args.command].run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
