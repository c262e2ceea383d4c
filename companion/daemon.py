"""The companion daemon: bearings over Zenoh in, SET_POSITION_TARGET_LOCAL_NED out.

One worker thread does everything after a sample arrives (decode, check, Perceive, Explore, Judge,
Execute, report); Zenoh callbacks only enqueue (see :mod:`companion.bus`). Per round in which the
drone receives:

1. **Perceive** the round's observation (seq 0): angles from FY00, identification of withheld
   emitter numbers, own position fix (:mod:`companion.perceive`). Ambiguous labels: report
   ``held_ambiguous`` and hold.
2. **Explore** / **Judge**: the announced mode's :meth:`companion.explore.ExploreMode.live_round`
   (registry :data:`companion.explore.EXPLORE_MODES`), with this daemon's I/O behind
   :class:`companion.explore.RoundIO`: ``measure_at`` visits each candidate (float32 target over
   MAVLink, then a ``probe`` get measured there, matched by track). ``probe`` runs ADNS over the
   candidates, ``predict`` moves on the one observation. An announcement of a mode this
   companion does not know is dropped as ``malformed``.
3. **Execute**: gate the target (finite, within ``max_offset_m`` of the start point), send it and
   keep streaming it; report ``done`` with target, position and error estimates.

As an emitter it reports ``emitting`` and stays put (its current target keeps streaming).
Targets are only sent while the vehicle is armed in its offboard mode (ArduPilot GUIDED, PX4
OFFBOARD), airborne, at the hold altitude of :class:`companion.autopilot.AltitudeRule`
(configured, announced, or settled after the climb; never below ``--min-altitude-m``); otherwise
the status says why it waits. A pilot's mode change stops the targets and keeps the companion's
state; back in the offboard mode it resumes where the vehicle is (no jump). RTL / LAND (and
PX4's AUTO.RTL, AUTO.LAND) make it report ``failsafe``. Bad input is dropped, counted
(``counters`` in every status) and logged with the reason.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.autopilot import AltitudeRule, Autopilot
from companion.autopilot.altitude import DEFAULT_MIN_ALTITUDE_M
from companion.bus import Bus, Inbound, ProbeFailed
from companion.clock import Clock, SystemClock
from companion.explore import (
    NO_ESTIMATE,
    Estimate,
    LiveRound,
    UnknownExploreMode,
    get_explore_mode,
)
from companion.fc import FlightController, Readiness
from companion.logs import JsonLogger
from companion.peje import SearchParams
from companion.perceive import (
    Ambiguous,
    Labelled,
    PerceptionError,
    alpha_from_reply,
    label,
)
from companion.round_logic import (
    RefusedTarget,
    Role,
    RoundBook,
    check_probe_reply,
    check_target,
    default_max_offset_m,
    local_xy_of_ned,
    role_in,
)
from companion.slots import MoveModel, SlotExpired
from protocol.errors import ProtocolError
from protocol.formation_spec import formation_spec
from protocol.geometry import Formation
from protocol.messages import (
    BearingObservation,
    CompanionStatus,
    MissionBrief,
    ProbeRequest,
    RoundAnnouncement,
    decode,
)

if TYPE_CHECKING:
    from companion.slotted import SlotBudget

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

    def __post_init__(self) -> None:
        self.formation.check_id(self.uav)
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


class _Stop(Exception):
    """The daemon is stopping (raised inside a round to abandon it)."""


class Companion:
    def __init__(
        self, cfg: CompanionConfig, log: JsonLogger | None = None, clock: Clock | None = None
    ) -> None:
        self.cfg = cfg
        self.log = log or JsonLogger(uav=cfg.uav, run=cfg.run)
        self.clock = clock or SystemClock()
        self.book = RoundBook(cfg.run, cfg.uav, cfg.formation.n_drones)
        slotted = cfg.timing == "slotted"
        self.counters: dict[str, int] = dict.fromkeys(
            COUNTERS + (SLOTTED_COUNTERS if slotted else ()), 0
        )
        self.search = cfg.search  # a silent mission's brief replaces it
        self.bus = Bus(
            cfg.run,
            cfg.uav,
            list(cfg.zenoh_connect),
            config_file=cfg.zenoh_config,
            onboard=slotted,
            want_brief=cfg.mission is None,
        )
        self.fc = FlightController(
            cfg.mavlink_url,
            cfg.uav,
            autopilot=cfg.autopilot,
            signing_key=cfg.signing_key,
            stream_rate_hz=cfg.stream_rate_hz,
            altitude=AltitudeRule(configured_m=cfg.altitude_m, min_altitude_m=cfg.min_altitude_m),
        )
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self._seq = 0
        self._status = CompanionStatus(uav=cfg.uav, round=-1, state="starting", seq=0)
        self._last_status_s = -math.inf
        self._ready = False
        self._left_guided = False  # seen disarmed / not GUIDED since the vehicle was last ready
        self._ready_state = ("waiting_vehicle", "starting")
        self._ready_mode: str | None = None  # the vehicle's mode when it was last ready
        self._left_note: str | None = None  # why the vehicle left the offboard mode, if it did
        self._sent_count = 0
        self._last_sent_s: float | None = None  # when the link last sent a setpoint
        self._announced_altitude: float | None = None
        self.current_local_xy: tuple[float, float] | None = None
        self.last_error: str | None = None
        self._identify_kw = {
            "method": cfg.identify_method,
            "deviation_m": cfg.deviation_m,
            "noise_std_rad": cfg.bearing_noise_std_rad,
        }
        self._slotted = None
        if slotted:
            from companion.slotted import SlottedRunner

            self._slotted = SlottedRunner(self)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self.log.info(
            "starting",
            mavlink=self.cfg.mavlink_url,
            autopilot=self.cfg.autopilot.name if self.cfg.autopilot else "auto",
            altitude_m=self.cfg.altitude_m,
            min_altitude_m=self.cfg.min_altitude_m,
            zenoh=list(self.cfg.zenoh_connect),
            explore=self.cfg.explore,
            max_offset_m=self.cfg.max_offset_m,
            signing=self.cfg.signing_key is not None,
            timing=self.cfg.timing,
        )
        self.bus.open()
        self.fc.start()
        self._publish(state="waiting_vehicle", detail="waiting for the vehicle's heartbeat")
        loop = self._slotted.loop if self._slotted is not None else self._loop
        self._worker = threading.Thread(target=loop, name="companion-worker", daemon=True)
        self._worker.start()

    def stop(self) -> None:
        self._stop.set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def close(self, timeout_s: float = 1.2) -> None:
        self._stop.set()
        w = self._worker
        if w is not None and w is not threading.current_thread():
            w.join(timeout_s)
        with contextlib.suppress(Exception):
            self._publish(state="stopped", detail="stopping")
        self.fc.close()
        self.bus.close()
        self.log.info("stopped", counters=self._all_counters())

    # ------------------------------------------------------------------ status
    def _all_counters(self) -> dict[str, int]:
        c = dict(self.counters)
        c["queue_overflow"] = self.bus.overflow
        fc = self.fc.counters
        for name in ("sent_setpoints", "rejected_targets", "reconnects", "bad_packets"):
            if name in fc:
                c[f"mavlink_{name}"] = int(fc[name])
        for name in ("stream_rerequests", "refused_altitude"):
            if name in fc:
                c[name] = int(fc[name])
        return c

    @property
    def down_m(self) -> float | None:
        """The NED down of the hold altitude (None while it is not known)."""
        alt = self.fc.hold_altitude_m()
        return None if alt is None else -alt

    def _publish(self, **changes: Any) -> None:
        self._seq += 1
        base = self._status
        fields: dict[str, Any] = {
            "uav": self.cfg.uav,
            "round": base.round,
            "state": base.state,
            "target_ned": self.fc.current_target,
            "position_estimate_xy": base.position_estimate_xy,
            "error_estimate_m": base.error_estimate_m,
            "identification": base.identification,
            "probes": base.probes,
            "detail": base.detail,
        }
        fields.update(changes)
        fields.update(
            seq=self._seq,
            counters=self._all_counters(),
            last_error=self.last_error,
            t_s=self.clock.wall(),
        )
        try:
            self._status = CompanionStatus(**fields)
        except ProtocolError as exc:  # e.g. an identification record too big: report without it
            self.log.error("status_invalid", field=exc.field, error=str(exc))
            fields["identification"] = {"error": f"not reportable: {exc.field}"[:200]}
            fields["last_error"] = str(exc)[:500]
            self._status = CompanionStatus(**fields)
        self._last_status_s = self.clock.monotonic()
        try:
            self.bus.publish_status(self._status)
        except Exception as exc:  # a closed session must not kill the worker
            self.log.warning("status_not_published", error=str(exc))

    def _report_round(self, ann: RoundAnnouncement, state: str, **changes: Any) -> None:
        base = {
            "probes": 0,
            "identification": None,
            "position_estimate_xy": None,
            "error_estimate_m": None,
            "detail": None,
        }
        base.update(changes)
        self._publish(round=ann.round, state=state, **base)
        self.log.info(
            "round_report",
            round=ann.round,
            state=state,
            target_ned=self._status.target_ned,
            error_estimate_m=self._status.error_estimate_m,
            detail=self._status.detail,
        )

    def _reject(self, counter: str, reason: str, **fields: Any) -> None:
        self.counters[counter] = self.counters.get(counter, 0) + 1
        if counter != "early":
            self.last_error = f"{counter}: {reason}"[:500]
        self.log.warning("dropped", counter=counter, reason=reason, **fields)

    @property
    def status(self) -> CompanionStatus:
        return self._status

    # ------------------------------------------------------------------ worker
    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                item: Inbound | None = self.bus.inbox.get(timeout=0.05)
            except queue.Empty:
                item = None
            try:
                self._tick()
                if item is not None:
                    self._handle(item)
            except _Stop:
                break
            except Exception as exc:  # never let one sample kill the daemon
                self.counters["rounds_failed"] += 1
                self.last_error = f"internal: {type(exc).__name__}: {exc}"[:500]
                self.log.error("internal_error", error=repr(exc))

    def _tick(self) -> None:
        now = self.clock.monotonic()
        sent = int(self.fc.link.counters.get("sent_setpoints", 0))
        if sent != self._sent_count:
            self._sent_count, self._last_sent_s = sent, now
        rerequest = self.fc.watch_streams()
        if rerequest is not None:
            self.log.warning(
                "stream_rerequested",
                reason=rerequest,
                rerequests=self.fc.counters_extra["stream_rerequests"],
            )
        r = self.fc.readiness()
        if r.ready and not self._ready:
            self._on_ready(r)
        elif not r.ready and self._ready:
            self._on_not_ready(r, now)
        if not r.ready and r.state in ("waiting_guided", "failsafe"):
            self._left_guided = True  # mode or arming changed: the current point is void
        if not r.ready and r.state != "failsafe" and self.fc.pre_offboard():
            self.log.info("pre_offboard_setpoint", target_ned=self.fc.current_target)
        why = r.why
        if not r.ready and r.state == "waiting_guided" and self._left_note:
            why = f"{self._left_note}; {r.why}"[:500]
        key = (r.state, why)
        if key != self._ready_state:
            self._ready_state = key
            state = r.state
            if r.ready:
                state = (
                    "idle"
                    if self._status.state
                    in ("waiting_vehicle", "waiting_guided", "failsafe", "starting")
                    else self._status.state
                )
            self.log.info(
                "vehicle",
                state=r.state,
                why=why,
                mode=getattr(r.vehicle, "mode", None),
                armed=getattr(r.vehicle, "armed", None),
                hold_altitude_m=self.fc.hold_altitude_m(),
                altitude_source=self.fc.altitude.source,
            )
            self._publish(state=state, detail=why)
        elif self.clock.monotonic() - self._last_status_s >= self.cfg.status_period_s:
            self._publish()

    def _on_not_ready(self, r: Readiness, now: float) -> None:
        """The vehicle stopped taking targets: stop sending, keep the companion's state, and
        say why (a pilot's mode change, RTL/LAND, disarm, link loss, landed)."""
        self._ready = False
        self._left_guided = False
        self.fc.link.stop_target_stream()
        to_mode = getattr(r.vehicle, "mode", None)
        from_mode = self._ready_mode
        age = None if self._last_sent_s is None else round(now - self._last_sent_s, 3)
        if r.state == "failsafe":
            self.counters["failsafes"] += 1
            self.last_error = f"failsafe: {r.why}"[:500]
            self.log.warning("vehicle_failsafe", mode=to_mode, from_mode=from_mode, why=r.why)
        elif r.state == "waiting_guided" and to_mode != from_mode:
            self.counters["mode_handovers"] += 1
            self._left_note = (
                f"vehicle left {from_mode} for {to_mode} (a pilot's or ground station's mode "
                "change, or the autopilot's failsafe): targets stopped"
            )
            self.log.warning(
                "vehicle_left_offboard",
                from_mode=from_mode,
                to_mode=to_mode,
                last_setpoint_sent_s_ago=age,
                stream_rate_hz=self.fc.stream_rate_hz,
            )
        else:
            self.log.warning("vehicle_not_ready", state=r.state, why=r.why)

    def _on_ready(self, r: Readiness) -> None:
        """Armed in the offboard mode (again), airborne, with a hold altitude: the current point
        is where the vehicle is now (a pilot may have moved it: no jump back), kept exactly when
        it has not moved; the altitude is the rule's (``AltitudeRule``)."""
        pos = self.fc.position_local()
        if pos is None:
            return
        self._ready = True
        self._ready_mode = getattr(r.vehicle, "mode", None)
        self._left_note = None
        rate = self.fc.stream_rate_hz
        if self.fc.current_target is not None and not self._left_guided:
            # Only the link was lost (a cut, a reconnect): the vehicle stayed armed in GUIDED,
            # holding the last target; keep it as the current point and stream it again.
            self.fc.link.start_target_stream(rate)
            self.log.info("vehicle_ready", resumed_target_ned=self.fc.current_target)
            return
        ap = self.fc.autopilot
        if ap is None or not ap.streams_before_offboard:
            self.fc.link.clear_target()  # else the pre-offboard setpoint keeps streaming
        prev = self.current_local_xy
        moved = None if prev is None else math.hypot(pos[0][0] - prev[0], pos[0][1] - prev[1])
        if prev is None or moved is None or moved > 1e-3:
            self.current_local_xy = pos[0]
        self.fc.link.start_target_stream(rate)
        self.log.info(
            "vehicle_ready",
            current_local_xy=self.current_local_xy,
            moved_m=moved,
            mode=self._ready_mode,
            down_m=self.down_m,
            altitude_source=self.fc.altitude.source,
        )

    def _handle(self, item: Inbound) -> None:
        n = self.cfg.formation.n_drones
        if item.kind == "round":
            try:
                ann = decode(item.payload, RoundAnnouncement, n_drones=n)
            except ProtocolError as exc:
                self._reject("malformed", str(exc), key=item.key, field=exc.field)
                return
            try:
                get_explore_mode(ann.explore)
            except UnknownExploreMode as exc:
                self._reject(
                    "malformed", f"round {ann.round}: {exc}", key=item.key, field="explore"
                )
                return
            v = self.book.on_announcement(ann)
            if not v.accept:
                self._reject(v.counter or "malformed", v.reason, key=item.key, round=ann.round)
                return
            self._note_altitude(ann)
            self._on_announcement(ann)
            early = self.book.take_early()
            if early is not None:
                self._on_observation(early)
        elif item.kind == "bearings":
            try:
                obs = decode(item.payload, BearingObservation, n_drones=n)
            except ProtocolError as exc:
                self._reject("malformed", str(exc), key=item.key, field=exc.field)
                return
            self._on_observation(obs)

    def _note_altitude(self, ann: RoundAnnouncement) -> None:
        """Take the announcement's mission altitude (once per value; logged)."""
        if ann.altitude_m is None or ann.altitude_m == self._announced_altitude:
            return
        self._announced_altitude = ann.altitude_m
        why = self.fc.announce_altitude(ann.altitude_m)
        if why is not None:
            self.last_error = why[:500]
            self.log.error("altitude_refused", round=ann.round, altitude_m=ann.altitude_m, why=why)
        else:
            self.log.info(
                "altitude_announced",
                round=ann.round,
                altitude_m=ann.altitude_m,
                hold_altitude_m=self.fc.hold_altitude_m(),
                altitude_source=self.fc.altitude.source,
            )

    def _on_announcement(self, ann: RoundAnnouncement) -> None:
        role = role_in(ann, self.cfg.uav)
        self.log.info(
            "round",
            round=ann.round,
            role=role.value,
            emitters=ann.emitters,
            explore=ann.explore,
            k_outer=ann.k_outer,
        )
        if role is Role.EMITTER:
            self.counters["rounds_emitting"] += 1
            self._report_round(ann, "emitting", detail="emitter this round: holding position")
        elif role is Role.RECEIVER:
            self._publish(
                round=ann.round,
                state="busy" if self._ready else self._ready_state[0],
                detail="waiting for the round's observation"
                if self._ready
                else self._ready_state[1],
                probes=0,
            )
        else:
            self._publish(
                round=ann.round,
                state="idle" if self._ready else self._ready_state[0],
                detail="not part of this round",
            )

    def _on_observation(self, obs: BearingObservation) -> None:
        v = self.book.on_observation(obs)
        if not v.accept:
            self._reject(v.counter or "malformed", v.reason, round=obs.round, seq=obs.seq)
            return
        ann = self.book.current
        assert ann is not None and ann.round == obs.round
        self._run_round(ann, obs)

    # ------------------------------------------------------------------ one round
    def _run_round(
        self,
        ann: RoundAnnouncement,
        obs: BearingObservation,
        budget: SlotBudget | None = None,
    ) -> None:
        """Perceive, explore, gate, send, report one round. ``budget`` (silent missions) holds
        the round when its slot has too little time left for the work or the move, and waits
        for the move to settle before the report."""
        cfg = self.cfg
        self._tick()
        if not self._ready or self.current_local_xy is None or self.down_m is None:
            state, why = self._ready_state
            if state == "failsafe":  # not a wait: this round is reported as not flown
                self.counters["rounds_failsafe"] += 1
                self._report_round(ann, "failsafe", detail=f"round {ann.round} not flown: {why}")
                return
            self.counters["rounds_not_ready"] += 1
            self.book.release(ann.round)  # a re-send of this round is taken once ready
            state, why = self._ready_state
            self._publish(round=ann.round, state=state, detail=f"round {ann.round} skipped: {why}")
            self.log.warning("round_skipped", round=ann.round, state=state, why=why)
            return
        if cfg.explore is not None and ann.explore != cfg.explore:
            self.counters["rounds_failed"] += 1
            self._report_round(
                ann,
                "held_error",
                detail=f"round explores by {ann.explore}, this companion by {cfg.explore}",
            )
            return
        t0 = self.clock.monotonic()
        start = self.current_local_xy
        mode = get_explore_mode(ann.explore)
        if budget is not None:
            try:
                budget.check_start(mode.name)
            except SlotExpired as exc:
                self._held_late(ann, exc, start, budget)
                return
        try:
            lab = label(obs, ann, cfg.uav, cfg.formation, **self._identify_kw)
        except Ambiguous as exc:
            self.counters["rounds_ambiguous"] += 1
            self.log.warning("round_ambiguous", round=ann.round, why=exc.why)
            self._report_round(
                ann,
                "held_ambiguous",
                identification={"ambiguous": True, **exc.details},
                detail=exc.why[:500],
            )
            return
        except PerceptionError as exc:
            self.counters["rounds_failed"] += 1
            self.last_error = f"perceive: {exc}"[:500]
            self.log.error("round_failed", round=ann.round, error=str(exc))
            self._report_round(ann, "held_error", detail=str(exc)[:500])
            return
        rnd = LiveRound(
            uav=cfg.uav,
            round=ann.round,
            k_outer=ann.k_outer,
            start_local_xy=start,
            labelled=lab,
            formation=cfg.formation,
            search=self.search,
        )
        io = _DaemonRoundIO(self, ann, lab, budget)
        probes = 0
        try:
            outcome = mode.live_round(rnd, io)
            target, probes = outcome.target_local_xy, outcome.probes
            check_target(target, self.down_m, cfg.max_offset_m)
            if budget is not None:
                budget.check_move(target)
        except SlotExpired as exc:
            self._held_late(ann, exc, start, budget, probes=io.probes, lab=lab, est=io.estimate)
            return
        except RefusedTarget as exc:
            self.counters["refused_targets"] += 1
            self.last_error = str(exc)[:500]
            self.log.error("target_refused", round=ann.round, target=exc.target, why=exc.why)
            self._hold(start, budget)
            self._report_round(
                ann,
                "held_refused",
                detail=str(exc)[:500],
                probes=probes,
                identification=lab.identification,
                position_estimate_xy=io.estimate.position_xy,
                error_estimate_m=io.estimate.error_m,
            )
            return
        except _Stop:
            raise
        except (ProbeFailed, PerceptionError, ProtocolError, ValueError) as exc:
            self.counters["rounds_failed"] += 1
            self.last_error = f"{type(exc).__name__}: {exc}"[:500]
            self.log.error("round_failed", round=ann.round, error=str(exc))
            self._hold(start, budget)
            self._report_round(
                ann,
                "held_error",
                detail=str(exc)[:500],
                probes=probes,
                identification=lab.identification,
            )
            return
        try:
            sent = self.fc.send_target(target, self.down_m)
        except RefusedTarget as exc:  # the altitude rule (landed meanwhile, below the floor)
            self.counters["refused_targets"] += 1
            self.last_error = str(exc)[:500]
            self.log.error("target_refused", round=ann.round, target=exc.target, why=exc.why)
            self._report_round(ann, "held_refused", detail=str(exc)[:500], probes=probes)
            return
        elapsed_ms = round(1e3 * (self.clock.monotonic() - t0), 3)
        self.current_local_xy = local_xy_of_ned(sent)
        self.counters["rounds_done"] += 1
        est = mode.estimate_after_send(rnd, outcome)
        self.log.info(
            "target_sent", round=ann.round, target_ned=sent, probes=probes, elapsed_ms=elapsed_ms
        )
        detail = None if budget is None else budget.finish(mode.name, sent)
        self._report_round(
            ann,
            "done",
            probes=probes,
            identification=lab.identification,
            position_estimate_xy=est.position_xy,
            error_estimate_m=est.error_m,
            detail=detail,
        )

    def _held_late(
        self,
        ann: RoundAnnouncement,
        exc: SlotExpired,
        start: tuple[float, float],
        budget: SlotBudget,
        *,
        probes: int = 0,
        lab: Labelled | None = None,
        est: Estimate = NO_ESTIMATE,
    ) -> None:
        """Too little of the slot left: back to (or stay at) the start point, report
        ``held_late``. Never a half move: the round's target is not sent."""
        self.counters["rounds_late"] = self.counters.get("rounds_late", 0) + 1
        self.log.warning(
            "round_held_late",
            round=ann.round,
            what=exc.what,
            needed_s=round(exc.needed_s, 4),
            left_s=round(exc.left_s, 4),
            probes=probes,
        )
        self._hold(start, budget)
        self._report_round(
            ann,
            "held_late",
            detail=str(exc)[:500],
            probes=probes,
            identification=None if lab is None else lab.identification,
            position_estimate_xy=est.position_xy,
            error_estimate_m=est.error_m,
        )

    def _hold(self, local_xy: tuple[float, float], budget: SlotBudget | None = None) -> None:
        """Go back to (or stay at) the round's start point, if it passes the gate; in a silent
        mission (``budget``) wait until the vehicle is seen there."""
        if self.fc.current_target is None or self.down_m is None:
            return
        with contextlib.suppress(RefusedTarget, ValueError):
            check_target(local_xy, self.down_m, self.cfg.max_offset_m)
            sent = self.fc.send_target(local_xy, self.down_m)
            if budget is not None:
                budget.settle(sent)


class _DaemonRoundIO:
    """The daemon's :class:`companion.explore.RoundIO` for one round: each candidate passes the
    target gate, goes to the vehicle over MAVLink, then a probe is asked over Zenoh and its reply
    matched to the round's labels by track."""

    def __init__(
        self,
        companion: Companion,
        ann: RoundAnnouncement,
        lab: Labelled,
        budget: SlotBudget | None = None,
    ) -> None:
        self._c = companion
        self._ann = ann
        self._lab = lab
        self._budget = budget
        self._seq = 0
        self.estimate: Estimate = NO_ESTIMATE  # the last one reported by progress()

    @property
    def probes(self) -> int:
        """Probes asked so far this round."""
        return self._seq

    def measure_at(self, candidates_local_xy: np.ndarray) -> np.ndarray:
        c = self._c
        cfg = c.cfg
        down = c.down_m
        assert down is not None
        lab = self._lab
        cand = np.asarray(candidates_local_xy, dtype=float)
        out = np.empty((cand.shape[0], len(lab.emitters)))
        for m in range(cand.shape[0]):
            if c.stopping:
                raise _Stop()
            if not c.fc.readiness().ready:
                raise ProbeFailed("vehicle left its offboard mode during the probes")
            local = (float(cand[m, 0]), float(cand[m, 1]))
            check_target(local, down, cfg.max_offset_m)
            if self._budget is not None:
                self._budget.check_probe(local)  # SlotExpired: no time left for this probe
            sent = c.fc.send_target(local, down)
            self._seq += 1
            seq = self._seq
            req = ProbeRequest(receiver=cfg.uav, round=self._ann.round, seq=seq, target_ned=sent)
            # a probe is a flight (kinematic dynamics): its query waits for the hop too
            pos = c.fc.position_local() if m == 0 else ((cand[m - 1, 0], cand[m - 1, 1]), down)
            here = None if pos is None else (float(pos[0][0]), float(pos[0][1]))
            hop_m = math.dist(here, local) if here is not None else cfg.max_offset_m
            timeout_s = cfg.probe_timeout_s + cfg.move_model.move_s(hop_m)
            if self._budget is not None:  # a silent slot: no probe may outlast the deadline
                timeout_s = self._budget.probe_timeout_s(timeout_s, local)
            try:
                raw = c.bus.probe(req, timeout_s)
                reply = decode(raw, BearingObservation, n_drones=cfg.formation.n_drones)
            except (ProbeFailed, ProtocolError) as exc:
                c.counters["probe_failures"] += 1
                raise ProbeFailed(f"probe {seq}: {exc}") from exc
            v = check_probe_reply(reply, req)
            if not v.accept:
                c.counters["probe_failures"] += 1
                raise ProbeFailed(f"probe {seq}: {v.reason}")
            out[m] = alpha_from_reply(reply, lab.labels, lab.emitters)
        return out

    def progress(self, detail: str, estimate: Estimate) -> None:
        self.estimate = estimate
        self._c._publish(
            round=self._ann.round,
            state="busy",
            detail=detail,
            probes=0,
            identification=self._lab.identification,
            position_estimate_xy=estimate.position_xy,
            error_estimate_m=estimate.error_m,
        )
