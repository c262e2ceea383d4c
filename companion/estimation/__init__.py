"""Estimation under noisy bearings (pure numpy/scipy; see ``docs/noise.md``).

* :func:`ml_fix`: maximum-likelihood origin from one round's K snapshots, heading offsets and
  uncertain emitters' offsets as nuisance, with its covariance (the Fisher information).
* :func:`fuse_round`: fusion across rounds on the vehicle's local origin, linked by its own
  displacement, with gates against wrong tracks and a reset for a prior gone wrong.
* :class:`NetworkModel` / :func:`advance_network`: the formation covariance model from the
  schedule, which tells a receiver how far a still-converging emitter may be.
* :func:`control_step`: the target ``desired_xy - o_hat`` with a deadband ("do not chase noise").
* :func:`crlb_rms_m`: the Cramer-Rao bound of a schedule.
"""

from companion.estimation.control import (
    ControlConfig,
    ControlDecision,
    NonFiniteTarget,
    control_step,
    desired_local_xy,
)
from companion.estimation.crlb import (
    crlb_information,
    crlb_rms_m,
    network_crlb_rms_m,
    snapshot_bound_m,
)
from companion.estimation.errors import DegenerateFix, InvalidSnapshot
from companion.estimation.fix import Fix, ml_fix
from companion.estimation.fusion import (
    EstimatorConfig,
    FusionResult,
    OriginEstimate,
    chi2_gate,
    fuse_round,
    initial_estimate,
    initial_estimate_at_desired,
)
from companion.estimation.information import (
    rms_from_information,
    round_information,
    round_information_full,
)
from companion.estimation.model import (
    NEVER_MOVED,
    EmitterBelief,
    JointPrior,
    Snapshot,
    desired_beliefs,
)
from companion.estimation.network import (
    NetworkModel,
    NetworkState,
    advance_covariances,
    advance_network,
    emitter_arrays,
    expected_rms_m,
    initial_network_state,
    own_covariances,
    schedule_covariances,
)

__all__ = [
    "NEVER_MOVED",
    "ControlConfig",
    "ControlDecision",
    "DegenerateFix",
    "EmitterBelief",
    "EstimatorConfig",
    "Fix",
    "FusionResult",
    "InvalidSnapshot",
    "JointPrior",
    "NetworkModel",
    "NetworkState",
    "NonFiniteTarget",
    "OriginEstimate",
    "Snapshot",
    "advance_covariances",
    "advance_network",
    "chi2_gate",
    "control_step",
    "crlb_information",
    "crlb_rms_m",
    "desired_beliefs",
    "desired_local_xy",
    "emitter_arrays",
    "expected_rms_m",
    "fuse_round",
    "initial_estimate",
    "initial_estimate_at_desired",
    "initial_network_state",
    "ml_fix",
    "network_crlb_rms_m",
    "own_covariances",
    "rms_from_information",
    "round_information",
    "round_information_full",
    "schedule_covariances",
    "snapshot_bound_m",
]
