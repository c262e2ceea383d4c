"""Cramer-Rao bound of a whole mission: per-drone RMS position error after every snapshot.

Model (the issue's): iid Gaussian bearing noise ``sigma``, an unknown heading offset per snapshot
(profiled out), emitters exactly at the assumed positions, the receiver's displacement between
rounds known (so every round informs the same unknown, the local origin), Fisher information
summed over every snapshot a drone received. In round r every drone that does not emit receives.

Measured (``benchmarks/noise_accuracy.py --crlb``): Table 9 formation, the golden seed-1 predict
schedule (``/work/golden/plan-predict-1.json``, 30 rounds), emitters and receivers at their
desired places: worst drone 0.098 m at 0.1 degrees (one snapshot a round), 0.031 m with ten,
0.98 m at 1 degree; round-robin (one circle emitter a round): 0.097 m at 0.1 degrees. One
snapshot with three emitters, worst receiver and emitter: 1.464 m at 0.1 degrees. Pooling every
drone's bearings (:func:`network_crlb_rms_m`, a centralised estimator): 0.088 m at 0.1 degrees.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.estimation.information import (
    rms_from_information,
    round_information,
    round_information_full,
)
from protocol.geometry import PAPER_FORMATION, Formation

FloatArray = NDArray[np.float64]


def _positions(formation: Formation, positions_xy: ArrayLike | None, n_rounds: int) -> FloatArray:
    if positions_xy is None:
        return np.broadcast_to(formation.all_desired_xy(), (n_rounds, formation.n_drones, 2))
    p = np.asarray(positions_xy, dtype=float)
    if p.shape == (formation.n_drones, 2):
        return np.broadcast_to(p, (n_rounds, formation.n_drones, 2))
    if p.shape != (n_rounds, formation.n_drones, 2):
        raise ValueError(
            f"positions_xy must be (N, 2) or (R, N, 2) = {(n_rounds, formation.n_drones, 2)}, "
            f"got {p.shape}"
        )
    return p


def _check_schedule(schedule: Sequence[Sequence[int]], formation: Formation) -> list[list[int]]:
    out = []
    for r, em in enumerate(schedule):
        ids = sorted({formation.check_id(int(j)) for j in em})
        if len(ids) != len(em):
            raise ValueError(f"round {r}: emitters {tuple(em)} repeat a drone")
        out.append(ids)
    return out


def crlb_information(
    schedule: Sequence[Sequence[int]],
    noise_std_rad: float,
    snapshots_per_round: int = 1,
    formation: Formation = PAPER_FORMATION,
    positions_xy: ArrayLike | None = None,
) -> FloatArray:
    """Fisher information (N, 2, 2) of every drone's position summed over the mission.

    ``schedule[r]`` the emitters of round r; ``positions_xy`` (N, 2) or (R, N, 2) where every
    drone is during each round (default: desired places).
    """
    if not (math.isfinite(noise_std_rad) and noise_std_rad > 0):
        raise ValueError(f"noise_std_rad must be finite and > 0, got {noise_std_rad!r}")
    if snapshots_per_round < 1:
        raise ValueError(f"snapshots_per_round must be >= 1, got {snapshots_per_round}")
    rounds = _check_schedule(schedule, formation)
    pos = _positions(formation, positions_xy, len(rounds))
    n = formation.n_drones
    info = np.zeros((n, 2, 2))
    for r, em in enumerate(rounds):
        recv = [k for k in range(n) if k not in em]
        if len(em) < 2 or not recv:
            continue
        p = pos[r]
        info[recv] += round_information(
            p[recv],
            np.broadcast_to(p[em], (len(recv), len(em), 2)),
            noise_std_rad,
            snapshots_per_round,
        )
    return info


def crlb_rms_m(
    schedule: Sequence[Sequence[int]],
    noise_std_rad: float,
    snapshots_per_round: int = 1,
    formation: Formation = PAPER_FORMATION,
    positions_xy: ArrayLike | None = None,
) -> FloatArray:
    """Per-drone RMS position bound (N,): ``sqrt(trace(F^-1))`` of :func:`crlb_information`;
    ``inf`` for a drone whose information is singular (FY00 and FY01 never receive)."""
    return rms_from_information(
        crlb_information(schedule, noise_std_rad, snapshots_per_round, formation, positions_xy)
    )


def snapshot_bound_m(receiver_xy: ArrayLike, emitter_xy: ArrayLike, noise_std_rad: float) -> float:
    """RMS bound of one snapshot (receiver (2,), emitters (E, 2)); ``inf`` if singular."""
    info = round_information(
        np.asarray(receiver_xy, dtype=float), np.asarray(emitter_xy, dtype=float), noise_std_rad
    )
    return float(rms_from_information(info))


def network_crlb_rms_m(
    schedule: Sequence[Sequence[int]],
    noise_std_rad: float,
    snapshots_per_round: int = 1,
    formation: Formation = PAPER_FORMATION,
    prior_std_m: float = 10.0,
) -> FloatArray:
    """Per-drone RMS bound (N,) of a *centralised* estimator: every circle drone's origin unknown
    (prior ``N(., prior_std_m^2 I)``), every bearing of the mission pooled, FY00 and FY01 exact,
    the geometry linearised at the desired places. A receiver's bearing to an emitter informs
    both; the decentralised estimator cannot use what others measured of it, so this bound can
    be below :func:`crlb_rms_m` (Table 9, golden schedule, 0.1 degrees: 0.088 m against 0.098 m).
    ``inf`` for FY00 and FY01 (exact, not estimated)."""
    if not (math.isfinite(noise_std_rad) and noise_std_rad > 0):
        raise ValueError(f"noise_std_rad must be finite and > 0, got {noise_std_rad!r}")
    rounds = _check_schedule(schedule, formation)
    des = formation.all_desired_xy()
    n = formation.n_drones
    circle = list(formation.non_reference_ids)
    col = {k: 2 * i for i, k in enumerate(circle)}
    m = 2 * len(circle)
    info = np.eye(m) / prior_std_m**2
    for em in rounds:
        if len(em) < 2:
            continue
        for k in range(n):
            if k in em or k not in col:
                continue
            full = round_information_full(
                des[k], des[em], noise_std_rad, snapshots_per_round
            )  # on [p_k, d_e...]
            sel = np.zeros((2 + 2 * len(em), m))
            sel[0, col[k]] = sel[1, col[k] + 1] = 1.0
            for i, j in enumerate(em):
                if j in col:  # an emitter's offset is its own origin error
                    sel[2 + 2 * i, col[j]] = sel[3 + 2 * i, col[j] + 1] = 1.0
            info += sel.T @ full @ sel
    cov = np.linalg.inv(info)
    out = np.full(n, np.inf)
    for k in circle:
        c = col[k]
        out[k] = math.sqrt(cov[c, c] + cov[c + 1, c + 1])
    return out
