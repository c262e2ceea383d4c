"""Telemetry logs: :class:`TlogWriter` and :func:`read_tlog`.

The ``.tlog`` format is what ``mavlogdump.py`` reads: a big-endian uint64 microsecond Unix
timestamp before each raw packet.
"""

from __future__ import annotations

import os
import struct
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from protocol.mavlink._dialect import MAVError, MavMessage, mavlink2
from protocol.mavlink.constants import MAGIC_V1, MAGIC_V2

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
    if m == MAGIC_V2 and pos + 3 <= len(data):
        return 12 + data[pos + 1] + (13 if data[pos + 2] & 1 else 0)
    if m == MAGIC_V1 and pos + 2 <= len(data):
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


__all__ = ["NotATlog", "TlogRecord", "TlogWriter", "read_tlog"]
