"""Explore/Judge inputs and the predict-mode move (pure).

* :func:`probe_problem`: the desired angles and Eq. 22 weights a receiver judges candidates with
  (probe mode runs :func:`companion.peje.adns_round` with these and a live measure callback).
* :func:`predict_move`: one predict-mode round, the float32 target the companion will send.

Both are what the simhost planner simulates, so a live round can be checked against them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.peje import desired_alpha, eq22_weights, float32_quantize, predict_step
from protocol.geometry import Formation

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Move:
    """Where to go (vehicle-local east, north; float32-exact) and what the round estimated."""

    target_local_xy: tuple[float, float]
    position_estimate_xy: tuple[float, float] | None
    error_estimate_m: float | None


def probe_problem(
    uav: int, emitters: tuple[int, ...], formation: Formation
) -> tuple[FloatArray, FloatArray]:
    """``(desired_alpha_rad (E,), weights (E,))`` for the angle emitters ``emitters``."""
    des = desired_alpha(uav, (0, *emitters), formation)
    return des, eq22_weights(len(emitters) - 1)


def predict_move(
    current_local_xy: ArrayLike,
    alpha_rad: ArrayLike,
    emitters: tuple[int, ...],
    uav: int,
    formation: Formation,
) -> Move:
    """Predict mode: :func:`companion.peje.predict_step`, target rounded through float32."""
    step = predict_step(current_local_xy, alpha_rad, (0, *emitters), uav, formation)
    t = float32_quantize(np.asarray(step.target_local_xy, dtype=float))
    p = step.position_estimate_xy
    return Move(
        target_local_xy=(float(t[0]), float(t[1])),
        position_estimate_xy=(float(p[0]), float(p[1])),
        error_estimate_m=float(step.error_estimate_m),
    )
