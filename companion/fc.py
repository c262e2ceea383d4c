"""Flight-controller adapter of the companion over :class:`protocol.mavlink.MavlinkLink`.

The companion is an onboard computer: sysid = its vehicle's (k + 1), compid 191, HEARTBEAT type 18
/ autopilot 8 at 1 Hz. It reads HEARTBEAT (armed, mode) and LOCAL_POSITION_NED, and sends
SET_POSITION_TARGET_LOCAL_NED (type_mask 0x0DF8, MAV_FRAME_LOCAL_NED), streaming the current
target at ``stream_rate_hz`` (>= 4 Hz, as PX4 OFFBOARD needs). It never arms, takes off or
changes mode. What differs between autopilots (when targets may be sent, a setpoint stream
before the offboard mode) is asked of its :class:`companion.autopilot.Autopilot`.
"""

from __future__ import annotations

from dataclasses import dataclass

from companion.autopilot import ArduPilot, Autopilot
from companion.round_logic import local_xy_of_ned, target_ned
from protocol.mavlink import MavlinkLink, VehicleState


@dataclass(frozen=True)
class Readiness:
    state: str  # "idle" when targets may be sent, else "waiting_vehicle" / "waiting_guided"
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
        stream_rate_hz: float = 4.0,
    ) -> None:
        self.uav = uav
        self.autopilot: Autopilot = autopilot if autopilot is not None else ArduPilot()
        self.link = MavlinkLink(
            url,
            source_system=uav + 1,
            source_component=191,
            target_system=uav + 1,
            signing_key=signing_key,
        )
        self.stream_rate_hz = stream_rate_hz

    def start(self) -> None:
        self.link.start()
        self.link.start_target_stream(self.stream_rate_hz)

    def close(self) -> None:
        self.link.close()

    def readiness(self) -> Readiness:
        st = self.link.state
        if st is None:
            return Readiness("waiting_vehicle", "no heartbeat from the vehicle yet", None)
        state, why = self.autopilot.readiness(
            st.connected, st.armed, st.mode, st.position_ned is not None
        )
        return Readiness(state, why, st)

    def pre_offboard(self, altitude_m: float | None) -> bool:
        """While not ready: stream the autopilot's pre-offboard setpoint if it wants one and
        none is streaming yet (:meth:`Autopilot.pre_offboard_target`; ArduPilot never does).
        True when a setpoint was sent now."""
        if not self.autopilot.streams_before_offboard:
            return False
        if self.link.current_target is not None and self.link.target_stream_rate_hz > 0:
            return False
        st = self.link.state
        if st is None or not st.connected:
            return False
        target = self.autopilot.pre_offboard_target(st.position_ned, altitude_m)
        if target is None:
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

    def send_target(
        self, local_xy: tuple[float, float], down_m: float
    ) -> tuple[float, float, float]:
        """Send (and stream) a target; returns the float32 NED values on the wire.

        Raises :class:`protocol.mavlink.InvalidTarget` for non-finite values (the companion's
        own gate, :func:`companion.round_logic.check_target`, runs before this).
        """
        n, e, d = target_ned(local_xy, down_m)
        return self.link.send_position_target(n, e, d)

    @property
    def current_target(self) -> tuple[float, float, float] | None:
        return self.link.current_target

    @property
    def counters(self) -> dict[str, int]:
        return self.link.counters
