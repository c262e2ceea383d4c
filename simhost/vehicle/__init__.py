"""Simulated vehicles that speak MAVLink 2 like ArduCopter SITL (see ``docs/mavlink.md``).

* :mod:`~simhost.vehicle.kinematics`: :class:`SimVehicle`, one drone's state and dynamics
  (instant or kinematic), thread-safe, no I/O.
* :mod:`~simhost.vehicle.loop`: :class:`IoLoop`, one selectors thread running any number of
  servers (socket I/O, message streams, kinematic ticks).
* :mod:`~simhost.vehicle.server`: :class:`VehicleServer`, a MAVLink 2 TCP server for one
  vehicle (several clients at once, each with its own stream rates; acks to the sender).
* :mod:`~simhost.vehicle.fleet`: :class:`Fleet`, N vehicles on one loop (ten vehicles, one
  thread).
* :mod:`~simhost.vehicle.messages`: :class:`VehicleMessages`, the vehicle-side message builders;
  :mod:`~simhost.vehicle.telemetry`: GPS_RAW_INT, VFR_HUD, BATTERY_STATUS, SYSTEM_TIME,
  STATUSTEXT, TIMESYNC and PING.
* what a ground station uses (``docs/gcs.md``): :mod:`~simhost.vehicle.gcs_services`
  (parameters, missions, global targets, STATUSTEXT events), :mod:`~simhost.vehicle.params`,
  :mod:`~simhost.vehicle.mission_protocol`, :mod:`~simhost.vehicle.autoflight` (RTL and LAND
  that fly), :mod:`~simhost.vehicle.commands`, :mod:`~simhost.vehicle.streams` (rates per
  connection), :mod:`~simhost.vehicle.routing` (ArduPilot's routing between clients),
  :mod:`~simhost.vehicle.gcs_udp` (the fleet's two-way GCS UDP endpoint).
* :mod:`~simhost.vehicle.personality` (base), :mod:`~simhost.vehicle.ardupilot`
  (:class:`ArduCopter`), :mod:`~simhost.vehicle.px4` (:class:`PX4`) and
  :mod:`~simhost.vehicle.registry` (``PERSONALITIES``,
  :func:`get_personality`): what makes a vehicle behave like one autopilot.

The MAVLink codec comes from :mod:`protocol.mavlink`; this package does not import pymavlink.
"""

from __future__ import annotations

from protocol.ids import DEFAULT_BASE_PORT, vehicle_port
from simhost.vehicle.ardupilot import ArduCopter
from simhost.vehicle.fleet import Fleet
from simhost.vehicle.kinematics import SimVehicle
from simhost.vehicle.loop import IoLoop
from simhost.vehicle.messages import VehicleMessages
from simhost.vehicle.personality import Personality, PrepareStep
from simhost.vehicle.px4 import PX4
from simhost.vehicle.registry import DEFAULT_PERSONALITY, PERSONALITIES, get_personality
from simhost.vehicle.server import DEFAULT_GCS_UDP, VehicleServer

__all__ = [
    "DEFAULT_BASE_PORT",
    "DEFAULT_GCS_UDP",
    "DEFAULT_PERSONALITY",
    "PERSONALITIES",
    "PX4",
    "ArduCopter",
    "Fleet",
    "IoLoop",
    "Personality",
    "PrepareStep",
    "SimVehicle",
    "VehicleMessages",
    "VehicleServer",
    "get_personality",
    "vehicle_port",
]
