"""Input checks shared by the localization functions (each error names the bad value)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.localization.errors import DuplicateEmitter, InvalidAngle, InvalidEmitter
from protocol.geometry import Formation


def check_angle(name: str, value: object) -> float:
    """Return ``value`` as a float, or raise :class:`InvalidAngle` if it is not a finite number."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InvalidAngle(name, value)
    x = float(value)
    if not math.isfinite(x):
        raise InvalidAngle(name, value)
    return x


def check_angles(name: str, values: ArrayLike) -> NDArray[np.float64]:
    """Array version of :func:`check_angle`; the error names the first bad element."""
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidAngle(name, values) from exc
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidAngle(f"{name}[{', '.join(map(str, idx))}]" if idx else name, a[idx])
    return a


def check_unknown_emitter(formation: Formation, emitter: object, receiver: int | None) -> int:
    """An emitter other than FY00, FY01 (the paper's FY0X, 2 <= X <= n) and the receiver."""
    k = formation.check_id(emitter)
    if formation.is_reference(k):
        raise InvalidEmitter(emitter, formation.n_drones, "FY00 and FY01 are the known emitters")
    if receiver is not None and k == receiver:
        raise InvalidEmitter(emitter, formation.n_drones, "it is the receiver itself")
    return k


def check_receiver(formation: Formation, receiver: object) -> int:
    """A receiver that is not FY00 or FY01 (the paper's FY0Y, 2 <= Y <= n)."""
    k = formation.check_id(receiver)
    if formation.is_reference(k):
        raise InvalidEmitter(
            receiver, formation.n_drones, "receiver must be a drone other than FY00 and FY01"
        )
    return k


def check_distinct(ids: Iterable[int]) -> None:
    seen: set[int] = set()
    for k in ids:
        if k in seen:
            raise DuplicateEmitter(k)
        seen.add(k)
