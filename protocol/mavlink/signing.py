"""MAVLink 2 signing: key files, the signing clock and the incoming signature/replay check.

Signing policy: with a key, every outgoing packet is signed; incoming packets must carry a valid
signature whose timestamp is newer than the last one seen on that (link id, sysid, compid) stream
(replays are rejected). The only unsigned message accepted is RADIO_STATUS (injected by radios,
never used for vehicle state), as ArduPilot does. HEARTBEAT is *not* accepted unsigned: a forged
heartbeat could fake the armed/GUIDED state a companion acts on.
"""

from __future__ import annotations

import hashlib
import os
import struct
import threading
import time
from pathlib import Path

from protocol.mavlink.constants import MSG_ID_RADIO_STATUS

SIGNING_EPOCH_UNIX_S = 1420070400.0  # 2015-01-01T00:00:00Z; signing timestamps count 10 µs


def signing_timestamp_now() -> int:
    """The MAVLink 2 signing timestamp for now: 10 µs units since 2015-01-01 UTC."""
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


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


__all__ = [
    "SIGNING_EPOCH_UNIX_S",
    "SignatureVerifier",
    "SigningKeyError",
    "load_signing_key",
    "signing_timestamp_now",
]
