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

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.peje.angles import alpha_and_gradient, angle_emitters, measure_alpha
from companion.peje.evaluation import eq22_weights, wrap_angle_diff
from protocol.geometry import Formation, InvalidDroneId

FloatArray = NDArray[np.float64]

GN_ITERATIONS = 8
_DAMPING = 1e-12  # relative Levenberg damping: makes the one-angle case (n = 0) a min-norm step


class DegenerateGeometry(ValueError):
    """The least-squares fix failed (non-finite result), e.g. a receiver on an emitter."""


def gauss_newton_fix(
    target_alpha_rad: ArrayLike,
    fy00_xy: ArrayLike,
    emitters_xy: ArrayLike,
    weights: ArrayLike,
    start_xy: ArrayLike,
    iterations: int = GN_ITERATIONS,
) -> FloatArray:
    """Batched weighted least squares: p minimising sum_j w_j wrap(alpha_j(p) - target_j)^2.

    Shapes: target (B, E), fy00 (B, 2), emitters (B, E, 2), weights (B, E), start (B, 2).
    Levenberg-damped Gauss-Newton with the normal equations solved in closed form (2x2).
    """
    p = np.array(start_xy, dtype=float, copy=True)
    tgt = np.asarray(target_alpha_rad, dtype=float)
    w = np.asarray(weights, dtype=float)
    for _ in range(iterations):
        alpha, g = alpha_and_gradient(p, fy00_xy, emitters_xy)
        r = wrap_angle_diff(tgt - alpha)  # (B, E)
        wg = w[..., None] * g  # (B, E, 2)
        a11 = np.sum(wg[..., 0] * g[..., 0], axis=-1)
        a12 = np.sum(wg[..., 0] * g[..., 1], axis=-1)
        a22 = np.sum(wg[..., 1] * g[..., 1], axis=-1)
        b1 = np.sum(wg[..., 0] * r, axis=-1)
        b2 = np.sum(wg[..., 1] * r, axis=-1)
        lam = _DAMPING * (a11 + a22)
        a11 = a11 + lam
        a22 = a22 + lam
        det = a11 * a22 - a12 * a12
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = (a22 * b1 - a12 * b2) / det
            dy = (a11 * b2 - a12 * b1) / det
        step = np.stack([dx, dy], axis=-1)
        step = np.where(np.isfinite(step), step, 0.0)
        p = p + step
    return p


def predict_targets_batch(
    current_local_xy: ArrayLike,
    measured_alpha_rad: ArrayLike,
    desired_alpha_rad: ArrayLike,
    weights: ArrayLike,
    fy00_desired_xy: ArrayLike,
    emitters_desired_xy: ArrayLike,
    receiver_desired_xy: ArrayLike,
    iterations: int = GN_ITERATIONS,
) -> tuple[FloatArray, FloatArray]:
    """Batched predict step. Shapes: current (B, 2), measured/desired/weights (B, E),
    fy00 (B, 2), emitters (B, E, 2), receiver desired (B, 2).

    Returns ``(target_local_xy (B, 2), position_estimate_xy (B, 2))``.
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
    target = np.asarray(current_local_xy, dtype=float) + (p_tgt - p_hat)
    if not np.all(np.isfinite(target)):
        raise DegenerateGeometry(f"predict step produced non-finite target {target!r}")
    return target, p_hat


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
    0 and 1); ``weights`` default to :func:`eq22_weights`.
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
