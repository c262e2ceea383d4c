"""The MAVLink codec of both sides: :class:`MavEncoder` packs, :class:`FrameParser` splits.

:class:`MavEncoder` packs messages (optionally signed) with its own sequence number. Its named
builders are the messages a companion or a ground station sends (HEARTBEAT,
SET_POSITION_TARGET_LOCAL_NED, COMMAND_LONG, SET_MODE, REQUEST_DATA_STREAM); any other message
is packed through the generic :meth:`MavEncoder.pack` (``pack("attitude", time_boot_ms=...)``),
which is how the vehicle simulator builds its telemetry without importing pymavlink.

:class:`FrameParser` splits a byte stream into frames, checks CRC and (with a
:class:`~protocol.mavlink.signing.SignatureVerifier`) MAVLink 2 signatures, and returns decoded
messages or :class:`BadPacket` records.
"""

from __future__ import annotations

import math
import struct
import threading
from dataclasses import dataclass
from typing import Any

from protocol.mavlink._dialect import MAVError, MavMessage, mavlink2
from protocol.mavlink.constants import (
    MAGIC_V1,
    MAGIC_V2,
    MAV_FRAME_LOCAL_NED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    TYPE_MASK_POSITION_ONLY,
)
from protocol.mavlink.signing import SignatureVerifier, SigningKeyError, signing_timestamp_now

_F32 = struct.Struct("<f")


def float32(value: float) -> float:
    """``value`` rounded to the nearest float32, as a Python float."""
    return float(_F32.unpack(_F32.pack(value))[0])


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

    def pack(self, name: str, *args: Any, **fields: Any) -> bytes:
        """Build and pack any message of the dialect by its lower-case name.

        ``pack("command_ack", command=176, result=0, progress=0, result_param2=0,
        target_system=255, target_component=190)``; the fields are pymavlink's
        ``<name>_encode`` parameters (the message's fields in XML order). ``ValueError`` for a
        name the dialect does not define.
        """
        build = getattr(self._mav, f"{name}_encode", None)
        if build is None or not name.islower():
            raise ValueError(f"MAVLink dialect ardupilotmega has no message {name!r}")
        return self.encode(build(*args, **fields))

    # Messages a companion or ground station sends ------------------------------------------
    def heartbeat(
        self, mav_type: int, autopilot: int, base_mode: int, custom_mode: int, system_status: int
    ) -> bytes:
        return self.encode(
            self._mav.heartbeat_encode(
                mav_type, autopilot, base_mode, custom_mode, system_status, 3
            )
        )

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


@dataclass(frozen=True)
class BadPacket:
    """Something in the byte stream that is not an acceptable MAVLink packet."""

    reason: str  # garbage, bad_crc, bad_length, bad_header, unsigned, bad_signature, replay
    detail: str
    raw: bytes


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
            if b != MAGIC_V2 and b != MAGIC_V1:
                nxt_v2 = buf.find(b"\xfd", pos)
                nxt_v1 = buf.find(b"\xfe", pos)
                cands = [i for i in (nxt_v2, nxt_v1) if i >= 0]
                nxt = min(cands) if cands else n
                out.append(BadPacket("garbage", f"{nxt - pos} bytes", bytes(buf[pos:nxt])))
                pos = nxt
                continue
            if b == MAGIC_V2:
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


__all__ = ["BadPacket", "FrameParser", "MavEncoder", "MavMessage", "float32", "is_finite_message"]
