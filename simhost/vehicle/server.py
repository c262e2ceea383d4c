"""A MAVLink 2 TCP server for one simulated vehicle (:class:`VehicleServer`).

Several clients at once (a companion, ground stations, MAVSDK, the fleet's GCS UDP endpoint):
each client has its own stream rates (:mod:`~simhost.vehicle.streams`: a GCS's
REQUEST_DATA_STREAM changes only its own link, as ArduPilot's per-channel rates), messages are
routed between the clients as ArduPilot routes them (:mod:`~simhost.vehicle.routing`),
COMMAND_ACKs go to the sender. Commands and streams follow the vehicle's personality
(:mod:`simhost.vehicle.personality`); the ground-station services (parameters, missions,
TIMESYNC, PING, global targets, STATUSTEXT) are :mod:`~simhost.vehicle.gcs_services`; packets
are built by :class:`~simhost.vehicle.messages.VehicleMessages`. No pymavlink here.
"""

from __future__ import annotations

import contextlib
import itertools
import selectors
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from protocol import mavlink as mav
from protocol.ids import AUTOPILOT_COMPID
from protocol.mavlink import BadPacket, FrameParser, MavEncoder, SignatureVerifier, TlogWriter
from simhost.vehicle.commands import run_command
from simhost.vehicle.gcs_services import GcsServices, uses_velocity
from simhost.vehicle.gcs_udp import GcsUdpEndpoint
from simhost.vehicle.kinematics import SimVehicle
from simhost.vehicle.loop import IoLoop
from simhost.vehicle.messages import VehicleMessages
from simhost.vehicle.routing import Routes
from simhost.vehicle.streams import StreamSchedule

DEFAULT_GCS_UDP = ("127.0.0.1", 14550)


@dataclass
class _Client:
    sock: socket.socket | None
    addr: Any
    parser: FrameParser | None
    schedule: StreamSchedule
    out: bytearray = field(default_factory=bytearray)
    writing: bool = False
    send: Callable[[bytes], None] | None = None  # a virtual client (the GCS UDP endpoint)


_MAX_CLIENT_BACKLOG = 4 << 20
_ids = itertools.count(1)
StreamListener = Callable[[int, int], None]


class VehicleServer:
    """MAVLink 2 TCP server for one :class:`SimVehicle` (see module doc).

    It speaks the vehicle's personality (``vehicle.personality``: its streams, default rates,
    stream groups and command parameters), so a server and its vehicle never disagree.
    ``stream_rates_hz``: override some default rates (Hz; 0 = only on request).
    ``loop``: share an :class:`IoLoop` (a Fleet does); without one the server runs its own.
    ``gcs_udp``: also serve a ground station at this UDP address (its own endpoint);
    ``gcs_endpoint``: a shared :class:`GcsUdpEndpoint` (a Fleet's) instead.
    ``tlog``: record every packet both ways (a shared :class:`TlogWriter`).
    """

    def __init__(
        self,
        vehicle: SimVehicle,
        port: int,
        *,
        signing_key: bytes | None = None,
        tlog: TlogWriter | None = None,
        gcs_udp: tuple[str, int] | None = None,
        host: str = "127.0.0.1",
        loop: IoLoop | None = None,
        stream_rates_hz: dict[int, float] | None = None,
        gcs_endpoint: GcsUdpEndpoint | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.host = host
        self.port = port
        self.signing_key = signing_key
        self.tlog = tlog
        self.gcs_udp = gcs_udp
        self.personality = vehicle.personality
        encoder = MavEncoder(vehicle.sysid, AUTOPILOT_COMPID, signing_key=signing_key)
        self._messages = VehicleMessages(encoder)
        self._verifier = SignatureVerifier(signing_key) if signing_key is not None else None
        self._own_loop = loop is None
        self._loop = loop if loop is not None else IoLoop(f"vehicle-{vehicle.sysid}-io")
        self._listener: socket.socket | None = None
        self._endpoint = gcs_endpoint
        self._own_endpoint = False
        self._clients: dict[int, _Client] = {}
        rates = dict(self.personality.stream_rates_hz)
        if stream_rates_hz:
            rates.update(stream_rates_hz)
        self._default_rates = dict(rates)
        self._routes = Routes(vehicle.sysid, AUTOPILOT_COMPID)
        self.services = GcsServices(vehicle, encoder, self._reply, self._broadcast)
        self._started = False
        self.clients_served = 0
        # fault injection: a received message for which this returns False is dropped unseen
        # (not logged, not handled; counted ``dropped_by_filter``)
        self.inbound_filter: Callable[[Any], bool] | None = None
        #: ``fn(cid, msg_id)`` for every streamed message sent to a client (on the loop thread)
        self.stream_listeners: list[StreamListener] = []

    @property
    def counters(self) -> dict[str, int]:
        return self.vehicle.counters

    @property
    def client_count(self) -> int:
        return sum(1 for c in self._clients.values() if c.sock is not None)

    @property
    def loop(self) -> IoLoop:
        return self._loop

    def start(self) -> None:
        if self._started:
            return
        lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        lst.bind((self.host, self.port))
        lst.listen(16)
        lst.setblocking(False)
        self._listener = lst
        if self.port == 0:
            self.port = lst.getsockname()[1]
        self._started = True
        if self._own_loop:
            self._loop.start()
        if self._endpoint is None and self.gcs_udp is not None:
            self._endpoint = GcsUdpEndpoint(
                self.gcs_udp, self._loop, signing_key=self.signing_key, tlog=self.tlog
            )
            self._own_endpoint = True
            self._endpoint.open()
        self._loop.call_wait(self._attach)

    def _attach(self) -> None:
        assert self._listener is not None
        self._loop.register(self._listener, selectors.EVENT_READ, self._on_accept)
        self._loop.add_ticker(self._on_tick)
        if self._endpoint is not None:
            self._endpoint.attach(self)

    def close(self) -> None:
        if not self._started:
            return
        self._started = False
        self._loop.call_wait(self._detach)
        if self._own_endpoint and self._endpoint is not None:
            self._endpoint.close()
        if self._own_loop:
            self._loop.close()

    def _detach(self) -> None:
        self._loop.remove_ticker(self._on_tick)
        if self._endpoint is not None:
            self._endpoint.detach(self)
        if self._listener is not None:
            self._loop.unregister(self._listener)
            self._listener.close()
            self._listener = None
        for cid in list(self._clients):
            self._drop(cid)

    def __enter__(self) -> VehicleServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def disconnect_clients(self) -> int:
        """Close every client connection (a link cut); the server keeps listening."""

        def run() -> int:
            tcp = [cid for cid, c in self._clients.items() if c.sock is not None]
            for cid in tcp:
                self._drop(cid)
            return len(tcp)

        return int(self._loop.call_wait(run) or 0)

    def add_virtual_client(self, send: Callable[[bytes], None], label: str) -> int:
        """A client that is no TCP connection (the GCS UDP endpoint); its id (loop thread)."""
        cid = next(_ids)
        self._clients[cid] = _Client(None, label, None, StreamSchedule(self._default_rates))
        self._clients[cid].send = send
        return cid

    def deliver(self, cid: int, msg: Any) -> None:
        """A message a virtual client received (already in the tlog), on the loop thread."""
        if cid not in self._clients:
            return
        if self.inbound_filter is not None and not self.inbound_filter(msg):
            self.vehicle.count("dropped_by_filter")
            return
        self._route(cid, msg)

    def client_identities(self) -> dict[int, list[tuple[int, int]]]:
        """Every client's id and the (sysid, compid) pairs seen on it."""
        return (
            self._loop.call_wait(
                lambda: {cid: self._routes.identities(cid) for cid in self._clients}
            )
            or {}
        )

    def identities_of(self, cid: int) -> list[tuple[int, int]]:
        """The (sysid, compid) pairs seen on client ``cid`` (loop thread: stream listeners)."""
        return self._routes.identities(cid)

    def stream_rates(self, cid: int) -> dict[int, float]:
        """One client's current stream rates (Hz; 0: off)."""
        client = self._clients.get(cid)
        if client is None:
            return {}
        return {mid: client.schedule.rate_hz(mid) for mid in self._default_rates}

    # ------------------------------------------------------------------ socket handling
    def _on_accept(self, _mask: int) -> None:
        assert self._listener is not None
        while True:
            try:
                sock, addr = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            cid = next(_ids)
            self._clients[cid] = _Client(
                sock, addr, FrameParser(self._verifier), StreamSchedule(self._default_rates)
            )
            self.clients_served += 1
            self.vehicle.count("clients_accepted")
            self._loop.register(sock, selectors.EVENT_READ, lambda m, c=cid: self._on_client(c, m))
            self._emit(mav.MSG_ID_HEARTBEAT, cid)  # be seen at once

    def _on_client(self, cid: int, mask: int) -> None:
        client = self._clients.get(cid)
        if client is None or client.sock is None or client.parser is None:
            return
        if mask & selectors.EVENT_WRITE:
            self._flush(cid, client)
            if cid not in self._clients:
                return
        if not mask & selectors.EVENT_READ:
            return
        try:
            data = client.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop(cid)
            return
        if not data:
            self._drop(cid)
            return
        for item in client.parser.feed(data):
            if isinstance(item, BadPacket):
                self._on_bad(item)
            else:
                if self.inbound_filter is not None and not self.inbound_filter(item):
                    self.vehicle.count("dropped_by_filter")
                    continue
                if self.tlog is not None:
                    self.tlog.write(item.get_msgbuf())
                self._route(cid, item)
                if cid not in self._clients:
                    return

    def _route(self, cid: int, msg: Any) -> None:
        """Forward as ArduPilot routes (never re-logged), then handle what is for us."""
        decision = self._routes.decide(cid, msg, list(self._clients))
        if decision.forward_to:
            raw = bytes(msg.get_msgbuf())
            for other in decision.forward_to:
                self._send_to(other, raw)
        if decision.local or not decision.forward_to:
            self._handle(cid, msg)

    def _on_bad(self, item: BadPacket) -> None:
        v = self.vehicle
        if item.reason == "bad_signature":
            v.count("bad_signature")
        elif item.reason == "unsigned":
            v.count("unsigned_rejected")
        elif item.reason == "replay":
            v.count("replay_rejected")
        else:
            v.count("bad_packets")

    def _drop(self, cid: int) -> None:
        client = self._clients.pop(cid, None)
        if client is None:
            return
        self._routes.drop(cid)
        if client.sock is None:
            return
        self._loop.unregister(client.sock)
        with contextlib.suppress(OSError):
            client.sock.close()
        self.vehicle.count("clients_dropped")

    def _flush(self, cid: int, client: _Client) -> None:
        assert client.sock is not None
        if client.out:
            try:
                sent = client.sock.send(client.out)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError:
                self._drop(cid)
                return
            del client.out[:sent]
        want_write = bool(client.out)
        if want_write != client.writing:
            client.writing = want_write
            events = selectors.EVENT_READ | (selectors.EVENT_WRITE if want_write else 0)
            self._loop.modify(client.sock, events, lambda m, c=cid: self._on_client(c, m))

    def _send_to(self, cid: int, packet: bytes) -> None:
        client = self._clients.get(cid)
        if client is None:
            return
        if client.send is not None:
            client.send(packet)
            return
        if len(client.out) > _MAX_CLIENT_BACKLOG:
            self.vehicle.count("slow_client_dropped")
            self._drop(cid)
            return
        client.out += packet
        if not client.writing:
            self._flush(cid, client)

    def _broadcast(self, packet: bytes) -> None:
        if not self._clients:
            return
        if self.tlog is not None:
            self.tlog.write(packet)
        for cid in list(self._clients):
            self._send_to(cid, packet)

    def _reply(self, cid: int, packet: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(packet)
        self._send_to(cid, packet)

    # ------------------------------------------------------------------ streams
    def _on_tick(self, now: float, dt: float) -> None:
        self.vehicle.tick(dt)
        for packet in self.services.poll():
            self._broadcast(packet)
        if not self._clients:
            return
        for mid in self._default_rates:
            due = [cid for cid, c in self._clients.items() if c.schedule.due(mid, now)]
            if not due:
                continue
            packet = self._encode_stream(mid)
            if packet is None:
                continue
            if self.tlog is not None:
                self.tlog.write(packet)
            for cid in due:
                self._send_to(cid, packet)
                for fn in self.stream_listeners:
                    fn(cid, mid)

    def _emit(self, mid: int, cid: int) -> bool:
        packet = self._encode_stream(mid)
        if packet is None:
            return False
        self._reply(cid, packet)
        return True

    def _encode_stream(self, mid: int) -> bytes | None:
        return self._messages.stream(mid, self.vehicle)

    def _set_rate(self, cid: int, msg_id: int, rate_hz: float | None) -> bool:
        """Set one client's rate of a stream (None: the default; 0: stop)."""
        client = self._clients.get(cid)
        return client is not None and client.schedule.set_rate(msg_id, rate_hz)

    # ------------------------------------------------------------------ message handling
    def _for_me(self, target_system: int) -> bool:
        return target_system in (0, self.vehicle.sysid)

    def _handle(self, cid: int, msg: Any) -> None:
        mid = msg.get_msgId()
        v = self.vehicle
        if mid == mav.MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            if not self._for_me(msg.target_system):
                v.count("foreign_target_system")
                return
            if uses_velocity(int(msg.type_mask)):
                self.services.refuse_velocity(time.monotonic())
            v.apply_target(
                int(msg.coordinate_frame),
                int(msg.type_mask),
                (float(msg.x), float(msg.y), float(msg.z)),
                float(msg.yaw),
            )
        elif mid in (mav.MSG_ID_COMMAND_LONG, mav.MSG_ID_COMMAND_INT):
            if not self._for_me(msg.target_system):
                v.count("foreign_target_system")
                return
            if mid == mav.MSG_ID_COMMAND_LONG:
                params = (
                    msg.param1, msg.param2, msg.param3, msg.param4,
                    msg.param5, msg.param6, msg.param7,
                )  # fmt: skip
                frame = None
            else:
                params = (
                    msg.param1, msg.param2, msg.param3, msg.param4,
                    float(msg.x), float(msg.y), msg.z,
                )  # fmt: skip
                frame = int(msg.frame)
            p = tuple(float(x) for x in params)
            command = int(msg.command)
            result = None
            if self.personality.command_params_ok(command, p):
                result = self.services.command(command, p, frame)
            if result is None:
                result = self._command(cid, command, p)
            else:
                v.count("commands")
            self._reply(
                cid,
                self._messages.command_ack(
                    command, result, msg.get_srcSystem(), msg.get_srcComponent()
                ),
            )
        elif mid == mav.MSG_ID_SET_MODE:
            if not self._for_me(msg.target_system):
                return
            v.count("commands")
            if msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = v.set_mode(int(msg.custom_mode))
            else:
                result = mav.MAV_RESULT_DENIED
            self._reply(
                cid,
                self._messages.command_ack(
                    self.personality.set_mode_ack_command,
                    result,
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                ),
            )
        elif mid == mav.MSG_ID_REQUEST_DATA_STREAM:
            if not self._for_me(msg.target_system):
                return
            group = self.personality.data_stream_groups.get(int(msg.req_stream_id), ())
            rate = float(msg.req_message_rate) if msg.start_stop else 0.0
            for m in group:
                self._set_rate(cid, m, rate)  # this client's rates only
            v.count("stream_requests")
        elif mid == mav.MSG_ID_HEARTBEAT:
            v.count("client_heartbeats")
        elif not self.services.handle(cid, msg, time.monotonic()):
            v.count("messages_ignored")

    def _command(self, cid: int, command: int, p: tuple[float, ...]) -> int:
        return run_command(self, cid, command, p)

    def set_client_rate(self, cid: int, msg_id: int, rate_hz: float | None) -> bool:
        """Set one client's rate of a stream (None: the default; 0: stop)."""
        return self._set_rate(cid, msg_id, rate_hz)

    def emit_to(self, cid: int, msg_id: int) -> bool:
        """Send one message of the streams' kind to one client now (REQUEST_MESSAGE)."""
        return self._emit(msg_id, cid)


__all__ = ["DEFAULT_GCS_UDP", "VehicleServer"]
