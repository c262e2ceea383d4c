"""The control law: fly to desired - o_hat, hold inside the estimate's uncertainty, clip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import (
    ControlConfig,
    NonFiniteTarget,
    OriginEstimate,
    control_step,
    desired_local_xy,
)

pytestmark = pytest.mark.unit


def _est(origin: tuple[float, float], std_m: float) -> OriginEstimate:
    return OriginEstimate(np.array(origin), np.eye(2) * std_m**2)


def test_target_is_desired_minus_origin() -> None:
    est = _est((10.0, -5.0), 0.1)
    desired = np.array([17.0, 98.0])
    dec = control_step(est, desired, (0.0, 0.0), ControlConfig(max_step_m=200.0))
    assert dec.moved and not dec.clipped
    assert dec.target_local_xy == pytest.approx(desired - est.origin_xy)
    assert desired_local_xy(est, desired) == pytest.approx(desired - est.origin_xy)
    assert dec.step_m == pytest.approx(math.hypot(7.0, 103.0))


def test_a_step_inside_the_uncertainty_is_skipped() -> None:
    est = _est((0.0, 0.0), 0.2)
    desired = np.array([50.0, 50.0])
    held = desired + np.array([0.05, -0.05])  # 0.07 m away, 0.35 sigma
    dec = control_step(est, desired, held, ControlConfig(deadband_sigma=0.5))
    assert not dec.moved
    assert dec.target_local_xy == pytest.approx(held)
    assert dec.mahalanobis == pytest.approx(math.hypot(0.05, 0.05) / 0.2)
    # the same step outside a tighter estimate is taken
    dec = control_step(_est((0.0, 0.0), 0.05), desired, held, ControlConfig(deadband_sigma=0.5))
    assert dec.moved and dec.target_local_xy == pytest.approx(desired)
    # deadband 0: always moves
    dec = control_step(est, desired, held, ControlConfig(deadband_sigma=0.0))
    assert dec.moved


def test_anisotropic_uncertainty_matters() -> None:
    """A 0.3 m step along the well-known axis is real, across the poorly known one noise."""
    est = OriginEstimate(np.zeros(2), np.diag([0.01, 1.0]))
    cfg = ControlConfig(deadband_sigma=1.0)
    assert control_step(est, (0.3, 0.0), (0.0, 0.0), cfg).moved
    assert not control_step(est, (0.0, 0.3), (0.0, 0.0), cfg).moved


def test_long_steps_are_clipped() -> None:
    est = _est((0.0, 0.0), 1.0)
    dec = control_step(est, (100.0, 0.0), (0.0, 0.0), ControlConfig(max_step_m=30.0))
    assert dec.clipped and dec.moved
    assert dec.target_local_xy == pytest.approx([30.0, 0.0])
    assert dec.step_m == pytest.approx(100.0)


def test_non_finite_is_refused() -> None:
    est = _est((0.0, 0.0), 1.0)
    with pytest.raises(NonFiniteTarget):
        control_step(est, (1.0, 1.0), (math.nan, 0.0))
    with pytest.raises(ValueError, match="deadband_sigma"):
        ControlConfig(deadband_sigma=-1.0)
    with pytest.raises(ValueError, match="finite"):
        OriginEstimate(np.array([math.inf, 0.0]), np.eye(2))
