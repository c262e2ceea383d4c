"""The target gate a companion applies (finite, within --max-offset-m), batched for the planner."""

from __future__ import annotations

import numpy as np
import pytest

from companion.round_logic import DEFAULT_MAX_OFFSET_M, RefusedTarget, check_target, hold_refused

pytestmark = pytest.mark.unit


def test_batched_gate_agrees_with_the_companion_check(rng: np.random.Generator) -> None:
    current = rng.uniform(-5, 5, size=(400, 2))
    target = rng.uniform(-60, 60, size=(400, 2))
    target[::37] = np.nan
    target[5::41, 1] = np.inf
    gated = hold_refused(target, current)
    for t, c, g in zip(target, current, gated, strict=True):
        try:
            check_target((t[0], t[1]), -10.0, DEFAULT_MAX_OFFSET_M)
        except RefusedTarget:
            np.testing.assert_array_equal(g, c)  # refused: the drone holds
        else:
            np.testing.assert_array_equal(g, t)
    assert np.all(np.isfinite(gated))
