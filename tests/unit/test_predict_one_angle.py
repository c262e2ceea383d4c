"""Predict mode with one angle (only FY00 and FY01 emit): a rank-1 step, stable to rounding.

With one angle the normal equations have rank 1. Solved through the Levenberg-damped 2x2 inverse
they divided rounding noise by a determinant of ~1e-12 trace^2: an angle 1e-16 rad off (the live
sensor's bearing differences against the planner's direct angle) moved the target by 2e-4 of the
step, and a live 8-round mission (seed 1, round 0 = FY00 and FY01 only) ended 4.6e-4 m from its
plan. The rank-1 case now takes the exact min-norm step.
"""

from __future__ import annotations

import numpy as np
import pytest

from companion.explore.predict import predict_move
from companion.peje.predict import gauss_newton_fix
from protocol.geometry import PAPER_FORMATION as F
from protocol.geometry import bearing_angle
from simhost.planner.starts import table9_xy

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("k", range(2, 10))
def test_one_angle_target_is_insensitive_to_rounding_of_the_angle(k: int) -> None:
    start = table9_xy()
    alpha = float(bearing_angle(start[k], start[0], start[1]))
    base = np.array(predict_move((0.0, 0.0), np.array([alpha]), (1,), k, F).target_local_xy)
    for ulps in (1, 2, 4, 16):
        nudged = np.nextafter(alpha, np.inf)
        for _ in range(ulps - 1):
            nudged = np.nextafter(nudged, np.inf)
        t = np.array(predict_move((0.0, 0.0), np.array([nudged]), (1,), k, F).target_local_xy)
        # an ulp of the angle (4e-16 rad) at 100 m is 4e-14 m: far below float32's 7.6e-6 m
        assert np.max(np.abs(t - base)) <= 1e-5, (k, ulps, t - base)


def test_rank_one_step_is_the_min_norm_step() -> None:
    """One angle: one Gauss-Newton step from p moves along the angle's gradient g by r / |g|^2
    (the min-norm solution of g . d = r), which fits the angle to first order."""
    des = F.all_desired_xy()
    p = des[5] + np.array([3.0, -2.0])
    fy00, fy01 = des[0], des[1]
    target = float(bearing_angle(des[5], fy00, fy01))
    got = gauss_newton_fix(
        np.array([[target]]), fy00[None], fy01[None, None], np.ones((1, 1)), p[None], 1
    )[0]
    h = 1e-6
    a0 = float(bearing_angle(p, fy00, fy01))
    g = np.array(
        [
            (float(bearing_angle(p + np.array([h, 0.0]), fy00, fy01)) - a0) / h,
            (float(bearing_angle(p + np.array([0.0, h]), fy00, fy01)) - a0) / h,
        ]
    )
    step = got - p
    expect = g * (target - a0) / (g @ g)
    assert np.allclose(step, expect, rtol=1e-4, atol=1e-9)
    assert abs(step @ np.array([-g[1], g[0]])) <= 1e-6 * np.linalg.norm(step) * np.linalg.norm(g)
