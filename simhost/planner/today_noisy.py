"""Today's predict mode under noisy bearings: one snapshot a round, no fusion (pure).

Every receiver moves by :func:`companion.peje.predict_step` on the round's observation (seq 0 of
:class:`simhost.sensor.SensorModel`, seeded ``(seed, round, receiver, 0)``: the same bearings as
the first snapshot of :func:`simhost.planner.noisy.simulate_noisy_mission`), exactly as the live
companion's predict mode does; a round without a fix or a refused target holds. The baseline the
fused estimator (:mod:`companion.estimation`) is measured against ("today" in docs/noise.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.peje import angle_emitters, predict_step
from companion.round_logic import hold_refused
from protocol.geometry import PAPER_FORMATION, Formation, wrap_2pi
from simhost.sensor import SensorModel

FloatArray = NDArray[np.float64]


def simulate_today_noisy(
    start_xy: ArrayLike,
    schedule: Sequence[Sequence[int]],
    noise_std_rad: float,
    seed: int,
    formation: Formation = PAPER_FORMATION,
) -> FloatArray:
    """Positions (R+1, N, 2) (formation frame, index 0 = start) of today's predict mode flying
    ``schedule`` with ``noise_std_rad`` of bearing noise and sensor seed ``seed``."""
    f = formation
    start = np.asarray(start_xy, dtype=float)
    if start.shape != (f.n_drones, 2) or not np.all(np.isfinite(start)):
        raise ValueError(f"start_xy must be finite with shape {(f.n_drones, 2)}")
    model = SensorModel(noise_std_rad=noise_std_rad, seed=seed)
    local = np.zeros_like(start)
    out = [start.copy()]
    for r, row in enumerate(schedule):
        em = tuple(sorted({int(j) for j in row}))
        pos = start + local
        tracks = model.tracks(r, em)
        new = local.copy()
        for k in f.non_reference_ids:
            if k in em:
                continue
            rd = model.observe(k, pos[k], {j: pos[j] for j in em}, tracks)
            b = {tracks.emitters_by_track[x.track]: x.bearing_rad for x in rd}
            alpha = wrap_2pi(np.array([b[j] - b[0] for j in angle_emitters(em, f)]))
            try:
                step = predict_step(local[k], alpha, em, k, f)
            except ValueError:  # DegenerateGeometry: no fix this round, hold
                continue
            new[k] = hold_refused(step.target_local_xy, local[k])
        local = new
        out.append(start + local)
    return np.stack(out)
