"""A noisy mission, closed loop and pure: the estimator and control law every receiver runs.

Round r of :func:`simulate_noisy_mission`:

1. every vehicle sits at its target plus hover ``N(0, hover_std_m^2)`` per axis (drawn per round
   from ``(seed, 0x484F, r)``); its local position reports the truth;
2. each receiver (every drone that does not emit) takes ``snapshots`` snapshots with the real
   sensor model (:class:`simhost.sensor.SensorModel`, seeded by ``(seed, round, receiver, seq)``
   with seq = snapshot index, so a live sensor with the same seed measures the same bearings):
   Gaussian noise, a fresh uniform heading offset per snapshot (or, with ``heading_drift_rad``,
   a uniform start and a random walk of that std per snapshot), missed detections; with
   ``wrong_track_probability`` one circle emitter's bearings carry another drone's label for
   the whole round (swapped with that drone's if it emits too);
3. it fuses the round (:func:`companion.estimation.fuse_round`) with beliefs about the emitters
   from ``beliefs``: "network" (emitters at their desired places, the joint prior of the
   formation covariance model :mod:`companion.estimation.network`, which every companion can
   compute from the announcements), "broadcast" (the same, but each emitter at its own current
   position estimate, as if published), "independent" (desired places, the model's per-drone
   covariances, cross terms dropped: an ablation) or "exact" (the true positions: an oracle);
4. and applies the control law (:func:`companion.estimation.control_step`); a target beyond
   ``max_offset_m`` of the start is refused (the vehicle holds), as the companion does; with
   ``float32_transport`` every target is rounded through float32, as MAVLink carries it.

Returns the true positions, each receiver's estimate and covariance per round.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.estimation import (
    ControlConfig,
    EmitterBelief,
    EstimatorConfig,
    NetworkModel,
    NetworkState,
    OriginEstimate,
    Snapshot,
    advance_network,
    initial_estimate_at_desired,
    initial_network_state,
)
from companion.estimation.receiver import (
    NoiseModel,
    ReceiverStep,
    estimator_network_model,
    receiver_round,
)
from companion.peje import float32_quantize
from companion.round_logic import DEFAULT_MAX_OFFSET_M
from protocol.geometry import PAPER_FORMATION, Formation
from simhost.hover import hover_offsets, odometry_offsets
from simhost.sensor import SensorModel, observe_snapshots

FloatArray = NDArray[np.float64]
BELIEF_MODES = ("network", "broadcast", "independent", "exact")
_TRACK_STREAM = 0x7A1C


@dataclass(frozen=True)
class NoisyMissionConfig:
    """The world (noise, hover, faults) and what the estimator assumes about it.

    ``estimator`` defaults to an :class:`EstimatorConfig` with the true noise (and, without the
    network model, the true hover); ``start_std_m`` is the prior every drone starts with (around
    its desired place) and the network model's start covariance; ``miss_probability`` is also
    what the network model assumes.
    """

    noise_std_rad: float = 0.0
    snapshots: int = 1
    heading_drift_rad: float | None = None
    hover_std_m: float = 0.0
    wrong_track_probability: float = 0.0
    miss_probability: float = 0.0
    beliefs: str = "network"
    start_std_m: float = 10.0
    estimator: EstimatorConfig | None = None
    control: ControlConfig = field(default_factory=ControlConfig)
    formation: Formation = PAPER_FORMATION
    max_offset_m: float = DEFAULT_MAX_OFFSET_M
    float32_transport: bool = False
    odometry_drift_m: float = 0.0

    def __post_init__(self) -> None:
        if self.beliefs not in BELIEF_MODES:
            raise ValueError(f"beliefs must be one of {BELIEF_MODES}, got {self.beliefs!r}")
        if self.snapshots < 1:
            raise ValueError(f"snapshots must be >= 1, got {self.snapshots}")
        if not 0.0 <= self.wrong_track_probability <= 1.0:
            raise ValueError(f"wrong_track_probability must be in [0, 1], got {self}")
        if self.heading_drift_rad is not None and not (
            math.isfinite(self.heading_drift_rad) and self.heading_drift_rad >= 0
        ):
            raise ValueError(f"heading_drift_rad must be >= 0, got {self.heading_drift_rad}")

    def estimator_config(self) -> EstimatorConfig:
        if self.estimator is not None:
            return self.estimator
        if self.beliefs in ("network", "broadcast") and self.noise_std_rad > 0:
            return self.noise_model().estimator_config()  # what a live companion runs
        # with a joint prior the network model carries the hover; without one the estimator does
        hover = self.hover_std_m if self.beliefs in ("independent", "exact") else 0.0
        return EstimatorConfig(
            noise_std_rad=self.noise_std_rad,
            hover_std_m=hover,
            odometry_drift_m=self.odometry_drift_m,
        )

    def noise_model(self) -> NoiseModel:
        """What the live companions of this mission assume (``emcon-companion --noise-deg``)."""
        return NoiseModel(
            noise_std_rad=self.noise_std_rad,
            snapshots=self.snapshots,
            hover_std_m=self.hover_std_m,
            odometry_drift_m=self.odometry_drift_m,
            miss_probability=self.miss_probability,
            start_std_m=self.start_std_m,
            control=self.control,
        )

    def network_model(self) -> NetworkModel:
        """With the network beliefs and noise and no estimator given: what a live companion
        runs (``noise_model().network_model``), as :meth:`estimator_config` is."""
        return estimator_network_model(self.formation, self.estimator_config(), self)


@dataclass(frozen=True, eq=False)
class NoisyMission:
    """``positions_xy`` (R+1, N, 2): true positions during each round and at the end (hover
    included); ``estimate_xy`` (R, N, 2) each receiver's estimate of its position during the
    round after fusing it (NaN for drones that did not receive), ``estimate_cov_m2``
    (R, N, 2, 2) its covariance; ``status`` (R, N) the fusion status ("" when not receiving);
    ``moved`` (R, N) whether the drone changed its target."""

    schedule: tuple[tuple[int, ...], ...]
    positions_xy: FloatArray
    estimate_xy: FloatArray
    estimate_cov_m2: FloatArray
    status: tuple[tuple[str, ...], ...]
    moved: NDArray[np.bool_]
    dropped: tuple[tuple[int, int, int], ...]
    config: NoisyMissionConfig
    seed: int

    @property
    def formation(self) -> Formation:
        return self.config.formation

    def errors_m(self) -> FloatArray:
        """|p - p*| (R+1, N) per drone."""
        d = self.positions_xy - self.formation.all_desired_xy()
        return np.hypot(d[..., 0], d[..., 1])

    @property
    def max_error_per_round_m(self) -> FloatArray:
        return self.errors_m().max(axis=-1)

    @property
    def final_max_error_m(self) -> float:
        return float(self.max_error_per_round_m[-1])

    def nees(self) -> FloatArray:
        """(R, N) normalised estimation error squared of every receiver's estimate (NaN else)."""
        e = self.estimate_xy - self.positions_xy[:-1]
        out = np.full(e.shape[:2], np.nan)
        ok = np.all(np.isfinite(e), axis=-1)
        for r, k in zip(*np.nonzero(ok), strict=True):
            out[r, k] = float(e[r, k] @ np.linalg.solve(self.estimate_cov_m2[r, k], e[r, k]))
        return out


def _relabel(
    labels: dict[int, int], emitters: Sequence[int], receiver: int, n: int, rng: np.random.Generator
) -> dict[int, int]:
    """One circle emitter's label replaced by another drone's (swapped if that one emits)."""
    circle = [j for j in emitters if j >= 2]
    if not circle:
        return labels
    victim = int(rng.choice(circle))
    others = [j for j in range(2, n) if j not in (victim, receiver)]
    wrong = int(rng.choice(others))
    out = dict(labels)
    out[victim] = wrong
    if wrong in labels:
        out[wrong] = victim
    return out


def _snapshots(
    model: SensorModel,
    cfg: NoisyMissionConfig,
    seed: int,
    r: int,
    k: int,
    pos: FloatArray,
    local: FloatArray,
    emitters: tuple[int, ...],
    tracks: object,
) -> list[Snapshot]:
    emitter_xy = {j: pos[j] for j in emitters}
    labels = {j: j for j in emitters}
    rng = np.random.default_rng([seed, _TRACK_STREAM, r, k])
    if cfg.wrong_track_probability > 0 and rng.random() < cfg.wrong_track_probability:
        labels = _relabel(labels, emitters, k, cfg.formation.n_drones, rng)
    shots = []
    snaps = observe_snapshots(
        model, k, pos[k], emitter_xy, tracks, cfg.snapshots, cfg.heading_drift_rad
    )
    for readings in snaps:
        b = {}
        for rd in readings:
            true_emitter = tracks.emitters_by_track[rd.track]  # type: ignore[attr-defined]
            b[labels[true_emitter]] = rd.bearing_rad
        shots.append(Snapshot.of(local[k], b))
    return shots


def _beliefs(
    mode: str,
    cfg: NoisyMissionConfig,
    emitters: tuple[int, ...],
    pos: FloatArray,
    local: FloatArray,
    net_state: NetworkState,
    estimates: list[OriginEstimate],
) -> dict[int, EmitterBelief]:
    f = cfg.formation
    if mode == "exact":
        return {j: EmitterBelief(tuple(pos[j])) for j in emitters}
    out = net_state.beliefs(emitters)
    if mode == "broadcast":
        for j in emitters:
            if not f.is_reference(j):
                b = out[j]
                out[j] = EmitterBelief(tuple(estimates[j].position_xy(local[j])), b.cov_m2, b.epoch)
    return out


def mission_inputs(
    cfg: NoisyMissionConfig, start_xy: ArrayLike, schedule: Sequence[Sequence[int]], seed: int
) -> tuple[FloatArray, tuple[tuple[int, ...], ...], SensorModel]:
    """What both noisy simulations start from: the checked start positions (N, 2), the schedule
    as sorted emitter tuples and the seeded sensor."""
    n = cfg.formation.n_drones
    start = np.asarray(start_xy, dtype=float)
    if start.shape != (n, 2) or not np.all(np.isfinite(start)):
        raise ValueError(f"start_xy must be finite with shape {(n, 2)}, got {start.shape}")
    rounds = tuple(tuple(sorted({int(j) for j in em})) for em in schedule)
    model = SensorModel(
        noise_std_rad=cfg.noise_std_rad,
        miss_probability=cfg.miss_probability,
        random_heading=cfg.heading_drift_rad is None,
        seed=seed,
    )
    return start, rounds, model


class MissionRecord:
    """What both noisy simulations (this one and
    :func:`simhost.planner.noisy_identify.simulate_identifying_mission`) record of a mission
    of ``n_rounds`` rounds of ``n`` drones, and how a receiver's step enters it
    (:meth:`take`)."""

    def __init__(self, n_rounds: int, n: int) -> None:
        self.positions = np.zeros((n_rounds + 1, n, 2))
        self.est_xy = np.full((n_rounds, n, 2), np.nan)
        self.est_cov = np.full((n_rounds, n, 2, 2), np.nan)
        self.moved = np.zeros((n_rounds, n), dtype=bool)
        self.status: list[tuple[str, ...]] = []
        self.dropped: list[tuple[int, int, int]] = []

    def take(
        self,
        step: ReceiverStep,
        r: int,
        k: int,
        row: list[str],
        target: FloatArray,
        cfg: NoisyMissionConfig,
    ) -> OriginEstimate:
        """Receiver ``k``'s step of round ``r``: its status into ``row``, its estimate and
        covariance, and its move into ``target`` when the control law moves it within the gate
        (through float32, as the transport carries it); its new origin estimate."""
        res, dec = step.result, step.decision
        row[k] = res.status
        self.dropped.extend((r, k, j) for j in res.dropped_emitters)
        self.est_xy[r, k] = step.estimate_xy
        self.est_cov[r, k] = step.cov_m2
        t = float32_quantize(dec.target_local_xy) if cfg.float32_transport else dec.target_local_xy
        if dec.moved and math.hypot(t[0], t[1]) <= cfg.max_offset_m:
            target[k] = t
            self.moved[r, k] = True
        return res.estimate

    def mission(
        self, rounds: tuple[tuple[int, ...], ...], cfg: NoisyMissionConfig, seed: int
    ) -> NoisyMission:
        return NoisyMission(
            schedule=rounds,
            positions_xy=self.positions,
            estimate_xy=self.est_xy,
            estimate_cov_m2=self.est_cov,
            status=tuple(self.status),
            moved=self.moved,
            dropped=tuple(self.dropped),
            config=cfg,
            seed=seed,
        )


def simulate_noisy_mission(
    start_xy: ArrayLike,
    schedule: Sequence[Sequence[int]],
    config: NoisyMissionConfig,
    seed: int = 0,
) -> NoisyMission:
    """Fly ``schedule`` from ``start_xy`` (N, 2) with noisy bearings (module docstring)."""
    cfg = config
    f = cfg.formation
    n = f.n_drones
    start, rounds, model = mission_inputs(cfg, start_xy, schedule, seed)
    est_cfg = cfg.estimator_config()
    net_state = initial_network_state(cfg.network_model())
    estimates = [initial_estimate_at_desired(f, k, (0.0, 0.0), cfg.start_std_m) for k in range(n)]
    target = np.zeros((n, 2))
    n_r = len(rounds)
    rec = MissionRecord(n_r, n)

    def hover(r: int) -> FloatArray:
        return hover_offsets(seed, r, n, cfg.hover_std_m)

    def odometry(r: int) -> FloatArray:
        return odometry_offsets(seed, r, n, cfg.odometry_drift_m)

    for r, emitters in enumerate(rounds):
        local = target + hover(r)  # what LOCAL_POSITION_NED reports
        pos = start + local - odometry(r)  # where it really is
        rec.positions[r] = pos
        tracks = model.tracks(r, emitters)
        row = [""] * n
        receivers = [k for k in f.non_reference_ids if k not in emitters]
        new_estimates = list(estimates)
        for k in receivers:
            shots = _snapshots(model, cfg, seed, r, k, pos, local, emitters, tracks)

            def beliefs_of(
                labels: tuple[int, ...],
                pos: FloatArray = pos,
                local: FloatArray = local,
                net: NetworkState = net_state,
                ests: list[OriginEstimate] = estimates,
            ) -> dict[int, EmitterBelief]:
                return _beliefs(cfg.beliefs, cfg, labels, pos, local, net, ests)

            step = receiver_round(
                estimates[k],
                shots,
                net_state,
                k,
                f,
                target[k],
                local[k],
                r,
                est_cfg,
                cfg.control,
                beliefs_of=None if cfg.beliefs == "network" else beliefs_of,
                joint=cfg.beliefs in ("network", "broadcast"),
            )
            new_estimates[k] = rec.take(step, r, k, row, target, cfg)
        estimates = new_estimates
        rec.status.append(tuple(row))
        net_state = advance_network(net_state, emitters, r)
    rec.positions[n_r] = start + target + hover(n_r) - odometry(n_r)
    return rec.mission(rounds, cfg, seed)
