"""Ambiguous identifications told apart by the fused prior: the true labelling singled out when
the prior is sharp, kept ambiguous when it is not; agreed labels; the held-receiver model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import (
    EstimatorConfig,
    NetworkModel,
    Snapshot,
    advance_network,
    initial_estimate_at_desired,
    initial_network_state,
)
from companion.estimation.labelling import agreed_labels, relabel, resolve_labelling
from protocol.geometry import PAPER_FORMATION, direction_rad

pytestmark = pytest.mark.unit

F = PAPER_FORMATION
DES = F.all_desired_xy()


def _bearings(
    receiver_xy: np.ndarray, emitters: dict[int, int], heading: float
) -> dict[int, float]:
    """Exact bearings by track (``emitters``: track -> drone at its desired place)."""
    return {t: direction_rad(receiver_xy, DES[e]) - heading for t, e in emitters.items()}


def test_agreed_labels_keep_only_what_every_candidate_says() -> None:
    cands = [{0: 0, 1: 1, 2: 3, 3: 8}, {0: 0, 1: 1, 2: 3, 3: 9}]
    assert agreed_labels(cands) == {0: 0, 1: 1, 2: 3}
    assert agreed_labels([]) == {}


@pytest.mark.parametrize("std_m, resolved", [(0.5, True), (60.0, False)])
def test_the_prior_resolves_only_when_it_is_sharp(std_m: float, resolved: bool) -> None:
    """Receiver FY06 at its desired place hears FY00, FY01 and FY03; the candidates label the
    third track FY03 (true) or FY04. A 0.5 m prior singles the truth out; a 60 m one cannot."""
    sigma = math.radians(0.5)
    cfg = EstimatorConfig(noise_std_rad=sigma)
    model = NetworkModel(F, sigma, start_std_m=std_m)
    net = initial_network_state(model)
    est = initial_estimate_at_desired(F, 6, (0.0, 0.0), std_m)
    truth = {0: 0, 1: 1, 2: 3}
    shot = _bearings(DES[6], truth, 0.3)
    cands = [truth, {0: 0, 1: 1, 2: 4}]
    snaps = [relabel([shot], c, (0.0, 0.0)) for c in cands]
    assert all(isinstance(s[0], Snapshot) for s in snaps)
    pick = resolve_labelling(est, snaps, net, 6, cfg)
    assert (pick == 0) if resolved else (pick is None)


def test_a_receiver_left_out_keeps_its_covariance() -> None:
    model = NetworkModel(F, math.radians(1.0))
    s0 = initial_network_state(model)
    full = advance_network(s0, (0, 1, 4), 0)
    only5 = advance_network(s0, (0, 1, 4), 0, receivers=(5,))
    assert only5.own_cov(5) == pytest.approx(full.own_cov(5))
    assert only5.own_cov(6) == pytest.approx(s0.own_cov(6))
    assert np.trace(full.own_cov(6)) < np.trace(s0.own_cov(6))
