"""Synthesise body-frame bearings from known positions, with seeded noise (for estimation tests)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from companion.estimation import Snapshot


def snapshots(
    rng: np.random.Generator,
    origin_xy: ArrayLike,
    locals_xy: Sequence[ArrayLike],
    emitters_xy: Mapping[int, ArrayLike],
    noise_std_rad: float,
    *,
    heading_rad: Sequence[float] | None = None,
) -> list[Snapshot]:
    """One snapshot per local position: ``b_j = atan2(e_j - p) - psi + n``, ``p = o + l``,
    ``psi`` uniform per snapshot unless given, ``n ~ N(0, sigma^2)``."""
    o = np.asarray(origin_xy, dtype=float)
    out = []
    for s, loc in enumerate(locals_xy):
        p = o + np.asarray(loc, dtype=float)
        psi = float(rng.uniform(0.0, 2 * math.pi)) if heading_rad is None else heading_rad[s]
        b = {}
        for j, e in emitters_xy.items():
            d = np.asarray(e, dtype=float) - p
            b[j] = math.atan2(d[1], d[0]) - psi + float(rng.normal(0.0, noise_std_rad))
        out.append(Snapshot.of(loc, b))
    return out
