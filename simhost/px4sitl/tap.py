"""The companion's onboard link, relayed (UDP): what the simhost sees of it and how a fault
cuts it.

PX4's onboard link of instance N listens on ``14580 + N`` and sends to ``14540 + N``. The relay
binds ``14540 + N`` (so PX4's packets come to it) and a port of its own for the companion
(:attr:`OnboardTap.port`; the companion's URL is ``udpout:127.0.0.1:<port>``), forwards both
ways, counts the companion's SET_POSITION_TARGET_LOCAL_NED (``setpoints_received``, the time of
the last one: :attr:`OnboardTap.last_setpoint_monotonic`), writes the companion's packets to
the mission's tlog, and drops those for which :attr:`OnboardTap.inbound_filter` (a function of
the parsed message id) returns False (``dropped_by_filter``): ``--setpoint-loss`` on PX4 (the
stream cut on the way, the companion does not know), the same attribute the built-in vehicle
servers have (:mod:`simhost.faults.setpoints`).
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

SET_POSITION_TARGET_LOCAL_NED = 84


class _Msg:
    """Just enough of a parsed message for an inbound filter: its id."""

    def __init__(self, msgid: int) -> None:
        self._id = msgid

    def get_msgId(self) -> int:
        return self._id


def frame_msgid(data: bytes) -> int | None:
    """The message id of a MAVLink 1 or 2 frame at the start of ``data``."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | (data[8] << 8) | (data[9] << 16)
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return None


class OnboardTap:
    """See the module docstring."""

    def __init__(
        self, px4_port: int, listen_port: int, *, tlog: Any = None, host: str = "127.0.0.1"
    ) -> None:
        self.px4 = (host, px4_port)
        self._tlog = tlog
        self._to_px4 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._to_px4.bind((host, listen_port))
        self._to_comp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._to_comp.bind((host, 0))
        self.port = self._to_comp.getsockname()[1]
        self._companion: tuple[str, int] | None = None
        self.inbound_filter: Callable[[Any], bool] | None = None
        self.counters: dict[str, int] = {"setpoints_received": 0, "dropped_by_filter": 0}
        self.last_setpoint_monotonic: float | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=f"px4tap-{self.px4[1]}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        poller = select.poll()
        poller.register(self._to_px4, select.POLLIN)
        poller.register(self._to_comp, select.POLLIN)
        while not self._stop.is_set():
            try:
                ready = poller.poll(200)
            except (OSError, ValueError):
                return
            for fd, _ in ready:
                try:
                    if fd == self._to_comp.fileno():
                        data, peer = self._to_comp.recvfrom(65535)
                        self._companion = peer
                        self._from_companion(data)
                    else:
                        data, _peer = self._to_px4.recvfrom(65535)
                        if self._companion is not None:
                            self._to_comp.sendto(data, self._companion)
                except OSError:
                    if self._stop.is_set():
                        return

    def _from_companion(self, data: bytes) -> None:
        mid = frame_msgid(data)
        if mid == SET_POSITION_TARGET_LOCAL_NED:
            f = self.inbound_filter
            if f is not None and not f(_Msg(mid)):
                self.counters["dropped_by_filter"] += 1
                return
            self.counters["setpoints_received"] += 1
            self.last_setpoint_monotonic = time.monotonic()
        if self._tlog is not None:
            with contextlib.suppress(Exception):
                self._tlog.write(data)
        self._to_px4.sendto(data, self.px4)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        for s in (self._to_px4, self._to_comp):
            with contextlib.suppress(OSError):
                s.close()
