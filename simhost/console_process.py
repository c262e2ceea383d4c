"""A child process of the simhost with a console: started in its own working directory with its
stdout and stderr in ``console.log`` there, ended by its own pid (SIGTERM, then SIGKILL), never by
name, and sent SIGTERM by the kernel when the simhost dies however it dies (``PR_SET_PDEATHSIG``).
The real autopilots (:class:`simhost.sitl.process.SitlProcess`,
:class:`simhost.px4sitl.process.Px4Process`) are such processes.
"""

from __future__ import annotations

import contextlib
import errno
import signal
import subprocess
from pathlib import Path
from typing import IO


def die_with_parent() -> None:
    """In the child before exec: SIGTERM when the simhost dies (Linux PR_SET_PDEATHSIG), so no
    autopilot outlives a killed mission."""
    import ctypes

    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


class ConsoleProcess:
    """One child process with its console (module docstring); :meth:`spawn` starts it."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = Path(workdir)
        self.proc: subprocess.Popen[bytes] | None = None
        self._console: IO[bytes] | None = None

    @property
    def console_path(self) -> Path:
        return self.workdir / "console.log"

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def spawn(
        self, cmd: list[str], *, env: dict[str, str] | None = None, new_session: bool = False
    ) -> int:
        """Start ``cmd`` in the working directory; its pid. ``new_session``: no terminal signals
        from the mission's shell."""
        self.workdir.mkdir(parents=True, exist_ok=True)
        self._console = self.console_path.open("wb")
        self.proc = subprocess.Popen(
            cmd,
            cwd=self.workdir,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=self._console,
            stderr=subprocess.STDOUT,
            start_new_session=new_session,
            preexec_fn=die_with_parent,  # before exec: only prctl
        )
        return self.proc.pid

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def returncode(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def terminate(self) -> None:
        """SIGTERM by pid, not waiting (a fleet ends all its processes in parallel)."""
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGTERM)

    def stop(self, timeout_s: float = 3.0) -> None:
        """SIGTERM by pid, SIGKILL after ``timeout_s``; the console closed; idempotent."""
        p = self.proc
        if p is not None and p.poll() is None:
            self.terminate()
            try:
                p.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    p.kill()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.wait(timeout=5.0)
        if self._console is not None:
            self._console.close()
            self._console = None

    def console_tail(self, lines: int = 15) -> str:
        """The last lines of the console (for an error message)."""
        try:
            text = self.console_path.read_text(errors="replace")
        except OSError as exc:
            return f"(no console: {exc.strerror or errno.errorcode.get(exc.errno or 0, '')})"
        return "\n".join(text.splitlines()[-lines:])
