"""Probe mode, the paper's (§4.3.2): ADNS visits every candidate point and measures there.

Live, :func:`companion.peje.adns_round` runs with a measure callback that sends each float32
candidate to the vehicle and asks the sensor for a probe there (:meth:`RoundIO.measure_at`);
N_inter · (w+1)(h+1) probes a round (5 · 121 = 605 with the paper's parameters). Simulated, the
same search runs with exact geometry as the measurement.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from companion.explore.base import (
    Estimate,
    ExploreMode,
    FloatArray,
    LiveOutcome,
    LiveRound,
    ReceiverBatch,
    RoundIO,
)
from companion.peje import adns_round, desired_alpha, eq22_weights, float32_quantize
from companion.perceive import locate_self
from protocol.geometry import Formation


def probe_problem(
    uav: int, emitters: tuple[int, ...], formation: Formation
) -> tuple[FloatArray, FloatArray]:
    """``(desired_alpha_rad (E,), weights (E,))`` a receiver judges candidates with, for the
    angle emitters ``emitters`` (FY01 first)."""
    des = desired_alpha(uav, (0, *emitters), formation)
    return des, eq22_weights(len(emitters) - 1)


class ProbeMode(ExploreMode):
    """Visit and measure every ADNS candidate (paper §4.3.2)."""

    name = "probe"
    default_resend_after_s = 5.0  # a live probe round takes seconds (605 probes)
    # slot start to target sent: at most 1.89 s in 127 rounds at load avg 10-13, 2.41 s at 19
    # beside 4 busy loops, 2.55 s (with the +0.2 s clocks) at 25 (docs/simhost.md)
    slot_work_s = 3.4
    default_objective = "final"  # the paper's Eq. 29 on the final positions
    uses_search_step = True

    def live_round(self, rnd: LiveRound, io: RoundIO) -> LiveOutcome:
        lab = rnd.labelled
        pos, err, _ = locate_self(lab.bearings_by_emitter, rnd.formation, rnd.uav)
        estimate = Estimate(pos, err)
        io.progress("probing", estimate)
        des, w = probe_problem(rnd.uav, lab.emitters, rnd.formation)

        def measure(cand: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.asarray(io.measure_at(cand[0]), dtype=float)[None]

        center, probes = adns_round(
            np.asarray([rnd.start_local_xy], dtype=float),
            measure,
            des,
            w,
            rnd.k_outer,
            rnd.search,
            quantize=float32_quantize,
        )
        return LiveOutcome((float(center[0, 0]), float(center[0, 1])), probes, estimate)

    def simulate_round(self, batch: ReceiverBatch) -> FloatArray:
        f0x = batch.fy00_xy[:, 0:1]
        f0y = batch.fy00_xy[:, 1:2]
        em = batch.emitters_xy
        # (E, B, 1) so that the inner loops run over the M candidates (contiguous).
        emx = np.ascontiguousarray(em[:, :, 0].T)[:, :, None]
        emy = np.ascontiguousarray(em[:, :, 1].T)[:, :, None]
        ox = batch.origin_xy[:, 0:1]
        oy = batch.origin_xy[:, 1:2]

        def measure(cand: FloatArray) -> FloatArray:
            # bearing_angle(p, FY00, E_j) up to a multiple of 2π (one atan2 of cross and dot);
            # Eq. 22 wraps differences, so the multiple does not matter. Computed in (E, B, M)
            # layout and returned as a (B, M, E) view.
            px = ox + cand[..., 0]
            py = oy + cand[..., 1]
            ux = f0x - px
            uy = f0y - py
            vx = emx - px
            vy = emy - py
            alpha = np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)
            return np.moveaxis(alpha, 0, -1)

        quantize = float32_quantize if batch.float32_transport else None
        new, _ = adns_round(
            batch.local_xy,
            measure,
            batch.desired_alpha_rad,
            batch.weights,
            batch.k_outer,
            batch.search,
            quantize,
        )
        return new
