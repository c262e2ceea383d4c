"""Rounds for one real companion flying a real ArduCopter SITL vehicle, without the simhost.

:class:`SitlRig` holds one SITL instance with SERIAL1 on a socat pty pair (the companion's
serial link; SERIAL2 on TCP for the same over TCP), an in-process Zenoh router, a ground station
on SERIAL0 (take-off) and the test's side of the bus. :meth:`SitlRig.fly_rounds` plays the
conductor and the bearing sensor for drone ``UAV``: each round it announces a predict round,
measures the bearings where the vehicle is (its LOCAL_POSITION_NED, through the ground station,
placed in the formation frame at ``ORIGIN_XY``), waits for the companion's round report and for
the vehicle to settle at the target; a round the companion skipped (its vehicle not ready, e.g.
during a link outage) is announced again, counted in ``resent``.

Used by ``tests/simulation/test_sitl_companion.py`` and ``benchmarks/serial_link.py``.
"""

from __future__ import annotations

import contextlib
import math
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from protocol import keys, zenoh_session
from protocol.geometry import PAPER_FORMATION
from protocol.messages import (
    Bearing,
    BearingObservation,
    CompanionStatus,
    RoundAnnouncement,
    decode,
    encode,
)
from simhost.sensor import SensorModel
from tests.support.ardusitl import GroundStation, PtyPair, Sitl
from tests.support.ports import free_port

RUN = "sitl"
UAV = 3
SYSID = UAV + 1
ALT_M = 10.0
F = PAPER_FORMATION
# the vehicle's home (local NED origin) in the formation frame: 3.6 m from its desired place
ORIGIN_XY = F.desired_xy(UAV) + np.array([3.0, -2.0])
EMITTERS = ((0, 1, 5), (0, 1, 4, 7), (0, 1, 6), (0, 1, 4), (0, 1, 7), (0, 1, 5, 6))
ROOT = Path(__file__).resolve().parents[2]


@dataclass
class RoundFigure:
    round: int
    state: str
    report_s: float  # announcement to the companion's round report (wall)
    settle_s: float  # report to the vehicle settled at the target (wall)
    resent: int  # announcements again after a skipped round
    target_ned: tuple[float, float, float] | None
    error_after_m: float  # distance of the vehicle to its desired place, settled


@dataclass
class Flight:
    rounds: list[RoundFigure] = field(default_factory=list)

    @property
    def final_error_m(self) -> float:
        return self.rounds[-1].error_after_m

    def summary(self) -> dict[str, Any]:
        return {
            "rounds": len(self.rounds),
            "final_error_m": round(self.final_error_m, 4),
            "report_s": [round(r.report_s, 3) for r in self.rounds],
            "settle_s": [round(r.settle_s, 2) for r in self.rounds],
            "resent": sum(r.resent for r in self.rounds),
            "targets_ned": [r.target_ned for r in self.rounds],
        }


class Companion:
    """An ``emcon-companion`` child process (JSON-lines log in a file)."""

    def __init__(self, args: list[str], log_path: Path) -> None:
        self.log_path = log_path
        with log_path.open("ab") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "companion.cli", *args],
                stdout=subprocess.DEVNULL,
                stderr=log,
                cwd=ROOT,
                start_new_session=True,
            )

    def events(self, name: str | None = None) -> list[dict[str, Any]]:
        import json

        out = []
        for line in self.log_path.read_text(errors="replace").splitlines():
            with contextlib.suppress(ValueError):
                e = json.loads(line)
                if name is None or e.get("event") == name:
                    out.append(e)
        return out

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode


class SitlRig:
    """See the module docstring. ``close()`` ends what it started, by pid."""

    def __init__(self, directory: Path | None = None, speedup: float = 3.0) -> None:
        self.dir = directory or Path(tempfile.mkdtemp(prefix="emcon-sitl-"))
        self._closers: list[Callable[[], None]] = []
        try:
            self.pty = PtyPair(self.dir)
            self._closers.append(self.pty.close)
            self.sitl = Sitl(
                self.dir / "sitl",
                speedup=speedup,
                sysid=SYSID,
                serial1=f"uart:{self.pty.a}:921600",
            )
            self._closers.append(self.sitl.close)
            self.zenoh_endpoint = zenoh_session.tcp_endpoint(free_port())
            router = zenoh_session.open_router(self.zenoh_endpoint)
            self._closers.append(router.close)
            self.session = zenoh_session.open_client(self.zenoh_endpoint)
            self._closers.append(self.session.close)
            self.gcs = GroundStation(self.sitl.serial0, SYSID)
            self._closers.append(self.gcs.close)
        except BaseException:
            self.close()
            raise
        self.statuses: list[CompanionStatus] = []
        self._lock = threading.Lock()
        block = zenoh.CongestionControl.BLOCK
        self._sub = self.session.declare_subscriber(keys.status_key(RUN, UAV), self._on_status)
        self.round_pub = self.session.declare_publisher(
            keys.round_key(RUN), congestion_control=block
        )
        self.obs_pub = self.session.declare_publisher(
            keys.bearings_key(RUN, UAV), congestion_control=block
        )
        self.model = SensorModel(seed=7)
        self.next_round = 0
        self.companions: list[Companion] = []

    # ---- the URLs of the companion's two links
    @property
    def serial_url(self) -> str:
        return f"serial:{self.pty.b}:921600"

    @property
    def tcp_url(self) -> str:
        return self.sitl.serial2

    def companion_args(self, mavlink: str, *extra: str) -> list[str]:
        return [
            "--uav",
            str(UAV),
            "--mavlink",
            mavlink,
            "--zenoh-connect",
            self.zenoh_endpoint,
            "--run",
            RUN,
            "--explore",
            "predict",
            "--altitude-m",
            f"{ALT_M:g}",
            "--log-level",
            "debug",
            *extra,
        ]

    def start_companion(self, mavlink: str, *extra: str) -> Companion:
        n = len(self.companions)
        c = Companion(self.companion_args(mavlink, *extra), self.dir / f"companion-{n}.jsonl")
        self.companions.append(c)
        return c

    # ---- the vehicle
    def take_off(self) -> float:
        """Streams, EKF, GUIDED, arm, take off (once); seconds from the SITL's start."""
        st = self.gcs.link.state
        if st is not None and st.armed and st.position_ned and -st.position_ned[2] > 9.0:
            return 0.0
        self.gcs.ask_streams()
        self.gcs.wait_ekf()
        self.gcs.take_off(ALT_M)
        self.gcs.wait_settled((0.0, 0.0), tol_m=0.5, timeout_s=30.0)
        return time.monotonic() - self.sitl.started_s

    def vehicle_xy(self) -> np.ndarray:
        """Where the vehicle is in the formation frame (its EKF position)."""
        n, e, _ = self.gcs.position_ned()
        return ORIGIN_XY + np.array([e, n])

    def error_m(self) -> float:
        return float(np.hypot(*(self.vehicle_xy() - F.desired_xy(UAV))))

    def fly_to_start(self, local_ne: tuple[float, float] = (0.0, 0.0)) -> None:
        """The ground station puts the vehicle back at ``local_ne`` (GUIDED target)."""
        self.gcs.link.send_position_target(local_ne[0], local_ne[1], -ALT_M)
        self.gcs.link.clear_target()
        self.gcs.wait_settled(local_ne, tol_m=0.1, timeout_s=30.0)

    # ---- the bus
    def _on_status(self, sample: zenoh.Sample) -> None:
        st = decode(sample.payload.to_bytes(), CompanionStatus)
        with self._lock:
            self.statuses.append(st)

    def last_status(self) -> CompanionStatus | None:
        with self._lock:
            return self.statuses[-1] if self.statuses else None

    def wait_status(
        self, pred: Callable[[CompanionStatus], bool], timeout_s: float, since: int = 0
    ) -> CompanionStatus:
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                for s in self.statuses[since:]:
                    if pred(s):
                        return s
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"no matching status within {timeout_s} s; last {self.last_status()}"
                )
            time.sleep(0.02)

    def wait_ready(self, timeout_s: float = 40.0) -> CompanionStatus:
        """The companion's status says idle (its vehicle ready) and the bus matches."""
        for pub in (self.round_pub, self.obs_pub):
            deadline = time.monotonic() + timeout_s
            while not pub.matching_status.matching and time.monotonic() < deadline:
                time.sleep(0.02)
        n = len(self.statuses)
        return self.wait_status(lambda s: s.state in ("idle", "done"), timeout_s, since=n)

    def observation(self, ann: RoundAnnouncement) -> BearingObservation:
        tracks = self.model.tracks(ann.round, ann.emitters)
        em = {k: F.desired_xy(k) for k in ann.emitters}
        readings = self.model.observe(UAV, self.vehicle_xy(), em, tracks)
        return BearingObservation(
            UAV,
            ann.round,
            0,
            time.time(),
            tuple(Bearing(r.track, r.emitter, r.bearing_rad) for r in readings),
        )

    def fly_rounds(
        self,
        n: int,
        *,
        settle_tol_m: float = 0.05,
        round_timeout_s: float = 20.0,
        between: Callable[[int], None] | None = None,
    ) -> Flight:
        """``n`` predict rounds (see the module docstring); ``between(i)`` runs after round i."""
        flight = Flight()
        for i in range(n):
            r = self.next_round
            self.next_round += 1
            emitters = EMITTERS[r % len(EMITTERS)]
            ann = RoundAnnouncement(RUN, r, emitters, (UAV,), "predict", r, 10.0, altitude_m=ALT_M)
            resent = 0
            deadline = time.monotonic() + round_timeout_s
            while True:
                t0 = time.monotonic()
                since = len(self.statuses)
                self.round_pub.put(encode(ann))
                self.obs_pub.put(encode(self.observation(ann)))
                st = self.wait_status(
                    lambda s, r=r: s.round == r and s.state != "busy" and s.state != "idle",
                    max(1.0, deadline - time.monotonic()),
                    since=since,
                )
                if st.is_round_report:
                    break
                resent += 1  # skipped (vehicle not ready): announce it again shortly
                time.sleep(0.5)
                if time.monotonic() > deadline:
                    raise AssertionError(f"round {r} not flown within {round_timeout_s} s: {st}")
            t_report = time.monotonic()
            target = st.target_ned
            if st.state == "done" and target is not None:
                self.gcs.wait_settled((target[0], target[1]), tol_m=settle_tol_m, timeout_s=30.0)
            flight.rounds.append(
                RoundFigure(
                    round=r,
                    state=st.state,
                    report_s=t_report - t0,
                    settle_s=time.monotonic() - t_report,
                    resent=resent,
                    target_ned=target,
                    error_after_m=self.error_m(),
                )
            )
            if between is not None:
                between(i)
        return flight

    def stop_companions(self) -> None:
        """Stop every companion still running (SIGTERM, then kill)."""
        for c in self.companions:
            if c.proc.poll() is None:
                c.stop(timeout_s=2.0)

    def close(self) -> None:
        for c in getattr(self, "companions", []):
            c.stop(timeout_s=2.0)
        for close in reversed(self._closers):
            with contextlib.suppress(Exception):
                close()
        self._closers.clear()


def distance(a: tuple[float, ...] | None, b: tuple[float, ...] | None) -> float:
    if a is None or b is None:
        return math.inf
    return math.dist(a[:2], b[:2])


__all__ = ["ALT_M", "RUN", "SYSID", "UAV", "Companion", "Flight", "SitlRig", "distance"]
