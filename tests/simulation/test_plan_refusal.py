"""A schedule whose predict steps would diverge is held by the planner as a companion holds.

Seed 2 of the float32-transport predict plan on Table 9 met such chromosomes: before the gate,
the planner raised "predict step produced non-finite target" and no plan came out.
"""

from __future__ import annotations

import numpy as np
import pytest

from simhost.planner import plan, start_positions

pytestmark = pytest.mark.simulation


def test_float32_predict_plan_of_seed_2_completes_and_converges() -> None:
    res = plan(start_positions("table9"), explore="predict", seed=2, float32_transport=True)
    assert np.all(np.isfinite(res.positions_xy))
    assert res.max_error_m < 1e-5  # float32 resolution at 100 m is ~7.6e-6 m per component
