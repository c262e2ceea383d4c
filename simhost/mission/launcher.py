"""Companion child processes: their command line and a launcher that starts, kills and stops them.

Each companion's stdout and stderr (its JSON log, :mod:`companion.logs`) go to
``companion-K.log`` in the mission's output directory; a restarted companion appends.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import IO, Any

from protocol.formation_spec import formation_spec
from protocol.geometry import PAPER_FORMATION, Formation
from simhost.events import EventLog


def companion_command(
    k: int,
    *,
    run: str,
    mavlink_url: str,
    zenoh_connect: str,
    signing_key_file: str | None,
    search: dict[str, Any] | None = None,
    formation: Formation = PAPER_FORMATION,
    extra: Sequence[str] = (),
) -> list[str]:
    """The ``emcon-companion`` command line of drone ``k`` (run as ``python -m companion.cli``).

    ``search`` (a :class:`companion.peje.SearchParams` as a dict) makes the companion search the
    way the planner simulated it; ``formation`` goes as its canonical spec
    (:func:`~protocol.formation_spec.formation_spec`: ``circle:N:R`` or inline JSON), which the
    companion parses back to an equal formation.
    """
    cmd = [
        sys.executable,
        "-m",
        "companion.cli",
        "--uav",
        str(k),
        "--run",
        run,
        "--mavlink",
        mavlink_url,
        "--zenoh-connect",
        zenoh_connect,
        "--formation",
        formation_spec(formation),
    ]
    if search:
        for flag, name in (
            ("--grid-w", "w"),
            ("--grid-h", "h"),
            ("--step0-m", "step0_m"),
            ("--n-inter", "n_inter"),
            ("--eta-inter", "eta_inter"),
            ("--eta-outer", "eta_outer"),
        ):
            cmd += [flag, repr(search[name])]
    if signing_key_file:
        cmd += ["--signing-key", signing_key_file]
    return cmd + list(extra)


class CompanionLauncher:
    """Starts companion ``k`` with ``command(k)``; kills one (SIGKILL: a crash, no goodbye);
    stops all (SIGTERM, then SIGKILL after ``stop_timeout_s``) on :meth:`close`."""

    def __init__(
        self,
        out_dir: Path,
        command: Callable[[int], list[str]],
        events: EventLog,
        *,
        stop_timeout_s: float = 5.0,
    ) -> None:
        self.out_dir = Path(out_dir)
        self._command = command
        self._events = events
        self._stop_timeout_s = stop_timeout_s
        self.children: list[subprocess.Popen[bytes]] = []  # every process started, in order
        self.by_uav: dict[int, subprocess.Popen[bytes]] = {}  # the latest of each drone
        self._logs: list[IO[bytes]] = []

    def log_path(self, k: int) -> Path:
        return self.out_dir / f"companion-{k}.log"

    def reset_logs(self, ids: Iterable[int]) -> None:
        """Empty the logs of ``ids`` (a fresh mission in a used directory)."""
        for k in ids:
            self.log_path(k).write_bytes(b"")

    def spawn(self, k: int) -> int:
        """Start companion ``k``; its pid (logged as ``companion_spawned``)."""
        log_fh = self.log_path(k).open("ab")
        self._logs.append(log_fh)
        cmd = self._command(k)
        proc = subprocess.Popen(
            cmd, stdout=log_fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
        )
        self.children.append(proc)
        self.by_uav[k] = proc
        self._events.log("companion_spawned", uav=k, pid=proc.pid, cmd=cmd)
        return proc.pid

    def kill(self, k: int) -> int | None:
        """SIGKILL companion ``k`` (no goodbye, no liveliness undeclare); its pid, or None if it
        was not running."""
        proc = self.by_uav.get(k)
        if proc is None or proc.poll() is not None:
            return None
        proc.kill()
        proc.wait(5.0)
        self._events.log("companion_killed", uav=k, pid=proc.pid)
        return proc.pid

    def _signal(self, k: int, sig: signal.Signals, event: str) -> int | None:
        proc = self.by_uav.get(k)
        if proc is None or proc.poll() is not None:
            return None
        proc.send_signal(sig)
        self._events.log(event, uav=k, pid=proc.pid)
        return proc.pid

    def pause(self, k: int) -> int | None:
        """SIGSTOP companion ``k`` (it stalls: no thread runs until :meth:`resume`)."""
        return self._signal(k, signal.SIGSTOP, "companion_paused")

    def resume(self, k: int) -> int | None:
        """SIGCONT companion ``k``."""
        return self._signal(k, signal.SIGCONT, "companion_resumed")

    def exit_codes(self, ids: Iterable[int]) -> dict[int, int] | None:
        """``{uav: exit code}`` when the latest companion of every drone in ``ids`` has been
        started and has exited (none of them can still come up); None otherwise."""
        codes: dict[int, int] = {}
        for k in ids:
            proc = self.by_uav.get(k)
            code = proc.poll() if proc is not None else None
            if code is None:
                return None
            codes[k] = code
        return codes

    def exited(self) -> list[list[str]]:
        """Command lines of the children that have exited."""
        return [list(p.args) for p in self.children if p.poll() is not None]  # type: ignore[arg-type]

    def stop_all(self) -> None:
        """SIGTERM every running child, SIGKILL those still running after the timeout."""
        for p in self.children:
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)  # a stalled (SIGSTOPped) child must see SIGTERM
                p.terminate()
        deadline = time.monotonic() + self._stop_timeout_s
        for p in self.children:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5.0)

    def close(self) -> None:
        """Stop every child and close their log files."""
        self.stop_all()
        for fh in self._logs:
            fh.close()
        self._logs.clear()

    def __enter__(self) -> CompanionLauncher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
