"""The companion daemon's configuration (:class:`CompanionConfig`) and its counter names."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from companion.autopilot import Autopilot
from companion.autopilot.altitude import DEFAULT_MIN_ALTITUDE_M
from companion.estimation.receiver import NoiseModel
from companion.explore import get_explore_mode
from companion.peje import SearchParams
from companion.round_logic import default_max_offset_m
from companion.slots import MoveModel
from protocol.formation_spec import formation_spec
from protocol.geometry import Formation
from protocol.messages import MissionBrief

COUNTERS = (
    "malformed",
    "duplicate",
    "stale",
    "foreign",
    "early",
    "queue_overflow",
    "refused_targets",
    "probe_failures",
    "rounds_done",
    "rounds_ambiguous",
    "rounds_failed",
    "rounds_not_ready",
    "rounds_emitting",
    "rounds_failsafe",
    "failsafes",
    "mode_handovers",
)
# Counters of a silent mission only (announced statuses keep the set above).
SLOTTED_COUNTERS = (
    "rounds_late",
    "slots_missed",
    "observations_unused",
    "moves_unsettled",
    "mission_slots",
)
TIMINGS = ("announced", "slotted")


@dataclass(frozen=True)
class CompanionConfig:
    uav: int
    mavlink_url: str
    zenoh_connect: tuple[str, ...]
    run: str
    explore: str | None = (
        None  # None: follow the announcement; else rounds of the other mode are held
    )
    formation: Formation = field(default_factory=Formation)
    search: SearchParams = field(default_factory=SearchParams)
    max_offset_m: float | None = None  # None: default_max_offset_m(formation)
    hold_trim: bool = False  # trim the streamed target so the autopilot's estimate rests on it
    # the altitude to hold above the start; None: the announcement's, else the settled one
    altitude_m: float | None = None
    min_altitude_m: float = DEFAULT_MIN_ALTITUDE_M  # never a target below this above the start
    signing_key: bytes | None = None
    zenoh_config: Path | None = None
    probe_timeout_s: float = 2.0
    status_period_s: float = 1.0
    stream_rate_hz: float | None = None  # None: the autopilot's (ArduPilot 4 Hz, PX4 10 Hz)
    identify_method: str = "consistency"  # or "hierarchical" (the paper's)
    deviation_m: float = 20.0  # assumed max deviation from the desired place (identification)
    bearing_noise_std_rad: float = 0.0  # assumed per-bearing noise std (identification)
    autopilot: Autopilot | None = None  # the flight controller's kind; None: from its heartbeat
    # "announced": rounds follow the conductor's announcements (the test harness);
    # "slotted": a silent mission on the companion's own clock (companion.slotted)
    timing: str = "announced"
    mission: MissionBrief | None = None  # slotted: the mission from a file (None: wait for one)
    move_model: MoveModel = field(default_factory=MoveModel)  # slotted: how long moves take
    # noisy bearings (--noise-deg > 0): predict rounds run the fused estimator
    # (companion.fused); None: today's predict step, bit for bit
    noise: NoiseModel | None = None

    def __post_init__(self) -> None:
        self.formation.check_id(self.uav)
        if self.noise is not None and self.bearing_noise_std_rad == 0.0:
            # identification under noise: the identifiers take the configured sigma
            object.__setattr__(self, "bearing_noise_std_rad", self.noise.noise_std_rad)
        if self.max_offset_m is None:
            object.__setattr__(self, "max_offset_m", default_max_offset_m(self.formation))
        if self.timing not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}, got {self.timing!r}")
        if self.mission is not None:
            if self.timing != "slotted":
                raise ValueError("a mission file is for --timing slotted only")
            if self.mission.run != self.run:
                raise ValueError(f"the mission is for run {self.mission.run!r}, not {self.run!r}")
            if self.mission.desired_formation != self.formation:
                raise ValueError(
                    f"the mission's formation ({self.mission.formation}) is not this "
                    f"companion's (--formation {formation_spec(self.formation)})"
                )
        if self.explore is not None:
            get_explore_mode(self.explore)  # UnknownExploreMode (a ValueError) names the known
        if not (math.isfinite(self.max_offset_m) and self.max_offset_m > 0):
            raise ValueError(f"max_offset_m must be finite and > 0, got {self.max_offset_m!r}")
        if self.identify_method not in ("consistency", "hierarchical"):
            raise ValueError(
                f"identify_method must be consistency or hierarchical, got {self.identify_method!r}"
            )
        if not (math.isfinite(self.min_altitude_m) and self.min_altitude_m >= 0):
            raise ValueError(f"min_altitude_m must be finite and >= 0, got {self.min_altitude_m!r}")
        if self.altitude_m is not None and not (
            math.isfinite(self.altitude_m) and self.altitude_m > 0
        ):
            raise ValueError(f"altitude_m must be finite and > 0, got {self.altitude_m!r}")
        if self.altitude_m is not None and self.altitude_m < self.min_altitude_m:
            raise ValueError(
                f"altitude_m {self.altitude_m:g} is below min_altitude_m {self.min_altitude_m:g}"
            )
        if self.stream_rate_hz is not None and not (
            math.isfinite(self.stream_rate_hz) and self.stream_rate_hz > 0
        ):
            raise ValueError(f"stream_rate_hz must be finite and > 0, got {self.stream_rate_hz!r}")
