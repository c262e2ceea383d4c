"""Simulated vehicles that speak MAVLink 2 like ArduCopter SITL (see ``docs/mavlink.md``).

* :class:`SimVehicle`: one drone's state and dynamics, thread-safe, no I/O.
* :class:`VehicleServer`: a MAVLink 2 TCP server for one vehicle (several clients at once: a
  companion, a ground station, MAVSDK); every client gets the vehicle's streams.
* :class:`IoLoop`: one selectors thread that runs any number of servers: socket I/O, the
  message streams and the kinematic ticks. A :class:`Fleet` shares one loop among all vehicles,
  so ten vehicles cost one thread.

The MAVLink codec comes from :mod:`protocol.mavlink`; this module does not import pymavlink.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import selectors
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from protocol import mavlink as mav
from protocol.ids import AUTOPILOT_COMPID, DEFAULT_BASE_PORT, sysid_of, vehicle_port
from protocol.mavlink import BadPacket, FrameParser, MavEncoder, SignatureVerifier, TlogWriter

EARTH_RADIUS_M = 6_378_137.0
DEFAULT_HOME_LAT_DEG = -35.363262  # ArduPilot SITL's default home (CMAC)
DEFAULT_HOME_LON_DEG = 149.165237
DEFAULT_HOME_ALT_AMSL_M = 584.0
DEFAULT_GCS_UDP = ("127.0.0.1", 14550)

#: Message streams a client can set with SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM.
DEFAULT_STREAM_RATES_HZ: dict[int, float] = {
    mav.MSG_ID_HEARTBEAT: 1.0,
    mav.MSG_ID_SYS_STATUS: 1.0,
    mav.MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MSG_ID_LOCAL_POSITION_NED: 4.0,
    mav.MSG_ID_GLOBAL_POSITION_INT: 4.0,
    mav.MSG_ID_ATTITUDE: 4.0,
    mav.MSG_ID_HOME_POSITION: 1.0,
    mav.MSG_ID_POSITION_TARGET_LOCAL_NED: 0.0,  # only on request, as ArduCopter
}
#: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) -> message ids.
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    2: (mav.MSG_ID_SYS_STATUS, mav.MSG_ID_EXTENDED_SYS_STATE),  # EXTENDED_STATUS
    6: (mav.MSG_ID_GLOBAL_POSITION_INT, mav.MSG_ID_LOCAL_POSITION_NED),  # POSITION
    10: (mav.MSG_ID_ATTITUDE,),  # EXTRA1
}
DATA_STREAM_GROUPS[0] = tuple(i for g in (2, 6, 10) for i in DATA_STREAM_GROUPS[g])  # ALL

_GUIDED = mav.COPTER_MODES["GUIDED"]
_AUTOPILOT_MODES = {mav.COPTER_MODES[m] for m in ("AUTO", "GUIDED", "RTL", "LAND", "SMART_RTL")}
_POSITION_FRAMES = {
    mav.MAV_FRAME_LOCAL_NED,
    mav.MAV_FRAME_LOCAL_OFFSET_NED,
    mav.MAV_FRAME_BODY_NED,
    mav.MAV_FRAME_BODY_OFFSET_NED,
}
_FORCE_BIT = 512
_YAW_IGNORE = 1024
_F32 = np.float32


def _f32_tuple(values: Sequence[float]) -> tuple[float, float, float]:
    a = np.asarray(values, dtype=np.float64).astype(np.float32).astype(np.float64)
    return (float(a[0]), float(a[1]), float(a[2]))


class SimVehicle:
    """One simulated drone. Thread-safe (one lock + condition).

    Local NED origin = the start point, ``origin_xy`` (formation frame, x east, y north).
    ``position_local_xy`` is (east, north) of the local NED position; ``position_xy`` adds
    ``origin_xy``. Dynamics ``instant`` jumps to each accepted target on receipt; ``kinematic``
    flies there with speed and acceleration limits (``tick(dt)`` is called by the server loop).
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
    ) -> None:
        if dynamics not in ("instant", "kinematic"):
            raise ValueError(f"dynamics must be 'instant' or 'kinematic', got {dynamics!r}")
        if not (isinstance(drone_id, int) and 0 <= drone_id < 254):
            raise ValueError(f"drone_id must be an int in 0..253, got {drone_id!r}")
        ox, oy = (float(v) for v in origin_xy)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"origin_xy must be finite, got {origin_xy!r}")
        self.drone_id = drone_id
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
        self._arrived = True
        self._yaw_rad = 0.0
        self._armed = False
        self._custom_mode = mav.COPTER_MODES["STABILIZE"]
        self._disarmed_ground_since = time.monotonic()
        self._t0 = time.monotonic()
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
        with self._cond:
            return self._pos_ned.copy()

    @property
    def velocity_ned(self) -> np.ndarray:
        with self._cond:
            return self._vel_ned.copy()

    @property
    def position_local_xy(self) -> np.ndarray:
        """(east, north) metres from the start point, float64."""
        with self._cond:
            return np.array([self._pos_ned[1], self._pos_ned[0]])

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
        return mav.COPTER_MODE_NAMES.get(self._custom_mode, f"MODE_{self._custom_mode}")

    @property
    def target_ned(self) -> tuple[float, float, float] | None:
        return self._target_ned

    @property
    def flying(self) -> bool:
        with self._cond:
            return self._armed and -self._pos_ned[2] > 0.1

    @property
    def time_boot_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    @property
    def base_mode(self) -> int:
        bm = (
            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if self._custom_mode in _AUTOPILOT_MODES:
            bm |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self._armed:
            bm |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return bm

    @property
    def system_status(self) -> int:
        return mav.MAV_STATE_ACTIVE if self.flying else mav.MAV_STATE_STANDBY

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
    def set_mode(self, custom_mode: int) -> int:
        if custom_mode not in mav.COPTER_MODE_NAMES:
            return mav.MAV_RESULT_FAILED
        with self._cond:
            self._custom_mode = custom_mode
            if custom_mode != _GUIDED:
                self._hold_locked()
            self._cond.notify_all()
        return mav.MAV_RESULT_ACCEPTED

    def arm(self, force: bool = False) -> int:
        with self._cond:
            self._armed = True
            self._cond.notify_all()
        return mav.MAV_RESULT_ACCEPTED

    def disarm(self, force: bool = False) -> int:
        with self._cond:
            if -self._pos_ned[2] > 0.1 and not force:
                return mav.MAV_RESULT_FAILED  # ArduCopter refuses to disarm in flight
            self._armed = False
            self._vel_ned[:] = 0.0
            self._disarmed_ground_since = time.monotonic()
            self._cond.notify_all()
        return mav.MAV_RESULT_ACCEPTED

    def takeoff(self, altitude_m: float) -> int:
        with self._cond:
            if not (self._armed and self._custom_mode == _GUIDED):
                return mav.MAV_RESULT_FAILED
            if not (math.isfinite(altitude_m) and 0 < altitude_m <= self.max_target_m):
                return mav.MAV_RESULT_FAILED
            target = (float(self._pos_ned[0]), float(self._pos_ned[1]), -float(altitude_m))
            self._set_target_locked(_f32_tuple(target))
        return mav.MAV_RESULT_ACCEPTED

    def apply_target(
        self, frame: int, type_mask: int, pos: tuple[float, float, float], yaw_rad: float = 0.0
    ) -> str:
        """Handle one SET_POSITION_TARGET_LOCAL_NED; returns the outcome (a counter name)."""
        with self._cond:
            self._counters["setpoints_received"] += 1
            outcome = self._apply_locked(frame, type_mask, pos, yaw_rad)
            self._counters[outcome] = self._counters.get(outcome, 0) + 1
            return outcome

    def _apply_locked(
        self, frame: int, type_mask: int, pos: tuple[float, float, float], yaw_rad: float
    ) -> str:
        if not (self._armed and self._custom_mode == _GUIDED):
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
        self._set_target_locked(_f32_tuple(absolute))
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
            self._target_ned = _f32_tuple(self._pos_ned)
            self._pos_ned[:] = self._target_ned
            self._vel_ned[:] = 0.0
            self._arrived = True
            self._cond.notify_all()

    def tick(self, dt_s: float) -> None:
        """Advance kinematic dynamics by ``dt_s`` (no-op for instant)."""
        with self._cond:
            if (
                self.auto_disarm_s is not None
                and self._armed
                and -self._pos_ned[2] <= 0.1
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
        want = _f32_tuple(target_ned)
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
            self._target_ned = _f32_tuple(local_ned)
            self._arrived = True
            self._cond.notify_all()


# ---------------------------------------------------------------------------------------------
# I/O loop
# ---------------------------------------------------------------------------------------------


class IoLoop:
    """One selectors thread for many servers; ``call_soon`` and timers are thread-safe."""

    def __init__(self, name: str = "vehicles-io", tick_s: float = 0.02) -> None:
        self.name = name
        self.tick_s = tick_s
        self._sel = selectors.DefaultSelector()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._sel.register(self._wake_r, selectors.EVENT_READ, None)
        self._calls: list[Callable[[], None]] = []
        self._calls_lock = threading.Lock()
        self._tickers: list[Callable[[float, float], None]] = []
        self._thread: threading.Thread | None = None
        self._stop = False
        self.errors = 0
        self.last_error: str | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
            self._thread.start()

    @property
    def in_loop(self) -> bool:
        return threading.current_thread() is self._thread

    def call_soon(self, fn: Callable[[], None]) -> None:
        with self._calls_lock:
            self._calls.append(fn)
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")

    def call_wait(self, fn: Callable[[], Any], timeout_s: float = 2.0) -> Any:
        """Run ``fn`` on the loop thread and return its result (direct call if not running)."""
        if self._thread is None or not self._thread.is_alive() or self.in_loop:
            return fn()
        done = threading.Event()
        box: list[Any] = []

        def run() -> None:
            try:
                box.append(fn())
            finally:
                done.set()

        self.call_soon(run)
        done.wait(timeout_s)
        return box[0] if box else None

    def add_ticker(self, fn: Callable[[float, float], None]) -> None:
        """``fn(now_monotonic_s, dt_s)`` every ``tick_s`` on the loop thread."""
        self._tickers.append(fn)

    def remove_ticker(self, fn: Callable[[float, float], None]) -> None:
        with contextlib.suppress(ValueError):
            self._tickers.remove(fn)

    def register(self, sock: socket.socket, events: int, handler: Callable[[int], None]) -> None:
        self._sel.register(sock, events, handler)

    def modify(self, sock: socket.socket, events: int, handler: Callable[[int], None]) -> None:
        self._sel.modify(sock, events, handler)

    def unregister(self, sock: socket.socket) -> None:
        with contextlib.suppress(KeyError, ValueError, OSError):
            self._sel.unregister(sock)

    def close(self) -> None:
        self._stop = True
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        if self._thread is not None and not self.in_loop:
            self._thread.join(timeout=1.0)
        self._thread = None
        with contextlib.suppress(OSError):
            self._sel.close()
        self._wake_r.close()
        self._wake_w.close()

    def _run(self) -> None:
        last_tick = time.monotonic()
        next_tick = last_tick + self.tick_s
        while not self._stop:
            timeout = max(0.0, next_tick - time.monotonic())
            try:
                events = self._sel.select(timeout)
            except (OSError, ValueError):
                if self._stop:
                    break
                raise
            for key, mask in events:
                if key.data is None:
                    with contextlib.suppress(OSError):
                        self._wake_r.recv(4096)
                    continue
                self._guard(lambda k=key, m=mask: k.data(m))
            if self._calls:
                with self._calls_lock:
                    calls, self._calls = self._calls, []
                for fn in calls:
                    self._guard(fn)
            now = time.monotonic()
            if now >= next_tick:
                dt = now - last_tick
                last_tick = now
                next_tick = now + self.tick_s
                for tk in list(self._tickers):
                    self._guard(lambda t=tk, n=now, d=dt: t(n, d))

    def _guard(self, fn: Callable[[], None]) -> None:
        try:
            fn()
        except Exception as exc:  # one bad handler must not stop every vehicle
            self.errors += 1
            self.last_error = repr(exc)


# ---------------------------------------------------------------------------------------------
# Server
# ---------------------------------------------------------------------------------------------


@dataclass
class _Client:
    sock: socket.socket
    addr: tuple[str, int]
    parser: FrameParser
    out: bytearray = field(default_factory=bytearray)
    writing: bool = False


_MAX_CLIENT_BACKLOG = 4 << 20
_ids = itertools.count(1)


class VehicleServer:
    """ArduCopter-like MAVLink 2 TCP server for one :class:`SimVehicle` (see module doc).

    ``loop``: share an :class:`IoLoop` (a Fleet does); without one the server runs its own.
    ``gcs_udp``: also send HEARTBEAT and GLOBAL_POSITION_INT to this UDP address.
    ``tlog``: record every packet both ways (a shared :class:`TlogWriter`).
    """

    def __init__(
        self,
        vehicle: SimVehicle,
        port: int,
        *,
        signing_key: bytes | None = None,
        tlog: TlogWriter | None = None,
        gcs_udp: tuple[str, int] | None = None,
        host: str = "127.0.0.1",
        loop: IoLoop | None = None,
        stream_rates_hz: dict[int, float] | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.host = host
        self.port = port
        self.signing_key = signing_key
        self.tlog = tlog
        self.gcs_udp = gcs_udp
        self._encoder = MavEncoder(vehicle.sysid, AUTOPILOT_COMPID, signing_key=signing_key)
        self._verifier = SignatureVerifier(signing_key) if signing_key is not None else None
        self._own_loop = loop is None
        self._loop = loop if loop is not None else IoLoop(f"vehicle-{vehicle.sysid}-io")
        self._listener: socket.socket | None = None
        self._udp: socket.socket | None = None
        self._clients: dict[int, _Client] = {}
        rates = dict(DEFAULT_STREAM_RATES_HZ)
        if stream_rates_hz:
            rates.update(stream_rates_hz)
        self._default_rates = dict(rates)
        self._intervals: dict[int, float] = {
            k: (1.0 / v if v > 0 else math.inf) for k, v in rates.items()
        }
        self._next_due: dict[int, float] = {}
        self._started = False
        self.clients_served = 0

    @property
    def counters(self) -> dict[str, int]:
        return self.vehicle.counters

    @property
    def client_count(self) -> int:
        return len(self._clients)

    @property
    def loop(self) -> IoLoop:
        return self._loop

    def start(self) -> None:
        if self._started:
            return
        lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        lst.bind((self.host, self.port))
        lst.listen(16)
        lst.setblocking(False)
        self._listener = lst
        if self.port == 0:
            self.port = lst.getsockname()[1]
        if self.gcs_udp is not None:
            self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._udp.setblocking(False)
        self._started = True
        if self._own_loop:
            self._loop.start()
        self._loop.call_wait(self._attach)

    def _attach(self) -> None:
        assert self._listener is not None
        self._loop.register(self._listener, selectors.EVENT_READ, self._on_accept)
        self._loop.add_ticker(self._on_tick)

    def close(self) -> None:
        if not self._started:
            return
        self._started = False
        self._loop.call_wait(self._detach)
        if self._own_loop:
            self._loop.close()

    def _detach(self) -> None:
        self._loop.remove_ticker(self._on_tick)
        if self._listener is not None:
            self._loop.unregister(self._listener)
            self._listener.close()
            self._listener = None
        for cid in list(self._clients):
            self._drop(cid)
        if self._udp is not None:
            self._udp.close()
            self._udp = None

    def __enter__(self) -> VehicleServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def disconnect_clients(self) -> int:
        """Close every client connection (a link cut); the server keeps listening."""

        def run() -> int:
            n = len(self._clients)
            for cid in list(self._clients):
                self._drop(cid)
            return n

        return int(self._loop.call_wait(run) or 0)

    # ------------------------------------------------------------------ socket handling
    def _on_accept(self, _mask: int) -> None:
        assert self._listener is not None
        while True:
            try:
                sock, addr = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            cid = next(_ids)
            self._clients[cid] = _Client(sock, addr, FrameParser(self._verifier))
            self.clients_served += 1
            self.vehicle.count("clients_accepted")
            self._loop.register(sock, selectors.EVENT_READ, lambda m, c=cid: self._on_client(c, m))
            self._emit(mav.MSG_ID_HEARTBEAT, broadcast=False, cid=cid)  # be seen at once

    def _on_client(self, cid: int, mask: int) -> None:
        client = self._clients.get(cid)
        if client is None:
            return
        if mask & selectors.EVENT_WRITE:
            self._flush(cid, client)
            if cid not in self._clients:
                return
        if not mask & selectors.EVENT_READ:
            return
        try:
            data = client.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop(cid)
            return
        if not data:
            self._drop(cid)
            return
        for item in client.parser.feed(data):
            if isinstance(item, BadPacket):
                self._on_bad(item)
            else:
                if self.tlog is not None:
                    self.tlog.write(item.get_msgbuf())
                self._handle(cid, item)

    def _on_bad(self, item: BadPacket) -> None:
        v = self.vehicle
        if item.reason == "bad_signature":
            v.count("bad_signature")
        elif item.reason == "unsigned":
            v.count("unsigned_rejected")
        elif item.reason == "replay":
            v.count("replay_rejected")
        else:
            v.count("bad_packets")

    def _drop(self, cid: int) -> None:
        client = self._clients.pop(cid, None)
        if client is None:
            return
        self._loop.unregister(client.sock)
        with contextlib.suppress(OSError):
            client.sock.close()
        self.vehicle.count("clients_dropped")

    def _flush(self, cid: int, client: _Client) -> None:
        if client.out:
            try:
                sent = client.sock.send(client.out)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError:
                self._drop(cid)
                return
            del client.out[:sent]
        want_write = bool(client.out)
        if want_write != client.writing:
            client.writing = want_write
            events = selectors.EVENT_READ | (selectors.EVENT_WRITE if want_write else 0)
            self._loop.modify(client.sock, events, lambda m, c=cid: self._on_client(c, m))

    def _send_to(self, cid: int, packet: bytes) -> None:
        client = self._clients.get(cid)
        if client is None:
            return
        if len(client.out) > _MAX_CLIENT_BACKLOG:
            self.vehicle.count("slow_client_dropped")
            self._drop(cid)
            return
        client.out += packet
        if not client.writing:
            self._flush(cid, client)

    def _broadcast(self, packet: bytes, *, gcs: bool = False) -> None:
        if not self._clients and not (gcs and self._udp is not None):
            return
        if self.tlog is not None:
            self.tlog.write(packet)
        for cid in list(self._clients):
            self._send_to(cid, packet)
        if gcs and self._udp is not None and self.gcs_udp is not None:
            with contextlib.suppress(OSError):
                self._udp.sendto(packet, self.gcs_udp)

    def _reply(self, cid: int, packet: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(packet)
        self._send_to(cid, packet)

    # ------------------------------------------------------------------ streams
    def _on_tick(self, now: float, dt: float) -> None:
        self.vehicle.tick(dt)
        if not self._clients and self._udp is None:
            return
        for mid, interval in self._intervals.items():
            if not math.isfinite(interval):
                continue
            due = self._next_due.get(mid, 0.0)
            if now >= due:
                # keep the cadence; after a pause (or the first time) restart from now
                self._next_due[mid] = due + interval if now - due < interval else now + interval
                self._emit(mid, broadcast=True)

    def _emit(self, mid: int, *, broadcast: bool, cid: int | None = None) -> bool:
        packet = self._encode_stream(mid)
        if packet is None:
            return False
        if broadcast:
            gcs = mid in (mav.MSG_ID_HEARTBEAT, mav.MSG_ID_GLOBAL_POSITION_INT)
            self._broadcast(packet, gcs=gcs)
        elif cid is not None:
            self._reply(cid, packet)
        return True

    def _encode_stream(self, mid: int) -> bytes | None:
        v = self.vehicle
        enc = self._encoder
        if mid == mav.MSG_ID_HEARTBEAT:
            return enc.heartbeat(
                mav.MAV_TYPE_QUADROTOR,
                mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                v.base_mode,
                v.custom_mode,
                v.system_status,
            )
        if mid == mav.MSG_ID_SYS_STATUS:
            return enc.sys_status(prearm_ok=True)
        if mid == mav.MSG_ID_EXTENDED_SYS_STATE:
            return enc.extended_sys_state(2 if v.flying else 1)  # IN_AIR / ON_GROUND
        if mid == mav.MSG_ID_LOCAL_POSITION_NED:
            p = v.position_ned
            vel = v.velocity_ned
            return enc.local_position_ned(
                v.time_boot_ms,
                (float(p[0]), float(p[1]), float(p[2])),
                (float(vel[0]), float(vel[1]), float(vel[2])),
            )
        if mid == mav.MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, rel = v.global_position()
            vel = v.velocity_ned
            return enc.global_position_int(
                v.time_boot_ms,
                lat,
                lon,
                v.home_alt_amsl_m + rel,
                rel,
                (float(vel[0]), float(vel[1]), float(vel[2])),
            )
        if mid == mav.MSG_ID_ATTITUDE:
            return enc.attitude(v.time_boot_ms, v._yaw_rad)
        if mid == mav.MSG_ID_HOME_POSITION:
            lat, lon = v.home_global()
            return enc.home_position(lat, lon, v.home_alt_amsl_m, (0.0, 0.0, 0.0))
        if mid == mav.MSG_ID_POSITION_TARGET_LOCAL_NED:
            t = v.target_ned
            if t is None:
                p = v.position_ned
                t = (float(p[0]), float(p[1]), float(p[2]))
            return enc.position_target_local_ned(
                v.time_boot_ms, mav.MAV_FRAME_LOCAL_NED, mav.TYPE_MASK_POSITION_ONLY, t
            )
        if mid == mav.MSG_ID_AUTOPILOT_VERSION:
            return enc.autopilot_version(uid=v.sysid)
        return None

    def set_stream_rate(self, msg_id: int, rate_hz: float | None) -> bool:
        """Set a stream's rate (None: the default; 0: stop). False for a message not streamed."""
        if msg_id not in self._default_rates:
            return False
        if rate_hz is None:
            rate_hz = self._default_rates[msg_id]
        self._intervals[msg_id] = 1.0 / rate_hz if rate_hz > 0 else math.inf
        self._next_due[msg_id] = 0.0
        return True

    # ------------------------------------------------------------------ message handling
    def _for_me(self, target_system: int) -> bool:
        return target_system in (0, self.vehicle.sysid)

    def _handle(self, cid: int, msg: Any) -> None:
        mid = msg.get_msgId()
        v = self.vehicle
        if mid == mav.MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            if not self._for_me(msg.target_system):
                v.count("foreign_target_system")
                return
            v.apply_target(
                int(msg.coordinate_frame),
                int(msg.type_mask),
                (float(msg.x), float(msg.y), float(msg.z)),
                float(msg.yaw),
            )
        elif mid in (mav.MSG_ID_COMMAND_LONG, mav.MSG_ID_COMMAND_INT):
            if not self._for_me(msg.target_system):
                v.count("foreign_target_system")
                return
            if mid == mav.MSG_ID_COMMAND_LONG:
                params = (
                    msg.param1, msg.param2, msg.param3, msg.param4,
                    msg.param5, msg.param6, msg.param7,
                )  # fmt: skip
            else:
                params = (
                    msg.param1, msg.param2, msg.param3, msg.param4,
                    float(msg.x), float(msg.y), msg.z,
                )  # fmt: skip
            result = self._command(cid, int(msg.command), tuple(float(p) for p in params))
            self._reply(
                cid,
                self._encoder.command_ack(
                    int(msg.command), result, msg.get_srcSystem(), msg.get_srcComponent()
                ),
            )
        elif mid == mav.MSG_ID_SET_MODE:
            if not self._for_me(msg.target_system):
                return
            v.count("commands")
            if msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = v.set_mode(int(msg.custom_mode))
            else:
                result = mav.MAV_RESULT_DENIED
            self._reply(
                cid,
                self._encoder.command_ack(
                    mav.MSG_ID_SET_MODE, result, msg.get_srcSystem(), msg.get_srcComponent()
                ),
            )
        elif mid == mav.MSG_ID_REQUEST_DATA_STREAM:
            if not self._for_me(msg.target_system):
                return
            group = DATA_STREAM_GROUPS.get(int(msg.req_stream_id), ())
            rate = float(msg.req_message_rate) if msg.start_stop else 0.0
            for m in group:
                self.set_stream_rate(m, rate)
        elif mid == mav.MSG_ID_HEARTBEAT:
            v.count("client_heartbeats")
        else:
            v.count("messages_ignored")

    def _command(self, cid: int, command: int, p: tuple[float, ...]) -> int:
        v = self.vehicle
        v.count("commands")
        if not all(math.isfinite(x) for x in p[:4]):
            return mav.MAV_RESULT_DENIED
        if command == mav.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mav.MAV_RESULT_DENIED
            return v.set_mode(int(p[1]))
        if command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            force = p[1] == mav.ARM_FORCE_MAGIC
            if p[0] == 1.0:
                return v.arm(force)
            if p[0] == 0.0:
                return v.disarm(force)
            return mav.MAV_RESULT_DENIED
        if command == mav.MAV_CMD_NAV_TAKEOFF:
            return v.takeoff(p[6])
        if command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            interval_us = p[1]
            if interval_us == 0:
                rate: float | None = None
            elif interval_us < 0:
                rate = 0.0
            else:
                rate = 1e6 / interval_us
            ok = self.set_stream_rate(int(p[0]), rate)
            return mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED
        if command == mav.MAV_CMD_REQUEST_MESSAGE:
            ok = self._emit(int(p[0]), broadcast=False, cid=cid)
            return mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED
        if command == mav.MAV_CMD_GET_HOME_POSITION:
            self._emit(mav.MSG_ID_HOME_POSITION, broadcast=False, cid=cid)
            return mav.MAV_RESULT_ACCEPTED
        if command == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._emit(mav.MSG_ID_AUTOPILOT_VERSION, broadcast=False, cid=cid)
            return mav.MAV_RESULT_ACCEPTED
        v.count("commands_unsupported")
        return mav.MAV_RESULT_UNSUPPORTED


# ---------------------------------------------------------------------------------------------
# Fleet
# ---------------------------------------------------------------------------------------------


class Fleet:
    """N vehicles, one TCP server each on ``base_port + 10*k``, all on one :class:`IoLoop`."""

    def __init__(
        self,
        origins_xy: Sequence[Sequence[float]],
        *,
        base_port: int = DEFAULT_BASE_PORT,
        dynamics: str = "instant",
        signing_key: bytes | None = None,
        tlog: TlogWriter | None = None,
        gcs_udp: tuple[str, int] | None = None,
        host: str = "127.0.0.1",
        altitude_m: float = 0.0,
        vehicle_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.base_port = base_port
        self.loop = IoLoop("fleet-io")
        self.vehicles = [
            SimVehicle(
                k, origin, dynamics=dynamics, altitude_m=altitude_m, **(vehicle_kwargs or {})
            )
            for k, origin in enumerate(origins_xy)
        ]
        self.servers = [
            VehicleServer(
                v,
                vehicle_port(base_port, v.drone_id),
                signing_key=signing_key,
                tlog=tlog,
                gcs_udp=gcs_udp,
                host=host,
                loop=self.loop,
            )
            for v in self.vehicles
        ]
        self.host = host

    def url(self, drone_id: int) -> str:
        return f"tcp:{self.host}:{vehicle_port(self.base_port, drone_id)}"

    def __len__(self) -> int:
        return len(self.vehicles)

    def __getitem__(self, drone_id: int) -> SimVehicle:
        return self.vehicles[drone_id]

    def __iter__(self) -> Iterator[SimVehicle]:
        return iter(self.vehicles)

    def start(self) -> None:
        self.loop.start()
        started: list[VehicleServer] = []
        try:
            for s in self.servers:
                s.start()
                started.append(s)
        except OSError:
            for s in started:
                s.close()
            self.loop.close()
            raise

    def close(self) -> None:
        for s in self.servers:
            s.close()
        self.loop.close()

    def __enter__(self) -> Fleet:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def counters(self) -> list[dict[str, int]]:
        return [v.counters for v in self.vehicles]


__all__ = [
    "DEFAULT_BASE_PORT",
    "DEFAULT_GCS_UDP",
    "Fleet",
    "IoLoop",
    "SimVehicle",
    "VehicleServer",
    "vehicle_port",
]
