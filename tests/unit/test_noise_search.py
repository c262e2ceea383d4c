"""The noise-aware schedule search: the polish only improves, and the GA + polish is seeded."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import NetworkModel
from protocol.geometry import PAPER_FORMATION
from simhost.planner.encoding import gene_table
from simhost.planner.ga import GAConfig, round_robin_codes
from simhost.planner.noise_fitness import expected_final_error_m
from simhost.planner.noise_search import noise_aware_codes, polish_codes
from tests.support.schedules import GOLDEN_PREDICT_SEED1

pytestmark = pytest.mark.unit

F = PAPER_FORMATION
MODEL = NetworkModel(F, math.radians(0.5))
TABLE = gene_table(F)


def test_polish_never_worsens_and_reports_the_fitness_of_what_it_returns() -> None:
    start = TABLE.codes(GOLDEN_PREDICT_SEED1[:12])
    before = float(expected_final_error_m(start[None], MODEL)[0])
    codes, err, sweeps = polish_codes(start, MODEL, max_sweeps=2)
    assert err == pytest.approx(float(expected_final_error_m(codes[None], MODEL)[0]), rel=1e-12)
    assert err < before
    assert 1 <= sweeps <= 2
    assert codes.shape == start.shape and np.all((codes >= 0) & (codes < TABLE.n_codes))


def test_polish_is_a_local_optimum_when_it_stops_early() -> None:
    codes, err, sweeps = polish_codes(round_robin_codes(TABLE, 8, 1), MODEL, max_sweeps=10)
    assert sweeps < 10  # converged
    for r in range(codes.size):
        trial = np.repeat(codes[None], TABLE.n_codes, axis=0)
        trial[:, r] = np.arange(TABLE.n_codes)
        assert expected_final_error_m(trial, MODEL).min() >= err * (1 - 1e-9)


def test_zero_sweeps_return_the_input() -> None:
    start = round_robin_codes(TABLE, 6, 2)
    codes, _, sweeps = polish_codes(start, MODEL, max_sweeps=0)
    assert sweeps == 0 and np.array_equal(codes, start)


def test_ga_then_polish_is_seeded_and_beats_the_ga_alone() -> None:
    ga = GAConfig(population=6, generations=3)
    a = noise_aware_codes(MODEL, 10, ga, np.random.default_rng(4), max_sweeps=1)
    b = noise_aware_codes(MODEL, 10, ga, np.random.default_rng(4), max_sweeps=1)
    assert np.array_equal(a.codes, b.codes) and a.error_m == b.error_m
    assert a.error_m < a.ga_error_m
    assert len(a.best_fitness) == 3 and a.polish_sweeps == 1
