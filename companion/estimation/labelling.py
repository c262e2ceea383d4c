"""Telling an ambiguous identification apart with the fused prior (withheld emitter numbers).

The identifiers (:mod:`companion.localization`) judge a labelling of the unnamed tracks by the
round's angles alone, the receiver anywhere within ``deviation_m`` (20 m) of its desired place
and the emitters exactly at theirs. At 2 degrees that leaves most rounds ambiguous (measured:
about 3 of 4 receiver-rounds, docs/noise.md "Live missions"), and a drone that holds round
after round never comes back from where the first noisy rounds put it.

A fused companion knows more than the 20 m disk: its own estimate and covariance, and the
formation covariance model's beliefs about every emitter. For each candidate labelling ``L``
the MAP of the round under the receiver's prior (:func:`companion.estimation.fusion._attempt`,
the very solve :func:`~companion.estimation.fuse_round` runs) has a total cost
``c_L = min_x [chi2 of the bearings + prior term]``, i.e. ``-2 log`` of the labelling's
marginal likelihood up to the log-determinant (linearised Gaussian). :func:`resolve_labelling`
accepts the lowest-cost labelling only when

* it passes the fusion's own gate (``chi2(bearings - snapshots)`` at ``gate_probability``), and
* every other candidate costs at least ``margin_chi2`` more (likelihood ratio
  ``exp(margin / 2)``; default 25: about 2.7e5 to 1);

otherwise the round stays ambiguous and the drone holds, as before. Pure (numpy only).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from companion.estimation.fusion import EstimatorConfig, OriginEstimate, _attempt, chi2_gate
from companion.estimation.model import Snapshot
from companion.estimation.network import NetworkState

#: Default cost margin between the best and the runner-up labelling.
DEFAULT_MARGIN_CHI2 = 25.0


def labelling_cost(
    estimate: OriginEstimate,
    shots: Sequence[Snapshot],
    network: NetworkState,
    uav: int,
    config: EstimatorConfig,
) -> tuple[float, int]:
    """``(MAP total cost, bearings - snapshots)`` of ``shots`` (labelled by one hypothesis)
    under ``uav``'s prior and the model's beliefs; ``(inf, 0)`` when the fit degenerates."""
    used = tuple(s for s in shots if len(s.emitters) >= 2)
    if not used:
        return math.inf, 0
    labels = tuple(sorted({j for s in used for j in s.emitters}))
    try:
        att = _attempt(
            estimate, used, network.beliefs(labels), network.joint_prior(uav, labels), config
        )
    except ValueError:
        return math.inf, 0
    return float(att.full.cost), att.dof_round + att.dof_innovation


def resolve_labelling(
    estimate: OriginEstimate,
    candidates: Sequence[Sequence[Snapshot]],
    network: NetworkState,
    uav: int,
    config: EstimatorConfig,
    margin_chi2: float = DEFAULT_MARGIN_CHI2,
) -> int | None:
    """The index of the candidate (each: the round's snapshots labelled by one hypothesis) the
    prior singles out (module docstring), or None (still ambiguous)."""
    if len(candidates) < 2:
        return None
    costs = [labelling_cost(estimate, c, network, uav, config) for c in candidates]
    order = sorted(range(len(costs)), key=lambda i: costs[i][0])
    best, runner = order[0], order[1]
    cost, dof = costs[best]
    if not math.isfinite(cost) or cost > chi2_gate(max(dof, 1), config.gate_probability):
        return None
    if costs[runner][0] - cost < margin_chi2:
        return None
    return best


def agreed_labels(candidates: Sequence[Mapping[int, int]]) -> dict[int, int]:
    """The labels (track -> emitter) every candidate labelling agrees on: as sure as an
    identification (the true labelling is one of the candidates), so their bearings may be
    fused while the disputed tracks are left out."""
    if not candidates:
        return {}
    first = candidates[0]
    return {t: e for t, e in first.items() if all(c.get(t) == e for c in candidates[1:])}


def relabel(
    snapshots: Sequence[Mapping[int, float]], labels: Mapping[int, int], local_xy: Sequence[float]
) -> list[Snapshot]:
    """Snapshots given as bearings by track, labelled through ``labels`` (track -> emitter;
    unlabelled tracks left out), at ``local_xy``."""
    return [
        Snapshot.of(local_xy, {labels[t]: b for t, b in snap.items() if t in labels})
        for snap in snapshots
    ]
