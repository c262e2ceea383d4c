"""Whether a round's emitters can fix a receiver: :mod:`protocol.conditioning` for one receiver
of a formation, with the Eq. 22 weights the predict and probe modes use.

The planner (``simhost.planner.encoding``) holds exactly the receivers this refuses: both compute
the amplification with :func:`protocol.conditioning.amplify` on the same desired places, to the
bit.
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from companion.peje.errors import DegenerateGeometry
from companion.peje.evaluation import eq22_weights
from companion.peje.order import angle_emitters
from protocol.conditioning import MAX_FIX_AMPLIFICATION, fix_amplification_at
from protocol.geometry import Formation


@lru_cache(maxsize=8192)
def _amplification(
    formation: Formation, receiver: int, emitters: tuple[int, ...], weights: tuple[float, ...]
) -> float:
    des = formation.all_desired_xy()
    return float(fix_amplification_at(des[receiver], des[0], des[list(emitters)], weights))


def fix_amplification(
    formation: Formation,
    receiver_id: int,
    emitter_ids: Iterable[int],
    weights: ArrayLike | None = None,
) -> float:
    """Amplification (m of fix error per m of emitter error) of ``receiver_id``'s fix from the
    round's emitters ``emitter_ids`` (including FY00 and FY01), all at their desired places, with
    ``weights`` in :func:`angle_emitters` order (default Eq. 22's)."""
    emitters = angle_emitters(emitter_ids, formation)
    k = formation.check_id(receiver_id)
    w = eq22_weights(len(emitters) - 1) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(emitters),):
        raise ValueError(f"weights must have shape ({len(emitters)},), got {w.shape}")
    return _amplification(formation, k, emitters, tuple(float(x) for x in w))


def check_fix_geometry(
    formation: Formation,
    receiver_id: int,
    emitter_ids: Iterable[int],
    weights: ArrayLike | None = None,
) -> float:
    """:func:`fix_amplification`, or :class:`DegenerateGeometry` when it exceeds
    :data:`~protocol.conditioning.MAX_FIX_AMPLIFICATION` (the receiver must hold)."""
    ids = tuple(emitter_ids)
    a = fix_amplification(formation, receiver_id, ids, weights)
    if not a <= MAX_FIX_AMPLIFICATION:
        emitters = angle_emitters(ids, formation)
        raise DegenerateGeometry(
            f"FY{int(receiver_id):02d} is (nearly) collinear or concyclic with FY00 and its "
            f"emitters: its fix amplifies emitter errors {a:.3g}-fold (limit "
            f"{MAX_FIX_AMPLIFICATION:g}); it holds this round",
            receiver=int(receiver_id),
            emitters=(0, *emitters),
            amplification=a,
        )
    return a
