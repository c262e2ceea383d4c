"""MAVProxy as a real child process, driven through its stdin (tests).

What works headless with MAVProxy 1.8.75: ``mavproxy.py --master URL --nodtr`` with stdin a
pipe reads one command per line (``param fetch``, ``mode RTL``, ``vehicle 2`` ...) and prints
its console to stdout; ``--non-interactive`` ignores stdin (only ``--cmd`` runs). MAVProxy does
not always exit on SIGTERM within seconds, so :meth:`MavProxy.close` kills it after 0.5 s. It
writes ``mav.tlog`` and ``mav.parm`` into its working directory (a test's tmp dir).
"""

from __future__ import annotations

import contextlib
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


def mavproxy_available() -> bool:
    return MAVPROXY.exists() or shutil.which("mavproxy.py") is not None


class MavProxy:
    """One MAVProxy process; ``lines`` is its console output so far."""

    def __init__(self, master: str, cwd: Path, *extra: str) -> None:
        exe = str(MAVPROXY) if MAVPROXY.exists() else "mavproxy.py"
        self.proc = subprocess.Popen(
            [exe, "--master", master, "--nodtr", *extra],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=cwd,
        )
        self.lines: list[tuple[float, str]] = []
        self.matched_at = 0.0  # the time of the line the last wait_for matched
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append((time.monotonic(), line.rstrip()))
                self._cond.notify_all()

    def send(self, command: str) -> float:
        """Type one command; returns the time it was sent."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return time.monotonic()

    def wait_for(self, pattern: str, timeout_s: float, since: float = 0.0) -> re.Match[str]:
        """The first console line after ``since`` matching ``pattern``; AssertionError with
        the recent output on timeout."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for t, line in self.lines:
                    if t >= since:
                        m = rx.search(line)
                        if m:
                            self.matched_at = t
                            return m
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    tail = "\n".join(line for _, line in self.lines[-30:])
                    raise AssertionError(f"MAVProxy: no line matching {pattern!r}:\n{tail}")
                self._cond.wait(min(left, 0.2))

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(0.5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        with contextlib.suppress(OSError):
            if self.proc.stdin is not None:
                self.proc.stdin.close()
        self._reader.join(2.0)


__all__ = ["MAVPROXY", "MavProxy", "mavproxy_available"]
