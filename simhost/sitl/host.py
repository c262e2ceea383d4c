"""What a real-autopilot fleet's mission glue (:mod:`simhost.sitl.mission`,
:mod:`simhost.px4sitl.mission`) uses of the mission that runs it: :class:`FleetHost`, a
Protocol that :class:`simhost.mission.lifecycle.Mission` satisfies. The glue sees the mission
through it and never imports the lifecycle, so the lifecycle may call the glue without a loop."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol


class FleetHost(Protocol):
    """The mission's parts the fleet glue reads and sets (types of the lifecycle's own)."""

    cfg: Any  #: simhost.mission.config.MissionConfig
    plan: Any  #: simhost.mission.planning.MissionPlan, once planned
    out: Path  #: the mission's out dir
    tlog: Any  #: the mission's TlogWriter
    signing_key: bytes | None
    events: Any  #: simhost.events.EventLog, once the mission started
    conductor: Any  #: simhost.conductor.Conductor
    fleet: Any  #: the backend fleet, once started
    silent: Any  #: simhost.mission.silent.SilentMission of a silent mission, else None
    timings: dict[str, float]
    results: list[Any]  #: the rounds run so far (simhost.rounds.RoundResult)
    say: Callable[[str], None]  #: one progress line to the user
    _stack: contextlib.ExitStack  #: the mission's teardown, last in first out

    def _read_fleet(self) -> None: ...
