"""Fusion across rounds: convergence, consistency, outliers, missed signals, resets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import (
    EstimatorConfig,
    InvalidSnapshot,
    JointPrior,
    OriginEstimate,
    Snapshot,
    desired_beliefs,
    fuse_round,
    initial_estimate,
    initial_estimate_at_desired,
    round_information,
)
from protocol.geometry import PAPER_FORMATION
from tests.support.bearings import snapshots

pytestmark = pytest.mark.unit

F = PAPER_FORMATION
DES = F.all_desired_xy()
ROUNDS = ((0, 1, 2), (0, 1, 3, 7), (0, 1), (0, 1, 8), (0, 1, 4, 6), (0, 1, 9), (0, 1, 2, 3))


def _em(ids: tuple[int, ...]) -> dict[int, np.ndarray]:
    return {j: DES[j] for j in ids}


def _converged(
    rng: np.random.Generator, k: int, origin: np.ndarray, sigma: float
) -> OriginEstimate:
    cfg = EstimatorConfig(noise_std_rad=sigma)
    est = initial_estimate_at_desired(F, k, std_m=10.0)
    for r in range(12):
        ids = ROUNDS[r % len(ROUNDS)]
        shots = snapshots(rng, origin, [(0.0, 0.0)], _em(ids), sigma)
        est = fuse_round(est, shots, _em(ids), cfg, round_index=r).estimate
    return est


def test_fusion_converges_and_is_consistent(rng: np.random.Generator) -> None:
    """Rounds linked by the drone's own displacement: the fused origin's error matches its
    covariance (NEES ~ chi2(2)) and the covariance is the summed information's inverse."""
    sigma = math.radians(0.5)
    k = 5
    origin = DES[k] + np.array([6.0, -4.0])
    # no linearisation allowance: the covariance is then exactly the summed Fisher information's
    cfg = EstimatorConfig(noise_std_rad=sigma, linearisation_factor=0.0)
    n_runs, n_rounds = 60, 14
    err, nees = [], []
    info_sum = np.eye(2) / 10.0**2
    for run in range(n_runs):
        est = initial_estimate_at_desired(F, k, std_m=10.0)
        local = np.zeros(2)
        for r in range(n_rounds):
            ids = ROUNDS[r % len(ROUNDS)]
            shots = snapshots(rng, origin, [local], _em(ids), sigma)
            res = fuse_round(est, shots, _em(ids), cfg, round_index=r)
            assert res.status == "fused"
            est = res.estimate
            if run == 0:
                info_sum = info_sum + round_information(
                    origin + local, np.stack([DES[j] for j in ids]), sigma
                )
            # the drone flies towards its desired place by what the estimate says
            local = DES[k] - est.origin_xy
        err.append(est.origin_xy - origin)
        nees.append(est.nees(origin))
    err_a = np.array(err)
    rms = math.sqrt(float(np.mean(np.sum(err_a**2, axis=1))))
    assert rms == pytest.approx(est.rms_m, rel=0.25)
    assert est.cov_m2 == pytest.approx(np.linalg.inv(info_sum), rel=0.05)
    assert 1.4 < float(np.mean(nees)) < 2.7
    assert rms < 0.5 * math.sqrt(float(np.trace(np.linalg.inv(round_information(
        DES[k], DES[[0, 1, 2]], sigma)))))  # fusing beats one round by far  # fmt: skip


def test_wrong_track_among_four_emitters_is_dropped(rng: np.random.Generator) -> None:
    sigma = math.radians(0.1)
    k = 4
    origin = DES[k] + np.array([0.3, -0.2])
    est = _converged(rng, k, origin, sigma)
    shots = snapshots(rng, origin, [(0.0, 0.0)], _em((0, 1, 3, 7)), sigma)
    # the tracks of FY03 and FY07 swapped
    b = dict(zip(shots[0].emitters, shots[0].bearings_rad, strict=True))
    b[3], b[7] = b[7], b[3]
    bad = [Snapshot.of((0.0, 0.0), b)]
    res = fuse_round(est, bad, _em((0, 1, 3, 7)), EstimatorConfig(noise_std_rad=sigma))
    assert res.accepted
    assert len(res.dropped_emitters) >= 1 and set(res.dropped_emitters) <= {3, 7}
    e_before = np.hypot(*(est.origin_xy - origin))
    e_after = np.hypot(*(res.estimate.origin_xy - origin))
    assert e_after < e_before + 3 * est.rms_m


def test_wrong_track_among_three_emitters_does_not_corrupt(rng: np.random.Generator) -> None:
    """No redundancy in the round: only the prior can tell; FY00/FY01 are still fused."""
    sigma = math.radians(0.1)
    k = 6
    origin = DES[k] + np.array([-0.4, 0.6])
    est = _converged(rng, k, origin, sigma)
    shots = snapshots(rng, origin, [(0.0, 0.0)], _em((0, 1, 3)), sigma)
    b = dict(zip(shots[0].emitters, shots[0].bearings_rad, strict=True))
    b[5] = b.pop(3)  # FY03's bearing labelled FY05
    res = fuse_round(est, [Snapshot.of((0.0, 0.0), b)], _em((0, 1, 5)), EstimatorConfig(sigma))
    assert res.status in ("partial", "rejected")
    assert res.estimate.rejected_in_row == est.rejected_in_row + 1
    assert np.hypot(*(res.estimate.origin_xy - origin)) < np.hypot(*(est.origin_xy - origin)) + (
        3 * est.rms_m
    )


def test_missed_signals_still_inform(rng: np.random.Generator) -> None:
    """Fewer bearings: FY00 and FY01 alone (one angle) fuse as a rank-1 update; with FY00
    missed, FY01 and FY03 still do."""
    sigma = math.radians(0.2)
    k = 3
    origin = DES[k] + np.array([1.0, 1.0])
    est = _converged(rng, k, origin, sigma)
    cfg = EstimatorConfig(noise_std_rad=sigma)
    for ids in ((0, 1), (1, 3)):
        shots = snapshots(rng, origin, [(0.0, 0.0)], _em(ids), sigma)
        res = fuse_round(est, shots, _em(ids), cfg)
        assert res.status == "fused"
        assert res.dof_innovation == 1
        lam = np.linalg.eigvalsh(np.linalg.inv(res.estimate.cov_m2) - np.linalg.inv(est.cov_m2))
        assert lam[0] == pytest.approx(0.0, abs=1e-6 * lam[1]) and lam[1] > 0


def test_no_data_keeps_the_estimate_and_drift_widens_it() -> None:
    est = initial_estimate((10.0, 20.0), 0.5)
    cfg = EstimatorConfig(noise_std_rad=0.01, odometry_drift_m=0.2)
    res = fuse_round(est, [Snapshot.of((0.0, 0.0), {0: 1.0})], _em((0,)), cfg)
    assert res.status == "no_data"
    assert res.estimate.origin_xy == pytest.approx(est.origin_xy)
    assert res.estimate.cov_m2 == pytest.approx(np.eye(2) * (0.25 + 0.04))


def test_a_wrong_prior_is_reset_by_consistent_rounds(rng: np.random.Generator) -> None:
    """A confident prior 5 m off: rounds that agree with each other and not with it are
    rejected (their FY00/FY01 part may still be fused), then the prior is widened."""
    sigma = math.radians(0.1)
    k = 7
    origin = DES[k] + np.array([0.5, 0.5])
    est = OriginEstimate(origin + np.array([3.0, -4.0]), np.eye(2) * 0.01)
    cfg = EstimatorConfig(noise_std_rad=sigma, reset_after=3)
    statuses = []
    for r in range(4):
        ids = ROUNDS[(r + 1) % len(ROUNDS)]
        ids = ids if len(ids) > 2 else (0, 1, 2, 9)
        res = fuse_round(est, snapshots(rng, origin, [(0.0, 0.0)], _em(ids), sigma), _em(ids), cfg)
        statuses.append(res.status)
        est = res.estimate
    assert "reset" in statuses
    assert statuses.index("reset") == 2
    assert np.hypot(*(est.origin_xy - origin)) < 1.5  # was 5 m off
    assert est.nees(origin) < 13.8  # and consistent again (chi2(2) 99.9 %)


def test_uncertain_emitter_is_trusted_less(rng: np.random.Generator) -> None:
    """An emitter 4 m off across the line of sight misleads a receiver that trusts it; one
    believed 5 m uncertain barely moves the estimate."""
    sigma = math.radians(0.1)
    k = 2
    origin = DES[k].copy()
    truth = _em((0, 1, 5))
    los = (truth[5] - origin) / np.hypot(*(truth[5] - origin))
    truth[5] = truth[5] + 4.0 * np.array([-los[1], los[0]])
    shots = snapshots(rng, origin, [(0.0, 0.0)], truth, sigma)
    prior = initial_estimate(origin, 0.3)
    cfg = EstimatorConfig(noise_std_rad=sigma)
    naive = fuse_round(prior, shots, _em((0, 1, 5)), cfg)
    aware = fuse_round(prior, shots, desired_beliefs(F, (0, 1, 5), {5: 25.0}), cfg)
    e_naive = np.hypot(*(naive.estimate.origin_xy - origin))
    e_aware = np.hypot(*(aware.estimate.origin_xy - origin))
    assert naive.status != "fused" or e_naive > 1.0  # trusted blindly, it misleads (or is refused)
    assert aware.status == "fused" and e_aware < 0.3 * max(e_naive, 1.0)
    assert aware.estimate.nees(origin) < 9.0


def test_joint_prior_without_cross_terms_equals_independent(rng: np.random.Generator) -> None:
    sigma = math.radians(0.3)
    k = 8
    origin = DES[k] + np.array([1.0, -1.0])
    prior = initial_estimate(origin + 0.5, 2.0)
    cov_e = {3: np.diag([1.0, 2.0]), 6: 0.5 * np.eye(2)}
    bel = desired_beliefs(F, (0, 1, 3, 6), cov_e)
    truth = {j: DES[j] for j in (0, 1, 3, 6)}
    shots = snapshots(rng, origin, [(0.0, 0.0), (0.2, 0.1)], truth, sigma)
    cfg = EstimatorConfig(noise_std_rad=sigma)
    a = fuse_round(prior, shots, bel, cfg)
    joint = np.zeros((6, 6))
    joint[:2, :2] = prior.cov_m2
    joint[2:4, 2:4] = cov_e[3]
    joint[4:6, 4:6] = cov_e[6]
    b = fuse_round(prior, shots, bel, cfg, joint=JointPrior((3, 6), joint))
    assert b.estimate.origin_xy == pytest.approx(a.estimate.origin_xy, abs=1e-9)
    assert b.estimate.cov_m2 == pytest.approx(a.estimate.cov_m2, rel=1e-6)
    # correlation between this drone's error and FY03's changes the answer
    joint[0:2, 2:4] = joint[2:4, 0:2] = 0.8 * np.sqrt(2.0**2 * 1.0) * np.eye(2) * 0.5
    c = fuse_round(prior, shots, bel, cfg, joint=JointPrior((3, 6), joint))
    assert not np.allclose(c.estimate.cov_m2, a.estimate.cov_m2, rtol=1e-3)
    with pytest.raises(InvalidSnapshot, match="JointPrior lacks"):
        fuse_round(prior, shots, bel, cfg, joint=JointPrior((3,), joint[:4, :4]))
