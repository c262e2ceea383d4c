"""Mission simulator: the companion.peje functions applied round by round to every receiver.

Batched over chromosomes (C) and the receivers of each round with numpy. Emitters stay put during
a round, receivers measure only emitters, so the receivers of one round are independent.

Frames: each vehicle's local origin is its start position; local xy = (east, north) = formation
xy - start. With ``float32_transport`` every local target (and, in probe mode, every candidate) is
rounded per component to float32, as MAVLink carries it, and the vehicle sits exactly there.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.peje.adns import adns_round, float32_quantize
from companion.peje.params import SearchParams
from companion.peje.predict import predict_targets_batch
from companion.round_logic import hold_refused
from protocol.geometry import Formation
from simhost.planner.encoding import GeneTable, gene_table

FloatArray = NDArray[np.float64]
Explore = Literal["probe", "predict"]
EXPLORE_MODES: tuple[str, ...] = ("probe", "predict")


def _check_explore(explore: str) -> None:
    if explore not in EXPLORE_MODES:
        raise ValueError(f"explore must be one of {EXPLORE_MODES}, got {explore!r}")


def simulate_round_batch(
    local_xy: FloatArray,
    start_xy: FloatArray,
    codes: NDArray[np.int64],
    k_outer: int,
    explore: str,
    params: SearchParams,
    table: GeneTable,
    float32_transport: bool,
) -> FloatArray:
    """One round for C missions at once. ``local_xy`` (C, N, 2) (not modified), ``codes`` (C,).

    Returns the new local xy (C, N, 2).
    """
    out = local_xy.copy()
    ci, ki = np.nonzero(table.receivers(codes))
    if ci.size == 0:
        return out
    slots = table.slot_emitter[codes[ci]]  # (B, 3)
    weights = table.slot_weight[codes[ci]]  # (B, 3)
    desired = table.desired_alpha[ki[:, None], slots]  # (B, 3)
    center = local_xy[ci, ki]
    origin = start_xy[ki]
    quantize = float32_quantize if float32_transport else None
    if explore == "probe":
        pos = start_xy[None] + local_xy  # (C, N, 2) formation frame
        f0 = pos[ci, 0]  # (B, 2)
        em = pos[ci[:, None], slots]  # (B, 3, 2)
        f0x = f0[:, 0:1]
        f0y = f0[:, 1:2]
        # (E, B, 1) so that the inner loops run over the M candidates (contiguous).
        emx = np.ascontiguousarray(em[:, :, 0].T)[:, :, None]
        emy = np.ascontiguousarray(em[:, :, 1].T)[:, :, None]
        ox = origin[:, 0:1]
        oy = origin[:, 1:2]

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

        new, _ = adns_round(center, measure, desired, weights, k_outer, params, quantize)
    else:
        pos = start_xy[None] + local_xy
        p = pos[ci, ki]
        f0 = pos[ci, 0]
        em = pos[ci[:, None], slots]
        u = f0 - p
        v = em - p[:, None, :]
        cross = u[:, None, 0] * v[..., 1] - u[:, None, 1] * v[..., 0]
        dot = u[:, None, 0] * v[..., 0] + u[:, None, 1] * v[..., 1]
        measured = np.arctan2(cross, dot)
        measured = np.where(measured < 0, measured + 2 * np.pi, measured)
        des_xy = table.formation.all_desired_xy()
        new, _ = predict_targets_batch(
            center,
            measured,
            desired,
            weights,
            des_xy[0][None],
            des_xy[slots],
            des_xy[ki],
            strict=False,
        )
        # A companion refuses a non-finite target or one beyond --max-offset-m and holds: the
        # plan does the same, so a diverging schedule scores badly instead of breaking the plan.
        new = hold_refused(new, center)
        if quantize is not None:
            new = quantize(new)
    out[ci, ki] = new
    return out


def simulate_codes(
    start_xy: ArrayLike,
    codes: NDArray[np.int64],
    explore: str,
    params: SearchParams,
    formation: Formation,
    float32_transport: bool = False,
    *,
    keep_rounds: bool = True,
) -> FloatArray:
    """Simulate C missions given gene indices ``codes`` (C, R). Returns formation xy
    (C, R+1, N, 2) (index 0 = start) or, with ``keep_rounds=False``, the final (C, N, 2)."""
    _check_explore(explore)
    table = gene_table(formation)
    start = np.asarray(start_xy, dtype=float)
    codes = np.atleast_2d(np.asarray(codes, dtype=np.int64))
    c, r_total = codes.shape
    local = np.zeros((c, formation.n_drones, 2))
    traj = [start[None] + local] if keep_rounds else None
    for r in range(r_total):
        local = simulate_round_batch(
            local, start, codes[:, r], r, explore, params, table, float32_transport
        )
        if traj is not None:
            traj.append(start[None] + local)
    if traj is None:
        return start[None] + local
    return np.stack(traj, axis=1)


def simulate_mission(
    start_xy: ArrayLike,
    schedule: tuple[tuple[int, ...], ...] | list,
    explore: str,
    params: SearchParams,
    formation: Formation,
    float32_transport: bool,
) -> FloatArray:
    """Positions (formation frame) after every round of one mission, shape (R+1, N, 2).

    Index 0 is ``start_xy`` (N, 2); index r+1 the positions after round r (k_outer = r).
    ``schedule`` holds the emitters of every round, each including 0 and 1.
    """
    start = np.asarray(start_xy, dtype=float)
    if start.shape != (formation.n_drones, 2):
        raise ValueError(f"start_xy must have shape {(formation.n_drones, 2)}, got {start.shape}")
    if not np.all(np.isfinite(start)):
        raise ValueError("start_xy must be finite")
    table = gene_table(formation)
    codes = table.codes(schedule)
    if codes.size == 0:
        return start[None].copy()
    return simulate_codes(start, codes[None], explore, params, formation, float32_transport)[0]
