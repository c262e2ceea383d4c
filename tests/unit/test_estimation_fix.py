"""The round's ML fix: exact without noise, unbiased and efficient with it, degenerate cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import (
    DegenerateFix,
    EmitterBelief,
    InvalidSnapshot,
    Snapshot,
    desired_beliefs,
    ml_fix,
    round_information,
)
from companion.localization.errors import DegenerateGeometry as LocalizationDegenerate
from companion.peje import DegenerateGeometry
from protocol.geometry import PAPER_FORMATION
from tests.support.bearings import snapshots

pytestmark = pytest.mark.unit

F = PAPER_FORMATION
DES = F.all_desired_xy()


def _emitters(ids: tuple[int, ...]) -> dict[int, np.ndarray]:
    return {j: DES[j] for j in ids}


def test_noise_free_fix_is_exact(rng: np.random.Generator) -> None:
    origin = DES[5] + np.array([4.0, -7.0])
    locs = [(0.0, 0.0), (1.5, -0.5), (-2.0, 3.0)]
    shots = snapshots(rng, origin, locs, _emitters((0, 1, 3, 8)), 0.0)
    fix = ml_fix(shots, _emitters((0, 1, 3, 8)), 0.0)
    assert np.hypot(*(fix.origin_xy - origin)) < 1e-7
    assert fix.position_xy(locs[1]) == pytest.approx(origin + locs[1], abs=1e-7)


@pytest.mark.parametrize(
    ("receiver", "ids", "k", "sigma_deg"),
    [
        (6, (0, 1, 2), 1, 0.1),  # the worst single snapshot of Table 9 (1.46 m at 0.1 deg)
        (4, (0, 1, 3, 8), 1, 0.5),
        (9, (0, 1, 5), 5, 1.0),
    ],
)
def test_fix_is_unbiased_and_efficient(
    rng: np.random.Generator, receiver: int, ids: tuple[int, ...], k: int, sigma_deg: float
) -> None:
    """Monte Carlo RMS within 15 % of the Cramer-Rao bound, no bias, NEES ~ chi2(2)."""
    sigma = math.radians(sigma_deg)
    origin = DES[receiver] + np.array([2.0, 1.0])
    em = _emitters(ids)
    bound = np.linalg.inv(
        round_information(origin, np.stack([em[j] for j in ids]), sigma, snapshots=k)
    )
    n = 400
    err = np.empty((n, 2))
    nees = np.empty(n)
    for i in range(n):
        fix = ml_fix(snapshots(rng, origin, [(0.0, 0.0)] * k, em, sigma), em, sigma)
        err[i] = fix.origin_xy - origin
        nees[i] = err[i] @ np.linalg.solve(fix.cov_m2, err[i])
    rms = math.sqrt(float(np.mean(np.sum(err**2, axis=1))))
    crlb = math.sqrt(float(np.trace(bound)))
    assert rms == pytest.approx(crlb, rel=0.15)
    # bias: each axis mean within 4 standard errors
    se = np.sqrt(np.diag(bound) / n)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * se)
    assert 1.7 < float(np.mean(nees)) < 2.3  # chi2(2): mean 2, standard error 0.1


def test_headings_are_estimated(rng: np.random.Generator) -> None:
    sigma = math.radians(0.2)
    origin = DES[3] + np.array([-3.0, 2.0])
    psi = [0.3, 2.0, -1.0, 5.5]
    em = _emitters((0, 1, 5, 7))
    shots = snapshots(rng, origin, [(0.0, 0.0)] * 4, em, sigma, heading_rad=psi)
    fix = ml_fix(shots, em, sigma)
    d = (fix.heading_rad - np.array(psi) + math.pi) % (2 * math.pi) - math.pi
    assert np.all(np.abs(d) < 5 * sigma)


def test_uncertain_emitter_widens_the_covariance(rng: np.random.Generator) -> None:
    """An emitter believed 2 m uncertain: the fix's information is the Schur complement over its
    offset (round_information with emitter covariances), larger covariance than exact."""
    sigma = math.radians(0.1)
    origin = DES[4] + np.array([1.0, 1.0])
    ids = (0, 1, 2, 7)
    shots = snapshots(rng, origin, [(0.0, 0.0)] * 3, _emitters(ids), sigma)
    cov_e = {2: np.diag([4.0, 1.0]), 7: 0.25}
    bel = desired_beliefs(F, ids, cov_e)
    exact = ml_fix(shots, _emitters(ids), sigma)
    loose = ml_fix(shots, bel, sigma)
    covs = np.stack([bel[j].cov_m2 for j in ids])
    info = round_information(
        loose.origin_xy, np.stack([DES[j] for j in ids]), sigma, 3, emitter_cov_m2=covs
    )
    # linearised at the estimated offsets, not at 0: equal to a few parts in 1e3
    assert loose.information == pytest.approx(info, rel=1e-2)
    assert np.trace(loose.cov_m2) > 1.5 * np.trace(exact.cov_m2)
    assert np.all(np.linalg.eigvalsh(loose.cov_m2 - exact.cov_m2) > -1e-12)


def test_fix_with_moved_emitter_beliefs(rng: np.random.Generator) -> None:
    """Beliefs are positions, not necessarily desired places."""
    origin = DES[8] + np.array([-5.0, 0.5])
    em = {0: DES[0], 1: DES[1], 3: DES[3] + np.array([9.0, -4.0])}
    shots = snapshots(rng, origin, [(0.0, 0.0)], em, 0.0)
    fix = ml_fix(shots, {j: EmitterBelief(tuple(v)) for j, v in em.items()}, 0.0)
    assert np.hypot(*(fix.origin_xy - origin)) < 1e-7


def test_degenerate_geometry_raises(rng: np.random.Generator) -> None:
    origin = DES[5]
    refs_only = snapshots(rng, origin, [(0.0, 0.0), (0.0, 0.0)], _emitters((0, 1)), 0.001)
    with pytest.raises(DegenerateFix) as info:
        ml_fix(refs_only, _emitters((0, 1)), 0.001, initial_origin_xy=origin)
    assert isinstance(info.value, DegenerateGeometry)
    assert isinstance(info.value, LocalizationDegenerate)
    assert "eigenvalues" in info.value.context
    # no snapshot with three bearings and no initial origin
    with pytest.raises(DegenerateFix, match="three bearings"):
        ml_fix(refs_only, _emitters((0, 1)), 0.001)
    # one bearing per snapshot says nothing
    one = [Snapshot.of((0.0, 0.0), {0: 1.0})]
    with pytest.raises(DegenerateFix, match="two bearings"):
        ml_fix(one, _emitters((0,)), 0.001)
    # receiver on an emitter's assumed place
    on = [Snapshot.of((0.0, 0.0), {0: 0.1, 1: 0.2, 2: 0.3})]
    with pytest.raises(DegenerateFix):
        ml_fix(on, _emitters((0, 1, 2)), 0.001, initial_origin_xy=DES[2])


def test_bad_inputs_are_named() -> None:
    with pytest.raises(InvalidSnapshot, match="twice"):
        Snapshot((0.0, 0.0), (0, 0), (1.0, 2.0))
    with pytest.raises(InvalidSnapshot, match="finite"):
        Snapshot.of((0.0, 0.0), {0: math.nan, 1: 0.0})
    with pytest.raises(InvalidSnapshot, match="finite"):
        Snapshot.of((math.inf, 0.0), {0: 0.0, 1: 0.0})
    with pytest.raises(InvalidSnapshot, match="semidefinite"):
        EmitterBelief((0.0, 0.0), np.diag([1.0, -1.0]))
    shots = [Snapshot.of((0.0, 0.0), {0: 0.1, 1: 0.2, 4: 0.3})]
    with pytest.raises(InvalidSnapshot, match="no belief") as info:
        ml_fix(shots, _emitters((0, 1)), 0.001, initial_origin_xy=DES[5])
    assert info.value.context["emitters"] == [4]
