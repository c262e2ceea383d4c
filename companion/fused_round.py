"""A noisy predict round in the daemon (:class:`FusedRound`): the round's snapshots through
:class:`companion.fused.FusedNavigator`, giving the target (or a hold inside the deadband) and
the estimate fields the report carries (docs/noise.md, "Live missions"); the round runner
(:class:`companion.round_runner.RoundRunner`) gates, sends and reports it.

The local position of the snapshots is the point the vehicle holds (its last target, exact)
or, when its position wanders (``--hover-error-m``, ``--odometry-drift-m-per-round``), a fresh
LOCAL_POSITION_NED. The drone moves only when the control law says so (a step inside the
estimate's uncertainty is not flown); the estimate is kept either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.fused import FusedNavigator, labelled_snapshots
from companion.perceive import Ambiguous, Labelled, PerceptionError
from protocol.messages import BearingObservation, RoundAnnouncement

if TYPE_CHECKING:
    from companion.estimation.receiver import NoiseModel
    from companion.fc import FlightController
    from companion.logs import JsonLogger
    from protocol.geometry import Formation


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


def cov_rows(cov: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    """A 2x2 covariance as the status carries it (rows, exactly symmetric)."""
    a, b, d = float(cov[0][0]), 0.5 * (float(cov[0][1]) + float(cov[1][0])), float(cov[1][1])
    return ((a, b), (b, d))


@dataclass(frozen=True)
class FusedOutcome:
    """What the fused estimator made of a round: the target to fly (None: the step is inside the
    estimate's uncertainty, the drone holds), the report's estimate fields and its detail."""

    target_local_xy: tuple[float, float] | None
    fields: dict[str, Any]
    what: str


class FusedRound:
    """The fused estimator of one noisy companion between and in its rounds: ``noise`` and
    ``formation`` configure it, ``fc`` gives a fresh position when the vehicle wanders, ``log``
    records each round."""

    def __init__(
        self,
        noise: NoiseModel,
        formation: Formation,
        uav: int,
        fc: FlightController,
        log: JsonLogger,
    ) -> None:
        self._noise = noise
        self._formation = formation
        self._uav = uav
        self._fc = fc
        self._log = log
        self.nav = FusedNavigator(noise, formation, uav)
        # the identifiers need scipy (~1.3 s to import on a loaded core): import it now, not in
        # the first round with withheld numbers, where ten companions importing it at once
        # made that round late (measured: 11 s at 1 degree, round timeout 10 s)
        from companion.localization import identify_by_consistency  # noqa: F401

    def note_round(self, rnd: int, emitters: tuple[int, ...]) -> None:
        """Every announced round advances the covariance model (whatever this drone's role)."""
        self.nav.note_round(rnd, emitters)

    def status_fields(self, here: tuple[float, float] | None) -> dict[str, Any]:
        """``estimate_xy`` / ``covariance_xy`` at the vehicle's current point ``here`` (every
        status of a noisy companion carries them; none before there is a point)."""
        if here is None:
            return {}
        xy, cov = self.nav.position_xy(here)
        return {"estimate_xy": tuple(map(float, xy)), "covariance_xy": cov_rows(cov)}

    def _snapshot_local_xy(self, start: tuple[float, float]) -> tuple[float, float]:
        noise = self._noise
        if noise.hover_std_m <= 0 and noise.odometry_drift_m <= 0:
            return start
        fresh = self._fc.fresh_position_local()
        if fresh is None:
            self._log.warning("position_not_fresh", using="held target")
            return start
        return fresh

    def resolve(
        self,
        ann: RoundAnnouncement,
        obs: BearingObservation,
        exc: Ambiguous,
        start: tuple[float, float],
    ) -> Labelled | None:
        """An ambiguous identification settled by the fused prior, or only its agreed labels
        (:meth:`companion.fused.FusedNavigator.resolve`); None: hold."""
        named = {b.track: b.emitter for b in obs.bearings if b.emitter is not None}
        cands = [{**named, **c} for c in exc.candidates]
        got = self.nav.resolve(ann.round, obs.snapshots, cands, self._snapshot_local_xy(start))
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
        self._log.info("round_resolved", round=ann.round, how=how, labels=record["labels"])
        return Labelled((), np.zeros(0), labels, {}, record)

    def snapshots(
        self, ann: RoundAnnouncement, obs: BearingObservation, lab: Labelled | None
    ) -> tuple[list[dict[int, float]], dict[str, Any] | None]:
        """The round's snapshots by emitter and the identification record. ``lab`` None: every
        bearing names its emitter (no emitter withheld), so each snapshot is used as it is, a
        missed signal simply absent (the sim's way; ``label`` would refuse an observation with a
        bearing missing); :class:`PerceptionError` if one names no announced emitter."""
        if lab is None:
            return named_snapshots(obs, ann), None
        self.nav.note_round(ann.round, (*ann.emitters, *lab.labels.values()))
        return labelled_snapshots(obs.snapshots, lab.labels), lab.identification

    def fuse(
        self,
        ann: RoundAnnouncement,
        snaps: list[dict[int, float]],
        ident: dict[str, Any] | None,
        start: tuple[float, float],
    ) -> FusedOutcome:
        """Fuse the round's snapshots, taken at the vehicle's point (``start``, the held target,
        or a fresh position when it wanders); ValueError for a degenerate fix the fusion could
        not absorb."""
        local = self._snapshot_local_xy(start)
        step = self.nav.receive(ann.round, snaps, local, start)
        res, dec = step.result, step.decision
        xy = (float(step.estimate_xy[0]), float(step.estimate_xy[1]))
        desired = self._formation.all_desired_xy()[self._uav]
        fields: dict[str, Any] = {
            "identification": ident,
            "position_estimate_xy": xy,
            "error_estimate_m": math.hypot(xy[0] - desired[0], xy[1] - desired[1]),
            "estimate_xy": xy,
            "covariance_xy": cov_rows(step.cov_m2),
        }
        what = (
            f"fused ({res.status}, {len(snaps)} snapshots): "
            + (f"step {dec.step_m:.3g} m" if dec.moved else f"held, step {dec.step_m:.3g} m")
            + f" = {dec.mahalanobis:.3g} sigma"
        )
        self._log.info(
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
        return FusedOutcome(target if dec.moved else None, fields, what)
