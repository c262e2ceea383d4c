"""One ArduCopter SITL process: its binary, its directory, its ports, its console.

The binary is the user's own (``--sitl-binary`` or ``$EMCON_SITL_BINARY``; docs/sitl.md says how
to build it). Each instance runs in its own directory (``eeprom.bin``, ``logs/``, ``terrain/``
and ``console.log``, its stdout and stderr) with its own ports: with ``--base-port B`` SITL puts
SERIAL0 on TCP ``B``, SERIAL1 on ``B + 2`` and SERIAL2 on ``B + 3`` (checked in ArduPilot's
``SITL_cmdline.cpp``, /work/shared/sitl/README.md), and ``--rc-in-port`` moves its RC-in UDP port
off ``5501 + 10 K``. It is ended by its own pid (SIGTERM, then SIGKILL), never by name.
"""

from __future__ import annotations

import os
import signal
from dataclasses import dataclass
from pathlib import Path

from simhost.console_process import ConsoleProcess

ENV_BINARY = "EMCON_SITL_BINARY"

#: TCP offsets of SITL's serial ports from its ``--base-port``
SERIAL_OFFSETS = {0: 0, 1: 2, 2: 3}
#: UDP offset of the RC-in port we give each instance (``--rc-in-port``)
RC_IN_OFFSET = 4


def terminate_as_interrupt() -> None:
    """Make SIGTERM (and SIGINT, even when inherited as ignored, e.g. from a background shell
    job) raise KeyboardInterrupt in the main thread, so the mission's teardown runs."""

    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


class SitlBinaryError(ValueError):
    """No usable ArduCopter SITL binary; the message names the path and what is wrong."""


def resolve_binary(path: str | None) -> Path:
    """The SITL binary: ``path``, else ``$EMCON_SITL_BINARY``; :class:`SitlBinaryError` naming it
    when missing or not executable."""
    given = path or os.environ.get(ENV_BINARY)
    if not given:
        raise SitlBinaryError(
            f"--vehicles sitl needs the ArduCopter SITL binary: give --sitl-binary PATH or set "
            f"${ENV_BINARY} (build it: docs/sitl.md)"
        )
    p = Path(given).expanduser()
    if not p.is_file():
        raise SitlBinaryError(f"SITL binary {str(p)!r} does not exist (or is not a file)")
    if not os.access(p, os.X_OK):
        raise SitlBinaryError(f"SITL binary {str(p)!r} is not executable")
    return p.resolve()


def default_defaults(binary: Path) -> Path | None:
    """``copter.parm`` beside the binary, when present (ArduPilot's default SITL parameters)."""
    parm = Path(binary).parent / "copter.parm"
    return parm if parm.is_file() else None


def serial_port(base_port: int, n: int) -> int:
    """TCP port of SERIALn of an instance started with ``--base-port base_port``."""
    return base_port + SERIAL_OFFSETS[n]


@dataclass(frozen=True)
class SitlSpec:
    """How to start one instance."""

    binary: Path
    workdir: Path
    instance: int  # -I K
    sysid: int
    base_port: int  # SERIAL0 on TCP base_port
    home: str  # LAT,LON,ALT,YAW
    speedup: float = 1.0
    defaults: Path | None = None
    model: str = "+"

    @property
    def rc_in_port(self) -> int:
        return self.base_port + RC_IN_OFFSET

    def command(self) -> list[str]:
        cmd = [
            str(self.binary),
            "--model",
            self.model,
            "--speedup",
            f"{self.speedup:g}",
        ]
        if self.defaults is not None:
            cmd += ["--defaults", str(self.defaults)]
        return [
            *cmd,
            "-w",
            "--base-port",  # before -I: SERIAL0 = B exactly
            str(self.base_port),
            "--rc-in-port",
            str(self.rc_in_port),
            "-I",
            str(self.instance),
            "--sysid",
            str(self.sysid),
            "--home",
            self.home,
            "--serial0",
            "tcp:0",  # listen without waiting for a client (stock: tcp:0:wait)
        ]  # SERIAL1 (tcp:2) and SERIAL2 (tcp:3) keep SITL's defaults


class SitlProcess(ConsoleProcess):
    """A running ArduCopter SITL (see the module docstring)."""

    def __init__(self, spec: SitlSpec) -> None:
        super().__init__(spec.workdir)
        self.spec = spec

    def start(self) -> int:
        return self.spawn(self.spec.command())
