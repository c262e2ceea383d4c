"""One PX4 SITL (SIH) process: its folder, its instance number, its ports, its console.

The PX4 build is the user's own folder holding ``bin/px4`` and ``etc/`` (``--px4-dir`` or
``$EMCON_PX4_DIR``; ``make px4_sitl_default`` gives ``build/px4_sitl_default/`` with both,
docs/sitl.md). Each instance runs in its own working directory (``eeprom/`` parameters,
``dataman``, ``log/``, ``console.log``) with ``-i N``:

* **N is unique on the machine**: PX4 makes ``/tmp/px4-sock-N`` and ``/tmp/px4_lock-N`` (shared
  by every network namespace). :func:`claim_instances` picks free N in
  :data:`INSTANCE_RANGE`: nobody holds ``/tmp/px4_lock-N`` (a ``flock`` probe), none of its UDP
  ports is bound, and our own claim file ``/tmp/px4-emcon-claim-N`` (O_EXCL, holding our pid;
  a dead pid's claim is taken over) so that missions and tests side by side never pick the same
  N. :meth:`Px4Process.stop` removes the claim and PX4's sock/lock files of its N.
* **Our own MAVLink links** (:func:`mavlink_rc`): PX4's start script sources
  ``px4-rc.mavlink`` from ``$PATH`` first (``rcS``: "user defined mavlink streams for instances
  can be in PATH"), and ``px4-rc.params`` likewise (:func:`params_rc`, before the commander
  starts: ``MAV_SYS_ID`` = the project's ``sysid_of(k)``, rcS forced N + 1 before, plus the
  fleet's boot parameters); each instance gets its own in ``<workdir>/rc/``, starting: the ground
  station link (UDP listen ``18570 + N``, sends to ``18470 + N``: the conductor), the onboard
  link (listen ``14580 + N``, sends to ``14540 + N``: the companion; the stock script sends every
  N >= 10 to 14549, which would mix the companions), the SIH truth link (listen ``19450 + N``,
  sends HIL_STATE_QUATERNION at 25 Hz to ``19410 + N``), a spare link for a user's ground station or
  MAVSDK (listen ``18670 + N``, sends to ``18370 + N``). The ground station link sends HEARTBEAT
  at 10 Hz (PX4's 1 Hz would time a mode change only to the second).
* **Home** at the drone's formation start: ``PX4_HOME_LAT`` / ``PX4_HOME_LON`` (the start
  script's ``param set SIH_LOC_LAT0/LON0``: integers in 1e-7 degree on this build,
  :mod:`simhost.px4sitl.geodesy`); the ground altitude is PX4's default (``SIH_LOC_H0``).

Ended by its own pid (SIGTERM: PX4 exits cleanly; SIGKILL after 5 s), never by name.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import re
import socket
from dataclasses import dataclass
from pathlib import Path

from simhost.console_process import ConsoleProcess

ENV_PX4_DIR = "EMCON_PX4_DIR"
#: instance numbers this project uses: 11..39 keep 14540 + N clear of 14550 (QGroundControl's)
#: and of every 14580 + M; 0-9 are left to people running PX4 by hand
INSTANCE_RANGE = range(11, 40)
CLAIM_FMT = "/tmp/px4-emcon-claim-{n}"
LOCK_FMT = "/tmp/px4_lock-{n}"
SOCK_FMT = "/tmp/px4-sock-{n}"

#: PX4's ready time is 34-35 s on an idle 2-core machine (README); at a load of 30 it is longer
DEFAULT_BOOT_TIMEOUT_S = 180.0


class Px4DirError(ValueError):
    """No usable PX4 folder; the message names the path and what is wrong."""


def resolve_px4_dir(path: str | None) -> Path:
    """The PX4 folder: ``path``, else ``$EMCON_PX4_DIR``; :class:`Px4DirError` naming it when
    it lacks an executable ``bin/px4`` or ``etc/init.d-posix/rcS``."""
    given = path or os.environ.get(ENV_PX4_DIR)
    if not given:
        raise Px4DirError(
            "--vehicles px4-sitl needs a PX4 SITL build: give --px4-dir DIR (holding bin/px4 and "
            f"etc/) or set ${ENV_PX4_DIR} (build it: docs/sitl.md)"
        )
    d = Path(given).expanduser()
    px4 = d / "bin" / "px4"
    if not px4.is_file() or not os.access(px4, os.X_OK):
        raise Px4DirError(f"PX4 folder {str(d)!r}: no executable bin/px4")
    if not (d / "etc" / "init.d-posix" / "rcS").is_file():
        raise Px4DirError(f"PX4 folder {str(d)!r}: no etc/init.d-posix/rcS")
    return d.resolve()


@dataclass(frozen=True)
class Px4Ports:
    """UDP ports of instance ``n`` (module docstring)."""

    n: int

    @property
    def gcs_local(self) -> int:
        return 18570 + self.n

    @property
    def gcs_remote(self) -> int:
        return 18470 + self.n

    @property
    def onboard_local(self) -> int:
        return 14580 + self.n

    @property
    def onboard_remote(self) -> int:
        return 14540 + self.n

    @property
    def spare_local(self) -> int:
        """A user's ground station or MAVSDK (PX4 listens here)."""
        return 18670 + self.n

    @property
    def spare_remote(self) -> int:
        return 18370 + self.n

    @property
    def sih_local(self) -> int:
        return 19450 + self.n

    @property
    def sih_remote(self) -> int:
        return 19410 + self.n

    def all(self) -> tuple[int, ...]:
        return (
            self.gcs_local,
            self.gcs_remote,
            self.onboard_local,
            self.onboard_remote,
            self.sih_local,
            self.sih_remote,
            self.spare_local,
            self.spare_remote,
        )


def _udp_free(port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def _lock_free(n: int) -> bool:
    """Nobody holds PX4's lock of instance ``n`` (a running PX4 flocks it)."""
    path = LOCK_FMT.format(n=n)
    if not os.path.exists(path):
        return True
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _claim(n: int) -> bool:
    path = CLAIM_FMT.format(n=n)
    for _ in range(2):
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            try:
                pid = int(Path(path).read_text().strip() or "0")
            except (OSError, ValueError):
                return False
            if pid and _pid_alive(pid):
                return False
            with contextlib.suppress(OSError):  # a dead run's claim
                os.unlink(path)
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return True
    return False


def release_instance(n: int) -> None:
    """Our claim of ``n`` and PX4's sock/lock files of ``n`` (after its process ended)."""
    for fmt in (CLAIM_FMT, SOCK_FMT, LOCK_FMT):
        with contextlib.suppress(OSError):
            os.unlink(fmt.format(n=n))


def claim_instances(count: int, rng: random.Random | None = None) -> list[int]:
    """``count`` free instance numbers (module docstring), claimed for this process."""
    rng = rng or random.Random()
    order = list(INSTANCE_RANGE)
    rng.shuffle(order)
    got: list[int] = []
    for n in order:
        if len(got) == count:
            break
        if not _lock_free(n) or not all(_udp_free(p) for p in Px4Ports(n).all()):
            continue
        if _claim(n):
            if _lock_free(n):
                got.append(n)
            else:
                os.unlink(CLAIM_FMT.format(n=n))
    if len(got) < count:
        for n in got:
            release_instance(n)
        raise RuntimeError(
            f"only {len(got)} free PX4 instance numbers in {INSTANCE_RANGE.start}.."
            f"{INSTANCE_RANGE.stop - 1} for {count} vehicles (others running: /tmp/px4_lock-N)"
        )
    return got


def mavlink_rc(ports: Px4Ports, sysid: int) -> str:
    """Our ``px4-rc.mavlink`` for one instance (module docstring)."""
    p = ports
    return f"""#!/bin/sh
# emcon-formation: this instance's MAVLink links (simhost/px4sitl/process.py)
# ground station (the mission's conductor)
mavlink start -x -u {p.gcs_local} -r 4000000 -f -o {p.gcs_remote}
mavlink stream -r 20 -s LOCAL_POSITION_NED -u {p.gcs_local}
mavlink stream -r 20 -s POSITION_TARGET_LOCAL_NED -u {p.gcs_local}
mavlink stream -r 4 -s GLOBAL_POSITION_INT -u {p.gcs_local}
mavlink stream -r 2 -s EXTENDED_SYS_STATE -u {p.gcs_local}
mavlink stream -r 1 -s HOME_POSITION -u {p.gcs_local}
# 10 Hz: a mode change (the offboard-loss failsafe) is seen within 0.1 s, not 1 s
mavlink stream -r 10 -s HEARTBEAT -u {p.gcs_local}
# onboard link (the companion)
mavlink start -x -u {p.onboard_local} -r 4000000 -f -m onboard -o {p.onboard_remote}
mavlink stream -r 2 -s EXTENDED_SYS_STATE -u {p.onboard_local}
mavlink stream -r 1 -s HOME_POSITION -u {p.onboard_local}
# spare: a user's ground station or MAVSDK (listen {p.spare_local}, sends to {p.spare_remote})
mavlink start -x -u {p.spare_local} -r 400000 -o {p.spare_remote}
# SIH truth
mavlink start -x -u {p.sih_local} -r 400000 -m custom -o {p.sih_remote}
mavlink stream -r 25 -s HIL_STATE_QUATERNION -u {p.sih_local}
"""


def make_module_links(px4_dir: Path, into: Path) -> int:
    """``px4-<module>`` links to ``bin/px4`` in ``into`` (first in the instance's PATH) for every
    alias of ``bin/px4-alias.sh``: PX4 dispatches on its name, and a copied folder whose
    ``bin/px4-*`` lost their links (plain files: "px4-param: Permission denied" in the console,
    nothing starts) flies with these. Returns how many were made."""
    alias = Path(px4_dir) / "bin" / "px4-alias.sh"
    target = Path(px4_dir) / "bin" / "px4"
    made = 0
    for line in alias.read_text().splitlines():
        m = re.match(r"^alias ([A-Za-z0-9_]+)=", line)
        if not m:
            continue
        link = Path(into) / f"px4-{m.group(1)}"
        if not link.is_symlink():
            with contextlib.suppress(FileNotFoundError):
                link.unlink()
            link.symlink_to(target)
        made += 1
    return made


def params_rc(sysid: int, params: dict[str, float] | None = None) -> str:
    """Our ``px4-rc.params``: sourced by rcS (from ``$PATH``) after it forced ``MAV_SYS_ID`` to
    N + 1 and before ``commander start`` (the commander reads MAV_SYS_ID once: set later, in
    ``px4-rc.mavlink``, the MAVLink links spoke as ``sysid`` but the commander ignored every
    COMMAND_LONG to it, measured), then PX4's own."""
    lines = [
        "#!/bin/sh",
        "# emcon-formation: this instance's parameters (simhost/px4sitl/process.py)",
        f"param set MAV_SYS_ID {int(sysid)}",
    ]
    for name, value in (params or {}).items():
        lines.append(f"param set {name} {value:g}")
    lines.append(". ${R}etc/init.d-posix/px4-rc.params")
    return "\n".join(lines) + "\n"


#: PX4 SITL with SIH is a real-time simulation (no lockstep): starved of CPU, its physics, EKF2
#: and controllers step late and the vehicle drifts (at nice 19 and load 20: setpoints 0.4 m
#: low, modes changed late). On a drone the autopilot has a processor of its own; here, as root,
#: a higher priority than the mission's other processes stands in for it.
PRIVILEGED_NICE = -10


def default_nice() -> int:
    """The instances' nice value: :data:`PRIVILEGED_NICE` as root (a negative nice needs it),
    else 0 (the other processes' own)."""
    return PRIVILEGED_NICE if os.geteuid() == 0 else 0


@dataclass(frozen=True)
class Px4Spec:
    """How to start one instance."""

    px4_dir: Path
    workdir: Path
    instance: int  # -i N
    sysid: int
    home_lat_e7: int  # SIH_LOC_LAT0 (an integer in 1e-7 degree)
    home_lon_e7: int
    speed_factor: float = 1.0
    model: str = "sihsim_quadx"
    nice: int = 0  # see default_nice()
    params: tuple[tuple[str, float], ...] = ()  # set at boot, before the commander starts

    @property
    def ports(self) -> Px4Ports:
        return Px4Ports(self.instance)

    def command(self) -> list[str]:
        cmd = [str(self.px4_dir / "bin" / "px4"), "-i", str(self.instance)]
        cmd += ["-d", str(self.px4_dir / "etc")]
        # nice -n adds to the caller's own: the instances get ``nice`` itself (a caller at -10
        # must not put them at -20, ahead of its own companions)
        inc = self.nice - os.getpriority(os.PRIO_PROCESS, 0)
        return ["nice", "-n", str(inc), *cmd] if inc else cmd

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        env["PATH"] = f"{self.workdir / 'rc'}:{env.get('PATH', '/usr/bin:/bin')}"
        env["PX4_SIM_MODEL"] = self.model
        env["PX4_HOME_LAT"] = str(int(self.home_lat_e7))  # the start script's SIH_LOC_LAT0
        env["PX4_HOME_LON"] = str(int(self.home_lon_e7))
        if self.speed_factor != 1.0:
            env["PX4_SIM_SPEED_FACTOR"] = f"{self.speed_factor:g}"
        else:
            env.pop("PX4_SIM_SPEED_FACTOR", None)
        return env


class Px4Process(ConsoleProcess):
    """One running instance (module docstring)."""

    def __init__(self, spec: Px4Spec) -> None:
        super().__init__(spec.workdir)
        self.spec = spec

    def start(self) -> int:
        rc = self.workdir / "rc"
        rc.mkdir(parents=True, exist_ok=True)
        (rc / "px4-rc.mavlink").write_text(mavlink_rc(self.spec.ports, self.spec.sysid))
        (rc / "px4-rc.params").write_text(params_rc(self.spec.sysid, dict(self.spec.params)))
        make_module_links(self.spec.px4_dir, rc)
        return self.spawn(self.spec.command(), env=self.spec.env(), new_session=True)

    def stop(self, timeout_s: float = 5.0) -> None:
        """SIGTERM by pid (PX4 exits cleanly), SIGKILL after ``timeout_s``; then the instance's
        /tmp files."""
        super().stop(timeout_s)
        release_instance(self.spec.instance)
