"""What a ground station needs from a simulated vehicle beyond a companion's protocol.

:class:`GcsServices` (one per :class:`~simhost.vehicle.server.VehicleServer`) answers
parameters (:mod:`~simhost.vehicle.params`), the mission protocol
(:mod:`~simhost.vehicle.mission_protocol`), TIMESYNC and PING; flies global targets
(SET_POSITION_TARGET_GLOBAL_INT, DO_REPOSITION, MISSION_ITEM guided requests: global <-> local
through the vehicle's home) and RTL / LAND commands; refuses velocity setpoints explicitly
(a STATUSTEXT, counted ``setpoints_refused_velocity``: the simulation flies positions only);
refuses NAV_TAKEOFF while flying (ArduCopter: FAILED); and turns the vehicle's events (mode
changes, arming, the autopilot's own messages) into STATUSTEXTs for every client.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import simhost.vehicle.telemetry as telemetry
from protocol import mavlink as mav
from simhost.vehicle.kinematics import EARTH_RADIUS_M
from simhost.vehicle.mission_protocol import MissionProtocol
from simhost.vehicle.params import param_value_packet

if TYPE_CHECKING:
    from simhost.vehicle.kinematics import SimVehicle

_RELATIVE_FRAMES = frozenset(
    {
        mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        # flat terrain at the home altitude: above terrain = above home
        mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
_AMSL_FRAMES = frozenset({mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT})
_VELOCITY_TEXT_EVERY_S = 2.0


def uses_velocity(type_mask: int) -> bool:
    """A SET_POSITION_TARGET_* that asks for a velocity (velocity bits not all ignored)."""
    return (type_mask & mav.TYPE_MASK_IGNORE_VELOCITY) != mav.TYPE_MASK_IGNORE_VELOCITY


def global_to_local_ned(
    v: SimVehicle, frame: int, lat_deg: float, lon_deg: float, alt_m: float
) -> tuple[float, float, float] | None:
    """Vehicle-local NED (origin: its start point) of a global position, through the same flat
    earth :meth:`SimVehicle.global_position` uses; None for a frame that is not global."""
    if frame in _RELATIVE_FRAMES:
        down = -alt_m
    elif frame in _AMSL_FRAMES:
        down = -(alt_m - v.home_alt_amsl_m)
    else:
        return None
    y = math.radians(lat_deg - v.home_lat_deg) * EARTH_RADIUS_M
    x = math.radians(lon_deg - v.home_lon_deg) * (
        EARTH_RADIUS_M * math.cos(math.radians(v.home_lat_deg))
    )
    return (y - float(v.origin_xy[1]), x - float(v.origin_xy[0]), down)


_FTP_NAK, _FTP_ERR_UNKNOWN_COMMAND = 129, 7


def ftp_nak(encoder: Any, msg: Any) -> bytes:
    """MAVLink FTP is not simulated: every request is NAKed (UnknownCommand), so a GCS falls
    back at once (MAVProxy's ``param fetch`` tries FTP first, then PARAM_REQUEST_LIST)."""
    req = bytes(msg.payload)
    seq = int.from_bytes(req[0:2], "little")
    payload = bytearray(251)
    payload[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
    payload[2] = req[2]  # session
    payload[3] = _FTP_NAK
    payload[4] = 1  # size
    payload[5] = req[3]  # the request's opcode
    payload[12] = _FTP_ERR_UNKNOWN_COMMAND
    return bytes(
        encoder.pack(
            "file_transfer_protocol",
            target_network=0,
            target_system=msg.get_srcSystem(),
            target_component=msg.get_srcComponent(),
            payload=list(payload),
        )
    )


class GcsServices:
    """See the module docstring. ``reply(cid, packet)`` answers one client, ``broadcast(packet)``
    sends to every client."""

    def __init__(
        self,
        vehicle: SimVehicle,
        encoder: Any,
        reply: Callable[[int, bytes], None],
        broadcast: Callable[[bytes], None],
    ) -> None:
        self.vehicle = vehicle
        self.encoder = encoder
        self._reply = reply
        self._broadcast = broadcast
        self.missions = MissionProtocol(encoder, vehicle.say)
        self._last_mode = vehicle.custom_mode
        self._last_armed = vehicle.armed
        self._last_offboard_loss = vehicle.autopilot_state.get("offboard_lost_at_s")
        self._velocity_text_s = -math.inf

    # ---------------------------------------------------------------- messages
    def handle(self, cid: int, msg: Any, now_s: float) -> bool:
        """Answer one message; False when it is none of these services'."""
        mid = msg.get_msgId()
        v = self.vehicle
        if mid == mav.MSG_ID_PARAM_REQUEST_LIST:
            if len(v.params):
                for entry in v.params.entries():
                    self._reply(cid, param_value_packet(self.encoder, v.params, entry))
            return True
        if mid == mav.MSG_ID_PARAM_REQUEST_READ:
            index = int(msg.param_index)
            entry = v.params.entry(index if index >= 0 else str(msg.param_id))
            if entry is not None:
                self._reply(cid, param_value_packet(self.encoder, v.params, entry))
            return True
        if mid == mav.MSG_ID_PARAM_SET:
            entry = v.params.set(str(msg.param_id), float(msg.param_value))
            if entry is not None:
                v.count("params_set")
                self._broadcast(param_value_packet(self.encoder, v.params, entry))
            return True
        if mid == mav.MSG_ID_TIMESYNC:
            if int(msg.tc1) == 0:
                self._reply(cid, telemetry.timesync_answer(self.encoder, int(msg.ts1)))
            return True
        if mid == mav.MSG_ID_PING:
            if int(msg.target_system) == 0:
                self._reply(cid, telemetry.ping_answer(self.encoder, msg))
            return True
        if mid == mav.MSG_ID_FILE_TRANSFER_PROTOCOL:
            self._reply(cid, ftp_nak(self.encoder, msg))
            return True
        if mid == mav.MSG_ID_SET_POSITION_TARGET_GLOBAL_INT:
            self._global_target(msg, now_s)
            return True
        return self.missions.handle(
            msg, lambda pkt: self._reply(cid, pkt), lambda *a: self.reposition(*a)
        )

    def refuse_velocity(self, now_s: float) -> None:
        """A velocity setpoint arrived: count it and say so (at most every 2 s)."""
        self.vehicle.count("setpoints_refused_velocity")
        if now_s - self._velocity_text_s >= _VELOCITY_TEXT_EVERY_S:
            self._velocity_text_s = now_s
            self.vehicle.say(
                mav.MAV_SEVERITY_WARNING, "Velocity setpoints not simulated: refused, holding"
            )

    def _global_target(self, msg: Any, now_s: float) -> None:
        v = self.vehicle
        if int(msg.target_system) not in (0, v.sysid):
            v.count("foreign_target_system")
            return
        mask = int(msg.type_mask)
        if uses_velocity(mask):
            self.refuse_velocity(now_s)
        local = global_to_local_ned(
            v, int(msg.coordinate_frame), msg.lat_int / 1e7, msg.lon_int / 1e7, float(msg.alt)
        )
        v.count("global_setpoints_received")
        if local is None:
            v.count("rejected_frame_or_mask")
            return
        v.apply_target(mav.MAV_FRAME_LOCAL_NED, mask, local, float(msg.yaw))

    # ---------------------------------------------------------------- commands
    def reposition(self, frame: int, lat_deg: float, lon_deg: float, alt_m: float) -> int:
        """Fly to a global position in the offboard mode (GUIDED); a MAV_RESULT."""
        v = self.vehicle
        p = v.personality
        if not v.armed:
            return mav.MAV_RESULT_FAILED
        if v.mode != p.offboard_mode:
            return mav.MAV_RESULT_DENIED
        if lat_deg == 0.0 and lon_deg == 0.0:  # ArduPilot: keep the horizontal position
            lat_deg, lon_deg, _ = v.global_position()
        if not all(math.isfinite(x) for x in (lat_deg, lon_deg, alt_m)):
            return mav.MAV_RESULT_DENIED
        local = global_to_local_ned(v, frame, lat_deg, lon_deg, alt_m)
        if local is None:
            return mav.MAV_RESULT_DENIED
        outcome = v.apply_target(mav.MAV_FRAME_LOCAL_NED, mav.TYPE_MASK_POSITION_ONLY, local)
        return mav.MAV_RESULT_ACCEPTED if outcome == "setpoints_applied" else mav.MAV_RESULT_FAILED

    def command(self, command: int, p: tuple[float, ...], frame: int | None) -> int | None:
        """The answer to a COMMAND_LONG/INT these services own, or None (``frame``: the
        COMMAND_INT's frame; None for COMMAND_LONG, whose positions are degrees)."""
        v = self.vehicle
        pers = v.personality
        if command == mav.MAV_CMD_DO_REPOSITION:
            if pers.name != "ardupilot":
                return None
            change_mode = int(p[1]) & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
            if v.mode != pers.offboard_mode:
                if not change_mode:
                    return mav.MAV_RESULT_DENIED
                result = v.set_mode(pers.modes[pers.offboard_mode])
                if result != mav.MAV_RESULT_ACCEPTED:
                    return result
            if frame is None:
                lat, lon, fr = p[4], p[5], mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
            else:
                lat, lon, fr = p[4] / 1e7, p[5] / 1e7, frame
            return self.reposition(fr, lat, lon, p[6])
        if command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return v.set_mode(pers.modes[pers.rtl_mode])
        if command == mav.MAV_CMD_NAV_LAND:
            return v.set_mode(pers.modes[pers.land_mode])
        if command == mav.MAV_CMD_NAV_TAKEOFF and v.flying:
            result = pers.check_takeoff_flying()
            if result != mav.MAV_RESULT_ACCEPTED:
                v.say(mav.MAV_SEVERITY_WARNING, "Takeoff refused: already flying")
                return result
        return None

    # ---------------------------------------------------------------- events
    def poll(self) -> list[bytes]:
        """STATUSTEXT packets for what happened since the last call (every tick)."""
        v = self.vehicle
        mode, armed = v.custom_mode, v.armed
        if mode != self._last_mode:
            v.say(mav.MAV_SEVERITY_INFO, f"Mode {v.mode}")
            self._last_mode = mode
        if armed != self._last_armed:
            v.say(mav.MAV_SEVERITY_INFO, "Arming motors" if armed else "Disarming motors")
            self._last_armed = armed
        lost = v.autopilot_state.get("offboard_lost_at_s")
        if lost is not None and lost != self._last_offboard_loss:
            self._last_offboard_loss = lost
            v.say(mav.MAV_SEVERITY_WARNING, f"Failsafe: offboard setpoints lost, {v.mode}")
        out = []
        while v.status_texts:
            severity, text = v.status_texts.popleft()
            out.append(telemetry.statustext(self.encoder, severity, text))
        return out


__all__ = ["GcsServices", "global_to_local_ned", "uses_velocity"]
