"""Predict mode (ours, for real flight): one observation per round, no probing.

The receiver measures its angles once. It fixes its own position by weighted least squares over
all the round's angles with the emitters at their desired places (Gauss-Newton from its desired
position), then judges candidate points with the model anchored at the measurement:

    alpha_model(p) = alpha_measured + alpha_nominal(p) - alpha_nominal(p_hat)

and moves to the point where alpha_model equals the desired angles in the weighted least-squares
sense (a second Gauss-Newton solve; when the fix is exact this is the desired position). The move
is a displacement, so the vehicle-local target is ``current_local + (p_target - p_hat)`` and the
unknown local origin cancels.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.peje.angles import alpha_and_gradient, measure_alpha
from companion.peje.conditioning import check_fix_geometry
from companion.peje.errors import DegenerateGeometry
from companion.peje.evaluation import eq22_weights, wrap_angle_diff
from companion.peje.order import angle_emitters
from protocol.geometry import Formation, InvalidDroneId

FloatArray = NDArray[np.float64]

GN_ITERATIONS = 8
_DAMPING = 1e-12  # relative Levenberg damping of the full-rank normal equations
# Normal equations whose determinant is below this fraction of trace^2 have rank 1 (one angle,
# n = 0, or gradients parallel to rounding): they take the exact min-norm step b / trace. The
# damped solve of a rank-1 system divides rounding noise by a determinant of ~1e-12 trace^2: an
# angle 1e-16 rad off moved the step by 2e-4 of its length (live vs plan 4.6e-4 m, seed 1).
_RANK1_RATIO = 1e-10
_TWO_PI = 2 * np.pi
_INV_TWO_PI = 1.0 / (2.0 * math.pi)


def gauss_newton_fix(
    target_alpha_rad: ArrayLike,
    fy00_xy: ArrayLike,
    emitters_xy: ArrayLike,
    weights: ArrayLike,
    start_xy: ArrayLike,
    iterations: int = GN_ITERATIONS,
) -> FloatArray:
    """Batched weighted least squares: p minimising sum_j w_j wrap(alpha_j(p) - target_j)^2.

    Shapes: target (B, E), fy00 (B, 2) (or broadcastable), emitters (B, E, 2), weights (B, E),
    start (B, 2). Levenberg-damped Gauss-Newton with the normal equations solved in closed form
    (2x2). Computed per angle slot on (B,) arrays with the operations of
    :func:`companion.peje.angles.alpha_and_gradient` and sums over the slots left to right
    (``np.sum`` over a short last axis adds in that order): bit-identical to the (B, E, 2) form
    and to the scalar :func:`_gauss_newton_fix_1`; 2.8 times as fast for B = 4000, E = 3.
    """
    p = np.array(start_xy, dtype=float, copy=True)
    b = p.shape[0]
    tgt = np.asarray(target_alpha_rad, dtype=float)
    em = np.asarray(emitters_xy, dtype=float)
    w = np.broadcast_to(np.asarray(weights, dtype=float), tgt.shape)
    f0 = np.broadcast_to(np.asarray(fy00_xy, dtype=float), (b, 2))
    e = em.shape[-2]
    ex = [np.broadcast_to(em[..., j, 0], (b,)) for j in range(e)]
    ey = [np.broadcast_to(em[..., j, 1], (b,)) for j in range(e)]
    tj = [tgt[..., j] for j in range(e)]
    wj = [w[..., j] for j in range(e)]
    f0x = f0[:, 0]
    f0y = f0[:, 1]
    px = p[:, 0]
    py = p[:, 1]
    for _ in range(iterations):
        ux = f0x - px
        uy = f0y - py
        nu = ux**2 + uy**2
        with np.errstate(divide="ignore", invalid="ignore"):
            gu_x = uy / nu
            gu_y = ux / nu
        a11, a12, a22, b1, b2 = _gn_terms(ux, uy, gu_x, gu_y, ex[0] - px, ey[0] - py, tj[0], wj[0])
        for j in range(1, e):
            t = _gn_terms(ux, uy, gu_x, gu_y, ex[j] - px, ey[j] - py, tj[j], wj[j])
            a11 = a11 + t[0]
            a12 = a12 + t[1]
            a22 = a22 + t[2]
            b1 = b1 + t[3]
            b2 = b2 + t[4]
        tr = a11 + a22
        rank1 = a11 * a22 - a12 * a12 <= _RANK1_RATIO * (tr * tr)
        lam = _DAMPING * tr
        a11 = a11 + lam
        a22 = a22 + lam
        det = a11 * a22 - a12 * a12
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = np.where(rank1, b1 / tr, (a22 * b1 - a12 * b2) / det)
            dy = np.where(rank1, b2 / tr, (a11 * b2 - a12 * b1) / det)
        px = px + np.where(np.isfinite(dx), dx, 0.0)
        py = py + np.where(np.isfinite(dy), dy, 0.0)
    return np.stack([px, py], axis=-1)


def _gn_terms(
    ux: FloatArray,
    uy: FloatArray,
    gu_x: FloatArray,
    gu_y: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    target: FloatArray,
    w: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """One angle's terms of the normal equations (``w gx gx, w gx gy, w gy gy, w gx r, w gy r``)
    with ``u = FY00 - p``, ``v = E_j - p``, ``gu = (uy, ux) / |u|^2``."""
    alpha = np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)
    alpha = np.where(alpha < 0, alpha + _TWO_PI, alpha)
    nv = vx**2 + vy**2
    with np.errstate(divide="ignore", invalid="ignore"):
        gx = vy / nv - gu_x
        gy = -vx / nv + gu_y
    a = target - alpha
    r = a + _TWO_PI * np.floor((math.pi - a) * _INV_TWO_PI)  # wrap_angle_diff
    wgx = w * gx
    wgy = w * gy
    return wgx * gx, wgx * gy, wgy * gy, wgx * r, wgy * r


def predict_targets_batch(
    current_local_xy: ArrayLike,
    measured_alpha_rad: ArrayLike,
    desired_alpha_rad: ArrayLike,
    weights: ArrayLike,
    fy00_desired_xy: ArrayLike,
    emitters_desired_xy: ArrayLike,
    receiver_desired_xy: ArrayLike,
    iterations: int = GN_ITERATIONS,
    *,
    strict: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """Batched predict step. Shapes: current (B, 2), measured/desired/weights (B, E),
    fy00 (B, 2), emitters (B, E, 2), receiver desired (B, 2).

    Returns ``(target_local_xy (B, 2), position_estimate_xy (B, 2))``. A non-finite target raises
    :class:`DegenerateGeometry`; with ``strict=False`` it is returned as is, for a caller that
    gates rows itself (the planner, which holds such a receiver as a companion would).
    """
    des_xy = np.asarray(receiver_desired_xy, dtype=float)
    meas = np.asarray(measured_alpha_rad, dtype=float)
    p_hat = gauss_newton_fix(
        meas, fy00_desired_xy, emitters_desired_xy, weights, des_xy, iterations
    )
    alpha_hat, _ = alpha_and_gradient(p_hat, fy00_desired_xy, emitters_desired_xy)
    resid = wrap_angle_diff(meas - alpha_hat)
    goal = np.asarray(desired_alpha_rad, dtype=float) - resid
    if np.all(np.abs(resid) == 0.0):
        p_tgt = des_xy
    else:
        p_tgt = gauss_newton_fix(
            goal, fy00_desired_xy, emitters_desired_xy, weights, des_xy, iterations
        )
    with np.errstate(invalid="ignore", over="ignore"):
        target = np.asarray(current_local_xy, dtype=float) + (p_tgt - p_hat)
    if strict and not np.all(np.isfinite(target)):
        raise DegenerateGeometry(f"predict step produced non-finite target {target!r}")
    return target, p_hat


class _Degenerate(Exception):
    """The scalar path met a zero distance (receiver on an emitter): use the batched form."""


def _wrap1(a: float) -> float:
    """:func:`wrap_angle_diff` of one float, the same operations in the same order."""
    return a + _TWO_PI * math.floor((math.pi - a) * _INV_TWO_PI)


def _alpha_grad_1(
    px: float, py: float, f0x: float, f0y: float, ex: list[float], ey: list[float]
) -> tuple[list[float], list[float], list[float]]:
    """:func:`alpha_and_gradient` for one receiver, as Python floats: ``(alpha, gx, gy)``.

    Every operation is the one numpy does element-wise, in the same order; the arctangent is
    numpy's own (``np.arctan2``, which may use SIMD code that differs from ``math.atan2`` in the
    last bit), so the results are bit-identical to the batched form.
    """
    ux = f0x - px
    uy = f0y - py
    vx = [x - px for x in ex]
    vy = [y - py for y in ey]
    cross = [ux * b - uy * a for a, b in zip(vx, vy, strict=True)]
    dot = [ux * a + uy * b for a, b in zip(vx, vy, strict=True)]
    alpha = [a + _TWO_PI if a < 0 else a for a in np.arctan2(cross, dot).tolist()]
    nu = ux * ux + uy * uy
    if nu == 0.0:
        raise _Degenerate
    gu_x = uy / nu
    gu_y = ux / nu
    gx: list[float] = []
    gy: list[float] = []
    for a, b in zip(vx, vy, strict=True):
        nv = a * a + b * b
        if nv == 0.0:
            raise _Degenerate
        gx.append(b / nv - gu_x)
        gy.append(-a / nv + gu_y)
    return alpha, gx, gy


def _gauss_newton_fix_1(
    target: list[float],
    f0x: float,
    f0y: float,
    ex: list[float],
    ey: list[float],
    w: list[float],
    px: float,
    py: float,
    iterations: int,
) -> tuple[float, float]:
    """:func:`gauss_newton_fix` for one receiver (B = 1) in Python floats, bit-identical.

    numpy sums a short row left to right starting from its first element; the sums below do the
    same (the first term initialises each sum).
    """
    n = len(target)
    for _ in range(iterations):
        alpha, gx, gy = _alpha_grad_1(px, py, f0x, f0y, ex, ey)
        a11 = a12 = a22 = b1 = b2 = 0.0
        for j in range(n):
            a = target[j] - alpha[j]
            r = a + _TWO_PI * math.floor((math.pi - a) * _INV_TWO_PI)  # wrap_angle_diff
            gxj = gx[j]
            gyj = gy[j]
            wgx = w[j] * gxj
            wgy = w[j] * gyj
            if j == 0:
                a11, a12, a22, b1, b2 = wgx * gxj, wgx * gyj, wgy * gyj, wgx * r, wgy * r
            else:
                a11 += wgx * gxj
                a12 += wgx * gyj
                a22 += wgy * gyj
                b1 += wgx * r
                b2 += wgy * r
        tr = a11 + a22
        rank1 = a11 * a22 - a12 * a12 <= _RANK1_RATIO * (tr * tr)
        lam = _DAMPING * tr
        a11 = a11 + lam
        a22 = a22 + lam
        det = a11 * a22 - a12 * a12
        den = tr if rank1 else det
        if den == 0.0:  # numpy: x / 0 is inf or nan, replaced by 0
            dx = dy = 0.0
        else:
            if rank1:
                dx = b1 / tr
                dy = b2 / tr
            else:
                dx = (a22 * b1 - a12 * b2) / det
                dy = (a11 * b2 - a12 * b1) / det
            if not math.isfinite(dx):
                dx = 0.0
            if not math.isfinite(dy):
                dy = 0.0
        px = px + dx
        py = py + dy
    return px, py


@lru_cache(maxsize=4096)
def _desired_geometry(
    formation: Formation, receiver_id: int, emitters: tuple[int, ...]
) -> tuple[tuple[float, ...], float, float, tuple[float, ...], tuple[float, ...], float, float]:
    """Desired angles, FY00's and the emitters' desired places, the receiver's desired place
    (computed once per receiver and emitter set with the same numpy calls as the batched path)."""
    des = formation.all_desired_xy()
    em = des[list(emitters)]
    des_alpha = measure_alpha(des[receiver_id], des[0], em)
    return (
        tuple(des_alpha.tolist()),
        float(des[0, 0]),
        float(des[0, 1]),
        tuple(em[:, 0].tolist()),
        tuple(em[:, 1].tolist()),
        float(des[receiver_id, 0]),
        float(des[receiver_id, 1]),
    )


def _predict_one(
    current_xy: tuple[float, float],
    meas: list[float],
    w: list[float],
    geometry: tuple[
        tuple[float, ...], float, float, tuple[float, ...], tuple[float, ...], float, float
    ],
    iterations: int,
) -> tuple[tuple[float, float], tuple[float, float]]:
    """:func:`predict_targets_batch` for one receiver in Python floats (bit-identical).

    Returns ``(target_local_xy, position_estimate_xy)``; raises :class:`_Degenerate` when a
    distance is zero (the batched form then decides, with numpy's inf/nan semantics).
    """
    des_alpha, f0x, f0y, ex_t, ey_t, dkx, dky = geometry
    ex, ey = list(ex_t), list(ey_t)
    hx, hy = _gauss_newton_fix_1(meas, f0x, f0y, ex, ey, w, dkx, dky, iterations)
    alpha_hat, _, _ = _alpha_grad_1(hx, hy, f0x, f0y, ex, ey)
    resid = [_wrap1(m - a) for m, a in zip(meas, alpha_hat, strict=True)]
    if all(abs(r) == 0.0 for r in resid):
        tx, ty = dkx, dky
    else:
        goal = [d - r for d, r in zip(des_alpha, resid, strict=True)]
        tx, ty = _gauss_newton_fix_1(goal, f0x, f0y, ex, ey, w, dkx, dky, iterations)
    target = (current_xy[0] + (tx - hx), current_xy[1] + (ty - hy))
    if not (math.isfinite(target[0]) and math.isfinite(target[1])):
        raise DegenerateGeometry(f"predict step produced non-finite target {target!r}")
    return target, (hx, hy)


@dataclass(frozen=True)
class PredictStep:
    """Result of one predict-mode round for one receiver."""

    target_local_xy: FloatArray  # (2,) where to fly, vehicle-local (east, north)
    position_estimate_xy: FloatArray  # (2,) least-squares fix of where it is now, formation frame
    error_estimate_m: float  # |position estimate - desired position|


def predict_step(
    current_local_xy: ArrayLike,
    measured_alpha_rad: ArrayLike,
    emitter_ids: Iterable[int],
    receiver_id: int,
    formation: Formation,
    *,
    weights: ArrayLike | None = None,
    iterations: int = GN_ITERATIONS,
) -> PredictStep:
    """One predict-mode round for a single receiver.

    ``measured_alpha_rad`` (E,) in :func:`angle_emitters` order of ``emitter_ids`` (which include
    0 and 1); ``weights`` default to :func:`eq22_weights`. Any formation. Raises
    :class:`DegenerateGeometry` when the emitters cannot fix the receiver at the desired places
    (:func:`companion.peje.conditioning.check_fix_geometry`: the planner holds such a receiver
    too) or the target comes out non-finite.
    """
    emitters = angle_emitters(emitter_ids, formation)
    k = formation.check_id(receiver_id)
    if k == 0 or k in emitters:
        raise InvalidDroneId(receiver_id, formation.n_drones, "it emits in this round")
    meas = np.asarray(measured_alpha_rad, dtype=float).reshape(-1)
    if meas.shape[0] != len(emitters):
        raise ValueError(
            f"measured_alpha_rad has {meas.shape[0]} angles; emitters {emitters} "
            f"need {len(emitters)}"
            " (FY01 first, then ascending)"
        )
    if not np.all(np.isfinite(meas)):
        raise ValueError(f"measured_alpha_rad must be finite, got {meas!r}")
    w = eq22_weights(len(emitters) - 1) if weights is None else np.asarray(weights, dtype=float)
    if w.shape == meas.shape:
        check_fix_geometry(formation, k, (0, *emitters), w)
    cur = np.asarray(current_local_xy, dtype=float).reshape(-1)
    if w.shape == meas.shape and cur.shape == (2,) and np.all(np.isfinite(w)):
        # Fast path: one receiver in Python floats, bit-identical to the batched form below.
        geometry = _desired_geometry(formation, k, emitters)
        try:
            target_xy, hat_xy = _predict_one(
                (float(cur[0]), float(cur[1])), meas.tolist(), w.tolist(), geometry, iterations
            )
        except _Degenerate:
            pass
        else:
            return PredictStep(
                target_local_xy=np.array(target_xy),
                position_estimate_xy=np.array(hat_xy),
                error_estimate_m=float(np.hypot(hat_xy[0] - geometry[5], hat_xy[1] - geometry[6])),
            )
    des = formation.all_desired_xy()
    em_xy = des[list(emitters)][None]
    des_alpha = measure_alpha(des[k], des[0], des[list(emitters)])
    target, p_hat = predict_targets_batch(
        np.asarray(current_local_xy, dtype=float).reshape(1, 2),
        meas[None],
        des_alpha[None],
        w[None],
        des[0][None],
        em_xy,
        des[k][None],
        iterations,
    )
    return PredictStep(
        target_local_xy=target[0],
        position_estimate_xy=p_hat[0],
        error_estimate_m=float(np.hypot(*(p_hat[0] - des[k]))),
    )


def predict_target(
    current_local_xy: ArrayLike,
    measured_alpha_rad: ArrayLike,
    emitter_ids: Iterable[int],
    receiver_id: int,
    formation: Formation,
    *,
    weights: ArrayLike | None = None,
    iterations: int = GN_ITERATIONS,
) -> FloatArray:
    """Target vehicle-local xy (2,) of :func:`predict_step`."""
    return predict_step(
        current_local_xy,
        measured_alpha_rad,
        emitter_ids,
        receiver_id,
        formation,
        weights=weights,
        iterations=iterations,
    ).target_local_xy
