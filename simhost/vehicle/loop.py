"""The I/O loop of the simulated vehicles (:class:`IoLoop`): one selectors thread that runs any
number of servers (socket I/O, the message streams and the kinematic ticks). A
:class:`~simhost.vehicle.fleet.Fleet` shares one loop among all its vehicles, so ten vehicles
cost one thread.
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import threading
import time
from collections.abc import Callable
from typing import Any


class IoLoop:
    """One selectors thread for many servers; ``call_soon`` and timers are thread-safe."""

    def __init__(self, name: str = "vehicles-io", tick_s: float = 0.02) -> None:
        self.name = name
        self.tick_s = tick_s
        self._sel = selectors.DefaultSelector()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._sel.register(self._wake_r, selectors.EVENT_READ, None)
        self._calls: list[Callable[[], None]] = []
        self._calls_lock = threading.Lock()
        self._tickers: list[Callable[[float, float], None]] = []
        self._thread: threading.Thread | None = None
        self._stop = False
        self.errors = 0
        self.last_error: str | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
            self._thread.start()

    @property
    def in_loop(self) -> bool:
        return threading.current_thread() is self._thread

    def call_soon(self, fn: Callable[[], None]) -> None:
        with self._calls_lock:
            self._calls.append(fn)
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")

    def call_wait(self, fn: Callable[[], Any], timeout_s: float = 2.0) -> Any:
        """Run ``fn`` on the loop thread and return its result (direct call if not running)."""
        if self._thread is None or not self._thread.is_alive() or self.in_loop:
            return fn()
        done = threading.Event()
        box: list[Any] = []

        def run() -> None:
            try:
                box.append(fn())
            finally:
                done.set()

        self.call_soon(run)
        done.wait(timeout_s)
        return box[0] if box else None

    def add_ticker(self, fn: Callable[[float, float], None]) -> None:
        """``fn(now_monotonic_s, dt_s)`` every ``tick_s`` on the loop thread."""
        self._tickers.append(fn)

    def remove_ticker(self, fn: Callable[[float, float], None]) -> None:
        with contextlib.suppress(ValueError):
            self._tickers.remove(fn)

    def register(self, sock: socket.socket, events: int, handler: Callable[[int], None]) -> None:
        self._sel.register(sock, events, handler)

    def modify(self, sock: socket.socket, events: int, handler: Callable[[int], None]) -> None:
        self._sel.modify(sock, events, handler)

    def unregister(self, sock: socket.socket) -> None:
        with contextlib.suppress(KeyError, ValueError, OSError):
            self._sel.unregister(sock)

    def close(self) -> None:
        self._stop = True
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        if self._thread is not None and not self.in_loop:
            self._thread.join(timeout=1.0)
        self._thread = None
        with contextlib.suppress(OSError):
            self._sel.close()
        self._wake_r.close()
        self._wake_w.close()

    def _run(self) -> None:
        last_tick = time.monotonic()
        next_tick = last_tick + self.tick_s
        while not self._stop:
            timeout = max(0.0, next_tick - time.monotonic())
            try:
                events = self._sel.select(timeout)
            except (OSError, ValueError):
                if self._stop:
                    break
                raise
            for key, mask in events:
                if key.data is None:
                    with contextlib.suppress(OSError):
                        self._wake_r.recv(4096)
                    continue
                self._guard(lambda k=key, m=mask: k.data(m))
            if self._calls:
                with self._calls_lock:
                    calls, self._calls = self._calls, []
                for fn in calls:
                    self._guard(fn)
            now = time.monotonic()
            if now >= next_tick:
                dt = now - last_tick
                last_tick = now
                next_tick = now + self.tick_s
                for tk in list(self._tickers):
                    self._guard(lambda t=tk, n=now, d=dt: t(n, d))

    def _guard(self, fn: Callable[[], None]) -> None:
        try:
            fn()
        except Exception as exc:  # one bad handler must not stop every vehicle
            self.errors += 1
            self.last_error = repr(exc)


__all__ = ["IoLoop"]
