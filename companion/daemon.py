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
   companion does not know is dropped as ``malformed``. With noise configured
   (``CompanionConfig.noise``, ``--noise-deg``) predict rounds run the fused estimator instead
   (:mod:`companion.fused_round`: every snapshot, fusion across rounds, the deadband), and
   every status carries ``estimate_xy`` / ``covariance_xy``.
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
from typing import TYPE_CHECKING

from companion.autopilot import AltitudeRule
from companion.bus import Bus, Inbound, ProbeFailed
from companion.clock import Clock, SystemClock
from companion.daemon_config import COUNTERS, SLOTTED_COUNTERS, TIMINGS, CompanionConfig
from companion.explore import (
    NO_ESTIMATE,
    Estimate,
    LiveRound,
    UnknownExploreMode,
    get_explore_mode,
)
from companion.fc import FlightController
from companion.fused import FusedNavigator
from companion.fused_round import FusedRounds
from companion.logs import JsonLogger
from companion.perceive import Ambiguous, Labelled, PerceptionError, label
from companion.round_io import DaemonRoundIO, _Stop
from companion.round_logic import (
    RefusedTarget,
    Role,
    RoundBook,
    check_target,
    local_xy_of_ned,
    role_in,
)
from companion.slots import SlotExpired
from companion.status_report import StatusReporter
from companion.vehicle_watch import VehicleWatch
from protocol.errors import ProtocolError
from protocol.messages import (
    BearingObservation,
    CompanionStatus,
    RoundAnnouncement,
    decode,
)

if TYPE_CHECKING:
    from companion.slotted import SlotBudget

__all__ = ["COUNTERS", "SLOTTED_COUNTERS", "TIMINGS", "Companion", "CompanionConfig", "_Stop"]


class Companion(StatusReporter, VehicleWatch, FusedRounds):
    """One drone's companion: lifecycle, the worker loop and its rounds (module docstring)."""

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
            hold_trim=cfg.hold_trim,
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
        self.fused = (  # noisy bearings: predict rounds run the fused estimator
            None if cfg.noise is None else FusedNavigator(cfg.noise, cfg.formation, cfg.uav)
        )
        if self.fused is not None:
            # the identifiers need scipy (~1.3 s to import on a loaded core): import it now, not
            # in the first round with withheld numbers, where ten companions importing it at
            # once made that round late (measured: 11 s at 1 degree, round timeout 10 s)
            from companion.localization import identify_by_consistency  # noqa: F401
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

    # ------------------------------------------------------------------ worker
    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                item: Inbound | None = self.bus.inbox.get(timeout=0.05)
            except queue.Empty:
                item = None
            try:
                self._tick()
                self.fc.trim_tick(self._ready)
                if item is not None:
                    self._handle(item)
            except _Stop:
                break
            except Exception as exc:  # never let one sample kill the daemon
                self.counters["rounds_failed"] += 1
                self.last_error = f"internal: {type(exc).__name__}: {exc}"[:500]
                self.log.error("internal_error", error=repr(exc))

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

    def _on_announcement(self, ann: RoundAnnouncement) -> None:
        role = role_in(ann, self.cfg.uav)
        if self.fused is not None:  # every round advances the covariance model
            me = (self.cfg.uav,) if role is Role.EMITTER else ()
            self.fused.note_round(ann.round, (*ann.emitters, *me))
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
        if self.fused is not None and mode.name == "predict" and ann.hidden_emitters == 0:
            try:
                self._run_fused(ann, obs, None, start, budget)
            except PerceptionError as exc:
                self.counters["rounds_failed"] += 1
                self.last_error = f"perceive: {exc}"[:500]
                self.log.error("round_failed", round=ann.round, error=str(exc))
                self._report_round(ann, "held_error", detail=str(exc)[:500])
            return
        try:
            lab = label(obs, ann, cfg.uav, cfg.formation, **self._identify_kw)
        except Ambiguous as exc:
            if self.fused is not None and mode.name == "predict":
                lab = self._resolve_fused(ann, obs, exc, start)
                if lab is not None:
                    self._run_fused(ann, obs, lab, start, budget)
                    return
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
        if self.fused is not None and mode.name == "predict":
            self._run_fused(ann, obs, lab, start, budget)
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
        io = DaemonRoundIO(self, ann, lab, budget)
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
