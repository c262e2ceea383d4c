"""The MAVLink adapter: the one module of the project that imports pymavlink.

Dialect ``ardupilotmega`` (a superset of ``common``), wire protocol MAVLink 2.

Three layers, see ``docs/mavlink.md``:

* **Codec** (both sides): :class:`MavEncoder` packs messages (optionally signed) with its own
  sequence number; :class:`FrameParser` splits a byte stream into frames, checks CRC and (with a
  :class:`SignatureVerifier`) MAVLink 2 signatures, and returns decoded messages or
  :class:`BadPacket` records. The vehicle simulator uses these and never imports pymavlink.
* **Client** :class:`MavlinkLink`: a companion computer (compid 191) or a ground station (255/190)
  talking to one vehicle over ``tcp:``/``udp:``; heartbeat and target-stream threads, a reader
  thread keeping a frozen :class:`VehicleState`, COMMAND_LONG helpers waiting for COMMAND_ACK,
  auto-reconnect, optional signing.
* **Logs**: :class:`TlogWriter` (the ``.tlog`` format ``mavlogdump.py`` reads: a big-endian uint64
  microsecond timestamp before each raw packet) and :func:`read_tlog`.

Signing policy: with a key, every outgoing packet is signed; incoming packets must carry a valid
signature whose timestamp is newer than the last one seen on that (link id, sysid, compid) stream
(replays are rejected). The only unsigned message accepted is RADIO_STATUS (injected by radios,
never used for vehicle state), as ArduPilot does. HEARTBEAT is *not* accepted unsigned: a forged
heartbeat could fake the armed/GUIDED state a companion acts on.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import select
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, BinaryIO

os.environ["MAVLINK20"] = "1"  # must precede any pymavlink import (process-global)
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

MavMessage = mavlink2.MAVLink_message
MAVError = mavlink2.MAVError

# --------------------------------------------------------------------------------------------
# Constants
# --------------------------------------------------------------------------------------------

MSG_ID_HEARTBEAT = mavlink2.MAVLINK_MSG_ID_HEARTBEAT
MSG_ID_SYS_STATUS = mavlink2.MAVLINK_MSG_ID_SYS_STATUS
MSG_ID_SET_MODE = mavlink2.MAVLINK_MSG_ID_SET_MODE
MSG_ID_ATTITUDE = mavlink2.MAVLINK_MSG_ID_ATTITUDE
MSG_ID_LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_ID_GLOBAL_POSITION_INT = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
MSG_ID_REQUEST_DATA_STREAM = mavlink2.MAVLINK_MSG_ID_REQUEST_DATA_STREAM
MSG_ID_COMMAND_INT = mavlink2.MAVLINK_MSG_ID_COMMAND_INT
MSG_ID_COMMAND_LONG = mavlink2.MAVLINK_MSG_ID_COMMAND_LONG
MSG_ID_COMMAND_ACK = mavlink2.MAVLINK_MSG_ID_COMMAND_ACK
MSG_ID_SET_POSITION_TARGET_LOCAL_NED = mavlink2.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
MSG_ID_POSITION_TARGET_LOCAL_NED = mavlink2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
MSG_ID_RADIO_STATUS = mavlink2.MAVLINK_MSG_ID_RADIO_STATUS
MSG_ID_AUTOPILOT_VERSION = mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MSG_ID_HOME_POSITION = mavlink2.MAVLINK_MSG_ID_HOME_POSITION
MSG_ID_EXTENDED_SYS_STATE = mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE

MAV_TYPE_QUADROTOR = mavlink2.MAV_TYPE_QUADROTOR  # 2
MAV_TYPE_GCS = mavlink2.MAV_TYPE_GCS  # 6
MAV_TYPE_ONBOARD_CONTROLLER = mavlink2.MAV_TYPE_ONBOARD_CONTROLLER  # 18
MAV_AUTOPILOT_ARDUPILOTMEGA = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA  # 3
MAV_AUTOPILOT_INVALID = mavlink2.MAV_AUTOPILOT_INVALID  # 8
MAV_AUTOPILOT_PX4 = mavlink2.MAV_AUTOPILOT_PX4  # 12

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128

MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9

MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
ARM_FORCE_MAGIC = 21196.0

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

#: ignore bits of SET_POSITION_TARGET_LOCAL_NED.type_mask: position only (x, y, z used).
TYPE_MASK_POSITION_ONLY = 0x0DF8
SYS_STATUS_PREARM_CHECK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK

#: ArduCopter custom_mode numbers (ArduCopter/mode.h).
COPTER_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "DRIFT": 11,
    "SPORT": 13,
    "FLIP": 14,
    "AUTOTUNE": 15,
    "POSHOLD": 16,
    "BRAKE": 17,
    "THROW": 18,
    "AVOID_ADSB": 19,
    "GUIDED_NOGPS": 20,
    "SMART_RTL": 21,
}
COPTER_MODE_NAMES: dict[int, str] = {v: k for k, v in COPTER_MODES.items()}
_PX4_MAIN_MODES = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
}

SIGNING_EPOCH_UNIX_S = 1420070400.0  # 2015-01-01T00:00:00Z; signing timestamps count 10 µs
_FLOAT32_MAX = 3.4028234663852886e38
_F32 = struct.Struct("<f")


def decode_mode_name(autopilot: int, base_mode: int, custom_mode: int) -> str:
    """A readable flight-mode name from HEARTBEAT fields (ArduCopter numbers, PX4 main modes)."""
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f"BASE_{base_mode}"
    if autopilot == MAV_AUTOPILOT_PX4:
        main = (custom_mode >> 16) & 0xFF
        return _PX4_MAIN_MODES.get(main, f"PX4_{custom_mode}")
    return COPTER_MODE_NAMES.get(custom_mode, f"MODE_{custom_mode}")


def signing_timestamp_now() -> int:
    """The MAVLink 2 signing timestamp for now: 10 µs units since 2015-01-01 UTC."""
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


def float32(value: float) -> float:
    """``value`` rounded to the nearest float32, as a Python float."""
    return float(_F32.unpack(_F32.pack(value))[0])


class InvalidTarget(ValueError):
    """A position target that must never reach a flight controller (NaN, inf, float32 overflow)."""

    def __init__(self, name: str, value: object, why: str) -> None:
        self.name = name
        self.value = value
        super().__init__(f"refusing position target: {name}={value!r} {why}")


class SigningKeyError(ValueError):
    """A signing key file that cannot be used."""


def load_signing_key(path: str | os.PathLike[str]) -> bytes:
    """Read a MAVLink 2 signing key from ``path``.

    A file of exactly 32 bytes is the raw key. Anything else is read as a UTF-8 passphrase
    (surrounding whitespace stripped) and the key is ``sha256(passphrase)``, which is what
    MAVProxy's ``signing setup PASSPHRASE`` derives. An empty passphrase is refused.
    """
    data = Path(path).read_bytes()
    if len(data) == 32:
        return data
    try:
        passphrase = data.decode("utf-8").strip()
    except UnicodeDecodeError as exc:
        raise SigningKeyError(
            f"signing key file {os.fspath(path)!r}: {len(data)} bytes, neither a raw 32-byte key "
            "nor a UTF-8 passphrase"
        ) from exc
    if not passphrase:
        raise SigningKeyError(f"signing key file {os.fspath(path)!r} is empty")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


# --------------------------------------------------------------------------------------------
# Codec
# --------------------------------------------------------------------------------------------


class MavEncoder:
    """Packs messages from one (sysid, compid), optionally signed. Thread-safe.

    ``encode`` returns the raw bytes; the caller sends them. The sequence number and signing
    timestamp advance per packed message.
    """

    def __init__(
        self,
        source_system: int,
        source_component: int,
        *,
        signing_key: bytes | None = None,
        link_id: int = 0,
    ) -> None:
        self._mav = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._lock = threading.Lock()
        self.source_system = source_system
        self.source_component = source_component
        if signing_key is not None:
            if len(signing_key) != 32:
                raise SigningKeyError(f"signing key must be 32 bytes, got {len(signing_key)}")
            self._mav.signing.secret_key = bytes(signing_key)
            self._mav.signing.link_id = link_id
            self._mav.signing.sign_outgoing = True
            self._mav.signing.timestamp = signing_timestamp_now()

    @property
    def signing(self) -> bool:
        return bool(self._mav.signing.sign_outgoing)

    @property
    def mav(self) -> Any:
        """The pymavlink MAVLink object, to build messages with ``mav.<name>_encode(...)``.

        Building a message object does not touch shared state; pack it with :meth:`encode`.
        """
        return self._mav

    def encode(self, msg: MavMessage) -> bytes:
        with self._lock:
            sig = self._mav.signing
            if sig.sign_outgoing:
                sig.timestamp = max(sig.timestamp, signing_timestamp_now())
            buf = msg.pack(self._mav)
            self._mav.seq = (self._mav.seq + 1) % 256
            return buf

    # Vehicle-side messages --------------------------------------------------------------
    def heartbeat(
        self, mav_type: int, autopilot: int, base_mode: int, custom_mode: int, system_status: int
    ) -> bytes:
        return self.encode(
            self._mav.heartbeat_encode(
                mav_type, autopilot, base_mode, custom_mode, system_status, 3
            )
        )

    def sys_status(self, *, prearm_ok: bool = True, voltage_mv: int = 12600) -> bytes:
        sensors = 0x0020FC2F  # gyro, accel, mag, baro, gps, ahrs, motors, ...
        health = sensors | (SYS_STATUS_PREARM_CHECK if prearm_ok else 0)
        present = sensors | SYS_STATUS_PREARM_CHECK
        return self.encode(
            self._mav.sys_status_encode(
                present, present, health, 100, voltage_mv, 500, 90, 0, 0, 0, 0, 0, 0
            )
        )

    def local_position_ned(
        self, time_boot_ms: int, pos_ned: tuple[float, float, float], vel_ned: tuple[float, ...]
    ) -> bytes:
        n, e, d = pos_ned
        vn, ve, vd = vel_ned
        return self.encode(self._mav.local_position_ned_encode(time_boot_ms, n, e, d, vn, ve, vd))

    def global_position_int(
        self,
        time_boot_ms: int,
        lat_deg: float,
        lon_deg: float,
        alt_amsl_m: float,
        relative_alt_m: float,
        vel_ned: tuple[float, ...],
        heading_deg: float = 0.0,
    ) -> bytes:
        vn, ve, vd = (round(v * 100) for v in vel_ned)
        return self.encode(
            self._mav.global_position_int_encode(
                time_boot_ms,
                round(lat_deg * 1e7),
                round(lon_deg * 1e7),
                round(alt_amsl_m * 1000),
                round(relative_alt_m * 1000),
                vn,
                ve,
                vd,
                round(heading_deg * 100) % 36000,
            )
        )

    def home_position(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float, pos_ned: tuple[float, ...]
    ) -> bytes:
        n, e, d = pos_ned
        return self.encode(
            self._mav.home_position_encode(
                round(lat_deg * 1e7),
                round(lon_deg * 1e7),
                round(alt_amsl_m * 1000),
                n,
                e,
                d,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
            )
        )

    def attitude(self, time_boot_ms: int, yaw_rad: float = 0.0) -> bytes:
        return self.encode(
            self._mav.attitude_encode(time_boot_ms, 0.0, 0.0, yaw_rad, 0.0, 0.0, 0.0)
        )

    def extended_sys_state(self, landed_state: int) -> bytes:
        return self.encode(self._mav.extended_sys_state_encode(0, landed_state))

    def command_ack(
        self, command: int, result: int, target_system: int = 0, target_component: int = 0
    ) -> bytes:
        return self.encode(
            self._mav.command_ack_encode(command, result, 0, 0, target_system, target_component)
        )

    def position_target_local_ned(
        self, time_boot_ms: int, frame: int, type_mask: int, pos_ned: tuple[float, ...]
    ) -> bytes:
        n, e, d = pos_ned
        return self.encode(
            self._mav.position_target_local_ned_encode(
                time_boot_ms, frame, type_mask, n, e, d, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )

    def autopilot_version(self, uid: int) -> bytes:
        caps = (
            mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
            | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        )
        zeros8 = [0] * 8
        return self.encode(
            self._mav.autopilot_version_encode(
                caps, 0x04050000, 0, 0, 0, zeros8, zeros8, zeros8, 0, 0, uid
            )
        )

    # Client-side messages ----------------------------------------------------------------
    def set_position_target_local_ned(
        self,
        target_system: int,
        target_component: int,
        pos_ned: tuple[float, float, float],
        *,
        frame: int = MAV_FRAME_LOCAL_NED,
        type_mask: int = TYPE_MASK_POSITION_ONLY,
        time_boot_ms: int = 0,
        yaw_rad: float = 0.0,
    ) -> bytes:
        """Pack a position target *without validation* (tests use it to send bad values raw)."""
        n, e, d = pos_ned
        msg = self._mav.set_position_target_local_ned_encode(
            time_boot_ms,
            target_system,
            target_component,
            frame,
            type_mask,
            n,
            e,
            d,
            0,
            0,
            0,
            0,
            0,
            0,
            yaw_rad,
            0,
        )
        return self.encode(msg)

    def command_long(
        self, target_system: int, target_component: int, command: int, params: tuple[float, ...]
    ) -> bytes:
        p = (*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
        return self.encode(
            self._mav.command_long_encode(target_system, target_component, command, 0, *p)
        )

    def set_mode(self, target_system: int, custom_mode: int) -> bytes:
        return self.encode(
            self._mav.set_mode_encode(target_system, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)
        )

    def request_data_stream(
        self, target_system: int, target_component: int, stream_id: int, rate_hz: int, on: bool
    ) -> bytes:
        return self.encode(
            self._mav.request_data_stream_encode(
                target_system, target_component, stream_id, rate_hz, 1 if on else 0
            )
        )


class SignatureVerifier:
    """MAVLink 2 signature and replay check, shareable by all connections of one endpoint.

    Unlike pymavlink's built-in check, the stream timestamp is only advanced after the signature
    verified, so a forged packet with a far-future timestamp cannot lock out the real sender.
    A stream (link id, sysid, compid) seen for the first time must be at most 60 s old.
    """

    def __init__(
        self, key: bytes, *, allow_unsigned_ids: frozenset[int] = frozenset({MSG_ID_RADIO_STATUS})
    ) -> None:
        if len(key) != 32:
            raise SigningKeyError(f"signing key must be 32 bytes, got {len(key)}")
        self._key = bytes(key)
        self.allow_unsigned_ids = allow_unsigned_ids
        self._streams: dict[tuple[int, int, int], int] = {}
        self._lock = threading.Lock()

    def check(self, frame: bytes, signed: bool, msg_id: int, sysid: int, compid: int) -> str | None:
        """None when acceptable, else the reason: ``unsigned``, ``bad_signature`` or ``replay``."""
        if not signed:
            return None if msg_id in self.allow_unsigned_ids else "unsigned"
        link_id = frame[-13]
        tlow, thigh = struct.unpack_from("<IH", frame, len(frame) - 12)
        ts = tlow + (thigh << 32)
        digest = hashlib.sha256(self._key + frame[:-6]).digest()[:6]
        if digest != frame[-6:]:
            return "bad_signature"
        key = (link_id, sysid, compid)
        with self._lock:
            last = self._streams.get(key)
            if last is not None:
                if ts <= last:
                    return "replay"
            elif ts + 6_000_000 < signing_timestamp_now():
                return "replay"
            self._streams[key] = ts
        return None


@dataclass(frozen=True)
class BadPacket:
    """Something in the byte stream that is not an acceptable MAVLink packet."""

    reason: str  # garbage, bad_crc, bad_length, bad_header, unsigned, bad_signature, replay
    detail: str
    raw: bytes


_MAGIC_V1 = 0xFE
_MAGIC_V2 = 0xFD
_MAX_BUFFER = 1 << 20


class FrameParser:
    """Incremental MAVLink 1/2 frame parser for one byte stream (one per connection).

    ``feed(data)`` returns decoded pymavlink messages and :class:`BadPacket` records in stream
    order. Each message keeps its raw bytes (``msg.get_msgbuf()``). Never raises on input.
    """

    def __init__(self, verifier: SignatureVerifier | None = None) -> None:
        self._mav = mavlink2.MAVLink(None)
        self._buf = bytearray()
        self.verifier = verifier

    def feed(self, data: bytes) -> list[MavMessage | BadPacket]:
        buf = self._buf
        buf += data
        out: list[MavMessage | BadPacket] = []
        pos = 0
        n = len(buf)
        while pos < n:
            b = buf[pos]
            if b != _MAGIC_V2 and b != _MAGIC_V1:
                nxt_v2 = buf.find(b"\xfd", pos)
                nxt_v1 = buf.find(b"\xfe", pos)
                cands = [i for i in (nxt_v2, nxt_v1) if i >= 0]
                nxt = min(cands) if cands else n
                out.append(BadPacket("garbage", f"{nxt - pos} bytes", bytes(buf[pos:nxt])))
                pos = nxt
                continue
            if b == _MAGIC_V2:
                if n - pos < 10:
                    break
                plen = buf[pos + 1]
                iflags = buf[pos + 2]
                if iflags & ~0x01:
                    out.append(
                        BadPacket(
                            "bad_header", f"incompat_flags={iflags}", bytes(buf[pos : pos + 1])
                        )
                    )
                    pos += 1
                    continue
                signed = bool(iflags & 0x01)
                total = 12 + plen + (13 if signed else 0)
            else:
                if n - pos < 6:
                    break
                plen = buf[pos + 1]
                signed = False
                total = 8 + plen
            if n - pos < total:
                break
            frame = bytes(buf[pos : pos + total])
            try:
                msg = self._mav.decode(bytearray(frame))
            except (MAVError, struct.error, IndexError, ValueError, TypeError) as exc:
                text = str(getattr(exc, "message", exc))
                reason = "bad_crc" if "CRC" in text else "bad_length"
                out.append(BadPacket(reason, text[:120], frame[:1]))
                pos += 1  # resync: a real frame may start inside this one
                continue
            pos += total
            if self.verifier is not None:
                why = self.verifier.check(
                    frame, signed, msg.get_msgId(), msg.get_srcSystem(), msg.get_srcComponent()
                )
                if why is not None:
                    out.append(BadPacket(why, msg.get_type(), frame))
                    continue
            out.append(msg)
        del buf[:pos]
        if len(buf) > _MAX_BUFFER:  # cannot happen with well-formed lengths; keep memory bounded
            out.append(BadPacket("garbage", f"{len(buf)} bytes dropped", b""))
            buf.clear()
        return out


def is_finite_message(msg: MavMessage) -> bool:
    """True when every float field of ``msg`` is finite."""
    return all(
        math.isfinite(v)
        for v in (getattr(msg, f) for f in msg.get_fieldnames())
        if isinstance(v, float)
    )


# --------------------------------------------------------------------------------------------
# Tlog
# --------------------------------------------------------------------------------------------

_TLOG_TS = struct.Struct(">Q")


class TlogWriter:
    """Append raw packets to a ``.tlog`` file: big-endian uint64 µs Unix time, then the packet.

    Thread-safe; shared by every vehicle of a mission. Flushes at most every 0.5 s and on close.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._fh: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115
        self._lock = threading.Lock()
        self._last_flush = time.monotonic()
        self.packets = 0

    def write(self, packet: bytes, t_s: float | None = None) -> None:
        ts = int((time.time() if t_s is None else t_s) * 1e6)
        with self._lock:
            if self._fh is None:
                return
            self._fh.write(_TLOG_TS.pack(ts) + packet)
            self.packets += 1
            now = time.monotonic()
            if now - self._last_flush > 0.5:
                self._fh.flush()
                self._last_flush = now

    def flush(self) -> None:
        with self._lock:
            if self._fh is not None:
                self._fh.flush()

    def close(self) -> None:
        with self._lock:
            if self._fh is not None:
                self._fh.close()
                self._fh = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class NotATlog(ValueError):
    """A file that is not a MAVLink telemetry log."""

    def __init__(self, path: str, why: str) -> None:
        self.path = path
        super().__init__(f"{path}: not a MAVLink .tlog ({why})")


@dataclass(frozen=True)
class TlogRecord:
    t_s: float
    msg: MavMessage


_TS_MIN_US = 946684800 * 10**6  # 2000-01-01
_TS_MAX_US = 4102444800 * 10**6  # 2100-01-01


def _frame_len(data: bytes, pos: int) -> int | None:
    if pos >= len(data):
        return None
    m = data[pos]
    if m == _MAGIC_V2 and pos + 3 <= len(data):
        return 12 + data[pos + 1] + (13 if data[pos + 2] & 1 else 0)
    if m == _MAGIC_V1 and pos + 2 <= len(data):
        return 8 + data[pos + 1]
    return None


def read_tlog(path: str | os.PathLike[str], *, strict_start: bool = True) -> Iterator[TlogRecord]:
    """Decode a ``.tlog``. Raises :class:`NotATlog` when the file does not start like one.

    Damaged records further in are skipped (resynchronising on the next plausible record).
    """
    p = os.fspath(path)
    data = Path(p).read_bytes()
    if not data:
        raise NotATlog(p, "empty file")
    mav = mavlink2.MAVLink(None)
    pos = 0
    first = True
    n = len(data)
    while pos + 8 < n:
        (ts,) = _TLOG_TS.unpack_from(data, pos)
        flen = _frame_len(data, pos + 8)
        msg = None
        if _TS_MIN_US <= ts <= _TS_MAX_US and flen is not None and pos + 8 + flen <= n:
            try:
                msg = mav.decode(bytearray(data[pos + 8 : pos + 8 + flen]))
            except (MAVError, struct.error, IndexError, ValueError):
                msg = None
        if msg is None:
            if first and strict_start:
                raise NotATlog(
                    p,
                    "no timestamped MAVLink packet at offset 0 (expected 8-byte big-endian µs "
                    "timestamp then 0xFD/0xFE)",
                )
            pos += 1
            continue
        first = False
        yield TlogRecord(ts / 1e6, msg)
        pos += 8 + flen


# --------------------------------------------------------------------------------------------
# Client
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VehicleState:
    """What a client knows about its vehicle; a snapshot, replaced on every update."""

    sysid: int
    compid: int
    armed: bool
    mode: str
    custom_mode: int
    base_mode: int
    system_status: int
    vehicle_type: int
    autopilot: int
    position_ned: tuple[float, float, float] | None = None
    velocity_ned: tuple[float, float, float] | None = None
    connected: bool = True
    last_heartbeat_monotonic_s: float = 0.0

    @property
    def guided(self) -> bool:
        return self.mode in ("GUIDED", "OFFBOARD")


class LinkUrlError(ValueError):
    """A MAVLink URL this adapter cannot open."""


@dataclass(frozen=True)
class LinkUrl:
    scheme: str  # tcp, udpin, udpout
    host: str
    port: int

    @classmethod
    def parse(cls, url: str) -> LinkUrl:
        """``tcp:H:P``, ``udp:H:P`` / ``udpin:H:P`` (listen), ``udpout:H:P`` (send to).

        ``udp:`` listens like pymavlink's ``mavutil`` does. ``tcp://host:port`` is also accepted.
        """
        scheme, sep, rest = url.partition(":")
        rest = rest.removeprefix("//")
        scheme = scheme.lower()
        if not sep or scheme not in ("tcp", "udp", "udpin", "udpout"):
            raise LinkUrlError(f"MAVLink URL {url!r}: scheme must be tcp:, udp:, udpin: or udpout:")
        host, sep2, port_s = rest.rpartition(":")
        try:
            port = int(port_s)
        except ValueError:
            port = -1
        if not sep2 or not host or not 0 < port < 65536:
            raise LinkUrlError(f"MAVLink URL {url!r}: expected {scheme}:HOST:PORT")
        return cls("udpin" if scheme == "udp" else scheme, host, port)


_GCS_TYPES = {MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER}


class MavlinkLink:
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
        self._encoder = MavEncoder(
            source_system, source_component, signing_key=signing_key, link_id=link_id
        )
        self._verifier = SignatureVerifier(signing_key) if signing_key is not None else None
        self._send_lock = threading.Lock()
        self._state_lock = threading.Condition()
        self._ack_cond = threading.Condition()
        self._acks: dict[int, tuple[int, int]] = {}  # command -> (count, result)
        self._counters: dict[str, int] = {}
        self._sock: socket.socket | None = None
        self._udp_peer: tuple[str, int] | None = None
        self._state: VehicleState | None = None
        self._link_up = False
        self._target: tuple[float, float, float] | None = None
        self._stream_rate_hz = 0.0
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
        out = []
        for name, v in (("north_m", north_m), ("east_m", east_m), ("down_m", down_m)):
            try:
                fv = float(v)
            except (TypeError, ValueError) as exc:
                raise InvalidTarget(name, v, "is not a number") from exc
            if not math.isfinite(fv):
                raise InvalidTarget(name, v, "is not finite")
            if abs(fv) > _FLOAT32_MAX:
                raise InvalidTarget(name, v, "overflows float32")
            f32 = float32(fv)
            if not math.isfinite(f32):
                raise InvalidTarget(name, v, "overflows float32")
            out.append(f32)
        return (out[0], out[1], out[2])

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
        self._wake_tx.set()

    def stop_target_stream(self) -> None:
        self._stream_rate_hz = 0.0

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

    def set_mode(self, mode: str, timeout_s: float = 2.0) -> int:
        """DO_SET_MODE (176) with param1 = 1 (custom mode) and param2 = the ArduCopter number."""
        try:
            number = COPTER_MODES[mode.upper()]
        except KeyError as exc:
            raise ValueError(
                f"unknown ArduCopter mode {mode!r}; known: {sorted(COPTER_MODES)}"
            ) from exc
        return self.command_long(
            MAV_CMD_DO_SET_MODE,
            float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            float(number),
            timeout_s=timeout_s,
        )

    def arm(self, timeout_s: float = 2.0, *, force: bool = False) -> int:
        return self.command_long(
            MAV_CMD_COMPONENT_ARM_DISARM,
            1.0,
            ARM_FORCE_MAGIC if force else 0.0,
            timeout_s=timeout_s,
        )

    def disarm(self, timeout_s: float = 2.0, *, force: bool = False) -> int:
        return self.command_long(
            MAV_CMD_COMPONENT_ARM_DISARM,
            0.0,
            ARM_FORCE_MAGIC if force else 0.0,
            timeout_s=timeout_s,
        )

    def takeoff(self, altitude_m: float, timeout_s: float = 2.0) -> int:
        if not (math.isfinite(altitude_m) and 0 < altitude_m < 10_000):
            raise ValueError(f"takeoff altitude_m must be in (0, 10000), got {altitude_m!r}")
        return self.command_long(
            MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, float(altitude_m), timeout_s=timeout_s
        )

    def request_message_interval(
        self, message_id: int, interval_us: int, timeout_s: float = 2.0
    ) -> int:
        return self.command_long(
            MAV_CMD_SET_MESSAGE_INTERVAL, float(message_id), float(interval_us), timeout_s=timeout_s
        )

    # ---------------------------------------------------------------- threads
    def _drop_socket(self) -> None:
        sock, self._sock = self._sock, None
        was_up = self._link_up
        self._link_up = False
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                sock.close()
        if was_up:
            with self._state_lock:
                self._state_lock.notify_all()

    def _open(self) -> socket.socket:
        u = self.url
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
        while not self._stop.is_set():
            try:
                sock = self._open()
            except OSError as exc:
                self.last_error = f"connect {self.url}: {exc}"
                self._count("connect_failures")
                self._stop.wait(self.reconnect_delay_s)
                continue
            parser = FrameParser(self._verifier)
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

    def _read(self, sock: socket.socket, parser: FrameParser) -> None:
        udp_in = self.url.scheme == "udpin"
        while not self._stop.is_set() and self._sock is sock:
            try:
                r, _, _ = select.select([sock], [], [], 0.2)
            except (OSError, ValueError):
                return
            if not r:
                continue
            try:
                if udp_in:
                    data, peer = sock.recvfrom(65535)
                    self._udp_peer = peer
                else:
                    data = sock.recv(65536)
            except OSError as exc:
                self.last_error = f"recv: {exc}"
                return
            if not data:
                self.last_error = "connection closed by peer"
                return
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
                next_hb = now
            rate = self._stream_rate_hz
            target = self._target
            if rate > 0 and now >= next_tgt:
                if target is not None and self._link_up:
                    self._send_target(target)
                    self._count("streamed_setpoints")
                next_tgt = now + 1.0 / rate
            waits = [next_hb - now]
            if rate > 0:
                waits.append(next_tgt - now)
            wait = max(0.0, min(min(waits), 0.25))
            self._wake_tx.wait(wait)
