"""One round of the companion, top to bottom (:class:`RoundRunner`).

Per round in which the drone receives (:meth:`RoundRunner.run`):

1. **Ready?** The vehicle must take targets (:class:`companion.vehicle_watch.VehicleWatch`);
   else the round is skipped (``rounds_not_ready``, a re-send is taken once ready) or, in a
   failsafe, reported as not flown.
2. **Perceive** the round's observation (seq 0): angles from FY00, identification of withheld
   emitter numbers, own position fix (:mod:`companion.perceive`). Ambiguous labels: report
   ``held_ambiguous`` and hold (a noisy companion may settle them with its fused prior).
3. **Explore** / **Judge**: the announced mode's :meth:`companion.explore.ExploreMode.live_round`
   (registry :data:`companion.explore.EXPLORE_MODES`), with the daemon's I/O behind
   :class:`companion.round_io.DaemonRoundIO`. With noise configured (``CompanionConfig.noise``,
   ``--noise-deg``) predict rounds run the fused estimator instead
   (:class:`companion.fused_round.FusedRound`: every snapshot, fusion across rounds, the
   deadband).
4. **Execute**: gate the target (finite, within ``max_offset_m`` of the start point), send it and
   keep streaming it; report ``done`` with target, position and error estimates. A refused target,
   a failed probe or too little of a silent slot left (``budget``) holds at the start point and
   reports why.

As an emitter it reports ``emitting`` and stays put (:meth:`RoundRunner.announce`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import TYPE_CHECKING

from companion.bus import ProbeFailed
from companion.explore import NO_ESTIMATE, Estimate, LiveRound, get_explore_mode
from companion.perceive import Ambiguous, Labelled, PerceptionError, label
from companion.round_io import DaemonRoundIO, RoundBudget, _Stop
from companion.round_logic import RefusedTarget, Role, check_target, role_in
from companion.slots import SlotExpired
from protocol.errors import ProtocolError
from protocol.messages import BearingObservation, RoundAnnouncement

if TYPE_CHECKING:
    from companion.bus import Bus
    from companion.clock import Clock
    from companion.daemon_config import CompanionConfig
    from companion.fc import FlightController
    from companion.fused_round import FusedRound
    from companion.logs import JsonLogger
    from companion.round_logic import RoundBook
    from companion.status_report import StatusReporter
    from companion.vehicle_watch import VehicleWatch


class RoundRunner:
    """The rounds of one companion (module docstring). It flies ``fc`` from the point ``watch``
    holds, probes on ``bus``, reports through ``reporter`` and counts in ``counters``; ``fused``
    is the fused estimator of a noisy companion (None: noise-free); ``book`` gives back a round
    skipped while the vehicle was not ready; ``stopping()`` abandons a round. ``search`` is the
    probe mode's grid (a silent mission's brief replaces it)."""

    def __init__(
        self,
        cfg: CompanionConfig,
        *,
        fc: FlightController,
        bus: Bus,
        clock: Clock,
        log: JsonLogger,
        counters: dict[str, int],
        book: RoundBook,
        reporter: StatusReporter,
        watch: VehicleWatch,
        fused: FusedRound | None,
        stopping: Callable[[], bool],
    ) -> None:
        self._cfg = cfg
        self._fc = fc
        self._bus = bus
        self._clock = clock
        self._log = log
        self._counters = counters
        self._book = book
        self._reporter = reporter
        self._watch = watch
        self._fused = fused
        self._stopping = stopping
        self.search = cfg.search
        self._identify_kw = {
            "method": cfg.identify_method,
            "deviation_m": cfg.deviation_m,
            "noise_std_rad": cfg.bearing_noise_std_rad,
        }

    # ------------------------------------------------------------------ the announcement
    def announce(self, ann: RoundAnnouncement) -> None:
        """A round begins: this drone's role in it, logged and reported (an emitter reports
        ``emitting`` and holds; a receiver waits for its observation)."""
        role = role_in(ann, self._cfg.uav)
        watch = self._watch
        if self._fused is not None:  # every round advances the covariance model
            me = (self._cfg.uav,) if role is Role.EMITTER else ()
            self._fused.note_round(ann.round, (*ann.emitters, *me))
        self._log.info(
            "round",
            round=ann.round,
            role=role.value,
            emitters=ann.emitters,
            explore=ann.explore,
            k_outer=ann.k_outer,
        )
        if role is Role.EMITTER:
            self._counters["rounds_emitting"] += 1
            self._reporter.report_round(
                ann, "emitting", detail="emitter this round: holding position"
            )
        elif role is Role.RECEIVER:
            self._reporter.publish(
                round=ann.round,
                state="busy" if watch.ready else watch.ready_state[0],
                detail="waiting for the round's observation"
                if watch.ready
                else watch.ready_state[1],
                probes=0,
            )
        else:
            self._reporter.publish(
                round=ann.round,
                state="idle" if watch.ready else watch.ready_state[0],
                detail="not part of this round",
            )

    # ------------------------------------------------------------------ one round
    def run(
        self,
        ann: RoundAnnouncement,
        obs: BearingObservation,
        budget: RoundBudget | None = None,
    ) -> None:
        """Perceive, explore, gate, send, report one round. ``budget`` (silent missions) holds
        the round when its slot has too little time left for the work or the move, and waits
        for the move to settle before the report."""
        cfg, watch, rep, counters = self._cfg, self._watch, self._reporter, self._counters
        watch.tick()
        # 1. ready?
        if not watch.ready or watch.current_local_xy is None or watch.down_m is None:
            state, why = watch.ready_state
            if state == "failsafe":  # not a wait: this round is reported as not flown
                counters["rounds_failsafe"] += 1
                rep.report_round(ann, "failsafe", detail=f"round {ann.round} not flown: {why}")
                return
            counters["rounds_not_ready"] += 1
            self._book.release(ann.round)  # a re-send of this round is taken once ready
            state, why = watch.ready_state
            rep.publish(round=ann.round, state=state, detail=f"round {ann.round} skipped: {why}")
            self._log.warning("round_skipped", round=ann.round, state=state, why=why)
            return
        if cfg.explore is not None and ann.explore != cfg.explore:
            counters["rounds_failed"] += 1
            rep.report_round(
                ann,
                "held_error",
                detail=f"round explores by {ann.explore}, this companion by {cfg.explore}",
            )
            return
        t0 = self._clock.monotonic()
        start = watch.current_local_xy
        mode = get_explore_mode(ann.explore)
        if budget is not None:
            try:
                budget.check_start(mode.name)
            except SlotExpired as exc:
                self._held_late(ann, exc, start, budget)
                return
        use_fused = self._fused is not None and mode.name == "predict"
        if use_fused and ann.hidden_emitters == 0:  # every bearing names its emitter
            try:
                self._run_fused(ann, obs, None, start, budget)
            except PerceptionError as exc:
                self._failed_perceive(ann, exc)
            return
        # 2. perceive
        try:
            lab = label(obs, ann, cfg.uav, cfg.formation, **self._identify_kw)
        except Ambiguous as exc:
            if use_fused:
                assert self._fused is not None
                lab = self._fused.resolve(ann, obs, exc, start)
                if lab is not None:
                    self._run_fused(ann, obs, lab, start, budget)
                    return
            counters["rounds_ambiguous"] += 1
            self._log.warning("round_ambiguous", round=ann.round, why=exc.why)
            rep.report_round(
                ann,
                "held_ambiguous",
                identification={"ambiguous": True, **exc.details},
                detail=exc.why[:500],
            )
            return
        except PerceptionError as exc:
            self._failed_perceive(ann, exc)
            return
        if use_fused:
            self._run_fused(ann, obs, lab, start, budget)
            return
        # 3. explore and judge
        rnd = LiveRound(
            uav=cfg.uav,
            round=ann.round,
            k_outer=ann.k_outer,
            start_local_xy=start,
            labelled=lab,
            formation=cfg.formation,
            search=self.search,
        )
        io = DaemonRoundIO(
            cfg,
            self._fc,
            self._bus,
            rep,
            counters,
            self._stopping,
            lambda: watch.down_m,
            ann,
            lab,
            budget,
        )
        probes = 0
        try:
            outcome = mode.live_round(rnd, io)
            target, probes = outcome.target_local_xy, outcome.probes
            check_target(target, watch.down_m, cfg.max_offset_m)
            if budget is not None:
                budget.check_move(target)
        except SlotExpired as exc:
            self._held_late(ann, exc, start, budget, probes=io.probes, lab=lab, est=io.estimate)
            return
        except RefusedTarget as exc:
            self._refused(ann, exc)
            self.hold(start, budget)
            rep.report_round(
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
            counters["rounds_failed"] += 1
            rep.error(f"{type(exc).__name__}: {exc}")
            self._log.error("round_failed", round=ann.round, error=str(exc))
            self.hold(start, budget)
            rep.report_round(
                ann,
                "held_error",
                detail=str(exc)[:500],
                probes=probes,
                identification=lab.identification,
            )
            return
        # 4. execute
        try:
            sent = self._fc.send_target(target, watch.down_m)
        except RefusedTarget as exc:  # the altitude rule (landed meanwhile, below the floor)
            self._refused(ann, exc)
            rep.report_round(ann, "held_refused", detail=str(exc)[:500], probes=probes)
            return
        elapsed_ms = round(1e3 * (self._clock.monotonic() - t0), 3)
        watch.moved_to(sent)
        counters["rounds_done"] += 1
        est = mode.estimate_after_send(rnd, outcome)
        self._log.info(
            "target_sent", round=ann.round, target_ned=sent, probes=probes, elapsed_ms=elapsed_ms
        )
        detail = None if budget is None else budget.finish(mode.name, sent)
        rep.report_round(
            ann,
            "done",
            probes=probes,
            identification=lab.identification,
            position_estimate_xy=est.position_xy,
            error_estimate_m=est.error_m,
            detail=detail,
        )

    def _run_fused(
        self,
        ann: RoundAnnouncement,
        obs: BearingObservation,
        lab: Labelled | None,
        start: tuple[float, float],
        budget: RoundBudget | None,
    ) -> None:
        """Steps 3 and 4 of a noisy predict round: the fused estimator's target (or its hold
        inside the deadband), gated, sent and reported with the estimate and its covariance."""
        fused, watch, rep, counters = self._fused, self._watch, self._reporter, self._counters
        assert fused is not None and watch.down_m is not None
        snaps, ident = fused.snapshots(ann, obs, lab)  # PerceptionError: the caller's
        try:
            out = fused.fuse(ann, snaps, ident, start)
        except ValueError as exc:  # a degenerate fix the fusion could not absorb
            counters["rounds_failed"] += 1
            rep.error(f"fused: {type(exc).__name__}: {exc}")
            self._log.error("round_failed", round=ann.round, error=str(exc))
            rep.report_round(ann, "held_error", detail=str(exc)[:500], identification=ident)
            return
        what, target = out.what, out.target_local_xy
        try:
            if target is not None:
                check_target(target, watch.down_m, self._cfg.max_offset_m)
                if budget is not None:
                    budget.check_move(target)
        except SlotExpired as exc:
            self.hold(start, budget)
            rep.report_round(ann, "held_late", detail=str(exc)[:500], **out.fields)
            return
        except RefusedTarget as exc:
            self._refused(ann, exc)
            self.hold(start, budget)
            rep.report_round(ann, "held_refused", detail=str(exc)[:500], **out.fields)
            return
        if target is not None:
            try:
                sent = self._fc.send_target(target, watch.down_m)
            except RefusedTarget as exc:
                counters["refused_targets"] += 1
                rep.error(str(exc))
                rep.report_round(ann, "held_refused", detail=str(exc)[:500], **out.fields)
                return
            watch.moved_to(sent)
            self._log.info("target_sent", round=ann.round, target_ned=sent, probes=0)
            if budget is not None:
                what = budget.finish("predict", sent) or what
        counters["rounds_done"] += 1
        rep.report_round(ann, "done", detail=what[:500], **out.fields)

    # ------------------------------------------------------------------ holds and failures
    def _failed_perceive(self, ann: RoundAnnouncement, exc: PerceptionError) -> None:
        self._counters["rounds_failed"] += 1
        self._reporter.error(f"perceive: {exc}")
        self._log.error("round_failed", round=ann.round, error=str(exc))
        self._reporter.report_round(ann, "held_error", detail=str(exc)[:500])

    def _refused(self, ann: RoundAnnouncement, exc: RefusedTarget) -> None:
        self._counters["refused_targets"] += 1
        self._reporter.error(str(exc))
        self._log.error("target_refused", round=ann.round, target=exc.target, why=exc.why)

    def _held_late(
        self,
        ann: RoundAnnouncement,
        exc: SlotExpired,
        start: tuple[float, float],
        budget: RoundBudget,
        *,
        probes: int = 0,
        lab: Labelled | None = None,
        est: Estimate = NO_ESTIMATE,
    ) -> None:
        """Too little of the slot left: back to (or stay at) the start point, report
        ``held_late``. Never a half move: the round's target is not sent."""
        self._counters["rounds_late"] = self._counters.get("rounds_late", 0) + 1
        self._log.warning(
            "round_held_late",
            round=ann.round,
            what=exc.what,
            needed_s=round(exc.needed_s, 4),
            left_s=round(exc.left_s, 4),
            probes=probes,
        )
        self.hold(start, budget)
        self._reporter.report_round(
            ann,
            "held_late",
            detail=str(exc)[:500],
            probes=probes,
            identification=None if lab is None else lab.identification,
            position_estimate_xy=est.position_xy,
            error_estimate_m=est.error_m,
        )

    def hold(self, local_xy: tuple[float, float], budget: RoundBudget | None = None) -> None:
        """Go back to (or stay at) the round's start point, if it passes the gate; in a silent
        mission (``budget``) wait until the vehicle is seen there."""
        down = self._watch.down_m
        if self._fc.current_target is None or down is None:
            return
        with contextlib.suppress(RefusedTarget, ValueError):
            check_target(local_xy, down, self._cfg.max_offset_m)
            sent = self._fc.send_target(local_xy, down)
            if budget is not None:
                budget.settle(sent)
