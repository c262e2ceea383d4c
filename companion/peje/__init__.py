"""PEJE adjustment (paper §4.3): Eq. 22, adaptive discrete neighbourhood search (probe mode) and
the predict mode. Pure numpy; shared by the live companion and the simhost planner.
See ``docs/peje.md``.
"""

from companion.peje.adns import (
    MeasurementShapeError,
    adns_round,
    adns_round_steps,
    float32_quantize,
    grid_offsets,
    sequential_measure,
)
from companion.peje.angles import alpha_and_gradient, desired_alpha, measure_alpha
from companion.peje.conditioning import check_fix_geometry, fix_amplification
from companion.peje.errors import DegenerateGeometry
from companion.peje.evaluation import deviation_eval, eq22_weights, wrap_angle_diff
from companion.peje.order import angle_emitters
from companion.peje.params import InvalidSearchParams, SearchParams
from companion.peje.predict import (
    PredictStep,
    gauss_newton_fix,
    predict_step,
    predict_target,
    predict_targets_batch,
)

__all__ = [
    "DegenerateGeometry",
    "InvalidSearchParams",
    "MeasurementShapeError",
    "PredictStep",
    "SearchParams",
    "adns_round",
    "adns_round_steps",
    "alpha_and_gradient",
    "angle_emitters",
    "check_fix_geometry",
    "desired_alpha",
    "deviation_eval",
    "eq22_weights",
    "fix_amplification",
    "float32_quantize",
    "gauss_newton_fix",
    "grid_offsets",
    "measure_alpha",
    "predict_step",
    "predict_target",
    "predict_targets_batch",
    "sequential_measure",
    "wrap_angle_diff",
]
