"""``emcon-simhost router``: a standalone Zenoh router (a router-mode Python session).

For missions whose companions run on other hosts, or to restart the router under a running
mission. It listens on explicit endpoints only (loopback by default), multicast scouting off::

    emcon-simhost router --listen tcp/0.0.0.0:7447
    emcon-simhost mission --router tcp/127.0.0.1:7447 --no-spawn

Stops on SIGINT/SIGTERM (session closed). ``--zenoh-config FILE`` starts from a JSON5 config
(TLS, user/password, access control); ``--listen`` endpoints are set on top.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on (repeatable) [tcp/127.0.0.1:7447]",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="another router to mesh with (repeatable)",
    )
    p.add_argument("--zenoh-config", metavar="FILE", help="JSON5 Zenoh config to start from")


def run(args: argparse.Namespace) -> int:
    from protocol import zenoh_session

    listen = args.listen or ["tcp/127.0.0.1:7447"]
    try:
        base = zenoh_session.config_from_file(args.zenoh_config) if args.zenoh_config else None
        cfg = zenoh_session.router_config(listen, base=base, connect_endpoints=args.connect)
        session = zenoh_session.open_session(cfg)
    except (ValueError, OSError, FileNotFoundError) as exc:
        print(f"emcon-simhost router: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # zenoh raises its own error type when it cannot listen
        print(f"emcon-simhost router: cannot start on {listen}: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"zenoh router {session.zid()} listening on {', '.join(listen)}", flush=True)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        session.close()
    print("zenoh router stopped", flush=True)
    return 0
