"""Bearing-only localization and emitter identification (paper §4.1-4.2). Pure functions.

Frames: formation frame (origin FY00's desired place, x east, y north), radians; see docs/frames.md.

Import cost: the identification modules (``angle_table``, ``consistency``, ``hierarchical``) need
``scipy.stats`` / ``scipy.optimize`` (0.4 s to import). They are loaded on first use of one of their
names (PEP 562 module ``__getattr__``), so a companion that is given every emitter's number
starts without them. Localization (``locate``, ``trilateration``) loads eagerly.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

from companion.localization.errors import (
    DegenerateGeometry,
    DuplicateEmitter,
    InvalidAngle,
    InvalidEmitter,
)
from companion.localization.identification import (
    DEFAULT_DEVIATION_M,
    AngleObservation,
    Candidate,
    Identification,
    observation_from_alphas,
    observation_from_bearings,
)
from companion.localization.locate import (
    LocateResult,
    alphas_from_bearings,
    locate,
    locate_from_bearings,
    locate_in_formation,
    solve_batch,
)
from companion.localization.trilateration import trilaterate, trilaterate_many

if TYPE_CHECKING:
    from companion.localization.angle_table import (
        AlphaInterval,
        AngleTable,
        DeviationIntervals,
        OverlapBand,
        angle_table,
        deviation_intervals,
        nominal_alpha2_rad,
        nominal_alpha2_turns,
    )
    from companion.localization.consistency import (
        identify_by_consistency,
        identify_by_consistency_from_alphas,
        identify_consistent,
    )
    from companion.localization.hierarchical import (
        identify,
        identify_from_alphas,
        identify_hierarchical,
    )

#: Names loaded on first use, and the submodule that defines each.
_LAZY: dict[str, str] = {
    **dict.fromkeys(
        (
            "AlphaInterval",
            "AngleTable",
            "DeviationIntervals",
            "OverlapBand",
            "angle_table",
            "deviation_intervals",
            "nominal_alpha2_rad",
            "nominal_alpha2_turns",
        ),
        "angle_table",
    ),
    **dict.fromkeys(
        ("identify_by_consistency", "identify_by_consistency_from_alphas", "identify_consistent"),
        "consistency",
    ),
    **dict.fromkeys(("identify", "identify_from_alphas", "identify_hierarchical"), "hierarchical"),
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    if name != "angle_table":  # see _Package
        globals()[name] = value
    return value


class _Package(types.ModuleType):
    """``angle_table`` names both a submodule and the function this package exports. Importing the
    submodule binds it as a package attribute; this property keeps the name on the function (as
    the eager ``from ... import angle_table`` did)."""

    @property
    def angle_table(self) -> Any:
        return importlib.import_module(f"{__name__}.angle_table").angle_table

    @angle_table.setter
    def angle_table(self, _value: Any) -> None:
        pass  # the import system binding the submodule: the function stays


sys.modules[__name__].__class__ = _Package

__all__ = [
    "DEFAULT_DEVIATION_M",
    "AlphaInterval",
    "AngleObservation",
    "AngleTable",
    "Candidate",
    "DegenerateGeometry",
    "DeviationIntervals",
    "DuplicateEmitter",
    "Identification",
    "InvalidAngle",
    "InvalidEmitter",
    "LocateResult",
    "OverlapBand",
    "alphas_from_bearings",
    "angle_table",
    "deviation_intervals",
    "identify",
    "identify_by_consistency",
    "identify_by_consistency_from_alphas",
    "identify_consistent",
    "identify_from_alphas",
    "identify_hierarchical",
    "locate",
    "locate_from_bearings",
    "locate_in_formation",
    "nominal_alpha2_rad",
    "nominal_alpha2_turns",
    "observation_from_alphas",
    "observation_from_bearings",
    "solve_batch",
    "trilaterate",
    "trilaterate_many",
]
