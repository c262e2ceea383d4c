"""The order of a round's angles (§4.3.1): which emitters a receiver measures against FY00, FY01
first, then ascending. Everything in :mod:`companion.peje` that indexes angles (the desired
angles, Eq. 22's weights, the fix conditioning) uses this one order.
"""

from __future__ import annotations

from collections.abc import Iterable

from protocol.geometry import Formation


def angle_emitters(emitter_ids: Iterable[int], formation: Formation) -> tuple[int, ...]:
    """The emitters whose angle (with FY00) a receiver measures, FY01 first, then ascending.

    ``emitter_ids`` must contain 0 and 1 (the paper's fixed emitters); raises ValueError
    otherwise, and :class:`InvalidDroneId` for numbers outside the formation.
    """
    ids = sorted({formation.check_id(k) for k in emitter_ids})
    if 0 not in ids or 1 not in ids:
        raise ValueError(f"emitters {tuple(emitter_ids)!r} must include FY00 and FY01")
    return tuple(k for k in ids if k != 0)
