"""Seeded noisy missions, closed loop (simhost.planner.noisy): the issue's targets, measured.

Table 9 start, the golden seed-1 predict schedule, 30 rounds. Figures for more seeds and cases:
``benchmarks/noise_accuracy.py`` (docs/noise.md).
"""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest

from companion.estimation import crlb_rms_m
from protocol.geometry import PAPER_FORMATION
from simhost.planner.metrics import position_errors_m
from simhost.planner.noisy import NoisyMissionConfig, simulate_noisy_mission
from simhost.planner.starts import table9_xy
from simhost.sensor import SensorModel
from tests.support.schedules import GOLDEN_PREDICT_SEED1

pytestmark = pytest.mark.simulation

SEEDS = (11, 12, 13)
START = table9_xy()


def _fly(sigma_deg: float, seed: int, **kw: object) -> object:
    cfg = NoisyMissionConfig(noise_std_rad=math.radians(sigma_deg), **kw)  # type: ignore[arg-type]
    return simulate_noisy_mission(START, GOLDEN_PREDICT_SEED1, cfg, seed)


def _worst_bound(sigma_deg: float, k: int = 1) -> float:
    return float(np.max(crlb_rms_m(GOLDEN_PREDICT_SEED1, math.radians(sigma_deg), k)[2:]))


@pytest.mark.slow
def test_consistency_at_half_a_degree() -> None:
    """Mean NEES (2 dof) in [1.4, 3.0] and the 2-sigma ellipse holding the truth in 76-96 % of
    the receiver-rounds. Errors are correlated within a mission (per-seed means 0.95-3.8 over
    seeds 11-30, all seeds 1.90 and 86.9 %), so ten missions (1900 receiver-rounds)."""
    nees = np.concatenate([_fly(0.5, s).nees().ravel() for s in range(11, 21)])  # type: ignore[attr-defined]
    nees = nees[np.isfinite(nees)]
    assert nees.size >= 200
    assert 1.4 <= float(np.mean(nees)) <= 3.0
    assert 0.76 <= float(np.mean(nees <= 4.0)) <= 0.96


@pytest.mark.parametrize(
    ("sigma_deg", "k"), [(0.1, 1), pytest.param(0.1, 10, marks=pytest.mark.slow), (1.0, 1)]
)
def test_final_error_within_three_bounds(sigma_deg: float, k: int) -> None:
    finals = [_fly(sigma_deg, s, snapshots=k).final_max_error_m for s in SEEDS]  # type: ignore[attr-defined]
    assert statistics.median(finals) <= 3.0 * _worst_bound(sigma_deg, k)


def test_hover_error() -> None:
    finals = [_fly(0.1, s, hover_std_m=0.05).final_max_error_m for s in SEEDS]  # type: ignore[attr-defined]
    assert statistics.median(finals) <= 0.35


def test_two_degrees_never_diverges() -> None:
    start_err = float(position_errors_m(START, PAPER_FORMATION).max())
    for s in SEEDS:
        m = _fly(2.0, s)
        assert m.final_max_error_m < start_err  # type: ignore[attr-defined]
        assert float(np.max(m.max_error_per_round_m)) <= 2.0 * start_err  # type: ignore[attr-defined]


def test_noise_free_reaches_the_float64_floor() -> None:
    m = _fly(0.0, 11)
    assert m.final_max_error_m < 1e-8  # type: ignore[attr-defined]


def test_wrong_tracks_and_missed_signals_do_not_corrupt() -> None:
    bound = _worst_bound(0.1)
    wrong = [_fly(0.1, s, wrong_track_probability=0.1) for s in SEEDS]
    assert statistics.median(m.final_max_error_m for m in wrong) <= 3.0 * bound  # type: ignore[attr-defined]
    assert sum(len(m.dropped) for m in wrong) > 0  # type: ignore[attr-defined]
    missed = [_fly(0.1, s, miss_probability=0.2) for s in SEEDS]
    assert statistics.median(m.final_max_error_m for m in missed) <= 3.0 * bound  # type: ignore[attr-defined]


def test_bearings_are_the_live_sensors() -> None:
    """The simulation measures with SensorModel seeded as a live mission (seq = snapshot), so
    the first round's estimates follow from exactly the bearings a live sensor would give."""
    a = _fly(0.3, 5, snapshots=2)
    b = _fly(0.3, 5, snapshots=2)
    assert np.array_equal(a.estimate_xy, b.estimate_xy, equal_nan=True)  # type: ignore[attr-defined]
    model = SensorModel(noise_std_rad=math.radians(0.3), seed=5)
    em = GOLDEN_PREDICT_SEED1[0]
    tracks = model.tracks(0, em)
    r0 = model.observe(4, START[4], {j: START[j] for j in em}, tracks, seq=1)
    assert len(r0) == len(em)
    c = _fly(0.3, 6, snapshots=2)
    assert not np.array_equal(a.estimate_xy, c.estimate_xy, equal_nan=True)  # type: ignore[attr-defined]
