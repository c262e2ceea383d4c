"""Withheld emitter numbers at 2 degrees (issue 10): the identifying closed loop must end below
its start, and never label a track wrong (docs/noise.md, "Live missions").

The schedule is the noise-aware plan of ``emcon-simhost plan --explore predict --noise-deg 2
--seed 11 --float32`` (what ``benchmarks/noise_live.py --cases s2h --seeds 11`` flies), copied
so the test does not plan (~7 s for the mission)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simhost.planner.noisy import NoisyMissionConfig
from simhost.planner.noisy_identify import simulate_identifying_mission
from simhost.planner.starts import table9_xy

pytestmark = pytest.mark.simulation

SEED = 11
SCHEDULE_SEED11_2DEG = (
    (0, 1), (0, 1, 7), (0, 1), (0, 1), (0, 1, 5), (0, 1), (0, 1, 2, 6), (0, 1, 3, 8),
    (0, 1, 4, 9), (0, 1, 2, 7), (0, 1, 4, 9), (0, 1, 3, 8), (0, 1, 5, 9), (0, 1, 2, 7),
    (0, 1, 2, 6), (0, 1, 3, 7), (0, 1, 3, 8), (0, 1, 4, 9), (0, 1, 5, 9), (0, 1, 5, 8),
    (0, 1, 2, 6), (0, 1, 3, 7), (0, 1, 2, 6), (0, 1, 5, 6), (0, 1, 4, 8), (0, 1, 4, 8),
    (0, 1, 3, 6), (0, 1, 5, 7), (0, 1, 4, 6), (0, 1, 5, 7),
)  # fmt: skip


def _start_error_m(start: np.ndarray, cfg: NoisyMissionConfig) -> float:
    d = start - cfg.formation.all_desired_xy()
    return float(np.hypot(d[:, 0], d[:, 1]).max())


def test_hidden_ids_at_2_degrees_end_below_start_and_never_wrong() -> None:
    start = table9_xy()
    cfg = NoisyMissionConfig(noise_std_rad=math.radians(2.0), float32_transport=True)
    got = simulate_identifying_mission(start, SCHEDULE_SEED11_2DEG, cfg, seed=SEED)
    start_m = _start_error_m(start, cfg)
    assert start_m == pytest.approx(12.0, abs=0.05)
    assert got.wrong == 0
    assert got.right > 100  # most receiver-rounds identified (fused prior, agreed labels)
    assert got.mission.final_max_error_m < start_m, got.mission.final_max_error_m


def test_without_the_fused_prior_the_same_mission_diverges() -> None:
    """The divergence the test above guards against: the identifiers alone leave ~3 of 4
    receiver-rounds ambiguous, and the drones the first noisy rounds pushed out never return."""
    start = table9_xy()
    cfg = NoisyMissionConfig(noise_std_rad=math.radians(2.0), float32_transport=True)
    got = simulate_identifying_mission(
        start, SCHEDULE_SEED11_2DEG, cfg, seed=SEED, resolve=False, partial=False
    )
    assert got.wrong == 0
    assert got.ambiguous > 100
    assert got.mission.final_max_error_m > _start_error_m(start, cfg)
