"""A TCP relay that delays every byte by a fixed time, in order: one-way delay without netem.

``python -m tests.support.delay_relay --delay-ms 20 LISTEN_HOST:PORT=TARGET_HOST:PORT ...``
listens on every LISTEN address; each accepted connection is joined to a new connection to its
TARGET, and every chunk read from either side is written to the other side ``delay_ms`` after it
was read (a queue per direction: order is preserved and the delay does not add up, so throughput
is unchanged). A half-close (EOF) is passed on after the data before it. It prints ``ready`` on
stdout once every listener is bound, and stops on SIGTERM / SIGINT, printing its counters
(connections, bytes each way) as one JSON line on stderr.

Used by the namespaced multi-host test (``tests/simulation/test_multihost_netns.py``): the
simhost's Zenoh router and vehicle ports are reached by the companions only through it, so every
Zenoh and MAVLink byte between a companion and the simhost is 20 ms late in each direction
(40 ms round trip).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import signal
import sys
from collections import Counter
from dataclasses import dataclass

CHUNK = 65536
COUNTS: Counter[str] = Counter()


@dataclass(frozen=True)
class Route:
    listen_host: str
    listen_port: int
    target_host: str
    target_port: int

    @staticmethod
    def parse(text: str) -> Route:
        try:
            listen, target = text.split("=")
            lh, lp = listen.rsplit(":", 1)
            th, tp = target.rsplit(":", 1)
            return Route(lh, int(lp), th, int(tp))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected LISTEN_HOST:PORT=TARGET_HOST:PORT, got {text!r}"
            ) from None


async def _pipe(
    reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay_s: float, name: str
) -> None:
    """Copy ``reader`` to ``writer``, each chunk ``delay_s`` after it was read."""
    loop = asyncio.get_running_loop()
    queue: asyncio.Queue[tuple[float, bytes | None]] = asyncio.Queue()

    async def read() -> None:
        try:
            while True:
                data = await reader.read(CHUNK)
                queue.put_nowait((loop.time() + delay_s, data or None))
                if not data:
                    return
        except (ConnectionError, OSError):
            queue.put_nowait((loop.time(), None))

    async def write() -> None:
        try:
            while True:
                due, data = await queue.get()
                wait = due - loop.time()
                if wait > 0:
                    await asyncio.sleep(wait)
                if data is None:
                    if writer.can_write_eof():
                        writer.write_eof()
                    return
                writer.write(data)
                COUNTS[f"bytes_{name}"] += len(data)
                await writer.drain()
        except (ConnectionError, OSError):
            return

    await asyncio.gather(read(), write())


async def _serve_one(
    route: Route, delay_s: float, c_reader: asyncio.StreamReader, c_writer: asyncio.StreamWriter
) -> None:
    COUNTS["connections"] += 1
    try:
        t_reader, t_writer = await asyncio.open_connection(route.target_host, route.target_port)
    except OSError:
        COUNTS["target_refused"] += 1
        c_writer.close()
        return
    for w in (c_writer, t_writer):
        sock = w.get_extra_info("socket")
        if sock is not None:
            import socket

            with contextlib.suppress(OSError):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    try:
        await asyncio.gather(
            _pipe(c_reader, t_writer, delay_s, "to_target"),
            _pipe(t_reader, c_writer, delay_s, "to_client"),
        )
    finally:
        for w in (c_writer, t_writer):
            with contextlib.suppress(Exception):
                w.close()


async def run(routes: list[Route], delay_s: float) -> None:
    servers = []
    for r in routes:
        servers.append(
            await asyncio.start_server(
                lambda rd, wr, r=r: _serve_one(r, delay_s, rd, wr),
                r.listen_host,
                r.listen_port,
                reuse_address=True,
            )
        )
    print("ready", flush=True)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    await stop.wait()
    for s in servers:
        s.close()
    print(json.dumps(dict(COUNTS)), file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="delay_relay", description=__doc__.splitlines()[0])
    p.add_argument("--delay-ms", type=float, default=20.0, help="one-way delay per direction")
    p.add_argument("routes", nargs="+", type=Route.parse, metavar="LISTEN=TARGET")
    a = p.parse_args(argv)
    asyncio.run(run(a.routes, a.delay_ms / 1e3))
    return 0


if __name__ == "__main__":
    sys.exit(main())
