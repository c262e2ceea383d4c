"""Bearing-only localization and emitter identification (paper §4.1-4.2). Pure functions.

Frames: formation frame (origin FY00's desired place, x east, y north), radians; see docs/frames.md.
"""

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
from companion.localization.errors import (
    DegenerateGeometry,
    DuplicateEmitter,
    InvalidAngle,
    InvalidEmitter,
)
from companion.localization.hierarchical import (
    identify,
    identify_from_alphas,
    identify_hierarchical,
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
