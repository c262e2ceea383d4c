"""One PX4 SITL (SIH) vehicle as the simhost sees it: truth, estimate, settling.

:class:`Px4Vehicle` is a :class:`simhost.sitl.vehicle.SitlVehicle` (the conductor's and the
bearing sensor's vehicle) read off two links of its instance:

* the **SIH truth link** (``19410 + N``): HIL_STATE_QUATERNION at 25 Hz, latitude/longitude in
  1e-7 degree (:mod:`simhost.px4sitl.geodesy`), altitude in mm AMSL, velocity in cm/s.
  :attr:`position_xy` is this truth; :attr:`true_altitude_m` is its altitude above the ground it
  booted on (the first truth altitude, on the ground).
* the **ground station link** (``18470 + N``, the conductor's): LOCAL_POSITION_NED (the EKF),
  HOME_POSITION, EXTENDED_SYS_STATE, GLOBAL_POSITION_INT, POSITION_TARGET_LOCAL_NED (what PX4
  applies in OFFBOARD), STATUSTEXT.

**The vertical frame** (measured, /work/shared/px4/README.md): PX4's local origin is the EKF's
origin, 1.8-2.2 m *below* the ground at start, and the EKF height drifts; the ground is
HOME_POSITION.z (set at arming). :attr:`altitude_m` is therefore ``home.z - z`` (above the
ground), the altitude the mission commands and checks, and a setpoint's altitude is
``home.z - setpoint.z`` (:meth:`record`'s ``target_altitudes_m``).

**Settling**: PX4 holds its *EKF* position on the target, and SIH's simulated GPS makes the EKF
wander about ±0.5 m around the truth (README), so the truth never rests: a few centimetres and
centimetres a second (ArduCopter's criterion) never fire. Settled here = the applied target
matches, the EKF within :data:`PX4_SETTLE_POS_M` horizontally and :data:`PX4_SETTLE_ALT_M`
vertically, EKF speed below :data:`PX4_SETTLE_EKF_SPEED_M_S`, truth speed below
:data:`PX4_SETTLE_TRUE_SPEED_M_S`, for :data:`PX4_SETTLE_DWELL_S` simulated seconds.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from simhost.sitl.vehicle import SitlVehicle

MSG_HIL_STATE_QUATERNION = 115
MSG_HOME_POSITION = 242
MSG_GLOBAL_POSITION_INT = 33
MSG_HEARTBEAT = 0
MSG_POSITION_TARGET_LOCAL_NED = 85
MSG_GPS_RAW_INT = 24

#: measured (6 vehicles, load 45 on 2 cores): after a 4.4 m move the EKF position is within
#: 0.28 m of the target after 4.7 s and then wanders 0.02-0.45 m about it at 0.1-0.33 m/s (EKF
#: speed) for as long as it holds: a 0.25 m / 0.3 m/s criterion took 34 s to fire once
PX4_SETTLE_POS_M = 0.5
PX4_SETTLE_ALT_M = 0.5
PX4_SETTLE_EKF_SPEED_M_S = 0.5
PX4_SETTLE_TRUE_SPEED_M_S = 0.6
PX4_SETTLE_DWELL_S = 1.0
#: POSITION_TARGET_LOCAL_NED ignored this long after the switch to OFFBOARD (PX4's own setpoint)
OFFBOARD_SETTLING_IN_S = 0.5


class Px4Vehicle(SitlVehicle):
    """See the module docstring. ``link`` is the ground station's started MavlinkLink, ``truth``
    the SIH link's (any object with ``add_listener``)."""

    def __init__(
        self,
        drone_id: int,
        origin_xy: np.ndarray,
        geo: Any,
        link: Any,
        *,
        truth: Any,
        speedup: float = 1.0,
        tlog: Any = None,
    ) -> None:
        super().__init__(drone_id, origin_xy, geo, link, speedup=speedup, tlog=tlog)
        self.truth_link = truth
        self.home_down_m: float | None = None
        self.home_e7: tuple[int, int] | None = None
        self.home_amsl_m: float | None = None
        self.home_messages = 0  # HOME_POSITION received (PX4 sets home again at arming)
        self.global_position_seen = False
        self.global_xy = np.full(2, np.nan)  # the EKF's global position, formation frame
        self.boot_truth_xy: np.ndarray | None = None  # the first truth (SIH's home)
        self.truth_messages = 0
        self.mode: str | None = None
        self.mode_changes: list[tuple[float, str]] = []  # (monotonic, mode): for faults
        self.gps_fix_type: int | None = None  # GPS_RAW_INT (the simulated receiver's fix)
        truth.add_listener(self._on_truth)

    # ---- readers ---------------------------------------------------------------------------
    def _on_truth(self, msg: Any) -> None:
        if msg.get_msgId() != MSG_HIL_STATE_QUATERNION:
            return
        x, y = self.geo.xy_of_latlon_e7(float(msg.lat), float(msg.lon))
        with self._cond:
            self._truth_xy = np.array([x, y])
            if self.boot_truth_xy is None:
                self.boot_truth_xy = self._truth_xy.copy()
            self._truth_vel = (msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)
            self._true_alt_amsl = msg.alt / 1000.0
            if self._ground_alt_amsl is None:
                self._ground_alt_amsl = msg.alt / 1000.0
            self._last_truth_t = time.monotonic()
            self._track_overshoot()
            self._cond.notify_all()
        self.truth_messages += 1
        self._count("hil_state_quaternion")

    def _on_message(self, msg: Any) -> None:
        mid = msg.get_msgId()
        if mid == MSG_POSITION_TARGET_LOCAL_NED and (
            self.mode != "OFFBOARD"
            or time.monotonic() - self.mode_changes[-1][0] < OFFBOARD_SETTLING_IN_S
        ):
            # the takeoff's and Hold's own setpoints, and PX4's in the first moment of OFFBOARD
            # (seen: 9.39-10.08 m above home before the companion's 10.000 m): not the
            # companion's targets
            return
        super()._on_message(msg)
        if msg.get_srcSystem() != self.drone_id + 1 or msg.get_srcComponent() != 1:
            return
        if mid == MSG_HOME_POSITION:
            with self._cond:
                self.home_down_m = float(msg.z)
                self.home_amsl_m = msg.altitude / 1000.0
                self.home_e7 = (int(msg.latitude), int(msg.longitude))
                self.home_messages += 1
                self._cond.notify_all()
        elif mid == MSG_GLOBAL_POSITION_INT:
            with self._cond:
                self.global_position_seen = True
                self.global_xy = np.array(self.geo.xy_of_latlon_e7(float(msg.lat), float(msg.lon)))
                self._cond.notify_all()
        elif mid == MSG_GPS_RAW_INT:
            self.gps_fix_type = int(msg.fix_type)
        elif mid == MSG_HEARTBEAT:
            st = self.link.state
            mode = None if st is None else st.mode
            if mode is not None and mode != self.mode:
                with self._cond:
                    self.mode = mode
                    self.mode_changes.append((time.monotonic(), mode))
                    self._cond.notify_all()

    # ---- what the conductor and the mission read -------------------------------------------
    @property
    def position_ned(self) -> np.ndarray:
        """The EKF's local NED (NaN before the first LOCAL_POSITION_NED): what the faults compare
        before and after (the built-in vehicles' name)."""
        ned = self.ekf_local_ned
        return np.full(3, np.nan) if ned is None else np.array(ned, dtype=float)

    def set_hold_error(self, *_offsets: Any) -> None:
        """The built-in vehicles' artificial hover error (``--hover-error-m``): a real PX4
        wanders by itself, so nothing is added (the option still tells the companions' fused
        estimator the hover std it should assume)."""

    def ready(self) -> bool:
        """Global position and home known (what a PX4 ground station waits for)."""
        return self.global_position_seen and self.home_down_m is not None

    def ekf_ready(self) -> bool:  # the ArduCopter fleet's name for it
        return self.ready()

    def gps_lost(self) -> bool:
        """The simulated GPS reports no 3D fix (GPS_RAW_INT fix_type < 3; ``--gps-loss``)."""
        return self.gps_fix_type is not None and self.gps_fix_type < 3

    @property
    def ground_down_m(self) -> float:
        """The ground in the local frame: HOME_POSITION.z (0 before it came)."""
        return 0.0 if self.home_down_m is None else self.home_down_m

    @property
    def altitude_m(self) -> float:
        """Above the ground (home), by the EKF: ``home.z - z``."""
        ned = self.ekf_local_ned
        return math.nan if ned is None else self.ground_down_m - ned[2]

    def _update_settled(self) -> None:
        tgt = self.applied_target_ned
        pos = self._ekf_ned
        if tgt is None or pos is None:
            self._settled_since = None
            return
        horiz = math.hypot(pos[0] - tgt[0], pos[1] - tgt[1])
        speed = math.sqrt(sum(v * v for v in self._ekf_vel))
        tspeed = math.sqrt(sum(v * v for v in self._truth_vel))
        ok = (
            horiz < PX4_SETTLE_POS_M
            and abs(pos[2] - tgt[2]) < PX4_SETTLE_ALT_M
            and speed < PX4_SETTLE_EKF_SPEED_M_S
            and not tspeed >= PX4_SETTLE_TRUE_SPEED_M_S
        )
        if not ok or self._settled_target != tgt:
            self._settled_target = tgt if ok else None
            self._settled_since = time.monotonic() if ok else None

    def _settled_on(self, target: tuple[float, float, float]) -> bool:
        def same(a: tuple[float, ...] | None) -> bool:
            return a is not None and max(abs(x - y) for x, y in zip(a, target, strict=True)) < 1e-3

        # the settled state must be of *this* target: a new target is applied (and reported)
        # before the next position message updates it, and the old target's rest counted for
        # the new one (rounds ended at once, vehicles still flying: 12.8 m final error, measured)
        if not same(self.applied_target_ned) or not same(self._settled_target):
            return False
        pos = self._ekf_ned
        if self._settled_since is None or pos is None:
            return False
        if math.hypot(pos[0] - target[0], pos[1] - target[1]) >= PX4_SETTLE_POS_M:
            return False
        return (time.monotonic() - self._settled_since) * self.speedup >= PX4_SETTLE_DWELL_S

    def truth_samples(self, duration_s: float, rate_hz: float = 10.0) -> np.ndarray:
        """Truth positions (formation frame) sampled for ``duration_s`` wall seconds."""
        out = []
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            out.append(self.position_xy)
            time.sleep(1.0 / rate_hz)
        return np.array(out)

    def record(self) -> dict[str, Any]:
        rec = super().record()
        g = self.ground_down_m
        rec["target_altitudes_m"] = sorted({round(g - d, 3) for d in self.target_downs})
        rec["home_down_m"] = self.home_down_m
        rec["truth_messages"] = self.truth_messages
        rec["modes"] = [m for _, m in self.mode_changes]
        rec["hover_wander_m"] = getattr(self, "hover_wander_m", None)
        if self.boot_truth_xy is not None:
            rec["boot_truth_minus_start_m"] = (self.boot_truth_xy - self.origin_xy).tolist()
        return rec
