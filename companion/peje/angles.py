"""Which angles a receiver measures in a round, and their desired values (§4.3.1).

In a round with emitters FY00, FY01 and possibly others, a receiver measures, for every emitter j
other than FY00, ``alpha_j = bearing_angle(p, FY00, FY0j)`` (FY00 is always the lower-numbered
line). The angle order used everywhere in this package is FY01 first, then the other emitters in
increasing number: :func:`companion.peje.order.angle_emitters`. Everything here works on any
formation (desired places from :meth:`protocol.geometry.Formation.all_desired_xy`).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.peje.conditioning import check_fix_geometry
from companion.peje.order import angle_emitters
from protocol.geometry import Formation, InvalidDroneId, bearing_angle

FloatArray = NDArray[np.float64]


def measure_alpha(receiver_xy: ArrayLike, fy00_xy: ArrayLike, emitters_xy: ArrayLike) -> FloatArray:
    """Angles ``bearing_angle(p, FY00, E_j)`` in [0, 2π).

    ``receiver_xy`` (..., 2), ``fy00_xy`` broadcastable to it, ``emitters_xy`` (..., E, 2)
    in :func:`angle_emitters` order. Returns (..., E).
    """
    p = np.asarray(receiver_xy, dtype=float)[..., None, :]
    lo = np.asarray(fy00_xy, dtype=float)[..., None, :]
    return bearing_angle(p, lo, np.asarray(emitters_xy, dtype=float))


def desired_alpha(
    receiver_id: int,
    emitter_ids: Iterable[int],
    formation: Formation,
    *,
    check_geometry: bool = True,
) -> FloatArray:
    """The angles the receiver would measure if it and every emitter were at their desired places.

    Shape (E,), in :func:`angle_emitters` order. Any formation. With ``check_geometry`` (the
    default) an emitter set that cannot fix the receiver (see
    :func:`companion.peje.conditioning.check_fix_geometry`) raises
    :class:`companion.peje.DegenerateGeometry`: a probe round judged with these angles would
    drift along the flat valley of Eq. 22; the receiver holds instead, as the planner has it.
    """
    ids = tuple(emitter_ids)
    k = formation.check_id(receiver_id)
    emitters = angle_emitters(ids, formation)
    if k in emitters or k == 0:
        raise InvalidDroneId(receiver_id, formation.n_drones, "it emits in this round")
    if check_geometry:
        check_fix_geometry(formation, k, ids)
    des = formation.all_desired_xy()
    return measure_alpha(des[k], des[0], des[list(emitters)])


def alpha_and_gradient(
    receiver_xy: ArrayLike, fy00_xy: ArrayLike, emitters_xy: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Angles as :func:`measure_alpha` and their gradient d alpha / d p, shape (..., E, 2).

    alpha = dir(hi - p) - dir(lo - p); d dir(a - p)/dp = (d_y, -d_x)/|d|^2 with d = a - p.
    """
    p = np.asarray(receiver_xy, dtype=float)[..., None, :]
    u = np.asarray(fy00_xy, dtype=float)[..., None, :] - p
    v = np.asarray(emitters_xy, dtype=float) - p
    cross = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    dot = u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]
    alpha = np.arctan2(cross, dot)
    alpha = np.where(alpha < 0, alpha + 2 * np.pi, alpha)
    nu = u[..., 0] ** 2 + u[..., 1] ** 2
    nv = v[..., 0] ** 2 + v[..., 1] ** 2
    gx = v[..., 1] / nv - u[..., 1] / nu
    gy = -v[..., 0] / nv + u[..., 0] / nu
    return alpha, np.stack([gx, gy], axis=-1)
