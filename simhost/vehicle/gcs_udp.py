"""The ground-station UDP endpoint of a fleet (``emcon-simhost mission --gcs-udp HOST:PORT``).

One UDP socket for every vehicle, sending to the ground station's address, as a telemetry radio
or a MAVLink router would: the GCS (MAVProxy ``--master udpin:HOST:PORT``, QGroundControl's UDP
link) sees every vehicle from one peer address, so its answers come back to that address. Each
vehicle's server treats the endpoint as one more client (its own stream rates, routing, answers).
A datagram from the GCS is parsed once, written to the tlog once and handed to the vehicle it
targets (``target_system``), or to every vehicle when it targets none or 0 (HEARTBEAT, a
broadcast request). Only datagrams from the configured address are taken (others are counted
``foreign_datagrams`` and dropped).
"""

from __future__ import annotations

import contextlib
import selectors
import socket
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from protocol.mavlink import BadPacket, FrameParser, SignatureVerifier, TlogWriter
from simhost.vehicle.routing import targets_of

if TYPE_CHECKING:
    from simhost.vehicle.kinematics import SimVehicle
    from simhost.vehicle.loop import IoLoop


class GcsClientHost(Protocol):
    """A vehicle the endpoint is a client of (:class:`~simhost.vehicle.server.VehicleServer` is
    one): it takes a virtual client and the messages that client receives."""

    vehicle: SimVehicle

    def add_virtual_client(self, send: Callable[[bytes], None], label: str) -> int: ...

    def deliver(self, cid: int, msg: Any) -> None: ...


class GcsUdpEndpoint:
    """See the module docstring. ``attach(server)`` makes it a client of that vehicle."""

    def __init__(
        self,
        address: tuple[str, int],
        loop: IoLoop,
        *,
        signing_key: bytes | None = None,
        tlog: TlogWriter | None = None,
        bind_host: str = "127.0.0.1",
    ) -> None:
        self.address = (address[0], int(address[1]))
        self.loop = loop
        self.tlog = tlog
        self._bind_host = bind_host
        self._verifier = SignatureVerifier(signing_key) if signing_key is not None else None
        self._parser = FrameParser(self._verifier)
        self._sock: socket.socket | None = None
        self._servers: dict[int, tuple[GcsClientHost, int]] = {}  # sysid -> (server, cid)
        self.counters: dict[str, int] = {
            "datagrams_in": 0,
            "datagrams_out": 0,
            "foreign_datagrams": 0,
            "bad_packets": 0,
        }

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None if self._sock is None else self._sock.getsockname()

    def open(self) -> None:
        if self._sock is not None:
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        host = "0.0.0.0" if self.address[0] not in ("127.0.0.1", "localhost") else self._bind_host
        sock.bind((host, 0))
        self._sock = sock
        self.loop.call_wait(lambda: self.loop.register(sock, selectors.EVENT_READ, self._on_read))

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            self.loop.call_wait(lambda: self.loop.unregister(sock))
            sock.close()
        self._servers.clear()

    def attach(self, server: GcsClientHost) -> None:
        """Make this endpoint a client of ``server`` (called by the server on the loop)."""
        cid = server.add_virtual_client(self.send, f"udp:{self.address[0]}:{self.address[1]}")
        self._servers[server.vehicle.sysid] = (server, cid)

    def detach(self, server: GcsClientHost) -> None:
        self._servers.pop(server.vehicle.sysid, None)

    def send(self, packet: bytes) -> None:
        if self._sock is None:
            return
        with contextlib.suppress(OSError):
            self._sock.sendto(packet, self.address)
            self.counters["datagrams_out"] += 1

    def _on_read(self, _mask: int) -> None:
        sock = self._sock
        if sock is None:
            return
        while True:
            try:
                data, peer = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if peer[1] != self.address[1] or (
                self.address[0] not in ("0.0.0.0", "localhost") and peer[0] != self.address[0]
            ):
                self.counters["foreign_datagrams"] += 1
                continue
            self.counters["datagrams_in"] += 1
            for item in self._parser.feed(data):
                if isinstance(item, BadPacket):
                    self.counters["bad_packets"] += 1
                    continue
                self._dispatch(item)

    def _dispatch(self, msg: Any) -> None:
        if self.tlog is not None:
            self.tlog.write(msg.get_msgbuf())
        ts, _ = targets_of(msg)
        if ts in (0, -1):
            targets = list(self._servers.values())
        else:
            got = self._servers.get(ts)
            targets = [got] if got is not None else []
        for server, cid in targets:
            server.deliver(cid, msg)


__all__ = ["GcsUdpEndpoint"]
