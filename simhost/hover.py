"""Vehicle realism, pure and seeded: how far each vehicle sits from its target in a round
(hover) and how far its own local position has drifted (odometry).

Both the live mission (:mod:`simhost.mission`, through
:meth:`simhost.vehicle.kinematics.SimVehicle.set_hold_error`) and the planner's closed-loop
simulation (:mod:`simhost.planner.noisy`) take these very draws, so a live mission with the
same seed flies the same errors as its prediction:

* hover in round r: ``N(0, hover_std_m^2)`` per axis and vehicle, from the generator
  ``(seed, 0x484F, r)`` (all vehicles at once, shape (N, 2)); round R (after the last) is the
  final hold;
* odometry drift by round r: a random walk ``sum_{i <= r} N(0, drift^2)`` per axis and vehicle
  (generator ``(seed, 0x0D0, i)``), zero in round 0. The vehicle's reported local position
  (LOCAL_POSITION_NED) is its true local position plus the drift, and it holds its target in
  that drifting frame.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
HOVER_STREAM = 0x484F
ODOMETRY_STREAM = 0x0D0


def _check(name: str, v: float) -> None:
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be finite and >= 0, got {v!r}")


def hover_offsets(seed: int, round_index: int, n_drones: int, hover_std_m: float) -> FloatArray:
    """(N, 2) east/north offsets of every vehicle from its target during round ``round_index``."""
    _check("hover_std_m", hover_std_m)
    if hover_std_m <= 0:
        return np.zeros((n_drones, 2))
    rng = np.random.default_rng([seed, HOVER_STREAM, round_index])
    return rng.normal(0.0, hover_std_m, (n_drones, 2))


def odometry_offsets(
    seed: int, round_index: int, n_drones: int, drift_m_per_round: float
) -> FloatArray:
    """(N, 2) drift of every vehicle's reported local position by round ``round_index``."""
    _check("drift_m_per_round", drift_m_per_round)
    out = np.zeros((n_drones, 2))
    if drift_m_per_round <= 0:
        return out
    for i in range(1, round_index + 1):
        out += np.random.default_rng([seed, ODOMETRY_STREAM, i]).normal(
            0.0, drift_m_per_round, (n_drones, 2)
        )
    return out
