"""One ArduCopter SITL vehicle as the simhost sees it: truth, estimate, settling.

:class:`SitlVehicle` is what the conductor and the bearing sensor need from a vehicle
(``simhost.conductor.ConductedVehicle``, ``simhost.sensor_service.SensedVehicle``), read off the
ground station's own link (SERIAL0, MAVLink 255/``gcs_compid_of(k)``):

* :attr:`position_xy`: the simulator's **truth** (SIMSTATE, message 164: lat/lng in degE7,
  about 1.1 cm a step in north, 0.9 cm in east at the default site), in the formation frame
  (:mod:`simhost.sitl.geodesy`). The bearing sensor measures here; every round's error and the
  report's ``live_final_xy`` are these.
* :attr:`ekf_local_ned` / :attr:`ekf_xy`: the EKF's estimate (LOCAL_POSITION_NED; its origin is
  the vehicle's home, which the mission places at its formation start), what the companion sees.
* :attr:`altitude_m`: the EKF's altitude above home (-LOCAL_POSITION_NED.z), the altitude the
  mission commands and checks; the truth altitude (SIM_STATE.alt above the ground it booted
  on) is :attr:`true_altitude_m`.
* :meth:`wait_for_target`: the vehicle has applied the target (POSITION_TARGET_LOCAL_NED, the
  GUIDED target ArduCopter reports, within :data:`TARGET_MATCH_M` of it: the companion's hold
  trim may move the wire's) and is **settled** on it: by its EKF within :data:`SETTLE_POS_M` of
  the requested target horizontally and :data:`SETTLE_ALT_M` vertically, truly (SIM_STATE
  velocity) slower than :data:`SETTLE_TRUE_SPEED_M_S` and by its EKF slower than
  :data:`SETTLE_EKF_SPEED_M_S`, all for :data:`SETTLE_DWELL_S` of simulated time. Measured on
  this build: after a move ArduCopter's EKF position rests 1.5-2.5 cm from the target and its EKF
  velocity reads about 2 cm/s while the truth moves < 0.5 cm/s, so an EKF-only criterion of a
  few centimetres never fires; after a 12 m move it overshoots 0.46 m and creeps back at
  5-15 cm/s for about 5 s, which the truth-speed bound waits out (docs/sitl.md).

Largest overshoot of each move (truth, past the target along the move) is kept for the report.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Any

import numpy as np

from simhost.sitl.geodesy import GeoOrigin

MSG_SIMSTATE = 164
MSG_SIM_STATE = 108
MSG_EKF_STATUS_REPORT = 193
MSG_LOCAL_POSITION_NED = 32
MSG_POSITION_TARGET_LOCAL_NED = 85
MSG_EXTENDED_SYS_STATE = 245
MSG_GPS_GLOBAL_ORIGIN = 49
MSG_STATUSTEXT = 253
MSG_GLOBAL_POSITION_INT = 33

#: EKF_STATUS_REPORT flags meaning "horizontal position absolute" (EKF_POS_HORIZ_ABS 16) and
#: "predicted horizontal position absolute" (EKF_PRED_POS_HORIZ_ABS 512), without
#: EKF_UNINITIALIZED (1024): what a ground station waits for before GUIDED and arming
EKF_POS_HORIZ_ABS = 16
EKF_PRED_POS_HORIZ_ABS = 512
EKF_UNINITIALIZED = 1024
EKF_GPS_GLITCHING = 32768

#: settle thresholds (see the module docstring and docs/sitl.md)
SETTLE_POS_M = 0.04
#: or at rest this long (simulated seconds) within :data:`REST_POS_M`: ArduCopter's EKF may rest
#: a few centimetres off for good (its velocity bias); the vehicle has stopped, the round goes on
REST_LONG_S = 6.0
REST_POS_M = 0.10
SETTLE_ALT_M = 0.10
SETTLE_TRUE_SPEED_M_S = 0.02
SETTLE_EKF_SPEED_M_S = 0.04
SETTLE_DWELL_S = 1.5  # simulated seconds (wall seconds x speedup)
#: the applied GUIDED target may differ from the requested one by the companion's hold trim
#: (companion/hold_trim.py, at most 0.10 m)
TARGET_MATCH_M = 0.12
#: a silent slot's "did not move" / "at its reported target" on SITL (the built-in vehicles':
#: 1e-6 / 1e-5 m): hover wander (±1-2 cm), EKF vs truth (up to 4 cm), the 1.1 cm truth grid
HALF_MOVE_TOL_M = 0.10
#: an applied target that moves less than this (a hold-trim step) does not restart the rest
#: timer: the settle criterion is the EKF on the *requested* target
TRIM_STEP_M = 0.03

#: stream intervals asked on the ground station's link (simulated-time microseconds)
STREAMS_US = {
    MSG_SIMSTATE: 50_000,
    MSG_SIM_STATE: 100_000,
    MSG_LOCAL_POSITION_NED: 50_000,
    MSG_EKF_STATUS_REPORT: 500_000,
    MSG_POSITION_TARGET_LOCAL_NED: 250_000,
    MSG_EXTENDED_SYS_STATE: 1_000_000,
    MSG_GLOBAL_POSITION_INT: 250_000,
}


class SitlVehicle:
    """See the module docstring. ``link`` is a started :class:`protocol.mavlink.MavlinkLink`."""

    def __init__(
        self,
        drone_id: int,
        origin_xy: np.ndarray,
        geo: GeoOrigin,
        link: Any,
        *,
        speedup: float = 1.0,
        tlog: Any = None,
    ) -> None:
        self.drone_id = drone_id
        self.origin_xy = np.asarray(origin_xy, dtype=float)
        self.geo = geo
        self.link = link
        self.speedup = float(speedup)
        self._tlog = tlog
        self._cond = threading.Condition()
        self._truth_xy: np.ndarray | None = None
        self._truth_vel: tuple[float, float, float] = (math.nan, math.nan, math.nan)
        self._true_alt_amsl: float | None = None
        self._ground_alt_amsl: float | None = None
        self._ekf_ned: tuple[float, float, float] | None = None
        self._ekf_vel: tuple[float, float, float] = (math.nan, math.nan, math.nan)
        self.ekf_flags = 0
        self.ekf_origin_e7: tuple[int, int] | None = None
        self.applied_target_ned: tuple[float, float, float] | None = None
        self.landed_state: int | None = None
        self.statustext: deque[str] = deque(maxlen=20)
        self._counters: dict[str, int] = {}
        self.counters_from: dict[str, int] = {}  # the companion tap's (setpoints_received)
        self._settled_since: float | None = None
        self._settled_target: tuple[float, float, float] | None = None
        # overshoot bookkeeping: the current move's start and target, the largest overshoot
        self._move: tuple[np.ndarray, np.ndarray] | None = None
        self.max_overshoot_m = 0.0
        self.max_overshoot_move_m = 0.0
        self.targets_applied = 0  # distinct GUIDED targets seen (POSITION_TARGET_LOCAL_NED)
        self.target_downs: set[float] = set()  # their NED down values (the mission altitude)
        self._last_truth_t: float | None = None
        link.add_listener(self._on_message)

    # ---- reader thread ---------------------------------------------------------------------
    def _count(self, name: str) -> None:
        self._counters[name] = self._counters.get(name, 0) + 1

    @property
    def counters(self) -> dict[str, int]:
        """Messages read on the ground station's link and the companion tap's counts."""
        return {**self._counters, **self.counters_from}

    def _on_message(self, msg: Any) -> None:
        if self._tlog is not None:
            try:
                self._tlog.write(bytes(msg.get_msgbuf()))
            except Exception:  # a tlog problem must not stop the truth
                self._count("tlog_errors")
        if msg.get_srcSystem() != self.drone_id + 1 or msg.get_srcComponent() != 1:
            return
        mid = msg.get_msgId()
        if mid == MSG_SIMSTATE:
            x, y = self.geo.xy_of_latlon_e7(float(msg.lat), float(msg.lng))
            with self._cond:
                self._truth_xy = np.array([x, y])
                self._last_truth_t = time.monotonic()
                self._track_overshoot()
                self._cond.notify_all()
            self._count("simstate")
        elif mid == MSG_SIM_STATE:
            with self._cond:
                self._true_alt_amsl = float(msg.alt)
                self._truth_vel = (float(msg.vn), float(msg.ve), float(msg.vd))
                if self._ground_alt_amsl is None:
                    self._ground_alt_amsl = float(msg.alt)
        elif mid == MSG_LOCAL_POSITION_NED:
            with self._cond:
                self._ekf_ned = (float(msg.x), float(msg.y), float(msg.z))
                self._ekf_vel = (float(msg.vx), float(msg.vy), float(msg.vz))
                self._update_settled()
                self._cond.notify_all()
        elif mid == MSG_EKF_STATUS_REPORT:
            with self._cond:
                self.ekf_flags = int(msg.flags)
                self._cond.notify_all()
        elif mid == MSG_POSITION_TARGET_LOCAL_NED:
            t = (float(msg.x), float(msg.y), float(msg.z))
            with self._cond:
                if self.applied_target_ned is None or _dist3(t, self.applied_target_ned) > 1e-4:
                    self._new_move(t)
                    self.targets_applied += 1
                    self.target_downs.add(round(t[2], 4))
                self.applied_target_ned = t
                self._cond.notify_all()
        elif mid == MSG_GPS_GLOBAL_ORIGIN:
            self.ekf_origin_e7 = (int(msg.latitude), int(msg.longitude))
        elif mid == MSG_EXTENDED_SYS_STATE:
            self.landed_state = int(msg.landed_state)
        elif mid == MSG_STATUSTEXT:
            self.statustext.append(str(msg.text))

    def _new_move(self, target_ned: tuple[float, float, float]) -> None:
        start = self._truth_xy
        tgt_xy = self.origin_xy + np.array([target_ned[1], target_ned[0]])
        self._move = None if start is None else (start.copy(), tgt_xy)

    def _track_overshoot(self) -> None:
        if self._move is None or self._truth_xy is None:
            return
        start, tgt = self._move
        d = tgt - start
        length = float(np.hypot(*d))
        if length < 0.05:  # a hold, not a move
            return
        past = float(np.dot(self._truth_xy - tgt, d / length))
        if past > self.max_overshoot_m:
            self.max_overshoot_m = past
            self.max_overshoot_move_m = length

    def _update_settled(self) -> None:
        """Track since when the vehicle rests (truth and EKF slow) on its applied target."""
        tgt = self.applied_target_ned
        pos = self._ekf_ned
        if tgt is None or pos is None:
            self._settled_since = None
            return
        speed = math.sqrt(sum(v * v for v in self._ekf_vel))
        tspeed = math.sqrt(sum(v * v for v in self._truth_vel))
        ok = (
            abs(pos[2] - tgt[2]) < SETTLE_ALT_M
            and speed < SETTLE_EKF_SPEED_M_S
            and not tspeed >= SETTLE_TRUE_SPEED_M_S  # nan (no SIM_STATE yet) passes
        )
        same = self._settled_target is not None and _dist3(self._settled_target, tgt) < TRIM_STEP_M
        if not ok or not same:
            self._settled_target = tgt if ok else None
            self._settled_since = time.monotonic() if ok else None

    # ---- what the conductor and the sensor read --------------------------------------------
    @property
    def position_xy(self) -> np.ndarray:
        """Truth, formation frame (NaN before the first SIMSTATE)."""
        with self._cond:
            return np.full(2, np.nan) if self._truth_xy is None else self._truth_xy.copy()

    @property
    def ekf_local_ned(self) -> tuple[float, float, float] | None:
        with self._cond:
            return self._ekf_ned

    @property
    def position_ned(self) -> np.ndarray:
        """The EKF's local NED (NaN before the first LOCAL_POSITION_NED): what the faults compare
        before and after (the built-in vehicles' and the PX4 vehicle's name)."""
        ned = self.ekf_local_ned
        return np.full(3, np.nan) if ned is None else np.array(ned, dtype=float)

    @property
    def ekf_xy(self) -> np.ndarray:
        """The EKF's position in the formation frame (its origin is the vehicle's home)."""
        ned = self.ekf_local_ned
        if ned is None:
            return np.full(2, np.nan)
        return self.origin_xy + np.array([ned[1], ned[0]])

    def ekf_minus_truth_m(self) -> float:
        return float(np.hypot(*(self.ekf_xy - self.position_xy)))

    @property
    def altitude_m(self) -> float:
        ned = self.ekf_local_ned
        return math.nan if ned is None else -ned[2]

    @property
    def true_altitude_m(self) -> float:
        with self._cond:
            if self._true_alt_amsl is None or self._ground_alt_amsl is None:
                return math.nan
            return self._true_alt_amsl - self._ground_alt_amsl

    def ekf_ready(self) -> bool:
        f = self.ekf_flags
        want = EKF_POS_HORIZ_ABS | EKF_PRED_POS_HORIZ_ABS
        return f & want == want and not f & EKF_UNINITIALIZED

    def wait(self, pred: Any, timeout_s: float) -> bool:
        """Wait (on this vehicle's messages) until ``pred()`` holds."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.1))
            return True

    def _settled_on(self, target: tuple[float, float, float]) -> bool:
        applied = self.applied_target_ned
        if applied is None or _dist3(applied, target) > TARGET_MATCH_M:
            return False
        if self._settled_since is None or self._settled_target is None:
            return False
        pos = self._ekf_ned
        if pos is None:
            return False
        off = math.hypot(pos[0] - target[0], pos[1] - target[1])
        rest_s = (time.monotonic() - self._settled_since) * self.speedup
        return (off < SETTLE_POS_M and rest_s >= SETTLE_DWELL_S) or (
            off < REST_POS_M and rest_s >= REST_LONG_S
        )

    def wait_for_target(self, target_ned: tuple[float, float, float], timeout_s: float) -> bool:
        """Applied and settled on ``target_ned`` (module docstring) within ``timeout_s``."""
        t = tuple(float(v) for v in target_ned)
        return self.wait(lambda: self._settled_on(t), timeout_s)  # type: ignore[arg-type]

    def record(self) -> dict[str, Any]:
        """The report's ``sitl`` entry for this vehicle (the fleet adds timings)."""
        off = self.ekf_xy - self.position_xy
        return {
            "ekf_minus_truth_m": [float(off[0]), float(off[1])],
            "ekf_vs_truth_m": float(np.hypot(*off)),
            "max_overshoot_m": self.max_overshoot_m,
            "max_overshoot_move_m": self.max_overshoot_move_m,
            "true_altitude_m": self.true_altitude_m,
            "ekf_altitude_m": self.altitude_m,
            "ekf_flags": self.ekf_flags,
            "targets_applied": self.targets_applied,
            "target_altitudes_m": sorted({-d for d in self.target_downs}),
            "final_hold": getattr(self, "final_hold", None),  # --sitl-final-hold-s
        }


def _dist3(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b, strict=True)))
