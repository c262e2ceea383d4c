"""The COMMAND_LONG / COMMAND_INT commands every simulated vehicle answers (mode, arming,
takeoff, message intervals and requests) for :class:`~simhost.vehicle.server.VehicleServer`;
the ground station's extra commands (DO_REPOSITION, RTL, LAND, takeoff while flying) are
:meth:`simhost.vehicle.gcs_services.GcsServices.command`, asked first."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from protocol import mavlink as mav

if TYPE_CHECKING:
    from simhost.vehicle.kinematics import SimVehicle
    from simhost.vehicle.personality import Personality


class CommandHost(Protocol):
    """What a command acts on: the vehicle, its personality and the per-client streams
    (:class:`~simhost.vehicle.server.VehicleServer` is one)."""

    vehicle: SimVehicle
    personality: Personality

    def set_client_rate(self, cid: int, msg_id: int, rate_hz: float | None) -> bool: ...

    def emit_to(self, cid: int, msg_id: int) -> bool: ...


def run_command(server: CommandHost, cid: int, command: int, p: tuple[float, ...]) -> int:
    """The MAV_RESULT of one command from client ``cid`` (params 1..7 as floats)."""
    v = server.vehicle
    v.count("commands")
    if not server.personality.command_params_ok(command, p):
        return mav.MAV_RESULT_DENIED
    if command == mav.MAV_CMD_DO_SET_MODE:
        custom_mode = server.personality.mode_of_command(p)
        if custom_mode is None:
            return mav.MAV_RESULT_DENIED
        return v.set_mode(custom_mode)
    if command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
        force = p[1] == mav.ARM_FORCE_MAGIC
        if p[0] == 1.0:
            return v.arm(force)
        if p[0] == 0.0:
            return v.disarm(force)
        return mav.MAV_RESULT_DENIED
    if command == mav.MAV_CMD_NAV_TAKEOFF:
        return v.takeoff(server.personality.takeoff_altitude_m(p, v.home_alt_amsl_m))
    if command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
        interval_us = p[1]
        if interval_us == 0:
            rate: float | None = None
        elif interval_us < 0:
            rate = 0.0
        else:
            rate = 1e6 / interval_us
        ok = server.set_client_rate(cid, int(p[0]), rate)  # this client's rate only
        return mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED
    if command == mav.MAV_CMD_REQUEST_MESSAGE:
        ok = server.emit_to(cid, int(p[0]))
        return mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED
    if command == mav.MAV_CMD_GET_HOME_POSITION:
        server.emit_to(cid, mav.MSG_ID_HOME_POSITION)
        return mav.MAV_RESULT_ACCEPTED
    if command == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        server.emit_to(cid, mav.MSG_ID_AUTOPILOT_VERSION)
        return mav.MAV_RESULT_ACCEPTED
    v.count("commands_unsupported")
    return mav.MAV_RESULT_UNSUPPORTED


__all__ = ["CommandHost", "run_command"]
