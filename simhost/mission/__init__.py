"""A live SITL mission: router, fleet, sensor, conductor and companion child processes.

* :mod:`.config`: :class:`MissionConfig` and its nested frozen parts;
* :mod:`.planning`: :func:`make_plan` (the schedule and its float32 prediction);
* :mod:`.launcher`: :func:`companion_command`, :class:`CompanionLauncher`;
* :mod:`.network`: the simhost's Zenoh session;
* :mod:`.resources`: open-files limit and timeouts that grow with the number of drones;
* :mod:`.lifecycle`: :class:`Mission` (set-up, ready, rounds, teardown, report) and
  :func:`run_mission`.
"""

from __future__ import annotations

from simhost.mission.config import (
    DEFAULT_ZENOH_PORT,
    CompanionsConfig,
    ConductorConfig,
    FaultsConfig,
    FleetConfig,
    MissionConfig,
    MissionError,
    NetworkConfig,
    PlanConfig,
    SensorConfig,
    TimingConfig,
)
from simhost.mission.launcher import CompanionLauncher, companion_command
from simhost.mission.lifecycle import Mission, run_mission, write_outputs
from simhost.mission.planning import MissionPlan, load_schedule, make_plan

__all__ = [
    "DEFAULT_ZENOH_PORT",
    "CompanionLauncher",
    "CompanionsConfig",
    "ConductorConfig",
    "FaultsConfig",
    "FleetConfig",
    "Mission",
    "MissionConfig",
    "MissionError",
    "MissionPlan",
    "NetworkConfig",
    "PlanConfig",
    "SensorConfig",
    "TimingConfig",
    "companion_command",
    "load_schedule",
    "make_plan",
    "run_mission",
    "write_outputs",
]
