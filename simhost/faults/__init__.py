"""Fault injection for live missions: what ``emcon-simhost mission`` can break on purpose.

Every fault is one class in one module of this package (a :class:`~simhost.faults.base.Fault`:
its option, parsing, checks, actions on the mission's hook points, report entries and
reliability checks), seeded and scheduled by round so a run can be repeated exactly:

* ``--kill-companion K@R[:restart]`` (:mod:`.kill`): SIGKILL companion K before round R;
  ``restart`` starts it again and waits until it is back before round R + 1.
* ``--cut-mavlink K@R`` (:mod:`.cut`): close every MAVLink connection of vehicle K.
* ``--attack-mavlink K@R:KIND`` (:mod:`.attack`): a third process (``python -m simhost.faults
  attack``) sends malformed or, with ``--signing``, forged MAVLink to vehicle K.
* ``--restart-router R[:DOWN_S]`` (:mod:`.router`): SIGKILL the router child process, restart it.
* ``--fault-observations loss=P,dup=P,delay=P,stale=P,reorder=P[,delay_max_s=S]``
  (:mod:`.observations`): lose, duplicate, delay, replay observations; reorder announcements.
* ``--fuzz-zenoh N`` (:mod:`.fuzz`): N malformed payloads per key before every round.
* ``--boot-order companions-first`` (:mod:`.boot`): companions up and connected before takeoff.
* ``--gcs-streams K@R[:stop|slow|interval]`` (:mod:`.streams`): a ground station changes vehicle
  K's stream rates.
* ``--mode-change K@R[:MODE]`` (:mod:`.modes`): LOITER (or MODE) for 1 s, then back.
* ``--rtl K@R`` (:mod:`.rtl`): vehicle K sent home; its companion must stop and say so.
* ``--setpoint-loss K@R[:SECONDS]`` (:mod:`.setpoints`): vehicle K gets no setpoint for a while.
* ``--sitl-wind SPD[:DIR[:TURB]]@R`` (:mod:`.sitl_wind`), ``--gps-glitch K@R:N,E``
  (:mod:`.gps_glitch`), ``--gps-loss K@R`` (:mod:`.gps_loss`): ArduPilot's simulator parameters
  on real ArduCopter SITL vehicles (``--vehicles sitl``, docs/sitl.md); ``--gps-loss`` also on
  real PX4 (``--vehicles px4-sitl``: SIM_GPS_USED 0).
* ``--mavsdk-handover K@R`` (:mod:`.mavsdk_handover`): MAVSDK takes real PX4 vehicle K and gives
  it back (``--vehicles px4-sitl``).

Flight-controller faults act through the conductor's ground-station links
(:meth:`simhost.conductor.Conductor.gcs_link`) with the vehicles' personality's mode numbers
(:mod:`.vehicle_ops`).

Timing faults of silent missions (``--timing slotted``):

* ``--clock-offset K:SECONDS`` (:mod:`.clock_offset`): companion K's clock reads SECONDS off.
* ``--short-slot K@SLOT[:LEFT_S]`` (:mod:`.short_slot`): K's fix of slot SLOT comes too late
  for its move.
* ``--start-late K@SLOT`` (:mod:`.late_start`): companion K starts only at slot SLOT.
* ``--miss-slot K@SLOT`` (:mod:`.missed_slot`): companion K stalls through slot SLOT.

The conductor re-sends a round's announcement and the missing receivers' observations every
``--resend-after-s`` while reports are missing; companions drop the copies as duplicates.

Adding a fault: a new module with a :class:`Fault` subclass, and one line in :data:`FAULTS`.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from typing import Any

from simhost.faults.attack import AttackMavlink
from simhost.faults.base import (
    CompanionControl,
    Evidence,
    Fault,
    FaultContext,
    FaultSet,
    FaultSpecError,
    RowKind,
)
from simhost.faults.boot import BootOrder
from simhost.faults.clock_offset import ClockOffset
from simhost.faults.cut import CutMavlink
from simhost.faults.fuzz import ZenohFuzz
from simhost.faults.gps_glitch import GpsGlitch
from simhost.faults.gps_loss import GpsLoss
from simhost.faults.kill import KillCompanion
from simhost.faults.late_start import LateStart
from simhost.faults.mavsdk_handover import MavsdkHandover
from simhost.faults.missed_slot import MissedSlot
from simhost.faults.modes import ModeChange
from simhost.faults.observations import ObservationFaults
from simhost.faults.router import RestartRouter
from simhost.faults.rtl import RtlMidMission
from simhost.faults.setpoints import SetpointLoss
from simhost.faults.short_slot import ShortSlot
from simhost.faults.sitl_wind import SitlWind
from simhost.faults.streams import GcsStreams

#: Every fault kind, in the order of their options and of their actions within a round.
FAULTS: tuple[type[Fault], ...] = (
    KillCompanion,
    CutMavlink,
    AttackMavlink,
    RestartRouter,
    ObservationFaults,
    ZenohFuzz,
    ClockOffset,
    ShortSlot,
    LateStart,
    MissedSlot,
    BootOrder,
    GcsStreams,
    ModeChange,
    RtlMidMission,
    SetpointLoss,
    SitlWind,
    GpsGlitch,
    GpsLoss,
    MavsdkHandover,
)

__all__ = [
    "FAULTS",
    "AttackMavlink",
    "BootOrder",
    "ClockOffset",
    "CompanionControl",
    "CutMavlink",
    "Evidence",
    "Fault",
    "FaultContext",
    "FaultSet",
    "FaultSpecError",
    "GcsStreams",
    "GpsGlitch",
    "GpsLoss",
    "KillCompanion",
    "LateStart",
    "MavsdkHandover",
    "MissedSlot",
    "ModeChange",
    "ObservationFaults",
    "RestartRouter",
    "RowKind",
    "RtlMidMission",
    "SetpointLoss",
    "ShortSlot",
    "SitlWind",
    "ZenohFuzz",
    "add_arguments",
    "config_values",
    "from_args",
    "parse_options",
    "row_kinds",
]


def add_arguments(group: argparse._ActionsContainer) -> None:
    """Every fault's option (the mission CLI's "fault injection" group)."""
    for kind in FAULTS:
        kind.add_argument(group)


def parse_options(values: Mapping[str, Any]) -> tuple[Fault, ...]:
    """The faults of option values keyed by destination (``{"kill_companion": ["3@5"]}``);
    :class:`FaultSpecError` naming the option for a bad one, ``KeyError``-free for missing ones.
    """
    unknown = set(values) - {k.dest() for k in FAULTS}
    if unknown:
        raise FaultSpecError(f"unknown fault options {sorted(unknown)}")
    out: list[Fault] = []
    for kind in FAULTS:
        out.extend(kind.from_value(values.get(kind.dest(), kind.default)))
    return tuple(out)


def from_args(args: argparse.Namespace) -> tuple[Fault, ...]:
    """The faults of a parsed mission command line."""
    return parse_options({k.dest(): getattr(args, k.dest()) for k in FAULTS})


def config_values(faults: tuple[Fault, ...]) -> dict[str, Any]:
    """The fault options as ``MissionConfig.to_dict()`` shows them (keyed by destination)."""
    return {
        k.dest(): k.config_value([f for f in faults if type(f) is k])
        for k in FAULTS
        # SITL-only faults appear only when given: built-in missions keep the keys they had
        if not getattr(k, "sitl_only", False) or any(type(f) is k for f in faults)
    }


def row_kinds() -> dict[str, tuple[type[Fault], RowKind]]:
    """Every reliability row: ``{row: (fault class, RowKind)}``."""
    return {row: (k, rk) for k in FAULTS for row, rk in k.rows.items()}
