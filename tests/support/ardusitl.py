"""The real ArduCopter SITL for tests: the binary, one instance, a pty pair, a ground station.

* :func:`sitl_binary` finds ``arducopter`` ($EMCON_SITL_BINARY, else ``../shared/sitl/arducopter``
  from the project root); :func:`skip_reason` says why a test cannot run (no binary, no socat).
* :class:`Sitl` runs one instance in its own directory on free ports (``--base-port B``:
  SERIAL0 = TCP B, SERIAL2 = TCP B + 3; ``--rc-in-port``), SERIAL1 on a serial device when
  given; ended by its pid.
* :class:`PtyPair` is ``socat -d -d pty,raw,echo=0,link=A pty,raw,echo=0,link=B`` (SITL on A,
  the companion on B); :meth:`PtyPair.pull` ends socat (both ends vanish, as an unplugged USB
  adapter), :meth:`PtyPair.plug` starts it again on the same paths.
* :class:`GroundStation` does what a ground station does before a companion flies: asks for the
  streams, waits for EKF_STATUS_REPORT's absolute position, GUIDED, arm, NAV_TAKEOFF.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

from protocol.mavlink import MavlinkLink
from tests.support.ports import free_port

ROOT = Path(__file__).resolve().parents[2]
MSG_EKF_STATUS_REPORT = 193
MSG_LOCAL_POSITION_NED = 32
MSG_SIMSTATE = 164
EKF_READY = 0x10 | 0x200  # horizontal position absolute, and predicted absolute
EKF_CONST_POS_MODE = 0x80


def sitl_binary() -> Path | None:
    env = os.environ.get("EMCON_SITL_BINARY")
    for cand in (Path(env) if env else None, ROOT.parent / "shared" / "sitl" / "arducopter"):
        if cand is not None and cand.is_file() and os.access(cand, os.X_OK):
            return cand
    return None


def skip_reason(*, socat: bool = False) -> str | None:
    """Why a SITL test cannot run here, or None."""
    if sitl_binary() is None:
        return (
            "no ArduCopter SITL binary (set EMCON_SITL_BINARY or put it at "
            f"{ROOT.parent / 'shared' / 'sitl' / 'arducopter'})"
        )
    if socat and shutil.which("socat") is None:
        return "socat is not installed (apt-get install socat): no pty pair for a serial link"
    return None


def _free_base() -> int:
    """A base port B with B .. B + 3 free (SERIAL0..2)."""
    for _ in range(200):
        b = free_port()
        if b < 60000 and all(_bindable(b + i) for i in range(4)):
            return b
    raise RuntimeError("no four free consecutive ports")


def _bindable(port: int) -> bool:
    import socket

    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


class PtyPair:
    """A socat pty pair at ``a`` and ``b`` (see the module docstring)."""

    def __init__(self, directory: Path) -> None:
        self.a = directory / "pty-fc"
        self.b = directory / "pty-companion"
        self.log = directory / "socat.log"
        self.proc: subprocess.Popen[bytes] | None = None
        self.plug()

    def plug(self, timeout_s: float = 5.0) -> None:
        assert self.proc is None
        with self.log.open("ab") as out:
            self.proc = subprocess.Popen(
                [
                    "socat",
                    "-d",
                    "-d",
                    f"pty,raw,echo=0,link={self.a}",
                    f"pty,raw,echo=0,link={self.b}",
                ],
                stdout=out,
                stderr=out,
            )
        deadline = time.monotonic() + timeout_s
        while not (self.a.exists() and self.b.exists()):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError(f"socat made no pty pair: {self.log.read_text()[-500:]}")
            time.sleep(0.02)

    def pull(self) -> None:
        p, self.proc = self.proc, None
        if p is None:
            return
        p.terminate()
        try:
            p.wait(3.0)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        for link in (self.a, self.b):  # socat removes them; make sure
            with contextlib.suppress(FileNotFoundError):
                link.unlink()

    def close(self) -> None:
        self.pull()


class Sitl:
    """One ArduCopter SITL instance (see the module docstring)."""

    def __init__(
        self,
        directory: Path,
        *,
        speedup: float = 3.0,
        sysid: int = 1,
        serial1: str | None = None,
        home: str = "-35.363261,149.165230,584,0",
    ) -> None:
        binary = sitl_binary()
        if binary is None:
            raise RuntimeError(skip_reason())
        self.dir = directory
        self.dir.mkdir(parents=True, exist_ok=True)
        self.base = _free_base()
        self.rc_in = free_port()
        self.sysid = sysid
        self.speedup = speedup
        args = [
            str(binary),
            "--model",
            "+",
            "--speedup",
            f"{speedup:g}",
            "--defaults",
            str(binary.parent / "copter.parm"),
            "-w",
            "--base-port",
            str(self.base),
            "--rc-in-port",
            str(self.rc_in),
            "-I",
            "0",
            "--sysid",
            str(sysid),
            "--home",
            home,
            "--serial0",
            "tcp:0",
        ]
        if serial1 is not None:
            args += ["--serial1", serial1]
        self.log = self.dir / "sitl.log"
        with self.log.open("wb") as out:
            self.proc = subprocess.Popen(args, cwd=self.dir, stdout=out, stderr=out)
        self.started_s = time.monotonic()

    @property
    def serial0(self) -> str:
        return f"tcp:127.0.0.1:{self.base}"

    @property
    def serial2(self) -> str:
        return f"tcp:127.0.0.1:{self.base + 3}"

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(3.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


class GroundStation:
    """A GCS link (sysid 255, compid 190) on SERIAL0: streams, EKF wait, take-off."""

    def __init__(self, url: str, sysid: int) -> None:
        self.link = MavlinkLink(
            url, source_system=255, source_component=190, target_system=sysid, is_gcs=True
        )
        self.ekf_flags: int | None = None
        self.simstate: Any = None
        self._lock = threading.Lock()
        self.link.add_listener(self._on)
        self.link.start()

    def _on(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "EKF_STATUS_REPORT":
            self.ekf_flags = int(msg.flags)
        elif t == "SIMSTATE":
            with self._lock:
                self.simstate = msg

    def ask_streams(self) -> None:
        self.link.wait_vehicle(30.0)
        for mid, us in ((MSG_EKF_STATUS_REPORT, 200_000), (MSG_LOCAL_POSITION_NED, 100_000)):
            with contextlib.suppress(TimeoutError):
                self.link.request_message_interval(mid, us)

    def ekf_ready(self) -> bool:
        f = self.ekf_flags
        return f is not None and f & EKF_READY == EKF_READY and not f & EKF_CONST_POS_MODE

    def wait_ekf(self, timeout_s: float = 90.0) -> float:
        deadline = time.monotonic() + timeout_s
        while not self.ekf_ready():
            if time.monotonic() > deadline:
                raise TimeoutError(f"EKF not ready within {timeout_s} s (flags {self.ekf_flags})")
            time.sleep(0.1)
        return time.monotonic()

    def take_off(self, altitude_m: float, timeout_s: float = 60.0) -> None:
        """GUIDED, arm (retried while pre-arm checks refuse), NAV_TAKEOFF, climb to 95 %."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.link.set_mode("GUIDED", timeout_s=3.0)
            if self.link.arm(timeout_s=3.0) == 0:
                break
            if time.monotonic() > deadline:
                raise TimeoutError("the vehicle refused to arm")
            time.sleep(1.0)
        assert self.link.takeoff(altitude_m, timeout_s=3.0) == 0
        self.wait_altitude(altitude_m, deadline - time.monotonic())

    def wait_altitude(self, altitude_m: float, timeout_s: float) -> None:
        self.link.wait_state(
            lambda s: s.position_ned is not None and -s.position_ned[2] > 0.95 * altitude_m,
            max(1.0, timeout_s),
        )

    def position_ned(self) -> tuple[float, float, float]:
        st = self.link.state
        assert st is not None and st.position_ned is not None
        return st.position_ned

    def wait_settled(
        self, target_ne: tuple[float, float], tol_m: float = 0.15, timeout_s: float = 30.0
    ) -> float:
        """Wait until LOCAL_POSITION_NED is within ``tol_m`` of ``target_ne`` and slow
        (< 0.1 m/s); the distance then. TimeoutError naming the last position otherwise."""
        deadline = time.monotonic() + timeout_s
        while True:
            st = self.link.state
            if st is not None and st.position_ned is not None and st.velocity_ned is not None:
                n, e, _ = st.position_ned
                d = ((n - target_ne[0]) ** 2 + (e - target_ne[1]) ** 2) ** 0.5
                v = (st.velocity_ned[0] ** 2 + st.velocity_ned[1] ** 2) ** 0.5
                if d < tol_m and v < 0.1:
                    return d
            if time.monotonic() > deadline:
                raise TimeoutError(f"not settled at {target_ne} within {timeout_s} s: {st}")
            time.sleep(0.05)

    def close(self) -> None:
        self.link.close()


__all__ = ["GroundStation", "PtyPair", "Sitl", "sitl_binary", "skip_reason"]
