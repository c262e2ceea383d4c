"""Errors of positions against the desired formation, and the fitness of Eq. 28-29.

Cartesian errors and Δd work on every formation; the polar (radial / angular) errors are about
FY00 as the centre of a circle and are defined for circle formations only
(:class:`protocol.geometry.NotACircle` otherwise).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from protocol.geometry import Formation, NotACircle, wrap_pi, xy_to_polar

FloatArray = NDArray[np.float64]

# Δd below this (m^2) is treated as this, so 1/Δd^2 stays finite (1e-30 m^2 ~ 1e-15 m per drone).
DELTA_D_FLOOR_M2 = 1e-30


def position_errors_m(xy: ArrayLike, formation: Formation) -> FloatArray:
    """|p_k - p_k*| per drone, shape (..., N)."""
    d = np.asarray(xy, dtype=float) - formation.all_desired_xy()
    return np.hypot(d[..., 0], d[..., 1])


def radial_errors_m(xy: ArrayLike, formation: Formation) -> FloatArray:
    """|rho_k - rho_k*| per drone (FY00: rho_0); circles only."""
    if not formation.is_circle:
        raise NotACircle("radial errors", formation)
    rho, _ = xy_to_polar(xy)
    rho_des = np.array([formation.desired_polar(k)[0] for k in formation.ids])
    return np.abs(rho - rho_des)


def angular_errors_rad(xy: ArrayLike, formation: Formation) -> FloatArray:
    """|wrap(theta_k - theta_k*)| per drone; 0 for FY00 (its polar angle is undefined); circles
    only."""
    if not formation.is_circle:
        raise NotACircle("angular errors", formation)
    _, theta = xy_to_polar(xy)
    th_des = np.array([formation.desired_polar(k)[1] for k in formation.ids])
    e = np.abs(wrap_pi(theta - th_des))
    e[..., 0] = 0.0
    return e


def delta_d_m2(xy: ArrayLike, formation: Formation) -> FloatArray:
    """Eq. 28: Δd = sum_k (x_k - x_k*)^2 + (y_k - y_k*)^2 (m^2), over the last two axes."""
    d = np.asarray(xy, dtype=float) - formation.all_desired_xy()
    return np.sum(d * d, axis=(-2, -1))


def fitness(delta_d: ArrayLike) -> FloatArray:
    """Eq. 29: f = 1 / Δd^2, with Δd floored at :data:`DELTA_D_FLOOR_M2`."""
    dd = np.maximum(np.asarray(delta_d, dtype=float), DELTA_D_FLOOR_M2)
    return 1.0 / (dd * dd)
