"""The deviation evaluation function of Eq. 22 and its weights."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
TWO_PI = 2.0 * math.pi


def wrap_angle_diff(angle_rad: ArrayLike) -> FloatArray:
    """Wrap angle differences into (-pi, pi]."""
    a = np.asarray(angle_rad, dtype=float)
    # a + 2π·floor((π - a)/2π): one floor instead of a (slow) float remainder.
    return a + TWO_PI * np.floor((math.pi - a) * (1.0 / TWO_PI))


def eq22_weights(n_circle_emitters: int) -> FloatArray:
    """Weights of Eq. 22 for the angles ``(alpha_01, alpha_x, alpha_y, ...)``.

    ``n_circle_emitters`` is n, the number of circle emitters besides FY01. The FY01 term is
    weighted by n, every other term by 1. With n = 0 the paper's function would be identically
    zero (the drone would fly to an arbitrary grid corner); we weight the FY01 term by
    ``max(n, 1)``, so with only FY00 and FY01 emitting the receiver still moves onto the arc
    through FY00 and FY01 that its desired angle defines (see ``docs/peje.md``).
    Returns shape (n + 1,).
    """
    if isinstance(n_circle_emitters, bool) or not isinstance(n_circle_emitters, int | np.integer):
        raise TypeError(f"n_circle_emitters must be an integer, got {n_circle_emitters!r}")
    n = int(n_circle_emitters)
    if n < 0:
        raise ValueError(f"n_circle_emitters must be >= 0, got {n}")
    w = np.ones(n + 1)
    w[0] = max(n, 1)
    return w


def deviation_eval(
    measured_alpha_rad: ArrayLike, desired_alpha_rad: ArrayLike, weights: ArrayLike
) -> FloatArray:
    """Eq. 22: ``sum_j weights_j * wrap(measured_j - desired_j)**2`` over the last axis.

    Broadcasts over leading axes (e.g. measured (B, M, E), desired and weights (B, 1, E)).
    Differences are wrapped into (-pi, pi] so 359.9° against 0.1° counts as 0.2°.
    """
    d = wrap_angle_diff(np.asarray(measured_alpha_rad, dtype=float) - desired_alpha_rad)
    return np.sum(np.asarray(weights, dtype=float) * d * d, axis=-1)
