"""The silent runner: a companion that runs a whole mission on its own clock
(``emcon-companion --timing slotted``).

Before the silence the companion gets the mission once (a :class:`~protocol.messages.MissionBrief`
from ``--mission FILE`` or the one pre-mission message on ``emcon/<run>/mission``). From then on
nothing leaves the drone: it reads only its own sensor (``uav/<k>/onboard/bearings`` and, in probe
mode, ``uav/<k>/onboard/probe``) and writes its status to its log and to
``uav/<k>/onboard/status``, which only the simulator taps. Per slot r of its clock
(:mod:`companion.slots`):

* **emitter**: report ``emitting`` (locally) and hold;
* **receiver**: take the first observation of slot r from its sensor, then run the daemon's own
  round (:meth:`companion.round_runner.RoundRunner.run`: Perceive, the explore mode, the target
  gate, the send) with a :class:`SlotBudget`, which holds the round (``held_late``, never a half
  move) when too little of the slot is left for the round's work, a probe or the move, and waits
  until the vehicle is seen settled before the report. No observation by the slot's deadline:
  ``held_late``.

A companion that starts late, or stalls, takes up the slot its clock says is current; the slots
that passed without it are logged (``slot_missed``) and counted (``slots_missed``). Observations
of an earlier slot, or of one already acted on (the sensor repeats them during the slot), are
counted ``observations_unused`` and dropped.

Runs on the daemon's one worker thread: :class:`companion.daemon.Companion`'s loop hands it
every sample (:meth:`SlottedRunner.handle`), asks it how long to wait (:meth:`SlottedRunner.wait_s`)
and lets it follow its clock (:meth:`SlottedRunner.on_clock`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from companion.explore import UnknownExploreMode, get_explore_mode
from companion.slots import (
    MoveModel,
    SlotMission,
    check_time,
    missed_slots,
    work_estimate_s,
)
from protocol.errors import ProtocolError
from protocol.messages import BearingObservation, MissionBrief, RoundAnnouncement, decode

if TYPE_CHECKING:
    from companion.bus import Bus, Inbound
    from companion.clock import Clock
    from companion.daemon_config import CompanionConfig
    from companion.fc import FlightController
    from companion.logs import JsonLogger
    from companion.round_logic import RoundBook
    from companion.round_runner import RoundRunner
    from companion.status_report import StatusReporter
    from companion.vehicle_watch import VehicleWatch

SETTLE_TOL_M = 0.01  # seen settled: within 1 cm of the target ...
SETTLE_SPEED_MPS = 0.05  # ... and slower than 5 cm/s
PROBE_HISTORY = 20  # probe durations the per-probe estimate looks back on


@dataclass
class SlotHistory:
    """What the last rounds of a silent mission took: work per explore mode, the recent probes."""

    work_s: dict[str, list[float]] = field(default_factory=dict)
    probe_s: list[float] = field(default_factory=list)


class SlotBudget:
    """The deadline of one receiver's round in slot ``slot`` (the round runner's hooks, see
    :meth:`companion.round_runner.RoundRunner.run`). Times are the companion's wall clock; the
    estimates come from ``history`` (and go back to it), the vehicle's place from ``fc`` (else
    ``current_xy()``, the companion's current point), flight times from ``move``."""

    def __init__(
        self,
        history: SlotHistory,
        slot: int,
        start_s: float,
        deadline_s: float,
        *,
        clock: Clock,
        fc: FlightController,
        move: MoveModel,
        log: JsonLogger,
        counters: dict[str, int],
        current_xy: Callable[[], tuple[float, float] | None],
    ) -> None:
        self._h = history
        self._clock = clock
        self._fc = fc
        self._move = move
        self._log = log
        self._counters = counters
        self.slot = slot
        self.deadline_s = deadline_s
        self._t_start = clock.monotonic()
        self.started_s = clock.wall() - start_s  # into the slot (own clock) at the start
        self._last_probe_s: float | None = None
        self._current_xy = current_xy  # the companion's current point
        self._start_xy = current_xy()

    def left_s(self) -> float:
        return self.deadline_s - self._clock.wall()

    def _check(self, what: str, needed_s: float) -> None:
        check_time(self.slot, what, self._clock.wall(), self.deadline_s, needed_s)

    def _vehicle_xy(self) -> tuple[float, float] | None:
        pos = self._fc.position_local()
        if pos is not None:
            return pos[0]
        return self._current_xy()

    def check_start(self, mode: str) -> None:
        """May the round's work start? It needs what this mode's last rounds took (median) plus
        seeing a move settled."""
        needed = work_estimate_s(self._h.work_s.get(mode, ())) + self._move.move_s(0)
        self._check(f"a {mode} round (typically {needed:.3f} s)", needed)

    def check_probe(self, candidate_local_xy: tuple[float, float]) -> None:
        """May one more probe start? It needs the slowest of the recent probes, the flight there
        and, should the round then be held, the flight back to the start point."""
        now = self._clock.monotonic()
        if self._last_probe_s is not None:
            self._h.probe_s.append(now - self._last_probe_s)
            del self._h.probe_s[:-PROBE_HISTORY]
        self._last_probe_s = now
        model = self._move
        here = self._vehicle_xy() or candidate_local_xy
        back = self._start_xy or candidate_local_xy
        needed = (
            max(self._h.probe_s, default=0.0)
            + model.margin * model.flight_s(_dist(here, candidate_local_xy))
            + model.move_s(_dist(candidate_local_xy, back))
        )
        self._check("a probe and the way back", needed)

    def probe_timeout_s(self, default_s: float, candidate_local_xy: tuple[float, float]) -> float:
        """The probe's timeout: the default, but never past what leaves time to fly back to the
        start point before the deadline (at least 10 ms)."""
        back = self._start_xy or candidate_local_xy
        way_back = self._move.move_s(_dist(candidate_local_xy, back))
        return max(0.01, min(default_s, self.left_s() - way_back))

    def check_move(self, target_local_xy: tuple[float, float]) -> None:
        """May the round's move start? Flight time from where the vehicle is, plus settling."""
        here = self._vehicle_xy() or target_local_xy
        d = _dist(here, target_local_xy)
        self._check(f"a move of {d:.3f} m", self._move.move_s(d))

    def settle(self, target_ned: tuple[float, float, float]) -> float | None:
        """Wait (until the deadline) until LOCAL_POSITION_NED shows the vehicle at ``target_ned``
        and at rest; seconds it took, or None when not seen settled in time."""
        t = self._clock.monotonic()

        def settled(st: Any) -> bool:
            p, v = st.position_ned, st.velocity_ned
            if p is None:
                return False
            if math.dist(p, target_ned) > SETTLE_TOL_M:
                return False
            return v is None or math.hypot(*v) <= SETTLE_SPEED_MPS

        try:
            self._fc.link.wait_state(settled, max(self.left_s(), 0.0))
        except TimeoutError:
            return None
        return self._clock.monotonic() - t

    def finish(self, mode: str, sent_ned: tuple[float, float, float]) -> str:
        """After the send: record the round's work time, wait for the move to settle; the
        ``done`` report's detail."""
        work = self._clock.monotonic() - self._t_start
        hist = self._h.work_s.setdefault(mode, [])
        hist.append(work)
        del hist[:-20]
        settle_s = self.settle(sent_ned)
        left = self.left_s()
        self._log.info(
            "slot_work",
            round=self.slot,
            started_s=round(self.started_s, 4),
            work_s=round(work, 4),
            settle_s=None if settle_s is None else round(settle_s, 4),
            left_s=round(left, 4),
        )
        if settle_s is None:
            self._counters["moves_unsettled"] = self._counters.get("moves_unsettled", 0) + 1
            self._log.error("move_unsettled", round=self.slot, target_ned=sent_ned)
            return f"slot {self.slot}: move not seen settled by the deadline"
        return (
            f"slot {self.slot}: work {work:.3f} s, settled {settle_s:.3f} s later, "
            f"{left:.3f} s before the deadline"
        )


def _dist(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


class SlottedRunner:
    """The silent mission of one companion (see the module docstring). It reads the bus's
    mission brief and bearings (``bus``), keeps the slots on ``clock``, runs each receiving
    slot's round through ``rounds`` with a :class:`SlotBudget`, reports through ``reporter``
    and counts in ``counters``; ``book`` is the companion's round book, ``watch`` its vehicle
    watch."""

    def __init__(
        self,
        cfg: CompanionConfig,
        *,
        bus: Bus,
        fc: FlightController,
        clock: Clock,
        log: JsonLogger,
        counters: dict[str, int],
        book: RoundBook,
        reporter: StatusReporter,
        watch: VehicleWatch,
        rounds: RoundRunner,
    ) -> None:
        self._cfg = cfg
        self._bus = bus
        self._fc = fc
        self._clock = clock
        self._log = log
        self._counters = counters
        self._book = book
        self._reporter = reporter
        self._watch = watch
        self._rounds = rounds
        self.mission: SlotMission | None = None
        self.slot: int | None = None  # the slot taken up last (n_slots once the mission is over)
        self.reported: set[int] = set()
        self.missed: list[int] = []
        self.history = SlotHistory()
        self._complete = False
        if cfg.mission is not None:  # adopted before the daemon starts
            self._adopt(cfg.mission, "file")

    # ------------------------------------------------------------------ the worker's hooks
    def wait_s(self) -> float:
        """Sleep until the next slot boundary or deadline, at most 50 ms."""
        m = self.mission
        if m is None:
            return 0.05
        now = self._clock.wall()
        t = m.timing
        r = t.slot_at(now)
        events = [t.start_s(r + 1) - now]
        if 0 <= r < m.n_slots and r not in self.reported:
            events.append(t.deadline_s(r) - now)
        ahead = [e for e in events if e > 0]
        return min(0.05, max(0.001, min(ahead))) if ahead else 0.001

    # ------------------------------------------------------------------ inputs
    def handle(self, item: Inbound) -> None:
        """One sample from the bus: the mission brief, or an observation of this drone."""
        n = self._cfg.formation.n_drones
        if item.kind == "mission":
            try:
                brief = decode(item.payload, MissionBrief)
            except ProtocolError as exc:
                self._reporter.reject("malformed", str(exc), key=item.key, field=exc.field)
                return
            if self.mission is not None:
                self._reporter.reject("duplicate", "mission brief received again", key=item.key)
                return
            self._adopt(brief, "message")
        elif item.kind == "bearings":
            try:
                obs = decode(item.payload, BearingObservation, n_drones=n)
            except ProtocolError as exc:
                self._reporter.reject("malformed", str(exc), key=item.key, field=exc.field)
                return
            self._on_observation(obs)
        else:
            self._reporter.reject(
                "foreign", f"{item.kind} sample in a silent mission", key=item.key
            )

    def _adopt(self, brief: MissionBrief, source: str) -> None:
        cfg = self._cfg
        if brief.run != cfg.run:
            self._reporter.reject(
                "foreign", f"mission brief for run {brief.run!r}, not {cfg.run!r}"
            )
            return
        try:
            mission = SlotMission.from_brief(brief)
            get_explore_mode(mission.explore)
        except (UnknownExploreMode, ValueError) as exc:
            self._reporter.reject("malformed", f"mission brief: {exc}")
            return
        if mission.formation != cfg.formation:
            self._reporter.reject(
                "malformed",
                f"mission formation {mission.formation} differs from this companion's "
                f"{cfg.formation} (--formation-radius-m / --n-circle)",
            )
            return
        self.mission = mission
        self._rounds.search = mission.search
        self._counters["mission_slots"] = mission.n_slots
        self._bus.stop_brief()
        t = mission.timing
        self._log.info(
            "mission",
            source=source,
            explore=mission.explore,
            slots=mission.n_slots,
            t0_unix_s=t.t0_unix_s,
            slot_s=t.slot_s,
            guard_s=t.guard_s,
            clock_offset_s=getattr(self._clock, "offset_s", 0.0),
        )
        if source == "message":  # the file's mission is adopted before the daemon starts
            self._reporter.publish(detail=f"mission of {mission.n_slots} slots received ({source})")

    def _on_observation(self, obs: BearingObservation) -> None:
        m = self.mission
        cur = self.slot
        if obs.receiver != self._cfg.uav:
            self._reporter.reject(
                "foreign", f"observation for uav {obs.receiver}, not {self._cfg.uav}"
            )
            return
        early = self._book.early
        if (
            m is None
            or cur is None
            or obs.round < cur
            or obs.round >= m.n_slots
            or (obs.round == cur and cur in self.reported)
            or (obs.round > cur and early is not None and early.round >= obs.round)
        ):
            # before the mission, an older slot, one already acted on, one already kept: the
            # sensor repeats every observation during its slot
            self._counters["observations_unused"] = self._counters.get("observations_unused", 0) + 1
            return
        v = self._book.on_observation(obs)
        if v.counter == "early":  # its slot has not begun on this clock (it runs late): kept
            self._counters["early"] += 1
            self._log.debug("observation_early", round=obs.round, slot=cur)
            return
        if not v.accept:
            self._reporter.reject(v.counter or "malformed", v.reason, round=obs.round, seq=obs.seq)
            return
        self._act(obs)

    # ------------------------------------------------------------------ the clock
    def on_clock(self) -> None:
        """Follow the slot clock: take up a new slot, hold a slot whose deadline passed."""
        m = self.mission
        if m is None:
            return
        now = self._clock.wall()
        r = min(m.timing.slot_at(now), m.n_slots)
        if r < 0:
            return
        cur = self.slot
        if cur is None or r > cur:
            gone = list(missed_slots(cur, r, m.n_slots))
            if cur is not None and cur < m.n_slots and cur not in self.reported:
                gone.insert(0, cur)  # taken up, but passed (stalled) before its report
            if gone:
                self.missed.extend(gone)
                self._counters["slots_missed"] = self._counters.get("slots_missed", 0) + len(gone)
                self._log.warning(
                    "slot_missed", slots=gone, now_slot=r, missed_total=len(self.missed)
                )
            if r >= m.n_slots:
                self.slot = r
                self._mission_complete()
                return
            self._begin_slot(r)
            return
        if r in self.reported or r >= m.n_slots:
            return
        if now >= m.timing.deadline_s(r):
            ann = self._book.current
            assert ann is not None and ann.round == r
            self._counters["rounds_late"] = self._counters.get("rounds_late", 0) + 1
            why = (
                "no observation"
                if self._watch.ready
                else f"vehicle not ready ({self._watch.ready_state[1]})"
            )
            self._log.warning("round_held_late", round=r, what=why, needed_s=None)
            self._reporter.report_round(ann, "held_late", detail=f"slot {r}: {why} by its deadline")
            self.reported.add(r)

    def _begin_slot(self, r: int) -> None:
        m = self.mission
        assert m is not None
        self.slot = r
        ann: RoundAnnouncement = m.announcement(r)
        v = self._book.on_announcement(ann)
        if not v.accept:  # cannot happen: slots only go forward
            self._log.error("slot_refused", round=r, reason=v.reason)
            return
        self._rounds.announce(ann)  # role, status; an emitter reports "emitting" here
        if self._reporter.status.round == r and self._reporter.status.is_round_report:
            self.reported.add(r)
            return
        early = self._book.take_early()
        if early is not None:
            self._on_observation(early)

    def _act(self, obs: BearingObservation) -> None:
        m = self.mission
        assert m is not None and self._book.current is not None
        r = obs.round
        t = m.timing
        budget = SlotBudget(
            self.history,
            r,
            t.start_s(r),
            t.deadline_s(r),
            clock=self._clock,
            fc=self._fc,
            move=self._cfg.move_model,
            log=self._log,
            counters=self._counters,
            current_xy=lambda: self._watch.current_local_xy,
        )
        self._rounds.run(self._book.current, obs, budget)
        if self._reporter.status.round == r and self._reporter.status.is_round_report:
            self.reported.add(r)

    def _mission_complete(self) -> None:
        if self._complete:
            return
        self._complete = True
        self._log.info(
            "mission_complete",
            slots_missed=self.missed,
            reported=len(self.reported),
            counters=self._reporter.all_counters(),
        )
        self._reporter.publish(detail=f"mission complete; slots missed: {self.missed or 'none'}")
