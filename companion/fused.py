"""The fused estimator in a companion (``emcon-companion --noise-deg S``): per-drone state kept
between rounds and the glue between the daemon's messages and the pure core.

:class:`FusedNavigator` holds what docs/noise.md ("Running it in a companion") lists: the
drone's :class:`~companion.estimation.OriginEstimate`, the formation covariance model's
:class:`~companion.estimation.NetworkState` (advanced after every announced round, whatever
this drone's role, from the round's emitters: every companion computes the same one) and the
configuration (:class:`~companion.estimation.receiver.NoiseModel`). A receiving round turns
the observation's K snapshots (labelled by the round's identification) into
:class:`~companion.estimation.Snapshot` s at the vehicle's local position and runs
:func:`companion.estimation.receiver.receiver_round`, the function the planner's noisy
simulation runs. Pure: no I/O, no clock, no threads (the daemon calls it from its worker).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from companion.estimation import (
    Snapshot,
    advance_network,
    initial_estimate_at_desired,
    initial_network_state,
)
from companion.estimation.labelling import agreed_labels, relabel, resolve_labelling
from companion.estimation.receiver import NoiseModel, ReceiverStep, receiver_round
from protocol.geometry import Formation
from protocol.messages import Bearing

FloatArray = NDArray[np.float64]


def labelled_snapshots(
    snapshots: Sequence[Sequence[Bearing]], labels: Mapping[int, int]
) -> list[dict[int, float]]:
    """Each snapshot's bearings by emitter, through the round's track labels (track -> drone);
    a track without a label (not identified) is left out."""
    return [
        {labels[b.track]: b.bearing_rad for b in snap if b.track in labels} for snap in snapshots
    ]


class FusedNavigator:
    """One drone's fused estimator state (module docstring)."""

    def __init__(self, noise: NoiseModel, formation: Formation, uav: int) -> None:
        formation.check_id(uav)
        self.noise = noise
        self.formation = formation
        self.uav = uav
        self.estimator = noise.estimator_config()
        self.estimate = initial_estimate_at_desired(formation, uav, (0.0, 0.0), noise.start_std_m)
        self.network = initial_network_state(noise.network_model(formation))
        self._emitters: dict[int, tuple[int, ...]] = {}  # round -> its emitters, as known here
        self._advanced_through = -1  # the network model includes every round up to this one
        self.last_step: ReceiverStep | None = None

    def note_round(self, round_index: int, emitters: Iterable[int]) -> None:
        """What this drone knows of round ``round_index``'s emitters (the announcement's; a
        receiver that identified withheld ones knows more: the larger set is kept)."""
        em = tuple(sorted({int(e) for e in emitters}))
        if len(em) > len(self._emitters.get(round_index, ())):
            self._emitters[round_index] = em

    def catch_up(self, before_round: int) -> None:
        """Advance the network model through every noted round before ``before_round``."""
        for r in sorted(self._emitters):
            if self._advanced_through < r < before_round:
                self.network = advance_network(self.network, self._emitters.pop(r), r)
                self._advanced_through = r
        for r in [r for r in self._emitters if r <= self._advanced_through]:
            del self._emitters[r]  # too late: the model has moved past it

    def resolve(
        self,
        round_index: int,
        snapshots: Sequence[Sequence[Bearing]],
        candidates: Sequence[Mapping[int, int]],
        local_xy: Sequence[float],
    ) -> tuple[dict[int, int], str] | None:
        """An ambiguous identification of round ``round_index`` told apart with the fused prior
        (:func:`companion.estimation.labelling.resolve_labelling`): ``(labels, "fused prior")``;
        else the labels every candidate agrees on, ``(labels, "agreed")``; else None (hold).
        ``candidates`` are complete labellings (track -> emitter, FY00 and FY01 included)."""
        if not candidates:
            return None
        self.catch_up(round_index)
        by_track = [{b.track: b.bearing_rad for b in snap} for snap in snapshots]
        local = np.asarray(local_xy, dtype=float).reshape(2)
        pick = resolve_labelling(
            self.estimate,
            [relabel(by_track, c, local) for c in candidates],
            self.network,
            self.uav,
            self.estimator,
        )
        if pick is not None:
            return dict(candidates[pick]), "fused prior"
        agreed = agreed_labels(candidates)
        if not set(agreed.values()) - set(self.formation.references):
            return None
        return agreed, "agreed"

    def receive(
        self,
        round_index: int,
        snapshots: Sequence[Mapping[int, float]],
        local_xy: Sequence[float],
        held_target_local_xy: Sequence[float],
    ) -> ReceiverStep:
        """Fuse round ``round_index``'s snapshots (bearings by emitter) taken at ``local_xy``
        and decide the target (the estimate is kept: :attr:`estimate`)."""
        self.catch_up(round_index)
        local = np.asarray(local_xy, dtype=float).reshape(2)
        shots = [Snapshot.of(local, dict(b)) for b in snapshots]
        step = receiver_round(
            self.estimate,
            shots,
            self.network,
            self.uav,
            self.formation,
            np.asarray(held_target_local_xy, dtype=float).reshape(2),
            local,
            round_index,
            self.estimator,
            self.noise.control,
        )
        self.estimate = step.estimate
        self.last_step = step
        return step

    def position_xy(self, local_xy: Sequence[float]) -> tuple[FloatArray, FloatArray]:
        """The current estimate of the formation-frame position at ``local_xy`` and its 2x2
        covariance."""
        return self.estimate.position_xy(local_xy), self.estimate.cov_m2
