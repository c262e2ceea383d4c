"""The control law on a fused estimate: where to fly, and when not to.

The desired place in vehicle-local coordinates is ``desired_xy - o_hat`` (``o_hat`` the estimated
formation-frame position of the local origin). The drone flies there unless the step from its
current target is inside the estimate's own uncertainty: a step ``s`` with
``s^T cov^-1 s < deadband_sigma^2`` says nothing the noise could not, so the drone holds
("do not chase noise"). With a fused estimate whose covariance shrinks round by round, the cost
of holding is small (the held target was itself a good estimate), and the vehicle no longer
jitters by the noise of every round. Steps longer than ``max_step_m`` are shortened to it (a
guard against a wild estimate; the companion's ``--max-offset-m`` gate still applies after this).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.estimation.fusion import OriginEstimate

FloatArray = NDArray[np.float64]


class NonFiniteTarget(ValueError):
    """The control law met a non-finite estimate or target (never sent to a vehicle)."""


@dataclass(frozen=True)
class ControlConfig:
    """``deadband_sigma``: hold when the step is within this many standard deviations of the
    estimate (Mahalanobis radius; 0 disables); ``max_step_m``: longest step per round."""

    deadband_sigma: float = 0.5
    max_step_m: float = 30.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.deadband_sigma) and self.deadband_sigma >= 0):
            raise ValueError(f"deadband_sigma must be finite and >= 0, got {self.deadband_sigma}")
        if not (math.isfinite(self.max_step_m) and self.max_step_m > 0):
            raise ValueError(f"max_step_m must be finite and > 0, got {self.max_step_m}")


@dataclass(frozen=True, eq=False)
class ControlDecision:
    """``target_local_xy`` (vehicle-local east, north) to command; ``moved`` False when the
    drone holds its previous target; ``step_m`` the length of the step the estimate asked for;
    ``mahalanobis`` that step in standard deviations of the estimate; ``clipped`` when
    ``max_step_m`` shortened it."""

    target_local_xy: FloatArray
    moved: bool
    step_m: float
    mahalanobis: float
    clipped: bool = False


def desired_local_xy(estimate: OriginEstimate, desired_xy: ArrayLike) -> FloatArray:
    """The desired place in vehicle-local coordinates: ``desired_xy - o_hat``."""
    return np.asarray(desired_xy, dtype=float).reshape(2) - estimate.origin_xy


def control_step(
    estimate: OriginEstimate,
    desired_xy: ArrayLike,
    held_target_local_xy: ArrayLike,
    config: ControlConfig = ControlConfig(),
) -> ControlDecision:
    """The next target (module docstring).

    ``held_target_local_xy`` is the target the vehicle holds now (its last commanded target, or
    its local position before the first command). Raises :class:`NonFiniteTarget` rather than
    returning a non-finite target.
    """
    held = np.asarray(held_target_local_xy, dtype=float).reshape(2)
    goal = desired_local_xy(estimate, desired_xy)
    if not (np.all(np.isfinite(goal)) and np.all(np.isfinite(held))):
        raise NonFiniteTarget(f"target {goal.tolist()} from held {held.tolist()} is not finite")
    step = goal - held
    length = float(math.hypot(step[0], step[1]))
    cov = estimate.cov_m2
    try:
        maha = float(math.sqrt(max(float(step @ np.linalg.solve(cov, step)), 0.0)))
    except np.linalg.LinAlgError:
        maha = math.inf
    if not math.isfinite(maha):
        maha = math.inf if length > 0 else 0.0
    if maha < config.deadband_sigma:
        return ControlDecision(held.copy(), False, length, maha)
    clipped = length > config.max_step_m
    if clipped:
        step = step * (config.max_step_m / length)
    return ControlDecision(held + step, True, length, maha, clipped)
