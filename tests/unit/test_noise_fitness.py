"""The noise-aware schedule fitness: batched, ranks schedules sensibly, drives the GA."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import NetworkModel, expected_rms_m, schedule_covariances
from protocol.geometry import PAPER_FORMATION
from simhost.planner.encoding import gene_table
from simhost.planner.ga import GAConfig, round_robin_codes, run_ga
from simhost.planner.noise_fitness import (
    NoiseEvaluator,
    expected_final_error_m,
    final_covariances,
)
from tests.support.schedules import GOLDEN_PREDICT_SEED1

pytestmark = pytest.mark.unit

F = PAPER_FORMATION
MODEL = NetworkModel(F, math.radians(0.5))


def test_batched_fitness_equals_the_model_one_schedule_at_a_time() -> None:
    table = gene_table(F)
    codes = np.stack([table.codes(GOLDEN_PREDICT_SEED1), round_robin_codes(table, 30, 2)])
    cov = final_covariances(codes, MODEL)
    for c in range(2):
        one = schedule_covariances(MODEL, table.schedule(codes[c]))[-1]
        assert cov[c] == pytest.approx(one, rel=1e-9, abs=1e-12)
    err = expected_final_error_m(codes, MODEL)
    rms = expected_rms_m(cov)[:, 2:]
    assert np.all(err <= rms.max(axis=1) + 1e-12) and np.all(err >= rms.mean(axis=1) - 1e-12)


def test_fitness_prefers_informative_schedules() -> None:
    """Only FY00 and FY01 emitting leaves every drone's tangential position to its 10 m prior."""
    table = gene_table(F)
    refs_only = np.zeros((1, 30), dtype=np.int64)  # code 0: nobody but FY00, FY01
    golden = table.codes(GOLDEN_PREDICT_SEED1)[None]
    assert (
        expected_final_error_m(refs_only, MODEL)[0] > 10 * expected_final_error_m(golden, MODEL)[0]
    )


def test_noise_evaluator_drives_the_ga() -> None:
    ev = NoiseEvaluator(MODEL)
    out = run_ga(ev, 30, GAConfig(population=8, generations=3), np.random.default_rng(0))
    assert len(out.best_fitness) == 3
    assert out.best_fitness[-1] >= out.best_fitness[0]  # elitism: never worse
    err = expected_final_error_m(out.best_codes[None], MODEL)[0]
    assert out.best_fitness[-1] == pytest.approx(1.0 / err**2)
    n = len(ev._memo)
    ev.score(np.stack([out.best_codes, out.best_codes]))
    assert len(ev._memo) == n  # memoised
