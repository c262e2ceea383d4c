"""``emcon-simhost router``: a standalone Zenoh router (a router-mode Python session).

For missions whose companions run on other hosts, or to restart the router under a running
mission. It listens on explicit endpoints only (loopback by default), multicast scouting off::

    emcon-simhost router --listen tcp/0.0.0.0:7447
    emcon-simhost mission --router tcp/127.0.0.1:7447 --no-spawn

Stops on SIGINT/SIGTERM (session closed). ``--zenoh-config FILE`` starts from a JSON5 config
(TLS, user/password, access control); ``--listen`` endpoints are set on top.

:class:`RouterProcess` runs it as a child process a mission can SIGKILL and restart
(``--restart-router``).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path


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


class RouterProcess:
    """``emcon-simhost router`` as a child process on one endpoint (restartable)."""

    def __init__(self, endpoint: str, log_path: Path) -> None:
        self.endpoint = endpoint
        self.log_path = log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0

    def start(self, timeout_s: float = 20.0) -> None:
        """Start the router and wait until it accepts TCP connections."""
        with self.log_path.open("ab") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "simhost.cli", "router", "--listen", self.endpoint],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )
        self.starts += 1
        host, _, port = self.endpoint.split("/", 1)[1].rpartition(":")
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:  # listening?
            if self.proc.poll() is not None:
                raise RuntimeError(
                    f"router exited with {self.proc.returncode}; see {self.log_path}"
                )
            with contextlib.suppress(OSError), socket.create_connection((host, int(port)), 0.2):
                return
            time.sleep(0.05)
        raise RuntimeError(f"router not listening on {self.endpoint} after {timeout_s} s")

    def kill(self) -> None:
        """SIGKILL (no goodbye to anyone)."""
        p = self.proc
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGKILL)
            p.wait(5.0)

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 5 s."""
        p = self.proc
        if p is not None and p.poll() is None:
            p.terminate()
            try:
                p.wait(5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5.0)
