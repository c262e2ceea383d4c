"""A noisy predict round in the daemon (a mixin of :class:`companion.daemon.Companion`): the
round's snapshots through :class:`companion.fused.FusedNavigator`, then the gate, the target
and the report with the estimate and its covariance (docs/noise.md, "Live missions").

The local position of the snapshots is the point the vehicle holds (its last target, exact)
or, when its position wanders (``--hover-error-m``, ``--odometry-drift-m-per-round``), a fresh
LOCAL_POSITION_NED. The drone moves only when the control law says so (a step inside the
estimate's uncertainty is not flown); the estimate is kept either way.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.fused import FusedNavigator, labelled_snapshots
from companion.perceive import Ambiguous, Labelled, PerceptionError
from companion.round_logic import RefusedTarget, check_target, local_xy_of_ned
from companion.slots import SlotExpired
from companion.status_report import _cov_rows
from protocol.messages import BearingObservation, RoundAnnouncement

if TYPE_CHECKING:
    from companion.daemon_config import CompanionConfig
    from companion.fc import FlightController
    from companion.logs import JsonLogger
    from companion.slotted import SlotBudget


def named_snapshots(obs: BearingObservation, ann: RoundAnnouncement) -> list[dict[int, float]]:
    """Each snapshot's bearings by the emitter the sensor names; :class:`PerceptionError` if one
    is unnamed or not announced."""
    out = []
    for snap in obs.snapshots:
        b: dict[int, float] = {}
        for x in snap:
            if x.emitter is None or x.emitter not in ann.emitters:
                raise PerceptionError(
                    f"track {x.track}: emitter {x.emitter} is not one of round {ann.round}'s "
                    f"announced emitters {list(ann.emitters)}"
                )
            b[x.emitter] = x.bearing_rad
        out.append(b)
    return out


class FusedRounds:
    """The daemon's fused predict round (state on :class:`companion.daemon.Companion`)."""

    cfg: CompanionConfig
    log: JsonLogger
    fc: FlightController
    counters: dict[str, int]
    last_error: str | None
    current_local_xy: tuple[float, float] | None
    fused: FusedNavigator | None

    def _report_round(self, ann: RoundAnnouncement, state: str, **changes: Any) -> None:
        raise NotImplementedError  # StatusReporter's

    def _hold(self, local_xy: tuple[float, float], budget: SlotBudget | None = None) -> None:
        raise NotImplementedError  # Companion's

    @property
    def down_m(self) -> float | None:
        raise NotImplementedError  # StatusReporter's

    def _snapshot_local_xy(self, start: tuple[float, float]) -> tuple[float, float]:
        noise = self.cfg.noise
        if noise is None or (noise.hover_std_m <= 0 and noise.odometry_drift_m <= 0):
            return start
        fresh = self.fc.fresh_position_local()
        if fresh is None:
            self.log.warning("position_not_fresh", using="held target")
            return start
        return fresh

    def _resolve_fused(
        self,
        ann: RoundAnnouncement,
        obs: BearingObservation,
        exc: Ambiguous,
        start: tuple[float, float],
    ) -> Labelled | None:
        """An ambiguous identification settled by the fused prior, or only its agreed labels
        (:meth:`companion.fused.FusedNavigator.resolve`); None: hold."""
        fused = self.fused
        assert fused is not None
        named = {b.track: b.emitter for b in obs.bearings if b.emitter is not None}
        cands = [{**named, **c} for c in exc.candidates]
        got = fused.resolve(ann.round, obs.snapshots, cands, self._snapshot_local_xy(start))
        if got is None:
            return None
        labels, how = got
        record = {
            "method": exc.details.get("method"),
            "status": "identified" if how == "fused prior" else "partial",
            "resolved_by": how,
            "candidates_fitting": len(cands),
            "labels": {str(t): e for t, e in sorted(labels.items())},
        }
        self.log.info("round_resolved", round=ann.round, how=how, labels=record["labels"])
        return Labelled((), np.zeros(0), labels, {}, record)

    def _run_fused(
        self,
        ann: RoundAnnouncement,
        obs: BearingObservation,
        lab: Labelled | None,
        start: tuple[float, float],
        budget: SlotBudget | None,
    ) -> None:
        """The fused predict round. ``lab`` None: every bearing names its emitter (no emitter
        withheld), so each snapshot is used as it is, a missed signal simply absent (the sim's
        way; ``label`` would refuse an observation with a bearing missing)."""
        fused = self.fused
        assert fused is not None and self.down_m is not None
        if lab is None:
            snaps = named_snapshots(obs, ann)
            ident = None
        else:
            fused.note_round(ann.round, (*ann.emitters, *lab.labels.values()))
            snaps = labelled_snapshots(obs.snapshots, lab.labels)
            ident = lab.identification
        local = self._snapshot_local_xy(start)
        try:
            step = fused.receive(ann.round, snaps, local, start)
        except ValueError as exc:  # a degenerate fix the fusion could not absorb
            self.counters["rounds_failed"] += 1
            self.last_error = f"fused: {type(exc).__name__}: {exc}"[:500]
            self.log.error("round_failed", round=ann.round, error=str(exc))
            self._report_round(ann, "held_error", detail=str(exc)[:500], identification=ident)
            return
        res, dec = step.result, step.decision
        xy = (float(step.estimate_xy[0]), float(step.estimate_xy[1]))
        desired = self.cfg.formation.all_desired_xy()[self.cfg.uav]
        est_fields: dict[str, Any] = {
            "identification": ident,
            "position_estimate_xy": xy,
            "error_estimate_m": math.hypot(xy[0] - desired[0], xy[1] - desired[1]),
            "estimate_xy": xy,
            "covariance_xy": _cov_rows(step.cov_m2),
        }
        what = (
            f"fused ({res.status}, {len(snaps)} snapshots): "
            + (f"step {dec.step_m:.3g} m" if dec.moved else f"held, step {dec.step_m:.3g} m")
            + f" = {dec.mahalanobis:.3g} sigma"
        )
        self.log.info(
            "fused_round",
            round=ann.round,
            status=res.status,
            reason=res.reason,
            dropped=list(res.dropped_emitters),
            moved=dec.moved,
            step_m=dec.step_m,
            estimate_xy=xy,
            local_xy=list(local),
        )
        target = (float(dec.target_local_xy[0]), float(dec.target_local_xy[1]))
        try:
            if dec.moved:
                check_target(target, self.down_m, self.cfg.max_offset_m)
                if budget is not None:
                    budget.check_move(target)
        except SlotExpired as exc:
            self._hold(start, budget)
            self._report_round(ann, "held_late", detail=str(exc)[:500], **est_fields)
            return
        except RefusedTarget as exc:
            self.counters["refused_targets"] += 1
            self.last_error = str(exc)[:500]
            self.log.error("target_refused", round=ann.round, target=exc.target, why=exc.why)
            self._hold(start, budget)
            self._report_round(ann, "held_refused", detail=str(exc)[:500], **est_fields)
            return
        if dec.moved:
            try:
                sent = self.fc.send_target(target, self.down_m)
            except RefusedTarget as exc:
                self.counters["refused_targets"] += 1
                self.last_error = str(exc)[:500]
                self._report_round(ann, "held_refused", detail=str(exc)[:500], **est_fields)
                return
            self.current_local_xy = local_xy_of_ned(sent)
            self.log.info("target_sent", round=ann.round, target_ned=sent, probes=0)
            if budget is not None:
                what = budget.finish("predict", sent) or what
        self.counters["rounds_done"] += 1
        self._report_round(ann, "done", detail=what[:500], **est_fields)
