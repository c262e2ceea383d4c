"""The formation covariance model: reduces to the single-drone filter, carries correlations,
batches, and never beats the emitter-exact bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import (
    NetworkModel,
    advance_covariances,
    advance_network,
    crlb_rms_m,
    emitter_arrays,
    expected_rms_m,
    initial_network_state,
    round_information,
    schedule_covariances,
)
from protocol.geometry import PAPER_FORMATION
from tests.support.schedules import GOLDEN_PREDICT_SEED1

pytestmark = pytest.mark.unit

F = PAPER_FORMATION
DES = F.all_desired_xy()


def test_references_only_is_the_single_drone_filter() -> None:
    """FY00 and FY01 alone: every receiver's update is P' = (P^-1 + F)^-1, no cross terms."""
    sigma = math.radians(0.2)
    model = NetworkModel(F, sigma, snapshots=3, start_std_m=4.0, linearisation_factor=0.0)
    state = advance_network(initial_network_state(model), (0, 1), 0)
    for k in F.non_reference_ids:
        info = round_information(DES[k], DES[[0, 1]], sigma, 3)
        want = np.linalg.inv(np.eye(2) / 16.0 + info)
        assert state.own_cov(k) == pytest.approx(want, rel=1e-9, abs=1e-12)
        assert state.epochs[k] == 0
    off = state.cov.copy()
    for i in range(len(model.circle)):
        off[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = 0.0
    assert np.max(np.abs(off)) < 1e-12


def test_hearing_an_uncertain_emitter_correlates_the_errors() -> None:
    sigma = math.radians(0.1)
    model = NetworkModel(F, sigma)
    state = advance_network(initial_network_state(model), (0, 1, 4), 0)
    k, j = 6, 4
    ik, ij = model.index(k), model.index(j)
    cross = state.cov[2 * ik : 2 * ik + 2, 2 * ij : 2 * ij + 2]
    assert np.max(np.abs(cross)) > 1.0  # m^2: FY06's error now follows FY04's (10 m) offset
    assert state.epochs[j] == -1 and state.epochs[k] == 0
    assert np.allclose(state.cov, state.cov.T)
    assert np.linalg.eigvalsh(state.cov)[0] > -1e-9
    prior = state.joint_prior(7, (0, 1, 4, 6))
    assert prior.offset_ids == (4, 6)
    assert prior.cov[:2, :2] == pytest.approx(state.own_cov(7))
    assert prior.cov[2:4, 4:6] == pytest.approx(state.cov[2 * ij : 2 * ij + 2, 2 * ik : 2 * ik + 2])
    hovering = NetworkModel(F, sigma, hover_std_m=0.1)
    hp = initial_network_state(hovering).joint_prior(7, (0, 1, 4))
    assert hp.offset_ids == (0, 1, 4)
    assert hp.cov[2:4, 2:4] == pytest.approx(np.eye(2) * 0.01)


def test_batched_equals_one_by_one() -> None:
    sigma = math.radians(0.3)
    model = NetworkModel(F, sigma, hover_std_m=0.05, odometry_drift_m=0.01)
    schedules = [GOLDEN_PREDICT_SEED1[:6], GOLDEN_PREDICT_SEED1[6:12], GOLDEN_PREDICT_SEED1[12:18]]
    cov = np.broadcast_to(model.initial_covariance(), (3, 16, 16)).copy()
    for r in range(6):
        idx, mask = emitter_arrays([s[r] for s in schedules], F.n_drones)
        cov, _ = advance_covariances(cov, idx, mask, model)
    for c, sched in enumerate(schedules):
        state = initial_network_state(model)
        for r, em in enumerate(sched):
            state = advance_network(state, em, r)
        assert cov[c] == pytest.approx(state.cov, rel=1e-9, abs=1e-12)


def test_emitter_errors_cost_accuracy_but_never_beat_the_bound() -> None:
    """The model's final RMS is at least the emitter-exact CRLB; measured 1.35-1.45 x on the
    golden schedule (the price of emitters that are themselves estimates)."""
    for sigma_deg in (0.1, 1.0):
        sigma = math.radians(sigma_deg)
        model = NetworkModel(F, sigma)
        cov = schedule_covariances(model, GOLDEN_PREDICT_SEED1)
        rms = expected_rms_m(cov[-1])[2:]
        bound = crlb_rms_m(GOLDEN_PREDICT_SEED1, sigma)[2:]
        assert np.all(rms >= 0.99 * bound)
        assert np.all(rms <= 2.0 * bound)
        # and the errors shrink as the mission goes on
        assert np.all(expected_rms_m(cov[10])[2:] > rms)


def test_noise_free_model_stays_finite() -> None:
    model = NetworkModel(F, 0.0)
    cov = schedule_covariances(model, GOLDEN_PREDICT_SEED1)
    assert np.all(np.isfinite(cov))
    assert float(expected_rms_m(cov[-1])[2:].max()) < 1e-6
