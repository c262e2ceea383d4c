"""A MAVLink 2 TCP server for one simulated vehicle (:class:`VehicleServer`).

Several clients at once (a companion, a ground station, MAVSDK): every client gets the vehicle's
streams, COMMAND_ACKs go to the sender. Commands and streams follow the vehicle's personality
(:mod:`simhost.vehicle.personality`); packets are built by
:class:`~simhost.vehicle.messages.VehicleMessages`. No pymavlink here.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import selectors
import socket
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from protocol import mavlink as mav
from protocol.ids import AUTOPILOT_COMPID
from protocol.mavlink import BadPacket, FrameParser, MavEncoder, SignatureVerifier, TlogWriter
from simhost.vehicle.kinematics import SimVehicle
from simhost.vehicle.loop import IoLoop
from simhost.vehicle.messages import VehicleMessages

DEFAULT_GCS_UDP = ("127.0.0.1", 14550)


@dataclass
class _Client:
    sock: socket.socket
    addr: tuple[str, int]
    parser: FrameParser
    out: bytearray = field(default_factory=bytearray)
    writing: bool = False


_MAX_CLIENT_BACKLOG = 4 << 20
_ids = itertools.count(1)


class VehicleServer:
    """MAVLink 2 TCP server for one :class:`SimVehicle` (see module doc).

    It speaks the vehicle's personality (``vehicle.personality``: its streams, default rates,
    stream groups and command parameters), so a server and its vehicle never disagree.
    ``stream_rates_hz``: override some default rates (Hz; 0 = only on request).
    ``loop``: share an :class:`IoLoop` (a Fleet does); without one the server runs its own.
    ``gcs_udp``: also send HEARTBEAT and GLOBAL_POSITION_INT to this UDP address.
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
    ) -> None:
        self.vehicle = vehicle
        self.host = host
        self.port = port
        self.signing_key = signing_key
        self.tlog = tlog
        self.gcs_udp = gcs_udp
        self.personality = vehicle.personality
        self._messages = VehicleMessages(
            MavEncoder(vehicle.sysid, AUTOPILOT_COMPID, signing_key=signing_key)
        )
        self._verifier = SignatureVerifier(signing_key) if signing_key is not None else None
        self._own_loop = loop is None
        self._loop = loop if loop is not None else IoLoop(f"vehicle-{vehicle.sysid}-io")
        self._listener: socket.socket | None = None
        self._udp: socket.socket | None = None
        self._clients: dict[int, _Client] = {}
        rates = dict(self.personality.stream_rates_hz)
        if stream_rates_hz:
            rates.update(stream_rates_hz)
        self._default_rates = dict(rates)
        self._intervals: dict[int, float] = {
            k: (1.0 / v if v > 0 else math.inf) for k, v in rates.items()
        }
        self._next_due: dict[int, float] = {}
        self._started = False
        self.clients_served = 0
        # fault injection: a received message for which this returns False is dropped unseen
        # (not logged, not handled; counted ``dropped_by_filter``)
        self.inbound_filter: Callable[[Any], bool] | None = None

    @property
    def counters(self) -> dict[str, int]:
        return self.vehicle.counters

    @property
    def client_count(self) -> int:
        return len(self._clients)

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
        if self.gcs_udp is not None:
            self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._udp.setblocking(False)
        self._started = True
        if self._own_loop:
            self._loop.start()
        self._loop.call_wait(self._attach)

    def _attach(self) -> None:
        assert self._listener is not None
        self._loop.register(self._listener, selectors.EVENT_READ, self._on_accept)
        self._loop.add_ticker(self._on_tick)

    def close(self) -> None:
        if not self._started:
            return
        self._started = False
        self._loop.call_wait(self._detach)
        if self._own_loop:
            self._loop.close()

    def _detach(self) -> None:
        self._loop.remove_ticker(self._on_tick)
        if self._listener is not None:
            self._loop.unregister(self._listener)
            self._listener.close()
            self._listener = None
        for cid in list(self._clients):
            self._drop(cid)
        if self._udp is not None:
            self._udp.close()
            self._udp = None

    def __enter__(self) -> VehicleServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def disconnect_clients(self) -> int:
        """Close every client connection (a link cut); the server keeps listening."""

        def run() -> int:
            n = len(self._clients)
            for cid in list(self._clients):
                self._drop(cid)
            return n

        return int(self._loop.call_wait(run) or 0)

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
            self._clients[cid] = _Client(sock, addr, FrameParser(self._verifier))
            self.clients_served += 1
            self.vehicle.count("clients_accepted")
            self._loop.register(sock, selectors.EVENT_READ, lambda m, c=cid: self._on_client(c, m))
            self._emit(mav.MSG_ID_HEARTBEAT, broadcast=False, cid=cid)  # be seen at once

    def _on_client(self, cid: int, mask: int) -> None:
        client = self._clients.get(cid)
        if client is None:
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
                self._handle(cid, item)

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
        self._loop.unregister(client.sock)
        with contextlib.suppress(OSError):
            client.sock.close()
        self.vehicle.count("clients_dropped")

    def _flush(self, cid: int, client: _Client) -> None:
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
        if len(client.out) > _MAX_CLIENT_BACKLOG:
            self.vehicle.count("slow_client_dropped")
            self._drop(cid)
            return
        client.out += packet
        if not client.writing:
            self._flush(cid, client)

    def _broadcast(self, packet: bytes, *, gcs: bool = False) -> None:
        if not self._clients and not (gcs and self._udp is not None):
            return
        if self.tlog is not None:
            self.tlog.write(packet)
        for cid in list(self._clients):
            self._send_to(cid, packet)
        if gcs and self._udp is not None and self.gcs_udp is not None:
            with contextlib.suppress(OSError):
                self._udp.sendto(packet, self.gcs_udp)

    def _reply(self, cid: int, packet: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(packet)
        self._send_to(cid, packet)

    # ------------------------------------------------------------------ streams
    def _on_tick(self, now: float, dt: float) -> None:
        self.vehicle.tick(dt)
        if not self._clients and self._udp is None:
            return
        for mid, interval in self._intervals.items():
            if not math.isfinite(interval):
                continue
            due = self._next_due.get(mid, 0.0)
            if now >= due:
                # keep the cadence; after a pause (or the first time) restart from now
                self._next_due[mid] = due + interval if now - due < interval else now + interval
                self._emit(mid, broadcast=True)

    def _emit(self, mid: int, *, broadcast: bool, cid: int | None = None) -> bool:
        packet = self._encode_stream(mid)
        if packet is None:
            return False
        if broadcast:
            gcs = mid in (mav.MSG_ID_HEARTBEAT, mav.MSG_ID_GLOBAL_POSITION_INT)
            self._broadcast(packet, gcs=gcs)
        elif cid is not None:
            self._reply(cid, packet)
        return True

    def _encode_stream(self, mid: int) -> bytes | None:
        return self._messages.stream(mid, self.vehicle)

    def set_stream_rate(self, msg_id: int, rate_hz: float | None) -> bool:
        """Set a stream's rate (None: the default; 0: stop). False for a message not streamed."""
        if msg_id not in self._default_rates:
            return False
        if rate_hz is None:
            rate_hz = self._default_rates[msg_id]
        self._intervals[msg_id] = 1.0 / rate_hz if rate_hz > 0 else math.inf
        self._next_due[msg_id] = 0.0
        return True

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
            else:
                params = (
                    msg.param1, msg.param2, msg.param3, msg.param4,
                    float(msg.x), float(msg.y), msg.z,
                )  # fmt: skip
            result = self._command(cid, int(msg.command), tuple(float(p) for p in params))
            self._reply(
                cid,
                self._messages.command_ack(
                    int(msg.command), result, msg.get_srcSystem(), msg.get_srcComponent()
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
                self.set_stream_rate(m, rate)
        elif mid == mav.MSG_ID_HEARTBEAT:
            v.count("client_heartbeats")
        else:
            v.count("messages_ignored")

    def _command(self, cid: int, command: int, p: tuple[float, ...]) -> int:
        v = self.vehicle
        v.count("commands")
        if not self.personality.command_params_ok(command, p):
            return mav.MAV_RESULT_DENIED
        if command == mav.MAV_CMD_DO_SET_MODE:
            custom_mode = self.personality.mode_of_command(p)
            if custom_mode is None:
                return mav.MAV_RESULT_DENIED
            return v.set_mode(custom_mode)
        if command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            force = p[1] == mav.ARM_FORCE_MAGIC
            if p[0] == 1.0:
                return v.arm(force)
            if p[0] == 0.0:
                return v.disarm(force)
            return mav.MAV_RESULT_DENIED
        if command == mav.MAV_CMD_NAV_TAKEOFF:
            return v.takeoff(self.personality.takeoff_altitude_m(p, v.home_alt_amsl_m))
        if command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            interval_us = p[1]
            if interval_us == 0:
                rate: float | None = None
            elif interval_us < 0:
                rate = 0.0
            else:
                rate = 1e6 / interval_us
            ok = self.set_stream_rate(int(p[0]), rate)
            return mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED
        if command == mav.MAV_CMD_REQUEST_MESSAGE:
            ok = self._emit(int(p[0]), broadcast=False, cid=cid)
            return mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED
        if command == mav.MAV_CMD_GET_HOME_POSITION:
            self._emit(mav.MSG_ID_HOME_POSITION, broadcast=False, cid=cid)
            return mav.MAV_RESULT_ACCEPTED
        if command == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._emit(mav.MSG_ID_AUTOPILOT_VERSION, broadcast=False, cid=cid)
            return mav.MAV_RESULT_ACCEPTED
        v.count("commands_unsupported")
        return mav.MAV_RESULT_UNSUPPORTED


__all__ = ["DEFAULT_GCS_UDP", "VehicleServer"]
