"""The messages a simulated vehicle sends, built through the codec's generic
:meth:`protocol.mavlink.MavEncoder.pack` (this package imports no pymavlink).

:class:`VehicleMessages` wraps one vehicle-side :class:`~protocol.mavlink.MavEncoder`
(sysid k + 1, compid 1): one builder per message, taking SI units and degrees where MAVLink wants
integers (1e7 degrees, millimetres, cm/s), and :meth:`VehicleMessages.stream`, the packet of one
streamed message for the vehicle's current state (the heartbeat fields come from the vehicle's
personality).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import simhost.vehicle.telemetry as telemetry
from protocol import mavlink as mav
from protocol.mavlink import MavEncoder
from simhost.vehicle.personality import CAPABILITIES

if TYPE_CHECKING:
    from simhost.vehicle.kinematics import SimVehicle

#: onboard_control_sensors of SYS_STATUS: gyro, accel, mag, baro, gps, ahrs, motors, ...
SENSORS = 0x0020FC2F


class VehicleMessages:
    """Vehicle-side builders over one encoder; each returns the packed (maybe signed) bytes."""

    def __init__(self, encoder: MavEncoder) -> None:
        self.encoder = encoder

    def heartbeat(
        self, mav_type: int, autopilot: int, base_mode: int, custom_mode: int, system_status: int
    ) -> bytes:
        return self.encoder.heartbeat(mav_type, autopilot, base_mode, custom_mode, system_status)

    def sys_status(self, *, prearm_ok: bool = True, voltage_mv: int = 12600) -> bytes:
        # the fence is neither present nor enabled (FENCE_ENABLE 0) and healthy (no breach),
        # as ArduPilot reports it
        health = (
            SENSORS | mav.SYS_STATUS_GEOFENCE | (mav.SYS_STATUS_PREARM_CHECK if prearm_ok else 0)
        )
        present = SENSORS | mav.SYS_STATUS_PREARM_CHECK
        return self.encoder.pack(
            "sys_status",
            onboard_control_sensors_present=present,
            onboard_control_sensors_enabled=present,
            onboard_control_sensors_health=health,
            load=100,
            voltage_battery=voltage_mv,
            current_battery=500,
            battery_remaining=90,
            drop_rate_comm=0,
            errors_comm=0,
            errors_count1=0,
            errors_count2=0,
            errors_count3=0,
            errors_count4=0,
        )

    def local_position_ned(
        self, time_boot_ms: int, pos_ned: tuple[float, float, float], vel_ned: tuple[float, ...]
    ) -> bytes:
        n, e, d = pos_ned
        vn, ve, vd = vel_ned
        return self.encoder.pack(
            "local_position_ned", time_boot_ms=time_boot_ms, x=n, y=e, z=d, vx=vn, vy=ve, vz=vd
        )

    def global_position_int(
        self,
        time_boot_ms: int,
        lat_deg: float,
        lon_deg: float,
        alt_amsl_m: float,
        relative_alt_m: float,
        vel_ned: tuple[float, ...],
        heading_deg: float = 0.0,
    ) -> bytes:
        vn, ve, vd = (round(v * 100) for v in vel_ned)
        return self.encoder.pack(
            "global_position_int",
            time_boot_ms=time_boot_ms,
            lat=round(lat_deg * 1e7),
            lon=round(lon_deg * 1e7),
            alt=round(alt_amsl_m * 1000),
            relative_alt=round(relative_alt_m * 1000),
            vx=vn,
            vy=ve,
            vz=vd,
            hdg=round(heading_deg * 100) % 36000,
        )

    def home_position(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float, pos_ned: tuple[float, ...]
    ) -> bytes:
        n, e, d = pos_ned
        return self.encoder.pack(
            "home_position",
            latitude=round(lat_deg * 1e7),
            longitude=round(lon_deg * 1e7),
            altitude=round(alt_amsl_m * 1000),
            x=n,
            y=e,
            z=d,
            q=[1.0, 0.0, 0.0, 0.0],
            approach_x=0.0,
            approach_y=0.0,
            approach_z=0.0,
        )

    def attitude(self, time_boot_ms: int, yaw_rad: float = 0.0) -> bytes:
        return self.encoder.pack(
            "attitude",
            time_boot_ms=time_boot_ms,
            roll=0.0,
            pitch=0.0,
            yaw=yaw_rad,
            rollspeed=0.0,
            pitchspeed=0.0,
            yawspeed=0.0,
        )

    def extended_sys_state(self, landed_state: int) -> bytes:
        return self.encoder.pack("extended_sys_state", vtol_state=0, landed_state=landed_state)

    def command_ack(
        self, command: int, result: int, target_system: int = 0, target_component: int = 0
    ) -> bytes:
        return self.encoder.pack(
            "command_ack",
            command=command,
            result=result,
            progress=0,
            result_param2=0,
            target_system=target_system,
            target_component=target_component,
        )

    def position_target_local_ned(
        self, time_boot_ms: int, frame: int, type_mask: int, pos_ned: tuple[float, ...]
    ) -> bytes:
        n, e, d = pos_ned
        return self.encoder.pack(
            "position_target_local_ned",
            time_boot_ms=time_boot_ms,
            coordinate_frame=frame,
            type_mask=type_mask,
            x=n,
            y=e,
            z=d,
            vx=0,
            vy=0,
            vz=0,
            afx=0,
            afy=0,
            afz=0,
            yaw=0,
            yaw_rate=0,
        )

    def autopilot_version(
        self, uid: int, *, capabilities: int = CAPABILITIES, flight_sw_version: int = 0
    ) -> bytes:
        zeros8 = [0] * 8
        return self.encoder.pack(
            "autopilot_version",
            capabilities=capabilities,
            flight_sw_version=flight_sw_version,
            middleware_sw_version=0,
            os_sw_version=0,
            board_version=0,
            flight_custom_version=zeros8,
            middleware_custom_version=zeros8,
            os_custom_version=zeros8,
            vendor_id=0,
            product_id=0,
            uid=uid,
        )

    # ------------------------------------------------------------------ streams
    def stream(self, mid: int, v: SimVehicle) -> bytes | None:
        """The packet of message ``mid`` for vehicle ``v`` now, or None for a message a
        simulated vehicle does not send."""
        p = v.personality
        if mid == mav.MSG_ID_HEARTBEAT:
            return self.heartbeat(
                p.mav_type, p.mav_autopilot, v.base_mode, v.custom_mode, v.system_status
            )
        if mid == mav.MSG_ID_SYS_STATUS:
            return self.sys_status(prearm_ok=True)
        if mid == mav.MSG_ID_EXTENDED_SYS_STATE:
            return self.extended_sys_state(p.landed_state(v.flying, v.custom_mode))
        if mid == mav.MSG_ID_LOCAL_POSITION_NED:
            pos = v.position_ned
            vel = v.velocity_ned
            return self.local_position_ned(
                v.time_boot_ms,
                (float(pos[0]), float(pos[1]), float(pos[2])),
                (float(vel[0]), float(vel[1]), float(vel[2])),
            )
        if mid == mav.MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, rel = v.global_position()
            vel = v.velocity_ned
            return self.global_position_int(
                v.time_boot_ms,
                lat,
                lon,
                v.home_alt_amsl_m + rel,
                rel,
                (float(vel[0]), float(vel[1]), float(vel[2])),
            )
        if mid == mav.MSG_ID_ATTITUDE:
            return self.attitude(v.time_boot_ms, v.yaw_rad)
        if mid == mav.MSG_ID_HOME_POSITION:
            lat, lon = v.home_global()
            return self.home_position(lat, lon, v.home_alt_amsl_m, (0.0, 0.0, 0.0))
        if mid == mav.MSG_ID_POSITION_TARGET_LOCAL_NED:
            t = v.target_ned
            if t is None:
                pos = v.position_ned
                t = (float(pos[0]), float(pos[1]), float(pos[2]))
            return self.position_target_local_ned(
                v.time_boot_ms, mav.MAV_FRAME_LOCAL_NED, mav.TYPE_MASK_POSITION_ONLY, t
            )
        if mid == mav.MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version(
                uid=v.sysid, capabilities=p.capabilities, flight_sw_version=p.flight_sw_version
            )
        # GPS_RAW_INT, VFR_HUD, BATTERY_STATUS, ...
        return telemetry.stream(self.encoder, mid, v)


__all__ = ["SENSORS", "VehicleMessages"]
