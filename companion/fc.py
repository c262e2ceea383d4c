"""Flight-controller adapter of the companion over :class:`protocol.mavlink.MavlinkLink`.

The companion is an onboard computer: sysid = its vehicle's (k + 1), compid 191, HEARTBEAT type 18
/ autopilot 8 at 1 Hz. It reads HEARTBEAT (armed, mode), LOCAL_POSITION_NED and EXTENDED_SYS_STATE
(landed state), and sends SET_POSITION_TARGET_LOCAL_NED (type_mask 0x0DF8, MAV_FRAME_LOCAL_NED),
streaming the current target at the autopilot's rate (ArduPilot 4 Hz, PX4 10 Hz) unless
configured. It never arms, takes off or changes mode.

What differs between autopilots (modes, when targets may be sent, a setpoint stream before the
offboard mode) is asked of its :class:`companion.autopilot.Autopilot` (``autopilot=None``: the one
the vehicle's HEARTBEAT.autopilot names). The altitude is the
:class:`~companion.autopilot.AltitudeRule`'s: every target passes :meth:`FlightController.gate`
(airborne, at or above the floor). The :class:`~companion.autopilot.StreamWatch` asks for
LOCAL_POSITION_NED again (SET_MESSAGE_INTERVAL) when a ground station stopped or slowed it.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from companion.autopilot import AltitudeRule, ArduPilot, Autopilot, StreamWatch
from companion.autopilot import autopilot_for_heartbeat as _autopilot_for_heartbeat
from companion.autopilot.altitude import AltitudeRefused
from companion.hold_trim import HoldTrim
from companion.round_logic import RefusedTarget, local_xy_of_ned, target_ned
from protocol.mavlink import MavlinkLink, VehicleState
from protocol.mavlink.constants import (
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MSG_ID_EXTENDED_SYS_STATE,
    MSG_ID_LOCAL_POSITION_NED,
)

MSG_ID_HOME_POSITION = 242  # PX4: the ground's z in the local frame (the altitude rule)
_EXT_STATE_INTERVAL_US = 1_000_000.0  # ask for EXTENDED_SYS_STATE at 1 Hz if none comes


@dataclass(frozen=True)
class Readiness:
    state: str  # "idle" when targets may be sent, else waiting_vehicle / waiting_guided / failsafe
    why: str | None
    vehicle: VehicleState | None

    @property
    def ready(self) -> bool:
        return self.state == "idle"


class FlightController:
    def __init__(
        self,
        url: str,
        uav: int,
        *,
        autopilot: Autopilot | None = None,
        signing_key: bytes | None = None,
        stream_rate_hz: float | None = None,
        altitude: AltitudeRule | None = None,
        position_interval_us: int = 100_000,
        clock: Callable[[], float] = time.monotonic,
        hold_trim: bool = False,
    ) -> None:
        self.uav = uav
        self.trim = HoldTrim() if hold_trim else None  # companion/hold_trim.py
        self._intended: tuple[float, float, float] | None = None  # NED, without the trim
        self._fixed_autopilot = autopilot
        self._detected: Autopilot | None = None
        self.altitude = altitude if altitude is not None else AltitudeRule()
        self.streams = StreamWatch(interval_s=position_interval_us / 1e6)
        self._position_interval_us = position_interval_us
        self._stream_rate_hz = stream_rate_hz
        self._clock = clock
        self._lock = threading.Lock()  # altitude rule and stream watch: reader vs worker thread
        self._positions = threading.Condition()  # LOCAL_POSITION_NED messages seen (counted)
        self._positions_seen = 0
        self._ext_state_seen = False
        self._ext_state_asked_s: float | None = None
        self._connected_since_s: float | None = None
        self.counters_extra: dict[str, int] = {"stream_rerequests": 0, "refused_altitude": 0}
        self.link = MavlinkLink(
            url,
            source_system=uav + 1,
            source_component=191,
            target_system=uav + 1,
            signing_key=signing_key,
            position_interval_us=position_interval_us,
        )
        self.link.add_listener(self._on_message)

    # ---- lifecycle -----------------------------------------------------------------------------
    def start(self) -> None:
        self.link.start()
        self.link.start_target_stream(self.stream_rate_hz)

    def close(self) -> None:
        self.link.close()

    # ---- the autopilot -------------------------------------------------------------------------
    @property
    def autopilot(self) -> Autopilot | None:
        """The configured autopilot, else the one the vehicle's heartbeat names (None before a
        heartbeat, or for an autopilot this companion does not know)."""
        if self._fixed_autopilot is not None:
            return self._fixed_autopilot
        if self._detected is None:
            st = self.link.state
            if st is not None:
                self._detected = _autopilot_for_heartbeat(st.autopilot)
        return self._detected

    @property
    def stream_rate_hz(self) -> float:
        if self._stream_rate_hz is not None:
            return self._stream_rate_hz
        ap = self.autopilot
        return ap.stream_rate_hz if ap is not None else ArduPilot.stream_rate_hz

    # ---- inputs (reader thread) ------------------------------------------------------------------
    def _on_message(self, msg: object) -> None:
        get = getattr(msg, "get_msgId", None)
        if get is None or msg.get_srcSystem() != self.uav + 1:  # type: ignore[attr-defined]
            return
        mid = get()
        if mid == MSG_ID_LOCAL_POSITION_NED:
            t = self._clock()
            with self._lock:
                self.streams.on_message(t)
                self.altitude.on_position(t, float(msg.z), float(msg.vz))  # type: ignore[attr-defined]
                if self.trim is not None:
                    m = msg  # LOCAL_POSITION_NED: x north, y east
                    speed = math.hypot(float(m.vx), float(m.vy))  # type: ignore[attr-defined]
                    self.trim.observe(t, float(m.y), float(m.x), speed)  # type: ignore[attr-defined]
            with self._positions:
                self._positions_seen += 1
                self._positions.notify_all()
        elif mid == MSG_ID_EXTENDED_SYS_STATE:
            with self._lock:
                self._ext_state_seen = True
                self.altitude.on_landed_state(int(msg.landed_state))  # type: ignore[attr-defined]
        elif mid == MSG_ID_HOME_POSITION:
            ap = self.autopilot
            if ap is not None and ap.ground_from_home:
                with self._lock:
                    self.altitude.on_home(float(msg.z))  # type: ignore[attr-defined]

    def announce_altitude(self, altitude_m: float | None) -> str | None:
        """The round announcement's altitude (None: none given); the refusal reason, if any."""
        with self._lock:
            why = self.altitude.announce(altitude_m)
        if why is not None:
            self.counters_extra["refused_altitude"] += 1
        return why

    def hold_altitude_m(self) -> float | None:
        with self._lock:
            return self.altitude.hold_altitude_m()

    def hold_down_m(self) -> float | None:
        """NED down of the hold altitude above the ground (None while it is not known)."""
        with self._lock:
            alt = self.altitude.hold_altitude_m()
            return None if alt is None else self.altitude.down_of(alt)

    # ---- the stream watchdog (worker thread) ----------------------------------------------
    def watch_streams(self) -> str | None:
        """Ask for LOCAL_POSITION_NED (and EXTENDED_SYS_STATE, if none came) again when needed;
        the reason when it did."""
        st = self.link.state
        now = self._clock()
        if st is None or not st.connected:
            self._connected_since_s = None
            return None
        if self._connected_since_s is None:
            self._connected_since_s = now
        with self._lock:
            reason = self.streams.due(now)
            ext_missing = not self._ext_state_seen
        ask_ext = self._ext_state_asked_s is None or now - self._ext_state_asked_s > 2.0
        if ext_missing and now - self._connected_since_s > 2.0 and ask_ext:
            self._ext_state_asked_s = now
            self._set_interval(st, MSG_ID_EXTENDED_SYS_STATE, _EXT_STATE_INTERVAL_US)
        if reason is None:
            return None
        self._set_interval(st, MSG_ID_LOCAL_POSITION_NED, float(self._position_interval_us))
        with self._lock:
            self.streams.on_request(now)
        self.counters_extra["stream_rerequests"] += 1
        return reason

    def _set_interval(self, st: VehicleState, msg_id: int, interval_us: float) -> None:
        """SET_MESSAGE_INTERVAL without waiting for its COMMAND_ACK (the worker must not block)."""
        pkt = self.link.encoder.command_long(
            st.sysid, st.compid, MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), interval_us)
        )
        self.link.send_bytes(pkt)

    # ---- decisions -------------------------------------------------------------------------
    def readiness(self) -> Readiness:
        st = self.link.state
        if st is None:
            return Readiness("waiting_vehicle", "no heartbeat from the vehicle yet", None)
        ap = self.autopilot
        if ap is None:
            return Readiness(
                "waiting_vehicle",
                f"the vehicle's autopilot ({st.autopilot}) is not one this companion knows; "
                "give --autopilot",
                st,
            )
        state, why = ap.readiness(st.connected, st.armed, st.mode, st.position_ned is not None)
        if state != "idle":
            return Readiness(state, why, st)
        with self._lock:
            why = self.altitude.readiness() or self._home_missing(ap)
        if why is not None:
            return Readiness("waiting_vehicle", why, st)
        return Readiness("idle", None, st)

    def _home_missing(self, ap: Autopilot) -> str | None:
        """Why the ground is not known yet (PX4: HOME_POSITION.z; the caller holds the lock)."""
        if ap.ground_from_home and not self.altitude.home_known:
            return "no HOME_POSITION from the vehicle yet: the ground of its local frame is unknown"
        return None

    def gate(self, down_m: float, target: tuple[float, ...] = ()) -> None:
        """Raise :class:`~companion.round_logic.RefusedTarget` unless a target at NED down
        ``down_m`` may go to the vehicle now (airborne, at or above the floor)."""
        with self._lock:
            try:
                self.altitude.gate(down_m)
            except AltitudeRefused as exc:
                self.counters_extra["refused_altitude"] += 1
                raise RefusedTarget(target or (down_m,), str(exc)) from None

    def pre_offboard(self) -> bool:
        """While not ready: stream the autopilot's pre-offboard setpoint (PX4: the vehicle's
        position at the hold altitude) if it wants one, the vehicle is armed, airborne and not
        in its offboard or a stop mode; re-sent when the vehicle moved (a pilot flew it). True
        when a setpoint was sent now."""
        ap = self.autopilot
        if ap is None or not ap.streams_before_offboard:
            return False
        st = self.link.state
        if st is None or not st.connected or not st.armed:
            return False
        if st.mode in ap.stop_modes or st.mode in ap.target_modes:
            return False
        with self._lock:
            # before HOME_POSITION the ground is unknown: a hold would be taken above PX4's EKF
            # origin, 1.3 m below the ground (setpoints 8.714 m above home, measured at load 18)
            if self.altitude.readiness() is not None or self._home_missing(ap) is not None:
                return False
            hold = self.altitude.hold_altitude_m()
            if hold is not None:  # above the origin: the base class makes it down = -hold
                hold -= self.altitude.ground_down_m
        target = ap.pre_offboard_target(st.position_ned, hold)
        if target is None:
            return False
        try:
            wire = self.link.validate_target(*target)
            self.gate(wire[2], wire)
        except (ValueError, RefusedTarget):
            return False
        cur = self.link.current_target
        if (
            cur is not None
            and self.link.target_stream_rate_hz > 0
            and not self.link.stream_paused  # paused by a reconnection: send it again
            and max(abs(a - b) for a, b in zip(cur, wire, strict=True)) < 1e-3
        ):
            return False
        self.link.send_position_target(*target)
        self.link.start_target_stream(self.stream_rate_hz)
        return True

    def position_local(self) -> tuple[tuple[float, float], float] | None:
        """``((east, north), down)`` from the last LOCAL_POSITION_NED, or None."""
        st = self.link.state
        if st is None or st.position_ned is None:
            return None
        return local_xy_of_ned(st.position_ned), float(st.position_ned[2])

    def fresh_position_local(
        self, messages: int = 2, timeout_s: float = 1.0
    ) -> tuple[float, float] | None:
        """(east, north) of a LOCAL_POSITION_NED received after this call: waits for
        ``messages`` more of them (the second one was surely sent after the call), None on
        timeout. For a vehicle whose position wanders (hover): where it is now."""
        with self._positions:
            want = self._positions_seen + messages
            if not self._positions.wait_for(
                lambda: self._positions_seen >= want, timeout=max(0.0, timeout_s)
            ):
                return None
        pos = self.position_local()
        return None if pos is None else pos[0]

    def send_target(
        self, local_xy: tuple[float, float], down_m: float
    ) -> tuple[float, float, float]:
        """Send (and stream) a target; returns the float32 NED values on the wire.

        Raises :class:`~companion.round_logic.RefusedTarget` when the altitude rule forbids it
        (vehicle not airborne, below the floor) and :class:`protocol.mavlink.InvalidTarget` for
        non-finite values (the companion's own gate, :func:`companion.round_logic.check_target`,
        runs before this).
        """
        n, e, d = target_ned(local_xy, down_m)
        self.gate(d, (n, e, d))
        if self.trim is None:
            return self.link.send_position_target(n, e, d)
        wire = self.link.validate_target(n, e, d)  # the intended point, as the round knows it
        self._intended = wire
        self.trim.reset_window()
        te, tn = self.trim.trim
        self.link.send_position_target(wire[0] + tn, wire[1] + te, wire[2])
        return wire

    def trim_tick(self, ready: bool) -> None:
        """One hold-trim step when due (``--hold-trim``; worker thread)."""
        if self.trim is None or not ready:
            return
        if self._intended is None:
            # No target sent yet: the vehicle holds its take-off point, its EKF origin (ArduCopter
            # sets the origin where it boots; the mission places that at the drone's start).
            with self._lock:  # the mission's altitude (configured or announced), never the
                # altitude it happened to settle at after the take-off
                src = self.altitude.source
                hold = self.altitude.hold_altitude_m()
            if hold is None or src not in ("configured", "announced"):
                return
            self._intended = self.link.validate_target(0.0, 0.0, -hold)
        with self._lock:
            new = self.trim.step(self._clock(), (self._intended[1], self._intended[0]))
        if new is None:
            return
        n, e, d = self._intended
        self.link.send_position_target(n + new[1], e + new[0], d)
        self.counters_extra["hold_trims"] = self.trim.steps

    @property
    def current_target(self) -> tuple[float, float, float] | None:
        return self.link.current_target

    @property
    def counters(self) -> dict[str, int]:
        c = self.link.counters
        c.update({k: v for k, v in self.counters_extra.items() if v})
        return c
