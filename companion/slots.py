"""The slot clock of a silent mission (pure): which slot is now, this drone's role in it, and
whether a round's work or a move may still start in it.

In a silent mission (``emcon-companion --timing slotted``) nothing is announced: every companion
holds the whole mission (a :class:`SlotMission`, from a :class:`~protocol.messages.MissionBrief`)
and acts on its own clock. Slot ``r`` is ``[t0 + r·D, t0 + (r + 1)·D)`` in unix seconds as the
companion's clock reads them; its *deadline* is ``guard_s`` before its end. A receiver of slot r
measures, runs PEJE, moves and is settled by the deadline; an emitter holds. With every clock
within ``guard_s`` of the true one, every move of slot r is over (in true time) before slot
r + 1 begins, when the next slot's emitters radiate and its receivers measure.

Nothing here reads a clock: every function takes the time (``now_s``, unix seconds of the
companion's clock) as an argument.

* :class:`SlotTiming`: t0, slot length, guard, number of slots; :meth:`SlotTiming.phase`.
* :class:`SlotMission`: the schedule with its roles, formation, search and timing.
* :class:`MoveModel`: how long a move takes to fly and be seen settled (``instant`` or a
  trapezoidal speed profile).
* :func:`check_time` (raises :class:`SlotExpired`), :func:`work_estimate_s`, :func:`missed_slots`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.peje.params import SearchParams
from companion.round_logic import Role
from protocol.formation_spec import formation_spec
from protocol.geometry import Formation
from protocol.messages import MissionBrief, RoundAnnouncement

DEFAULT_GUARD_S = 0.25
"""Default guard: the clock error a schedule tolerates (±0.2 s) plus 50 ms of scheduling jitter."""

DEFAULT_SETTLE_S = 0.15
"""Time to *see* a move settled: one LOCAL_POSITION_NED period (10 Hz) plus the link's latency."""

MAX_CLOCK_OFFSET_S = 0.2
"""The clock error silent missions are specified for (each companion within ±0.2 s)."""

WORK_HISTORY = 5  # rounds of one explore mode the work estimate looks back on


class SlotExpired(RuntimeError):
    """Too little of the slot is left for what the round would do next: the companion holds (no
    half moves) and reports the slot ``held_late``."""

    def __init__(self, slot: int, what: str, needed_s: float, left_s: float) -> None:
        self.slot = slot
        self.what = what
        self.needed_s = needed_s
        self.left_s = left_s
        super().__init__(
            f"slot {slot}: {what} needs {needed_s:.3f} s, {max(left_s, 0.0):.3f} s left to the "
            "deadline: holding"
        )


@dataclass(frozen=True)
class SlotPhase:
    """Where a time falls: ``slot`` (may be < 0 before t0 or >= n_slots after the mission),
    seconds since the slot began and until its deadline (negative once past it)."""

    slot: int
    since_start_s: float
    to_deadline_s: float
    n_slots: int

    @property
    def before_mission(self) -> bool:
        return self.slot < 0

    @property
    def after_mission(self) -> bool:
        return self.slot >= self.n_slots

    @property
    def in_mission(self) -> bool:
        return 0 <= self.slot < self.n_slots


@dataclass(frozen=True)
class SlotTiming:
    """``n_slots`` slots of ``slot_s`` seconds from ``t0_unix_s``; moves settled ``guard_s``
    before each slot ends."""

    t0_unix_s: float
    slot_s: float
    n_slots: int
    guard_s: float = DEFAULT_GUARD_S

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t0_unix_s) and self.t0_unix_s >= 0):
            raise ValueError(f"t0_unix_s must be finite and >= 0, got {self.t0_unix_s!r}")
        if not (math.isfinite(self.slot_s) and self.slot_s > 0):
            raise ValueError(f"slot_s must be finite and > 0, got {self.slot_s!r}")
        if not (math.isfinite(self.guard_s) and 0 <= self.guard_s < self.slot_s / 2):
            raise ValueError(
                f"guard_s must be >= 0 and below half the slot ({self.slot_s / 2:g} s), "
                f"got {self.guard_s!r}"
            )
        if isinstance(self.n_slots, bool) or not isinstance(self.n_slots, int) or self.n_slots < 1:
            raise ValueError(f"n_slots must be an integer >= 1, got {self.n_slots!r}")

    def start_s(self, r: int) -> float:
        return self.t0_unix_s + r * self.slot_s

    def end_s(self, r: int) -> float:
        return self.t0_unix_s + (r + 1) * self.slot_s

    def deadline_s(self, r: int) -> float:
        """Every move of slot ``r`` is settled by then (``guard_s`` before the slot ends)."""
        return self.end_s(r) - self.guard_s

    @property
    def end_of_mission_s(self) -> float:
        return self.end_s(self.n_slots - 1)

    def slot_at(self, now_s: float) -> int:
        """The slot ``now_s`` falls in (negative before t0, ``>= n_slots`` after the last)."""
        return math.floor((now_s - self.t0_unix_s) / self.slot_s)

    def phase(self, now_s: float) -> SlotPhase:
        r = self.slot_at(now_s)
        return SlotPhase(r, now_s - self.start_s(r), self.deadline_s(r) - now_s, self.n_slots)

    def work_window_s(self, max_offset_s: float = 0.0) -> float:
        """True-time seconds a receiver has for its round in the worst case of a clock
        ``max_offset_s`` off (<= ``guard_s``): from the slot's start in true time (when its
        observation exists) to its own deadline, ``slot_s - guard_s - |offset|``."""
        return self.slot_s - self.guard_s - abs(max_offset_s)


@dataclass(frozen=True, eq=False)
class SlotMission:
    """A whole silent mission as a companion holds it: run, explore mode, the emitters of every
    slot (FY00 and FY01 included), the formation, the search the planner simulated, the clock."""

    run: str
    explore: str
    schedule: tuple[tuple[int, ...], ...]
    formation: Formation
    search: SearchParams
    timing: SlotTiming

    def __post_init__(self) -> None:
        if len(self.schedule) != self.timing.n_slots:
            raise ValueError(
                f"schedule has {len(self.schedule)} slots, the timing {self.timing.n_slots}"
            )
        n = self.formation.n_drones
        for r, row in enumerate(self.schedule):
            if not set(self.formation.references) <= set(row):
                raise ValueError(f"slot {r}: emitters {row} must include FY00 and FY01")
            bad = [k for k in row if not 0 <= k < n]
            if bad:
                raise ValueError(f"slot {r}: emitters {bad} outside 0..{n - 1}")

    @classmethod
    def from_brief(cls, brief: MissionBrief) -> SlotMission:
        """The mission a :class:`~protocol.messages.MissionBrief` describes (ValueError, e.g.
        :class:`~companion.peje.params.InvalidSearchParams`, when it does not make one)."""
        return cls(
            run=brief.run,
            explore=brief.explore,
            schedule=tuple(tuple(sorted(row)) for row in brief.schedule),
            formation=brief.desired_formation,
            search=SearchParams(
                w=brief.grid_w,
                h=brief.grid_h,
                step0_m=brief.step0_m,
                n_inter=brief.n_inter,
                eta_inter=brief.eta_inter,
                eta_outer=brief.eta_outer,
                n_adj=len(brief.schedule),
            ),
            timing=SlotTiming(
                t0_unix_s=brief.t0_unix_s,
                slot_s=brief.slot_s,
                n_slots=len(brief.schedule),
                guard_s=brief.guard_s,
            ),
        )

    def to_brief(self) -> MissionBrief:
        s, t = self.search, self.timing
        return MissionBrief(
            run=self.run,
            explore=self.explore,
            schedule=self.schedule,
            formation=formation_spec(self.formation),
            grid_w=s.w,
            grid_h=s.h,
            step0_m=float(s.step0_m),
            n_inter=s.n_inter,
            eta_inter=float(s.eta_inter),
            eta_outer=float(s.eta_outer),
            t0_unix_s=float(t.t0_unix_s),
            slot_s=float(t.slot_s),
            guard_s=float(t.guard_s),
        )

    @property
    def n_slots(self) -> int:
        return self.timing.n_slots

    def emitters(self, r: int) -> tuple[int, ...]:
        return self.schedule[r]

    def receivers(self, r: int) -> tuple[int, ...]:
        em = set(self.schedule[r])
        return tuple(k for k in self.formation.ids if k not in em)

    def role(self, uav: int, r: int) -> Role:
        """``EMITTER`` or ``RECEIVER`` in slot ``r`` (every drone that does not emit listens);
        ``IDLE`` outside the mission."""
        if not 0 <= r < self.n_slots:
            return Role.IDLE
        return Role.EMITTER if uav in self.schedule[r] else Role.RECEIVER

    def announcement(self, r: int) -> RoundAnnouncement:
        """Slot ``r`` in the shape the companion's round logic takes (never sent: in a silent
        mission every companion makes its own from the schedule). ``k_outer`` is the slot index,
        as the planner simulates it; every emitter is named."""
        return RoundAnnouncement(
            run=self.run,
            round=r,
            emitters=self.schedule[r],
            receivers=self.receivers(r),
            explore=self.explore,
            k_outer=r,
            deadline_s=self.timing.slot_s,
        )


@dataclass(frozen=True)
class MoveModel:
    """How long a move takes: ``kind`` "instant" (the SITL's instant dynamics hold a target on
    receipt) or "kinematic" (a trapezoidal speed profile with ``max_speed_mps`` and
    ``max_accel_mps2``, the vehicle's WPNAV_SPEED / WPNAV_ACCEL), stretched by ``margin`` for the
    controller's discrete steps, plus ``settle_s`` to see it settled in LOCAL_POSITION_NED."""

    kind: str = "kinematic"
    max_speed_mps: float = 10.0
    max_accel_mps2: float = 5.0
    settle_s: float = DEFAULT_SETTLE_S
    margin: float = 1.2

    def __post_init__(self) -> None:
        if self.kind not in ("instant", "kinematic"):
            raise ValueError(f"move model must be instant or kinematic, got {self.kind!r}")
        for name in ("max_speed_mps", "max_accel_mps2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ValueError(f"settle_s must be finite and >= 0, got {self.settle_s!r}")
        if not (math.isfinite(self.margin) and self.margin >= 1):
            raise ValueError(f"margin must be finite and >= 1, got {self.margin!r}")

    def flight_s(self, distance_m: float) -> float:
        """Seconds to fly ``distance_m`` from rest to rest (0 for instant dynamics)."""
        d = abs(float(distance_m))
        if self.kind == "instant" or d == 0.0:
            return 0.0
        v, a = self.max_speed_mps, self.max_accel_mps2
        if d <= v * v / a:  # triangular profile: never reaches max speed
            return 2.0 * math.sqrt(d / a)
        return d / v + v / a

    def move_s(self, distance_m: float) -> float:
        """Seconds from sending a target ``distance_m`` away to seeing the vehicle settled."""
        return self.margin * self.flight_s(distance_m) + self.settle_s


def slot_minimum_s(
    work_s: float,
    move_s: float,
    guard_s: float = DEFAULT_GUARD_S,
    max_offset_s: float = MAX_CLOCK_OFFSET_S,
) -> float:
    """The shortest slot in which a round of ``work_s`` and a move of ``move_s`` (flight and
    settling) fit with every clock up to ``max_offset_s`` off: the slot less the guard and the
    worst offset (:meth:`SlotTiming.work_window_s`) must hold both. Rounded up to 50 ms."""
    need = guard_s + abs(max_offset_s) + work_s + move_s
    return math.ceil(need * 20 - 1e-9) / 20


def check_time(slot: int, what: str, now_s: float, deadline_s: float, needed_s: float) -> None:
    """Raise :class:`SlotExpired` unless ``needed_s`` more seconds end by ``deadline_s``."""
    left = deadline_s - now_s
    if not needed_s <= left:
        raise SlotExpired(slot, what, needed_s, left)


def work_estimate_s(durations_s: Sequence[float]) -> float:
    """What the next round of a mode will take, from the last :data:`WORK_HISTORY` rounds of it:
    their median (0 with none). The median, not the maximum: one round slowed by the machine's
    load must not hold every later one."""
    recent = sorted(float(d) for d in list(durations_s)[-WORK_HISTORY:])
    if not recent:
        return 0.0
    m = len(recent)
    return recent[m // 2] if m % 2 else 0.5 * (recent[m // 2 - 1] + recent[m // 2])


def missed_slots(last_slot: int | None, now_slot: int, n_slots: int) -> range:
    """Slots of the mission that passed between ``last_slot`` (the last one this companion took
    up, None before any) and ``now_slot`` without it: the slots a stalled or late-started
    companion missed."""
    first = 0 if last_slot is None else last_slot + 1
    return range(max(first, 0), max(min(now_slot, n_slots), 0))
