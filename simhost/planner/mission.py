"""Mission simulator: the explore mode's ``simulate_round`` applied round by round to every
receiver (:mod:`companion.explore`; ``explore`` is a registered name or a mode object).

Batched over chromosomes (C) and the receivers of each round with numpy. Emitters stay put during
a round, receivers measure only emitters, so the receivers of one round are independent.

Frames: each vehicle's local origin is its start position; local xy = (east, north) = formation
xy - start. With ``float32_transport`` every local target (and, in probe mode, every candidate) is
rounded per component to float32, as MAVLink carries it, and the vehicle sits exactly there.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.explore import ExploreMode, ReceiverBatch, get_explore_mode
from companion.peje.params import SearchParams
from protocol.geometry import Formation
from simhost.planner.encoding import GeneTable, gene_table

FloatArray = NDArray[np.float64]


def simulate_round_batch(
    local_xy: FloatArray,
    start_xy: FloatArray,
    codes: NDArray[np.int64],
    k_outer: int,
    explore: str | ExploreMode,
    params: SearchParams,
    table: GeneTable,
    float32_transport: bool,
) -> FloatArray:
    """One round for C missions at once. ``local_xy`` (C, N, 2) (not modified), ``codes`` (C,).

    The receivers of every mission form one :class:`companion.explore.ReceiverBatch` that the
    explore mode's ``simulate_round`` moves. Returns the new local xy (C, N, 2).
    """
    mode = get_explore_mode(explore)
    out = local_xy.copy()
    ci, ki = np.nonzero(table.receivers(codes))
    if ci.size == 0:
        return out
    slots = table.slot_emitter[codes[ci]]  # (B, 3)
    pos = start_xy[None] + local_xy  # (C, N, 2) formation frame
    batch = ReceiverBatch(
        local_xy=local_xy[ci, ki],
        origin_xy=start_xy[ki],
        fy00_xy=pos[ci, 0],
        emitters_xy=pos[ci[:, None], slots],
        receivers=ki,
        emitters=slots,
        desired_alpha_rad=table.desired_alpha[ki[:, None], slots],
        weights=table.slot_weight[codes[ci]],
        k_outer=k_outer,
        search=params,
        formation=table.formation,
        float32_transport=float32_transport,
    )
    out[ci, ki] = mode.simulate_round(batch)
    return out


def simulate_codes(
    start_xy: ArrayLike,
    codes: NDArray[np.int64],
    explore: str | ExploreMode,
    params: SearchParams,
    formation: Formation,
    float32_transport: bool = False,
    *,
    keep_rounds: bool = True,
) -> FloatArray:
    """Simulate C missions given gene indices ``codes`` (C, R). Returns formation xy
    (C, R+1, N, 2) (index 0 = start) or, with ``keep_rounds=False``, the final (C, N, 2)."""
    mode = get_explore_mode(explore)
    table = gene_table(formation)
    start = np.asarray(start_xy, dtype=float)
    codes = np.atleast_2d(np.asarray(codes, dtype=np.int64))
    c, r_total = codes.shape
    local = np.zeros((c, formation.n_drones, 2))
    traj = [start[None] + local] if keep_rounds else None
    for r in range(r_total):
        local = simulate_round_batch(
            local, start, codes[:, r], r, mode, params, table, float32_transport
        )
        if traj is not None:
            traj.append(start[None] + local)
    if traj is None:
        return start[None] + local
    return np.stack(traj, axis=1)


def simulate_mission(
    start_xy: ArrayLike,
    schedule: tuple[tuple[int, ...], ...] | list,
    explore: str | ExploreMode,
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
