"""The Cramer-Rao bound: against finite-difference Fisher information and the issue's figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import (
    crlb_information,
    crlb_rms_m,
    network_crlb_rms_m,
    rms_from_information,
    round_information,
    snapshot_bound_m,
)
from companion.estimation.information import round_information_full
from protocol.geometry import PAPER_FORMATION
from simhost.planner.encoding import gene_table
from simhost.planner.ga import round_robin_codes
from tests.support.schedules import GOLDEN_PREDICT_SEED1

pytestmark = pytest.mark.unit

F = PAPER_FORMATION
DES = F.all_desired_xy()


def _bearings(theta: np.ndarray, emitters: np.ndarray) -> np.ndarray:
    """b_j(p, psi) = atan2(e_j - p) - psi, theta = (p_x, p_y, psi)."""
    d = emitters - theta[:2]
    return np.arctan2(d[:, 1], d[:, 0]) - theta[2]


def _fd_information(
    p: np.ndarray, emitters: np.ndarray, sigma: float, h: float = 1e-5
) -> np.ndarray:
    """Fisher information of p from one snapshot: finite-difference Jacobian of the bearings in
    (p, psi), J^T J / sigma^2, the heading eliminated as a scalar nuisance
    ``A_pp - A_p,psi A_psi,psi^-1 A_psi,p`` (no projection matrix)."""
    theta = np.array([p[0], p[1], 0.3])
    jac = np.empty((emitters.shape[0], 3))
    for i in range(3):
        dt = np.zeros(3)
        dt[i] = h
        jac[:, i] = (_bearings(theta + dt, emitters) - _bearings(theta - dt, emitters)) / (2 * h)
    full = jac.T @ jac / sigma**2
    return full[:2, :2] - np.outer(full[:2, 2], full[2, :2]) / full[2, 2]


@pytest.mark.parametrize(("k", "ids"), [(5, (0, 1, 2)), (3, (0, 1, 6, 9)), (8, (0, 1, 4))])
def test_snapshot_information_matches_finite_differences(k: int, ids: tuple[int, ...]) -> None:
    sigma = math.radians(0.1)
    p = DES[k] + np.array([1.3, -2.1])
    em = DES[list(ids)]
    assert round_information(p, em, sigma) == pytest.approx(_fd_information(p, em, sigma), rel=1e-6)


def test_mission_bound_matches_finite_differences() -> None:
    """Summed over the golden schedule: the bound of every drone, via finite differences."""
    sigma = math.radians(0.1)
    info = crlb_information(GOLDEN_PREDICT_SEED1, sigma, snapshots_per_round=2)
    for k in F.non_reference_ids:
        fd = sum(
            2 * _fd_information(DES[k], DES[list(em)], sigma)
            for em in GOLDEN_PREDICT_SEED1
            if k not in em
        )
        assert info[k] == pytest.approx(fd, rel=1e-6)


def test_issue_figures() -> None:
    """The issue's independent lower bound: ~0.10 m at 0.1 deg (one snapshot a round), 0.033 m
    with ten, ~1.0 m at 1 deg; one snapshot with three emitters, worst drone 1.46 m."""
    b01 = crlb_rms_m(GOLDEN_PREDICT_SEED1, math.radians(0.1))
    assert np.all(np.isinf(b01[:2]))  # FY00 and FY01 never receive
    assert float(np.max(b01[2:])) == pytest.approx(0.10, rel=0.03)
    b10 = crlb_rms_m(GOLDEN_PREDICT_SEED1, math.radians(0.1), snapshots_per_round=10)
    assert float(np.max(b10[2:])) == pytest.approx(0.033, rel=0.08)
    # K snapshots at one place: exactly 1/sqrt(K) of one
    assert b10[2:] == pytest.approx(b01[2:] / math.sqrt(10), rel=1e-12)
    b1 = crlb_rms_m(GOLDEN_PREDICT_SEED1, math.radians(1.0))
    assert float(np.max(b1[2:])) == pytest.approx(1.0, rel=0.03)
    worst = max(
        snapshot_bound_m(DES[k], DES[[0, 1, x]], math.radians(0.1))
        for k in F.non_reference_ids
        for x in F.non_reference_ids
        if x != k
    )
    assert worst == pytest.approx(1.46, abs=0.01)


def test_round_robin_bound_is_close_to_the_golden_one() -> None:
    table = gene_table(F)
    rr = table.schedule(round_robin_codes(table, 30, 1))
    b = crlb_rms_m(rr, math.radians(0.1))[2:]
    g = crlb_rms_m(GOLDEN_PREDICT_SEED1, math.radians(0.1))[2:]
    assert float(np.max(b)) == pytest.approx(float(np.max(g)), rel=0.05)


def test_receiver_positions_change_the_bound() -> None:
    """Optional positions: a receiver 20 m further out sees the emitters under smaller angles."""
    sigma = math.radians(0.1)
    pos = DES.copy()
    pos[5] = pos[5] * 1.2
    moved = crlb_rms_m(GOLDEN_PREDICT_SEED1, sigma, positions_xy=pos)
    base = crlb_rms_m(GOLDEN_PREDICT_SEED1, sigma)
    assert moved[5] > base[5]
    assert moved[3] != base[3]  # FY05 emits to FY03 in some rounds
    per_round = np.broadcast_to(pos, (len(GOLDEN_PREDICT_SEED1), *pos.shape))
    assert crlb_rms_m(GOLDEN_PREDICT_SEED1, sigma, positions_xy=per_round) == pytest.approx(moved)


def test_emitter_uncertainty_schur_matches_explicit_inverse() -> None:
    """round_information with emitter covariances = inverse of the (p, p) block of the inverse
    of the full information on (p, d) plus the offsets' prior information."""
    sigma = math.radians(0.2)
    p = DES[7]
    em = DES[[0, 1, 3, 9]]
    cov = np.zeros((4, 2, 2))
    cov[2] = [[2.0, 0.3], [0.3, 1.0]]
    cov[3] = np.eye(2) * 0.5
    got = round_information(p, em, sigma, 3, emitter_cov_m2=cov)
    full = round_information_full(p, em, sigma, 3)
    keep = [0, 1, 6, 7, 8, 9]  # FY00's and FY01's offsets are exactly 0: not parameters
    a = full[np.ix_(keep, keep)]
    a[2:4, 2:4] += np.linalg.inv(cov[2])
    a[4:6, 4:6] += np.linalg.inv(cov[3])
    want = np.linalg.inv(np.linalg.inv(a)[:2, :2])
    assert got == pytest.approx(want, rel=1e-6)
    # an emitter known to nothing adds nothing: as if it were not heard
    cov[3] = np.eye(2) * 1e6
    mask = np.array([True, True, True, False])
    assert round_information(p, em, sigma, 3, emitter_cov_m2=cov) == pytest.approx(
        round_information(p, em, sigma, 3, emitter_cov_m2=cov, mask=mask), rel=1e-4
    )


def test_hover_is_profiled_like_an_offset() -> None:
    sigma = math.radians(0.1)
    p = DES[4]
    em = DES[[0, 1, 6]]
    hover = round_information(p, em, sigma, 4, emitter_cov_m2=np.eye(2) * 0.01)
    full = round_information_full(p, em, sigma, 4, hover_std_m=0.1)
    assert full[:2, :2] == pytest.approx(hover, rel=1e-9)


def test_centralised_bound() -> None:
    """Pooling every bearing (the emitters' origins unknown too) informs each drone also by
    what others measured of it: below the per-drone bound on the golden schedule; with only
    FY00 and FY01 emitting nothing couples the drones and it is the per-drone one plus prior."""
    sigma = math.radians(0.1)
    cen = network_crlb_rms_m(GOLDEN_PREDICT_SEED1, sigma)
    assert np.all(np.isinf(cen[:2]))
    assert np.all(cen[2:] < crlb_rms_m(GOLDEN_PREDICT_SEED1, sigma)[2:])
    refs = [(0, 1)] * 4
    got = network_crlb_rms_m(refs, sigma, prior_std_m=3.0)
    for k in F.non_reference_ids:
        info = crlb_information(refs, sigma)[k] + np.eye(2) / 9.0
        assert got[k] == pytest.approx(math.sqrt(np.trace(np.linalg.inv(info))), rel=1e-9)


def test_singular_information_has_infinite_bound() -> None:
    info = round_information(DES[5], DES[[0, 1]], 0.01)
    assert math.isinf(float(rms_from_information(info)))
    with pytest.raises(ValueError, match="noise_std_rad"):
        crlb_rms_m(GOLDEN_PREDICT_SEED1, 0.0)
