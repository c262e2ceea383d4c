"""Predict mode, ours: one observation per round, no probes (docs/peje.md, "Predict mode").

Live, :func:`predict_move` fixes the receiver's position from the round's angles (Gauss-Newton
from the desired place) and moves by the difference to the desired place; the target is rounded
through float32 as MAVLink carries it. Simulated, :func:`companion.peje.predict_targets_batch`
does the same for a whole batch; a target the companion would refuse (non-finite, or beyond
``default_max_offset_m(formation)`` of the start point, the companion's default) holds, as the
companion does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from companion.explore.base import (
    Estimate,
    ExploreMode,
    FloatArray,
    LiveOutcome,
    LiveRound,
    ReceiverBatch,
    RoundIO,
)
from companion.peje import float32_quantize, predict_step, predict_targets_batch
from companion.perceive import locate_self
from companion.round_logic import default_max_offset_m, hold_refused
from protocol.geometry import Formation


@dataclass(frozen=True)
class Move:
    """Where to go (vehicle-local east, north; float32-exact) and what the round estimated."""

    target_local_xy: tuple[float, float]
    position_estimate_xy: tuple[float, float] | None
    error_estimate_m: float | None


def predict_move(
    current_local_xy: ArrayLike,
    alpha_rad: ArrayLike,
    emitters: tuple[int, ...],
    uav: int,
    formation: Formation,
) -> Move:
    """One predict-mode round: :func:`companion.peje.predict_step`, target rounded through
    float32. Raises ``DegenerateGeometry`` (a ValueError) when the angles give no fix."""
    step = predict_step(current_local_xy, alpha_rad, (0, *emitters), uav, formation)
    t = float32_quantize(np.asarray(step.target_local_xy, dtype=float))
    p = step.position_estimate_xy
    return Move(
        target_local_xy=(float(t[0]), float(t[1])),
        position_estimate_xy=(float(p[0]), float(p[1])),
        error_estimate_m=float(step.error_estimate_m),
    )


class PredictMode(ExploreMode):
    """Move straight to the place the round's angles predict (one observation, no probes)."""

    name = "predict"
    default_resend_after_s = 1.0  # a live predict round takes milliseconds
    # slot start to target sent: at most 0.082 s in 381 rounds at load avg 8-13, 0.15 s at 25,
    # 0.45 s (a starved companion) at 20 beside 4 busy loops (docs/simhost.md)
    slot_work_s = 0.4
    # Every predict schedule ends at the float64 floor, so the planner scores the whole
    # trajectory (faster convergence scores higher).
    default_objective = "trajectory"

    def live_round(self, rnd: LiveRound, io: RoundIO) -> LiveOutcome:
        lab = rnd.labelled
        move = predict_move(rnd.start_local_xy, lab.alpha_rad, lab.emitters, rnd.uav, rnd.formation)
        return LiveOutcome(
            move.target_local_xy, 0, Estimate(move.position_estimate_xy, move.error_estimate_m)
        )

    def estimate_after_send(self, rnd: LiveRound, outcome: LiveOutcome) -> Estimate:
        # The fix of all the round's angles (locate_self), after the send so that it does not
        # delay the target; the move's own estimate when there is none.
        pos, err, _ = locate_self(rnd.labelled.bearings_by_emitter, rnd.formation, rnd.uav)
        if pos is None:
            return outcome.estimate
        return Estimate(pos, err)

    def simulate_round(self, batch: ReceiverBatch) -> FloatArray:
        p = batch.position_xy
        f0 = batch.fy00_xy
        em = batch.emitters_xy
        u = f0 - p
        v = em - p[:, None, :]
        cross = u[:, None, 0] * v[..., 1] - u[:, None, 1] * v[..., 0]
        dot = u[:, None, 0] * v[..., 0] + u[:, None, 1] * v[..., 1]
        measured = np.arctan2(cross, dot)
        measured = np.where(measured < 0, measured + 2 * np.pi, measured)
        des_xy = batch.formation.all_desired_xy()
        center = batch.local_xy
        new, _ = predict_targets_batch(
            center,
            measured,
            batch.desired_alpha_rad,
            batch.weights,
            des_xy[0][None],
            des_xy[batch.emitters],
            des_xy[batch.receivers],
            strict=False,
        )
        # A companion refuses a non-finite target or one beyond --max-offset-m and holds: the
        # plan does the same, so a diverging schedule scores badly instead of breaking the plan.
        new = hold_refused(new, center, default_max_offset_m(batch.formation))
        if batch.float32_transport:
            new = float32_quantize(new)
        return new
