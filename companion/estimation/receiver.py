"""One receiver's round under noise, as the companion runs it live and the planner simulates it.

:class:`NoiseModel` is what every companion of a noisy mission assumes (the bearing noise, K
snapshots a round, hover and odometry drift per round, missed signals, the start prior); it
builds the :class:`EstimatorConfig`, :class:`NetworkModel` and :class:`ControlConfig`.
:func:`receiver_round` is the receiving round: the beliefs about the round's emitters and the
receiver's joint prior from the formation covariance model, :func:`fuse_round` over the
round's snapshots, then :func:`control_step`. ``companion.fused`` (live) and
``simhost.planner.noisy`` (the plan's prediction) both call it, so a live noisy mission runs
the very functions its plan simulated.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.estimation.control import ControlConfig, ControlDecision, control_step
from companion.estimation.fusion import EstimatorConfig, FusionResult, OriginEstimate, fuse_round
from companion.estimation.model import EmitterBelief, Snapshot
from companion.estimation.network import NetworkModel, NetworkState
from protocol.geometry import Formation

FloatArray = NDArray[np.float64]
BeliefsOf = Callable[[tuple[int, ...]], dict[int, EmitterBelief]]


class NoisyWorld(Protocol):
    """What the formation covariance model takes from a mission's noise besides the estimator
    (:class:`NoiseModel`, the planner's ``NoisyMissionConfig``)."""

    @property
    def snapshots(self) -> int: ...
    @property
    def start_std_m(self) -> float: ...
    @property
    def hover_std_m(self) -> float: ...
    @property
    def miss_probability(self) -> float: ...


@dataclass(frozen=True)
class NoiseModel:
    """What a noisy mission's companions assume (SI units). ``noise_std_rad`` > 0 (the fused
    estimator is for noisy bearings; a noise-free companion keeps the predict step)."""

    noise_std_rad: float
    snapshots: int = 1
    hover_std_m: float = 0.0
    odometry_drift_m: float = 0.0
    miss_probability: float = 0.0
    start_std_m: float = 10.0
    control: ControlConfig = field(default_factory=ControlConfig)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise_std_rad) and self.noise_std_rad > 0):
            raise ValueError(f"noise_std_rad must be finite and > 0, got {self.noise_std_rad!r}")
        if not (isinstance(self.snapshots, int) and self.snapshots >= 1):
            raise ValueError(f"snapshots must be an integer >= 1, got {self.snapshots!r}")
        for name in ("hover_std_m", "odometry_drift_m", "start_std_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if not 0.0 <= self.miss_probability < 1.0:
            raise ValueError(f"miss_probability must be in [0, 1), got {self.miss_probability!r}")

    def estimator_config(self) -> EstimatorConfig:
        """The estimator's: the hover is carried by the network model's joint prior."""
        return EstimatorConfig(
            noise_std_rad=self.noise_std_rad, odometry_drift_m=self.odometry_drift_m
        )

    def network_model(self, formation: Formation) -> NetworkModel:
        return estimator_network_model(formation, self.estimator_config(), self)


def estimator_network_model(
    formation: Formation, est: EstimatorConfig, world: NoisyWorld
) -> NetworkModel:
    """The formation covariance model an estimator ``est`` runs with: its bearing noise,
    odometry drift, noise floor and linearisation factor; the ``world``'s snapshots a round,
    start prior, hover and miss probability."""
    return NetworkModel(
        formation=formation,
        noise_std_rad=est.noise_std_rad,
        snapshots=world.snapshots,
        start_std_m=world.start_std_m,
        hover_std_m=world.hover_std_m,
        odometry_drift_m=est.odometry_drift_m,
        min_noise_std_rad=est.min_noise_std_rad,
        linearisation_factor=est.linearisation_factor,
        miss_probability=world.miss_probability,
    )


@dataclass(frozen=True, eq=False)
class ReceiverStep:
    """A receiving round's outcome: the fusion ``result`` (new estimate, status, chi-squares,
    dropped emitters), the control ``decision``, the emitters the bearings were labelled with,
    and the estimate of the receiver's formation-frame position during the round with its
    covariance."""

    result: FusionResult
    decision: ControlDecision
    labels: tuple[int, ...]
    estimate_xy: FloatArray
    cov_m2: FloatArray

    @property
    def estimate(self) -> OriginEstimate:
        return self.result.estimate


def receiver_round(
    estimate: OriginEstimate,
    shots: Sequence[Snapshot],
    network: NetworkState,
    uav: int,
    formation: Formation,
    held_target_local_xy: ArrayLike,
    local_xy: ArrayLike,
    round_index: int,
    estimator: EstimatorConfig,
    control: ControlConfig,
    *,
    beliefs_of: BeliefsOf | None = None,
    joint: bool = True,
) -> ReceiverStep:
    """Fuse one round's ``shots`` (taken at ``local_xy``) and decide the target.

    ``beliefs_of(labels)`` replaces the network model's beliefs about the emitters (the
    planner's ablations); ``joint`` False drops the receiver's joint prior (emitters then
    independent of the receiver)."""
    labels = tuple(sorted({j for s in shots for j in s.emitters}))
    beliefs = network.beliefs(labels) if beliefs_of is None else beliefs_of(labels)
    prior = network.joint_prior(uav, labels) if joint else None
    res = fuse_round(estimate, shots, beliefs, estimator, joint=prior, round_index=round_index)
    est = res.estimate
    desired = formation.all_desired_xy()[uav]
    dec = control_step(est, desired, held_target_local_xy, control)
    return ReceiverStep(res, dec, labels, est.position_xy(local_xy), est.cov_m2)
