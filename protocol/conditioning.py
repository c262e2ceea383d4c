"""How well a round's bearing angles fix a receiver: the error amplification of its fix.

A receiver p measures ``alpha_j = bearing_angle(p, FY00, E_j)`` for every emitter ``E_j`` other
than FY00 (FY01 first, then ascending: ``companion.peje.angle_emitters``) and fixes itself by
weighted least squares (the Eq. 22 weights ``w_j``) with every emitter at its desired place. An
emitter ``E_j`` off its place by ``e_j`` (across the line of sight) turns ``alpha_j`` by
``e_j / |E_j - p|``, and the fix moves by

    dp = K D e,    K = (J^T W J)^-1 J^T W,    D = diag(1 / |E_j - p|),

with ``J`` (E x 2) the gradient of the angles at p (``d alpha_j / dp``). The **amplification**
``A = ||K D||_2`` (largest singular value) is the metres the fix moves per metre of emitter error,
in the worst direction: scale-free, of order 1 for a well-spread set, infinite when the angles
cannot fix p (the receiver on a circle through FY00 and every emitter, or on a line through
them: the circles of Fig. 2 coincide). Evaluated at the **desired places** it is a property of
``(formation, receiver, emitters)`` alone, which the planner and the companion both compute.

One angle (only FY00 and FY01 emit, the paper's "nobody else" gene): the fix is rank 1 by design:
the receiver moves along the angle's gradient onto its arc (minimum-norm step) and
``A = ||J^+ D|| = |p - FY00| / |FY01 - FY00|``, finite for every formation.

Measured (every receiver and every gene of at most two emitters besides FY01, desired places;
``tests/unit/test_conditioning.py``): the paper's circle at most 4.07; ``circle:25:150`` 10.8;
``circle:61:400`` 27.0 and ``circle:200:400`` 89.6, both for the genes whose only emitter besides
the references is a neighbour of FY01 (two emitters 1/60 or 1/199 of a turn apart: every receiver
sees them nearly in line); the shipped grid, lattice and V at most 25.7 except their exactly
degenerate pairs (A = inf: on the grid FY02 with FY03, all on the line FY00-FY01; FY05 with FY04,
FY00, FY01, FY05, FY04 being a rectangle's corners, hence concyclic). Above
:data:`MAX_FIX_AMPLIFICATION` a receiver holds (the planner leaves it out of the round, the
companion raises ``DegenerateGeometry``): on ``circle:200:400`` 400 (receiver, gene) pairs, all
197 receivers of the genes {FY02} and {FY199} and 1-4 receivers of three pair genes (A 51-57).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: A receiver whose fix amplifies emitter errors more than this (m per m) holds in that round.
#: Above every gene of the paper's formation (4.07, so its plans are unchanged) and of the shipped
#: grid, lattice and V (25.7) but for their exactly degenerate (infinite) pairs.
MAX_FIX_AMPLIFICATION = 50.0

#: ``det(J^T W J)`` below this fraction of its trace squared counts as singular (A = inf).
_SINGULAR_DET = 1e-14


def angle_gradients(
    receiver_xy: ArrayLike, fy00_xy: ArrayLike, emitters_xy: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Gradient ``d alpha_j / dp`` (..., E, 2) of ``bearing_angle(p, FY00, E_j)`` and the squared
    distances ``|E_j - p|^2`` (..., E). ``receiver_xy`` (..., 2), ``fy00_xy`` broadcastable to it,
    ``emitters_xy`` (..., E, 2). Element-wise operations only, so any batch gives the same bits.
    """
    p = np.asarray(receiver_xy, dtype=float)[..., None, :]
    u = np.asarray(fy00_xy, dtype=float)[..., None, :] - p
    v = np.asarray(emitters_xy, dtype=float) - p
    nu = u[..., 0] * u[..., 0] + u[..., 1] * u[..., 1]
    nv = v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        gx = v[..., 1] / nv - u[..., 1] / nu
        gy = u[..., 0] / nu - v[..., 0] / nv
    return np.stack([gx, gy], axis=-1), nv


def fix_terms(grad: ArrayLike, dist2: ArrayLike) -> FloatArray:
    """Per-angle terms (..., 7) of the amplification, from :func:`angle_gradients`:
    ``gx², gx gy, gy²`` (for ``J^T W J``), the same over ``|E - p|²`` (for ``J^T W D² W J``), and
    ``1 / (|grad| |E - p|)`` (the one-angle amplification). Element-wise."""
    g = np.asarray(grad, dtype=float)
    d2 = np.asarray(dist2, dtype=float)
    gx = g[..., 0]
    gy = g[..., 1]
    xx = gx * gx
    xy = gx * gy
    yy = gy * gy
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack(
            [xx, xy, yy, xx / d2, xy / d2, yy / d2, 1.0 / np.sqrt((xx + yy) * d2)], axis=-1
        )


def amplification_from_terms(terms: ArrayLike, weights: ArrayLike) -> FloatArray:
    """``A = ||K D||_2`` (module docstring) from :func:`fix_terms` (..., E, 7) and the Eq. 22
    ``weights`` (..., E) (0 = slot unused; an unused slot's terms must be finite). One used angle:
    its minimum-norm amplification; none, or a singular system: inf. See :func:`amplify`."""
    t = np.asarray(terms, dtype=float)
    w = np.broadcast_to(np.asarray(weights, dtype=float), t.shape[:-1])
    return amplify(
        [t[..., j, :].T for j in range(t.shape[-2])], [w[..., j].T for j in range(t.shape[-2])]
    ).T


def amplify(slot_terms: Sequence[ArrayLike], slot_weights: Sequence[ArrayLike]) -> FloatArray:
    """The amplification from per-slot terms: ``slot_terms[j]`` (7, ...) are :func:`fix_terms`
    of angle j moved to the front axis, ``slot_weights[j]`` (...) its weight. The sums run over
    the slots in order and zero-weight slots add exact zeros, so any batch or padding gives the
    same bits (the planner's gene table and the companion's single receiver agree exactly)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        m11: FloatArray | float = 0.0
        m12: FloatArray | float = 0.0
        m22: FloatArray | float = 0.0
        p11: FloatArray | float = 0.0
        p12: FloatArray | float = 0.0
        p22: FloatArray | float = 0.0
        used: FloatArray | int = 0
        single: FloatArray | float = np.inf
        for tj, wj_in in zip(slot_terms, slot_weights, strict=True):
            t = np.asarray(tj, dtype=float)
            wj = np.asarray(wj_in, dtype=float)
            ww = wj * wj
            m11 = m11 + wj * t[0]
            m12 = m12 + wj * t[1]
            m22 = m22 + wj * t[2]
            p11 = p11 + ww * t[3]
            p12 = p12 + ww * t[4]
            p22 = p22 + ww * t[5]
            on = wj > 0
            used = used + on
            single = np.where(on, t[6], single)
        det = m11 * m22 - m12 * m12
        tr = m11 + m22
        # M^-1 P M^-1 = adj(M) P adj(M) / det^2 with adj(M) = [[m22, -m12], [-m12, m11]]
        a11 = m22 * p11 - m12 * p12
        a12 = m22 * p12 - m12 * p22
        a21 = m11 * p12 - m12 * p11
        a22 = m11 * p22 - m12 * p12
        det2 = det * det
        q11 = (a11 * m22 - a12 * m12) / det2
        q12 = (a12 * m11 - a11 * m12) / det2
        q22 = (a22 * m11 - a21 * m12) / det2
        half = 0.5 * (q11 + q22)
        full = np.sqrt(half + np.sqrt(np.maximum(half * half - (q11 * q22 - q12 * q12), 0.0)))
        singular = ~(det > _SINGULAR_DET * tr * tr) | ~np.isfinite(full)
    out = np.where(singular, np.inf, full)
    out = np.where(np.equal(used, 1), single, out)
    return np.asarray(np.where(np.equal(used, 0), np.inf, out), dtype=float)


def fix_amplification_at(
    receiver_xy: ArrayLike, fy00_xy: ArrayLike, emitters_xy: ArrayLike, weights: ArrayLike
) -> FloatArray:
    """:func:`amplification` of a receiver at ``receiver_xy`` (..., 2) from emitters
    ``emitters_xy`` (..., E, 2) in angle order with Eq. 22 ``weights`` (..., E)."""
    grad, dist2 = angle_gradients(receiver_xy, fy00_xy, emitters_xy)
    return amplification_from_terms(fix_terms(grad, dist2), weights)
