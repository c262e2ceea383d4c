"""A recording relay in front of each companion's SERIAL1: the companion's own link to its
autopilot, with what the companion sends written to the mission's ``mission.tlog`` and counted.

ArduCopter SITL listens on SERIAL1 for one client; the relay listens on a port of its own
(chosen by the OS), accepts the companion and pipes bytes both ways to SERIAL1 unchanged
(MAVLink 2, signed or not). Each frame from the companion is parsed (never altered) so the tlog
has every SET_POSITION_TARGET_LOCAL_NED, heartbeat and command the companion sent, exactly as a
built-in mission's tlog has, and ``counters["setpoints_received"]`` counts its setpoints: the
report's ``setpoints_per_sysid`` and the evidence functions of the reliability rows
(``simhost.evidence``) then work on SITL missions unchanged. Each direction is one thread; a
connection lost on either side closes both (the companion reconnects, as to SITL itself).
"""

from __future__ import annotations

import contextlib
import socket
import threading
from typing import Any

SET_POSITION_TARGET_LOCAL_NED = 84


class CompanionTap:
    """Relay ``127.0.0.1:<port>`` -> ``upstream`` (the vehicle's SERIAL1)."""

    def __init__(self, upstream: tuple[str, int], *, tlog: Any = None, sysid: int) -> None:
        self.upstream = upstream
        self.sysid = sysid
        self._tlog = tlog
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._srv.bind(("127.0.0.1", 0))
        self._srv.listen(2)
        self.port = self._srv.getsockname()[1]
        self.counters: dict[str, int] = {"setpoints_received": 0, "connections": 0}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._socks: list[socket.socket] = []
        self._threads: list[threading.Thread] = []

    def start(self) -> None:
        t = threading.Thread(target=self._accept, name=f"tap-{self.sysid}", daemon=True)
        t.start()
        self._threads.append(t)

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self._srv.accept()
            except OSError:
                return
            try:
                up = socket.create_connection(self.upstream, timeout=2.0)
            except OSError:
                client.close()
                continue
            for s in (client, up):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                s.settimeout(None)
            with self._lock:
                self.counters["connections"] += 1
                self._socks += [client, up]
            for src, dst, record in ((client, up, True), (up, client, False)):
                t = threading.Thread(
                    target=self._pump, args=(src, dst, record), name="tap-pump", daemon=True
                )
                t.start()
                self._threads.append(t)

    def _pump(self, src: socket.socket, dst: socket.socket, record: bool) -> None:
        from protocol.mavlink import FrameParser

        parser = FrameParser() if record else None
        try:
            while not self._stop.is_set():
                data = src.recv(65536)
                if not data:
                    break
                dst.sendall(data)
                if parser is not None:
                    self._record(parser.feed(data))
        except OSError:
            pass
        finally:
            for s in (src, dst):
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                with contextlib.suppress(OSError):
                    s.close()

    def _record(self, items: list[Any]) -> None:
        for msg in items:
            buf = getattr(msg, "get_msgbuf", None)
            if buf is None:
                continue
            if msg.get_msgId() == SET_POSITION_TARGET_LOCAL_NED:
                with self._lock:
                    self.counters["setpoints_received"] += 1
            if self._tlog is not None:
                with contextlib.suppress(Exception):
                    self._tlog.write(bytes(buf()))

    def close(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._srv.close()
        with self._lock:
            socks, self._socks = self._socks, []
        for s in socks:
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                s.close()
        for t in self._threads:
            t.join(timeout=1.0)
