"""One simulated drone's state and dynamics (:class:`SimVehicle`): thread-safe, no I/O.

Dynamics ``instant`` jump to each accepted target on receipt; ``kinematic`` fly there with speed
and acceleration limits, stepped by the server's I/O loop. The autopilot rules (which modes
exist and follow targets, arming, takeoff) come from the vehicle's
:class:`~simhost.vehicle.personality.Personality` (ArduCopter by default).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np

from protocol import mavlink as mav
from protocol.ids import sysid_of
from simhost.vehicle.ardupilot import ArduCopter
from simhost.vehicle.params import ParamStore
from simhost.vehicle.personality import Personality

EARTH_RADIUS_M = 6_378_137.0
DEFAULT_HOME_LAT_DEG = -35.363262  # ArduPilot SITL's default home (CMAC)
DEFAULT_HOME_LON_DEG = 149.165237
DEFAULT_HOME_ALT_AMSL_M = 584.0

_POSITION_FRAMES = {
    mav.MAV_FRAME_LOCAL_NED,
    mav.MAV_FRAME_LOCAL_OFFSET_NED,
    mav.MAV_FRAME_BODY_NED,
    mav.MAV_FRAME_BODY_OFFSET_NED,
}
_FORCE_BIT = 512
_YAW_IGNORE = 1024
_AIRBORNE_M = 0.1  # above this height over the start point the vehicle counts as in the air


def f32_tuple(values: Sequence[float]) -> tuple[float, float, float]:
    """Three values rounded to float32 (what a MAVLink float field carries), as Python floats."""
    a = np.asarray(values, dtype=np.float64).astype(np.float32).astype(np.float64)
    return (float(a[0]), float(a[1]), float(a[2]))


class SimVehicle:
    """One simulated drone. Thread-safe (one lock + condition).

    Local NED origin = the start point, ``origin_xy`` (formation frame, x east, y north).
    ``position_local_xy`` is (east, north) of the local NED position; ``position_xy`` adds
    ``origin_xy``. Dynamics ``instant`` jumps to each accepted target on receipt; ``kinematic``
    flies there with speed and acceleration limits (``tick(dt)`` is called by the server loop).
    ``personality``: the autopilot it behaves like (default :class:`ArduCopter`), shared
    read-only by any number of vehicles.
    """

    def __init__(
        self,
        drone_id: int,
        origin_xy: Sequence[float] = (0.0, 0.0),
        *,
        dynamics: str = "instant",
        altitude_m: float = 0.0,
        max_speed_mps: float = 10.0,
        max_accel_mps2: float = 5.0,
        climb_rate_mps: float = 3.0,
        max_target_m: float = 10_000.0,
        home_lat_deg: float = DEFAULT_HOME_LAT_DEG,
        home_lon_deg: float = DEFAULT_HOME_LON_DEG,
        home_alt_amsl_m: float = DEFAULT_HOME_ALT_AMSL_M,
        auto_disarm_s: float | None = None,
        personality: Personality | None = None,
    ) -> None:
        if dynamics not in ("instant", "kinematic"):
            raise ValueError(f"dynamics must be 'instant' or 'kinematic', got {dynamics!r}")
        if not (isinstance(drone_id, int) and 0 <= drone_id < 254):
            raise ValueError(f"drone_id must be an int in 0..253, got {drone_id!r}")
        ox, oy = (float(v) for v in origin_xy)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"origin_xy must be finite, got {origin_xy!r}")
        self.drone_id = drone_id
        self.personality: Personality = personality if personality is not None else ArduCopter()
        self.sysid = sysid_of(drone_id)
        self.origin_xy = np.array([ox, oy], dtype=np.float64)
        self.dynamics = dynamics
        self.max_speed_mps = max_speed_mps
        self.max_accel_mps2 = max_accel_mps2
        self.climb_rate_mps = climb_rate_mps
        self.max_target_m = max_target_m
        self.home_lat_deg = home_lat_deg
        self.home_lon_deg = home_lon_deg
        self.home_alt_amsl_m = home_alt_amsl_m
        self.auto_disarm_s = auto_disarm_s
        self._cond = threading.Condition()
        self._pos_ned = np.array([0.0, 0.0, -float(altitude_m)])
        self._vel_ned = np.zeros(3)
        self._target_ned: tuple[float, float, float] | None = None  # last accepted, float32-exact
        # set_hold_error: (north, east, 0) hover about the target, and odometry drift
        self._hover_ned = np.zeros(3)
        self._odometry_ned = np.zeros(3)
        self._arrived = True
        self._yaw_rad = 0.0
        self._armed = False
        self._custom_mode = self.personality.initial_custom_mode
        self._disarmed_ground_since = time.monotonic()
        self._t0 = time.monotonic()
        self.autopilot_state: dict[str, float] = {}  # the personality's per-vehicle memory
        self.targets_applied = 0
        self._counters: dict[str, int] = {
            "setpoints_received": 0,
            "setpoints_applied": 0,
            "setpoints_ignored_not_guided": 0,
            "rejected_nonfinite": 0,
            "rejected_out_of_range": 0,
            "rejected_frame_or_mask": 0,
            "bad_packets": 0,
            "bad_signature": 0,
            "unsigned_rejected": 0,
            "replay_rejected": 0,
            "commands": 0,
            "commands_unsupported": 0,
        }
        # the autopilot's parameters (simhost.vehicle.params) and its STATUSTEXTs to send
        self.params = ParamStore(self.personality.parameters, self)
        self.status_texts: deque[tuple[int, str]] = deque(maxlen=64)

    # ------------------------------------------------------------------ read-only state
    @property
    def counters(self) -> dict[str, int]:
        with self._cond:
            return dict(self._counters)

    def count(self, name: str, n: int = 1) -> None:
        with self._cond:
            self._counters[name] = self._counters.get(name, 0) + n

    @property
    def position_ned(self) -> np.ndarray:
        """The local NED position the vehicle reports (LOCAL_POSITION_NED): where it holds, plus
        its hover error (:meth:`set_hold_error`)."""
        with self._cond:
            return self._pos_ned + self._hover_ned

    @property
    def velocity_ned(self) -> np.ndarray:
        with self._cond:
            return self._vel_ned.copy()

    @property
    def position_local_xy(self) -> np.ndarray:
        """(east, north) metres from the start point, float64: where it really is (its reported
        position less its odometry drift)."""
        with self._cond:
            p = self._pos_ned + self._hover_ned - self._odometry_ned
            return np.array([p[1], p[0]])

    def set_hold_error(
        self, hover_local_xy: Sequence[float], odometry_local_xy: Sequence[float] = (0.0, 0.0)
    ) -> None:
        """Vehicle realism hook (:mod:`simhost.hover`): from now on the vehicle sits
        ``hover_local_xy`` (east, north) off the position it holds, and reports it
        (LOCAL_POSITION_NED); its reported local frame has drifted ``odometry_local_xy`` from
        the true one (the true position is the reported one less the drift). Zeros: exact."""
        he, hn = (float(v) for v in hover_local_xy)
        oe, on = (float(v) for v in odometry_local_xy)
        if not all(math.isfinite(v) for v in (he, hn, oe, on)):
            raise ValueError(f"hold errors must be finite: {hover_local_xy}, {odometry_local_xy}")
        with self._cond:
            self._hover_ned = np.array([hn, he, 0.0])
            self._odometry_ned = np.array([on, oe, 0.0])
            self._cond.notify_all()

    @property
    def position_xy(self) -> np.ndarray:
        """Formation-frame position: ``origin_xy + position_local_xy``."""
        return self.origin_xy + self.position_local_xy

    @property
    def altitude_m(self) -> float:
        with self._cond:
            return float(-self._pos_ned[2])

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def custom_mode(self) -> int:
        return self._custom_mode

    @property
    def mode(self) -> str:
        return self.personality.mode_name(self._custom_mode)

    @property
    def target_ned(self) -> tuple[float, float, float] | None:
        return self._target_ned

    @property
    def yaw_rad(self) -> float:
        return self._yaw_rad

    @property
    def flying(self) -> bool:
        with self._cond:
            return self._armed and -self._pos_ned[2] > _AIRBORNE_M

    @property
    def time_boot_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    @property
    def base_mode(self) -> int:
        return self.personality.base_mode(self._custom_mode, self._armed)

    @property
    def system_status(self) -> int:
        return self.personality.system_status(self.flying)

    def global_position(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, relative_alt_m) of the formation-frame position (flat earth)."""
        x, y = self.position_xy
        lat = self.home_lat_deg + math.degrees(y / EARTH_RADIUS_M)
        lon = self.home_lon_deg + math.degrees(
            x / (EARTH_RADIUS_M * math.cos(math.radians(self.home_lat_deg)))
        )
        return lat, lon, self.altitude_m

    def home_global(self) -> tuple[float, float]:
        x, y = self.origin_xy
        lat = self.home_lat_deg + math.degrees(y / EARTH_RADIUS_M)
        lon = self.home_lon_deg + math.degrees(
            x / (EARTH_RADIUS_M * math.cos(math.radians(self.home_lat_deg)))
        )
        return lat, lon

    # ------------------------------------------------------------------ commands
    # The personality decides (a MAV_RESULT); the vehicle applies the change under its lock.
    def set_mode(self, custom_mode: int) -> int:
        with self._cond:
            result = self.personality.check_mode_change(self, custom_mode, time.monotonic())
            if result != mav.MAV_RESULT_ACCEPTED:
                return result
            self.enter_mode_locked(custom_mode)
        return mav.MAV_RESULT_ACCEPTED

    def enter_mode_locked(self, custom_mode: int, *, hold: bool = True) -> None:
        """Switch mode (the caller holds the lock: a command, or the personality's own rules);
        a mode that does not follow targets makes a moving vehicle hold (unless ``hold`` is
        False: a takeoff keeps climbing)."""
        self._custom_mode = custom_mode
        if hold and not self.personality.follows_targets(custom_mode):
            self._hold_locked()
        self._cond.notify_all()

    @property
    def arrived(self) -> bool:
        """At its applied target (always true for instant dynamics)."""
        return self._arrived

    def arm(self, force: bool = False) -> int:
        with self._cond:
            result = self.personality.check_arm(airborne=self._airborne_locked(), force=force)
            if result != mav.MAV_RESULT_ACCEPTED:
                return result
            self._armed = True
            self._cond.notify_all()
        return mav.MAV_RESULT_ACCEPTED

    def disarm(self, force: bool = False) -> int:
        with self._cond:
            result = self.personality.check_disarm(airborne=self._airborne_locked(), force=force)
            if result != mav.MAV_RESULT_ACCEPTED:
                return result
            self._armed = False
            self._vel_ned[:] = 0.0
            self._disarmed_ground_since = time.monotonic()
            self._cond.notify_all()
        return mav.MAV_RESULT_ACCEPTED

    def takeoff(self, altitude_m: float) -> int:
        with self._cond:
            result = self.personality.check_takeoff(
                armed=self._armed,
                custom_mode=self._custom_mode,
                altitude_m=altitude_m,
                max_altitude_m=self.max_target_m,
            )
            if result != mav.MAV_RESULT_ACCEPTED:
                return result
            target = (float(self._pos_ned[0]), float(self._pos_ned[1]), -float(altitude_m))
            self._set_target_locked(f32_tuple(target))
            self.personality.on_takeoff(self)
        return mav.MAV_RESULT_ACCEPTED

    def _airborne_locked(self) -> bool:
        return bool(-self._pos_ned[2] > _AIRBORNE_M)

    def apply_target(
        self, frame: int, type_mask: int, pos: tuple[float, float, float], yaw_rad: float = 0.0
    ) -> str:
        """Handle one SET_POSITION_TARGET_LOCAL_NED; returns the outcome (a counter name)."""
        with self._cond:
            self._counters["setpoints_received"] += 1
            self.personality.on_setpoint(self, time.monotonic())
            outcome = self._apply_locked(frame, type_mask, pos, yaw_rad)
            self._counters[outcome] = self._counters.get(outcome, 0) + 1
            return outcome

    def _apply_locked(
        self, frame: int, type_mask: int, pos: tuple[float, float, float], yaw_rad: float
    ) -> str:
        if not self.personality.accepts_target(self._custom_mode, self._armed):
            return "setpoints_ignored_not_guided"  # ArduCopter: silently ignored, never acked
        if (
            frame not in _POSITION_FRAMES
            or (type_mask & 0x1FF) != 0x1F8
            or type_mask & _FORCE_BIT
            or type_mask & ~0xFFF
        ):
            self._hold_locked()
            return "rejected_frame_or_mask"
        use_yaw = not type_mask & _YAW_IGNORE
        if not all(math.isfinite(v) for v in pos) or (use_yaw and not math.isfinite(yaw_rad)):
            self._hold_locked()
            return "rejected_nonfinite"
        if frame == mav.MAV_FRAME_LOCAL_NED:
            absolute = pos
        else:  # offset frames; heading is north (yaw 0), so body axes are NED axes
            absolute = (
                float(self._pos_ned[0]) + pos[0],
                float(self._pos_ned[1]) + pos[1],
                float(self._pos_ned[2]) + pos[2],
            )
        if max(abs(v) for v in absolute) > self.max_target_m or absolute[2] > 0.0:
            self._hold_locked()
            return "rejected_out_of_range"
        if use_yaw:
            self._yaw_rad = float(yaw_rad)
        self._set_target_locked(f32_tuple(absolute))
        return "setpoints_applied"

    def _set_target_locked(self, target: tuple[float, float, float]) -> None:
        self._target_ned = target
        self.targets_applied += 1
        if self.dynamics == "instant":
            self._pos_ned[:] = target
            self._vel_ned[:] = 0.0
            self._arrived = True
        else:
            self._arrived = bool(np.array_equal(self._pos_ned, np.asarray(target)))
        self._cond.notify_all()

    def _hold_locked(self) -> None:
        """Stop where it is (ArduCopter's reaction to an unusable target or a mode change)."""
        if self.dynamics == "kinematic" and not self._arrived:
            self._target_ned = f32_tuple(self._pos_ned)
            self._pos_ned[:] = self._target_ned
            self._vel_ned[:] = 0.0
            self._arrived = True
            self._cond.notify_all()

    def say(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (the server sends it to every client)."""
        self.status_texts.append((int(severity), text))

    def fly_locked(self, pos_ned: Sequence[float], vel_ned: Sequence[float]) -> None:
        """The autopilot's own flight (RTL, LAND: :mod:`simhost.vehicle.autoflight`) moves the
        vehicle; the caller holds the lock. The target follows, so nothing else moves it."""
        self._pos_ned[:] = [float(x) for x in pos_ned]
        self._vel_ned[:] = [float(x) for x in vel_ned]
        self._target_ned = f32_tuple(self._pos_ned)
        self._arrived = True
        self._cond.notify_all()

    def tick(self, dt_s: float) -> None:
        """Advance kinematic dynamics by ``dt_s`` (no-op for instant)."""
        with self._cond:
            self.personality.on_tick(self, time.monotonic())
            if (
                self.auto_disarm_s is not None
                and self._armed
                and not self._airborne_locked()
                and self._target_ned is None
                and time.monotonic() - self._disarmed_ground_since > self.auto_disarm_s
            ):
                self._armed = False
            if self.dynamics != "kinematic" or self._arrived or self._target_ned is None:
                return
            target = np.asarray(self._target_ned)
            delta = target - self._pos_ned
            dist = float(np.linalg.norm(delta))
            speed_now = float(np.linalg.norm(self._vel_ned))
            if dist < 1e-3 and speed_now < 0.05:
                self._pos_ned[:] = target
                self._vel_ned[:] = 0.0
                self._arrived = True
                self._cond.notify_all()
                return
            # desired speed: limited by max speed and by the braking distance
            v_des = min(self.max_speed_mps, math.sqrt(2.0 * self.max_accel_mps2 * dist))
            v_cmd = delta / dist * v_des if dist > 0 else np.zeros(3)
            dv = v_cmd - self._vel_ned
            dv_norm = float(np.linalg.norm(dv))
            max_dv = self.max_accel_mps2 * dt_s
            if dv_norm > max_dv:
                dv *= max_dv / dv_norm
            self._vel_ned += dv
            step = self._vel_ned * dt_s
            if float(np.linalg.norm(step)) >= dist:
                self._pos_ned[:] = target
                self._vel_ned[:] = 0.0
                self._arrived = True
            else:
                self._pos_ned += step
            self._cond.notify_all()

    def wait_for_target(self, target_ned: Sequence[float], timeout_s: float) -> bool:
        """Block until this (float32-rounded) target is the applied one and, for kinematic
        dynamics, the vehicle has arrived there. False on timeout."""
        want = f32_tuple(target_ned)
        with self._cond:
            return self._cond.wait_for(
                lambda: self._target_ned == want and self._arrived, timeout=max(0.0, timeout_s)
            )

    def wait_until(self, predicate: Callable[[SimVehicle], bool], timeout_s: float) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: predicate(self), timeout=max(0.0, timeout_s))

    def place(self, local_ned: Sequence[float]) -> None:
        """Test/conductor helper: put the vehicle at a local NED position (no MAVLink)."""
        with self._cond:
            self._pos_ned[:] = [float(v) for v in local_ned]
            self._vel_ned[:] = 0.0
            self._target_ned = f32_tuple(local_ned)
            self._arrived = True
            self._cond.notify_all()


__all__ = [
    "DEFAULT_HOME_ALT_AMSL_M",
    "DEFAULT_HOME_LAT_DEG",
    "DEFAULT_HOME_LON_DEG",
    "EARTH_RADIUS_M",
    "SimVehicle",
    "f32_tuple",
]
