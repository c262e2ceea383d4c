"""The client link: a companion computer (compid 191) or a ground station (255/190) talking to
one vehicle over ``tcp:``/``udp:`` or a serial port (``serial:DEVICE:BAUD``,
:mod:`protocol.mavlink.serial_link`).

:class:`MavlinkLink` runs heartbeat and target-stream threads and a reader thread keeping a
frozen :class:`VehicleState`; COMMAND_LONG helpers wait for COMMAND_ACK; it reconnects by
itself (a serial device that disappeared is reopened with back-off, 0.2 s doubling to 1 s; the
first 0.3 s read from a serial port are dropped, ``stale_bytes_dropped``: bytes queued before
the open, old heartbeats and positions) and signs when given a key (see
:mod:`protocol.mavlink.signing` for the policy).

When the link is lost, what it knew of the vehicle is stale: the state reads disconnected until
a heartbeat arrives on the new connection, the position until a new LOCAL_POSITION_NED, and the
target stream pauses: it streams again only once the user sends a target or restarts the stream
on the new connection (:attr:`MavlinkLink.generation` counts the connections), so no target from
before the loss reaches a vehicle whose state has not been read again.
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import replace

from protocol.autopilot_modes import decode_mode_name
from protocol.mavlink._dialect import MavMessage
from protocol.mavlink.codec import BadPacket, FrameParser, MavEncoder
from protocol.mavlink.commands import CommandHelpers
from protocol.mavlink.constants import (
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_STATE_ACTIVE,
    MAV_TYPE_GCS,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MSG_ID_COMMAND_ACK,
    MSG_ID_HEARTBEAT,
    MSG_ID_LOCAL_POSITION_NED,
)
from protocol.mavlink.serial_link import SerialPort
from protocol.mavlink.signing import SignatureVerifier
from protocol.mavlink.state import InvalidTarget, VehicleState, validate_target
from protocol.mavlink.url import LinkUrl

_GCS_TYPES = {MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER}
# what a serial link reads in its first moments is dropped: bytes queued before the open
SERIAL_DRAIN_S = 0.3


class MavlinkLink(CommandHelpers):
    """A client link to one vehicle (companion computer or ground station). See module doc.

    Threads (daemon): ``io`` (connect, read, reconnect) and ``tx`` (heartbeat, target stream).
    Sending is serialised by a lock around pack + socket write.
    """

    def __init__(
        self,
        url: str,
        *,
        source_system: int,
        source_component: int = 191,
        target_system: int | None = None,
        signing_key: bytes | None = None,
        heartbeat_rate_hz: float = 1.0,
        is_gcs: bool = False,
        link_id: int = 0,
        position_interval_us: int = 100_000,
        reconnect_delay_s: float = 0.2,
        reconnect_max_delay_s: float | None = None,
        request_streams: bool = True,
    ) -> None:
        self.url = LinkUrl.parse(url)
        self.source_system = source_system
        self.source_component = source_component
        self.target_system = target_system
        self.is_gcs = is_gcs
        self.heartbeat_rate_hz = heartbeat_rate_hz
        self.position_interval_us = position_interval_us
        self.reconnect_delay_s = reconnect_delay_s
        # back-off between failed opens: serial ports double up to 1 s; sockets keep the delay
        if reconnect_max_delay_s is None:
            reconnect_max_delay_s = max(1.0, reconnect_delay_s) if self.url.is_serial else 0.0
        self.reconnect_max_delay_s = max(reconnect_delay_s, reconnect_max_delay_s)
        self._encoder = MavEncoder(
            source_system, source_component, signing_key=signing_key, link_id=link_id
        )
        self._verifier = SignatureVerifier(signing_key) if signing_key is not None else None
        self._send_lock = threading.Lock()
        self._state_lock = threading.Condition()
        self._ack_cond = threading.Condition()
        self._acks: dict[int, tuple[int, int]] = {}  # command -> (count, result)
        self._counters: dict[str, int] = {}
        self._sock: socket.socket | SerialPort | None = None
        self._udp_peer: tuple[str, int] | None = None
        self._state: VehicleState | None = None
        self._link_up = False
        self._target: tuple[float, float, float] | None = None
        self._stream_rate_hz = 0.0
        self._generation = 0  # connections opened so far
        self._stream_generation = 0  # the connection the target stream was (re)started on
        self._lost_at_s: float | None = None  # when the link was last lost (monotonic)
        self._stop = threading.Event()
        self._wake_tx = threading.Event()
        self._threads: list[threading.Thread] = []
        self._listeners: list[Callable[[MavMessage], None]] = []
        self._streams_requested = not request_streams
        self._request_streams = request_streams
        self.last_error: str | None = None

    # ---------------------------------------------------------------- lifecycle
    def start(self) -> None:
        if self._threads:
            return
        for name, fn in (("io", self._io_loop), ("tx", self._tx_loop)):
            t = threading.Thread(
                target=fn, name=f"mavlink-{name}-{self.source_system}", daemon=True
            )
            t.start()
            self._threads.append(t)

    def close(self) -> None:
        self._stop.set()
        self._wake_tx.set()
        self._drop_socket()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=1.0)
        self._threads.clear()
        with self._state_lock:
            self._state_lock.notify_all()

    def __enter__(self) -> MavlinkLink:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- state
    @property
    def counters(self) -> dict[str, int]:
        with self._state_lock:
            return dict(self._counters)

    @property
    def connected(self) -> bool:
        return self._link_up

    @property
    def generation(self) -> int:
        """How many connections (opens of the socket or serial port) the link has made."""
        return self._generation

    @property
    def lost_at_monotonic_s(self) -> float | None:
        """When the link was last lost (``time.monotonic()``), None if never."""
        return self._lost_at_s

    def _next_generation(self) -> int:
        """The connection a target set now belongs to: this one, or the next while down."""
        return self._generation if self._link_up else self._generation + 1

    @property
    def stream_paused(self) -> bool:
        """True when a stream is set but paused since a reconnection (see the module doc)."""
        return self._stream_rate_hz > 0 and self._stream_generation != self._generation

    @property
    def signing(self) -> bool:
        return self._encoder.signing

    @property
    def current_target(self) -> tuple[float, float, float] | None:
        return self._target

    @property
    def state(self) -> VehicleState | None:
        with self._state_lock:
            st = self._state
            if st is None:
                return None
            alive = self._link_up and time.monotonic() - st.last_heartbeat_monotonic_s < 3.0
            return st if st.connected == alive else replace(st, connected=alive)

    def wait_vehicle(self, timeout_s: float) -> VehicleState:
        """Block until a heartbeat from the vehicle arrived (and the link is up)."""
        st = self.wait_state(lambda s: s.connected, timeout_s)
        return st

    def wait_state(
        self, predicate: Callable[[VehicleState], bool], timeout_s: float
    ) -> VehicleState:
        """Block until ``predicate(state)`` holds; raises TimeoutError with the last state."""
        deadline = time.monotonic() + timeout_s
        with self._state_lock:
            while True:
                st = self.state
                if st is not None and predicate(st):
                    return st
                left = deadline - time.monotonic()
                if left <= 0 or self._stop.is_set():
                    raise TimeoutError(
                        f"{self.url.scheme}:{self.url.host}:{self.url.port}: vehicle state "
                        f"condition not met within {timeout_s:.1f} s (last state {st})"
                    )
                self._state_lock.wait(min(left, 0.5))

    def add_listener(self, callback: Callable[[MavMessage], None]) -> None:
        """Call ``callback(msg)`` (on the reader thread) for every accepted message."""
        self._listeners.append(callback)

    def _count(self, name: str, n: int = 1) -> None:
        with self._state_lock:
            self._counters[name] = self._counters.get(name, 0) + n

    # ---------------------------------------------------------------- sending
    def send_bytes(self, packet: bytes) -> bool:
        """Write one packed packet; False (and counted) when the link is down."""
        with self._send_lock:
            return self._write(packet)

    def _write(self, packet: bytes) -> bool:
        sock = self._sock
        if sock is None:
            self._count("send_dropped_link_down")
            return False
        try:
            if self.url.scheme == "udpin":
                assert isinstance(sock, socket.socket)
                if self._udp_peer is None:
                    self._count("send_dropped_no_peer")
                    return False
                sock.sendto(packet, self._udp_peer)
            else:
                sock.sendall(packet)
        except OSError as exc:
            self.last_error = f"send failed: {exc}"
            self._count("send_errors")
            self._drop_socket()
            return False
        return True

    def _send(self, build: Callable[[MavEncoder], bytes]) -> bool:
        with self._send_lock:
            return self._write(build(self._encoder))

    @property
    def encoder(self) -> MavEncoder:
        """This link's encoder (same sysid/compid/signing), e.g. to craft raw packets in tests."""
        return self._encoder

    def _target_sys(self) -> int:
        if self.target_system is not None:
            return self.target_system
        st = self._state
        return st.sysid if st is not None else 1

    def _target_comp(self) -> int:
        st = self._state
        return st.compid if st is not None else 1

    @staticmethod
    def validate_target(north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
        """The float32-rounded target, or :class:`InvalidTarget` naming the bad component."""
        return validate_target(north_m, east_m, down_m)

    def send_position_target(
        self, north_m: float, east_m: float, down_m: float
    ) -> tuple[float, float, float]:
        """Validate, send (type_mask 0x0DF8, MAV_FRAME_LOCAL_NED) and make it the streamed target.

        Returns the float32 values actually on the wire. Raises :class:`InvalidTarget` (counted
        as ``rejected_targets``) for NaN, inf or values that overflow float32.
        """
        try:
            target = self.validate_target(north_m, east_m, down_m)
        except InvalidTarget as exc:
            self._count("rejected_targets")
            self.last_error = str(exc)
            raise
        self._target = target
        self._stream_generation = self._next_generation()
        self._send_target(target)
        return target

    def _send_target(self, target: tuple[float, float, float]) -> None:
        ts, tc = self._target_sys(), self._target_comp()
        boot_ms = int(time.monotonic() * 1000) & 0xFFFFFFFF
        ok = self._send(
            lambda enc: enc.set_position_target_local_ned(ts, tc, target, time_boot_ms=boot_ms)
        )
        if ok:
            self._count("sent_setpoints")

    def clear_target(self) -> None:
        """Stop streaming (the vehicle holds the last target it received)."""
        self._target = None

    def start_target_stream(self, rate_hz: float = 4.0) -> None:
        """Re-send the current target at ``rate_hz`` (>= 4 Hz recommended; PX4 needs > 2 Hz)."""
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be finite and > 0, got {rate_hz!r}")
        self._stream_rate_hz = rate_hz
        self._stream_generation = self._next_generation()
        self._wake_tx.set()

    def stop_target_stream(self) -> None:
        self._stream_rate_hz = 0.0

    @property
    def target_stream_rate_hz(self) -> float:
        """The rate the current target is re-sent at (0: not streaming)."""
        return self._stream_rate_hz

    def command_long(
        self,
        command: int,
        *params: float,
        timeout_s: float = 2.0,
        target_component: int | None = None,
    ) -> int:
        """Send COMMAND_LONG and return the COMMAND_ACK result; TimeoutError without an ack."""
        ts = self._target_sys()
        tc = self._target_comp() if target_component is None else target_component
        with self._ack_cond:
            before = self._acks.get(command, (0, 0))[0]
        self._count("commands_sent")
        if not self._send(lambda enc: enc.command_long(ts, tc, command, tuple(params))):
            raise TimeoutError(f"command {command}: link down, not sent")
        deadline = time.monotonic() + timeout_s
        with self._ack_cond:
            while True:
                count, result = self._acks.get(command, (0, 0))
                if count > before:
                    return result
                left = deadline - time.monotonic()
                if left <= 0 or self._stop.is_set():
                    self._count("command_timeouts")
                    raise TimeoutError(f"command {command}: no COMMAND_ACK within {timeout_s} s")
                self._ack_cond.wait(left)

    # ---------------------------------------------------------------- threads
    def _drop_socket(self) -> None:
        sock, self._sock = self._sock, None
        was_up = self._link_up
        if was_up:
            self._on_lost()  # stale before the link reads down: no window with old state
        self._link_up = False
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                sock.close()
        if was_up:
            with self._state_lock:
                self._state_lock.notify_all()

    def _open(self) -> socket.socket | SerialPort:
        u = self.url
        if u.is_serial:
            return SerialPort.open(u.device, u.baud)
        if u.scheme == "tcp":
            sock = socket.create_connection((u.host, u.port), timeout=1.0)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.settimeout(1.0)
            return sock
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if u.scheme == "udpin":
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((u.host, u.port))
        else:
            sock.connect((u.host, u.port))
        return sock

    def _io_loop(self) -> None:
        first = True
        delay = self.reconnect_delay_s
        while not self._stop.is_set():
            try:
                sock = self._open()
            except OSError as exc:
                self.last_error = f"connect {self.url}: {exc}"
                self._count("connect_failures")
                self._stop.wait(delay)
                delay = min(2 * delay, max(self.reconnect_max_delay_s, self.reconnect_delay_s))
                continue
            delay = self.reconnect_delay_s
            parser = FrameParser(self._verifier)
            self._generation += 1
            self._sock = sock
            self._link_up = True
            if not first:
                self._count("reconnects")
            first = False
            self._streams_requested = not self._request_streams
            self._wake_tx.set()  # heartbeat right away so the vehicle sees us
            try:
                self._read(sock, parser)
            finally:
                if self._sock is sock:
                    self._drop_socket()
            if not self._stop.is_set():
                self._count("link_lost")
                self._stop.wait(self.reconnect_delay_s)

    def _on_lost(self) -> None:
        """The link is gone: what it knew of the vehicle is stale (see the module doc)."""
        self._lost_at_s = time.monotonic()
        with self._state_lock:
            if self._state is not None:
                self._state = replace(
                    self._state,
                    connected=False,
                    position_ned=None,
                    velocity_ned=None,
                    last_heartbeat_monotonic_s=-math.inf,
                )
            self._state_lock.notify_all()

    def _read(self, sock: socket.socket | SerialPort, parser: FrameParser) -> None:
        udp_in = self.url.scheme == "udpin"
        # A serial port may hand over bytes queued before it was opened (a USB adapter's FIFO,
        # a pty's buffers): old heartbeats and positions. Read and drop them for a moment.
        drain_until = time.monotonic() + SERIAL_DRAIN_S if self.url.is_serial else 0.0
        # poll, not select: a simhost with hundreds of vehicles has file descriptors >= 1024,
        # which select() refuses (ValueError), and the link would never read.
        poller = select.poll()
        try:
            poller.register(sock, select.POLLIN)
        except (OSError, ValueError):
            return
        while not self._stop.is_set() and self._sock is sock:
            try:
                r = poller.poll(200)
            except (OSError, ValueError):
                return
            if not r:
                continue
            try:
                if udp_in:
                    assert isinstance(sock, socket.socket)
                    data, peer = sock.recvfrom(65535)
                    self._udp_peer = peer
                else:
                    data = sock.recv(65536)
            except OSError as exc:
                self.last_error = f"recv: {exc}"
                return
            if data is None:  # a serial port woke up with nothing to read
                continue
            if not data:
                self.last_error = "connection closed by peer"
                return
            if drain_until and time.monotonic() < drain_until:
                self._count("stale_bytes_dropped", len(data))
                continue
            for item in parser.feed(data):
                if isinstance(item, BadPacket):
                    self._count("bad_packets")
                    if item.reason in ("unsigned", "bad_signature", "replay"):
                        self._count(f"rejected_{item.reason}")
                    continue
                self._handle(item)

    def _handle(self, msg: MavMessage) -> None:
        mid = msg.get_msgId()
        self._count("messages_received")
        if mid == MSG_ID_HEARTBEAT:
            if msg.type in _GCS_TYPES or msg.autopilot == MAV_AUTOPILOT_INVALID:
                return
            sysid = msg.get_srcSystem()
            if self.target_system is not None and sysid != self.target_system:
                self._count("foreign_heartbeats")
                return
            self._count("heartbeats_received")
            with self._state_lock:
                old = self._state
                self._state = VehicleState(
                    sysid=sysid,
                    compid=msg.get_srcComponent(),
                    armed=bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
                    mode=decode_mode_name(msg.autopilot, msg.base_mode, msg.custom_mode),
                    custom_mode=msg.custom_mode,
                    base_mode=msg.base_mode,
                    system_status=msg.system_status,
                    vehicle_type=msg.type,
                    autopilot=msg.autopilot,
                    position_ned=old.position_ned if old else None,
                    velocity_ned=old.velocity_ned if old else None,
                    connected=True,
                    last_heartbeat_monotonic_s=time.monotonic(),
                )
                self._state_lock.notify_all()
            if not self._streams_requested:
                self._streams_requested = True
                tc = msg.get_srcComponent()
                interval = float(self.position_interval_us)
                self._send(
                    lambda enc: enc.command_long(
                        sysid,
                        tc,
                        MAV_CMD_SET_MESSAGE_INTERVAL,
                        (float(MSG_ID_LOCAL_POSITION_NED), interval),
                    )
                )
        elif mid == MSG_ID_LOCAL_POSITION_NED:
            if not self._from_vehicle(msg):
                return
            with self._state_lock:
                if self._state is not None:
                    self._state = replace(
                        self._state,
                        position_ned=(float(msg.x), float(msg.y), float(msg.z)),
                        velocity_ned=(float(msg.vx), float(msg.vy), float(msg.vz)),
                    )
                    self._state_lock.notify_all()
        elif mid == MSG_ID_COMMAND_ACK:
            if not self._from_vehicle(msg):
                return
            if msg.target_system not in (0, self.source_system):
                return
            self._count("acks_received")
            with self._ack_cond:
                count, _ = self._acks.get(msg.command, (0, 0))
                self._acks[msg.command] = (count + 1, int(msg.result))
                self._ack_cond.notify_all()
        for cb in self._listeners:
            try:
                cb(msg)
            except Exception as exc:  # a listener bug must not kill the reader
                self.last_error = f"listener: {exc!r}"
                self._count("listener_errors")

    def _from_vehicle(self, msg: MavMessage) -> bool:
        st = self._state
        return st is not None and msg.get_srcSystem() == st.sysid

    def _tx_loop(self) -> None:
        hb_period = 1.0 / self.heartbeat_rate_hz if self.heartbeat_rate_hz > 0 else math.inf
        next_hb = time.monotonic()
        next_tgt = time.monotonic()
        if self.is_gcs:
            hb = (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)
        else:
            hb = (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)
        while not self._stop.is_set():
            now = time.monotonic()
            if self._wake_tx.is_set():
                self._wake_tx.clear()
                next_hb = min(next_hb, now)
                next_tgt = min(next_tgt, now)
            if self._link_up and now >= next_hb:
                if self._send(lambda enc: enc.heartbeat(*hb)):
                    self._count("heartbeats_sent")
                next_hb = now + hb_period
            elif not self._link_up:
                # Not now (that spun this loop at 40 % of a core while the vehicle was away):
                # a (re)connect sets _wake_tx, which sends the heartbeat at once.
                next_hb = now + hb_period
            rate = self._stream_rate_hz
            target = self._target
            if rate > 0 and now >= next_tgt:
                live = self._stream_generation == self._generation
                if target is not None and self._link_up and live:
                    self._send_target(target)
                    self._count("streamed_setpoints")
                next_tgt = now + 1.0 / rate
            waits = [next_hb - now]
            if rate > 0:
                waits.append(next_tgt - now)
            wait = max(0.0, min(min(waits), 0.25))
            self._wake_tx.wait(wait)


__all__ = ["InvalidTarget", "MavlinkLink", "VehicleState"]
