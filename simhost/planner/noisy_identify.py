"""A noisy mission with the emitter numbers withheld (``--hide-emitter-ids``), closed loop and
pure: what the live companions do when they must identify the round's emitters themselves.

:func:`simulate_noisy_mission` labels every bearing with its true emitter; a live mission with
withheld numbers does not. Here each receiver of round r, as the companion
(:mod:`companion.daemon`, :func:`companion.perceive.label`) does:

1. takes the round's K snapshots (the sensor's very draws, :func:`simhost.sensor.
   observe_snapshots`); only FY00's and FY01's tracks carry their numbers;
2. identifies the other tracks from the first snapshot (:func:`companion.perceive.
   identify_tracks`, ``hidden=True``, the identifiers' deviation and sigma); ambiguous (or
   inconsistent): it **holds**, fusing nothing;
3. otherwise labels every snapshot through the identification and runs
   :func:`companion.estimation.receiver.receiver_round` with **its own** formation covariance
   model: each drone notes a round's emitters as it knows them (a receiver that identified: the
   round's emitters; one that held: FY00 and FY01; an emitter: FY00, FY01 and itself), exactly
   as :class:`companion.fused.FusedNavigator` does, so the models of the drones differ.

Returns the :class:`~simhost.planner.noisy.NoisyMission` (status ``"ambiguous"`` for a held
receiver-round, its estimate NaN) and the identification counts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from companion.estimation import (
    advance_network,
    initial_estimate_at_desired,
    initial_network_state,
)
from companion.estimation.labelling import (
    DEFAULT_MARGIN_CHI2,
    agreed_labels,
    relabel,
    resolve_labelling,
)
from companion.estimation.receiver import receiver_round
from companion.localization import DEFAULT_DEVIATION_M
from companion.peje import float32_quantize
from companion.perceive import Ambiguous, identify_tracks
from simhost.hover import hover_offsets, odometry_offsets
from simhost.planner.noisy import NoisyMission, NoisyMissionConfig
from simhost.sensor import SensorModel, observe_snapshots


@dataclass(frozen=True, eq=False)
class IdentifyingMission:
    """The mission and its identifications: ``right``/``wrong`` receiver-rounds identified,
    ``ambiguous`` held (rounds where only FY00 and FY01 emit need no identification)."""

    mission: NoisyMission
    right: int
    wrong: int
    ambiguous: int
    resolved: int = 0
    partial: int = 0


def simulate_identifying_mission(
    start_xy: ArrayLike,
    schedule: Sequence[Sequence[int]],
    config: NoisyMissionConfig,
    seed: int = 0,
    *,
    method: str = "consistency",
    deviation_m: float = DEFAULT_DEVIATION_M,
    held_model: bool = False,
    resolve: bool = True,
    partial: bool = True,
    margin_chi2: float = DEFAULT_MARGIN_CHI2,
) -> IdentifyingMission:
    """Fly ``schedule`` with withheld emitter numbers (module docstring). ``config.beliefs``
    must be "network" and ``config.noise_std_rad`` > 0 (the live fused companion's)."""
    cfg = config
    if cfg.beliefs != "network" or cfg.noise_std_rad <= 0:
        raise ValueError("an identifying mission needs beliefs='network' and noise_std_rad > 0")
    f = cfg.formation
    n = f.n_drones
    refs = tuple(f.references)
    start = np.asarray(start_xy, dtype=float)
    if start.shape != (n, 2) or not np.all(np.isfinite(start)):
        raise ValueError(f"start_xy must be finite with shape {(n, 2)}, got {start.shape}")
    rounds = tuple(tuple(sorted({int(j) for j in em})) for em in schedule)
    est_cfg = cfg.estimator_config()
    model = SensorModel(
        noise_std_rad=cfg.noise_std_rad,
        miss_probability=cfg.miss_probability,
        random_heading=cfg.heading_drift_rad is None,
        seed=seed,
    )
    nets = [initial_network_state(cfg.network_model())] * n
    estimates = [initial_estimate_at_desired(f, k, (0.0, 0.0), cfg.start_std_m) for k in range(n)]
    target = np.zeros((n, 2))
    n_r = len(rounds)
    positions = np.zeros((n_r + 1, n, 2))
    est_xy = np.full((n_r, n, 2), np.nan)
    est_cov = np.full((n_r, n, 2, 2), np.nan)
    moved = np.zeros((n_r, n), dtype=bool)
    status: list[tuple[str, ...]] = []
    dropped: list[tuple[int, int, int]] = []
    right = wrong = ambiguous = resolved = partials = 0
    for r, emitters in enumerate(rounds):
        local = target + hover_offsets(seed, r, n, cfg.hover_std_m)
        pos = start + local - odometry_offsets(seed, r, n, cfg.odometry_drift_m)
        positions[r] = pos
        tracks = model.tracks(r, emitters)
        hidden = [j for j in emitters if j not in refs]
        row = [""] * n
        noted = [tuple(sorted({*refs, k})) if k in emitters else refs for k in range(n)]
        # who each drone's model counts as a receiver: every one (None) unless the round needs
        # identification; then (held_model) only the drone itself, and only if it fused
        fusers: list[tuple[int, ...] | None] = [() if hidden and held_model else None] * n
        new_estimates = list(estimates)
        for k in f.non_reference_ids:
            if k in emitters:
                continue
            snaps = observe_snapshots(
                model, k, pos[k], {j: pos[j] for j in emitters}, tracks, cfg.snapshots,
                cfg.heading_drift_rad,
            )  # fmt: skip
            truth = tracks.emitters_by_track
            first = snaps[0]
            labels = {rd.track: truth[rd.track] for rd in first if truth[rd.track] in refs}
            if hidden:
                named = {truth[rd.track]: rd.bearing_rad for rd in first if truth[rd.track] in refs}
                unknown = {rd.track: rd.bearing_rad for rd in first if truth[rd.track] not in refs}
                if len(named) < len(refs) or len(first) != len(emitters):
                    row[k] = "ambiguous"  # the companion's PerceptionError: it holds
                    continue
                try:
                    found, _ = identify_tracks(
                        named, unknown, refs, f, k, method=method, deviation_m=deviation_m,
                        noise_std_rad=cfg.noise_std_rad, hidden=True,
                    )  # fmt: skip
                except Ambiguous as exc:
                    pick = None
                    if resolve and exc.candidates:
                        cands = [{**labels, **c} for c in exc.candidates]
                        by_track = [{rd.track: rd.bearing_rad for rd in sn} for sn in snaps]
                        pick = resolve_labelling(
                            estimates[k], [relabel(by_track, c, local[k]) for c in cands],
                            nets[k], k, est_cfg, margin_chi2,
                        )  # fmt: skip
                    if pick is not None:
                        found = dict(exc.candidates[pick])
                        resolved += 1
                    else:
                        found = agreed_labels(exc.candidates) if partial else {}
                        if not found:
                            ambiguous += 1
                            row[k] = "ambiguous"
                            continue
                        partials += 1
                ok = all(truth[t] == e for t, e in found.items())
                right, wrong = right + ok, wrong + (not ok)
                labels.update(found)
                noted[k] = tuple(sorted({*refs, *found.values()}))
                if held_model:
                    fusers[k] = (k,)
            else:
                labels = {rd.track: truth[rd.track] for rd in first}
            shots = relabel(
                [{rd.track: rd.bearing_rad for rd in sn} for sn in snaps], labels, local[k]
            )
            step = receiver_round(
                estimates[k], shots, nets[k], k, f, target[k], local[k], r, est_cfg, cfg.control
            )
            res, dec = step.result, step.decision
            row[k] = res.status
            dropped.extend((r, k, j) for j in res.dropped_emitters)
            new_estimates[k] = res.estimate
            est_xy[r, k] = step.estimate_xy
            est_cov[r, k] = step.cov_m2
            t = (
                float32_quantize(dec.target_local_xy)
                if cfg.float32_transport
                else dec.target_local_xy
            )
            if dec.moved and math.hypot(t[0], t[1]) <= cfg.max_offset_m:
                target[k] = t
                moved[r, k] = True
        estimates = new_estimates
        status.append(tuple(row))
        nets = [advance_network(nets[k], noted[k], r, fusers[k]) for k in range(n)]
    positions[n_r] = (
        start
        + target
        + hover_offsets(seed, n_r, n, cfg.hover_std_m)
        - odometry_offsets(seed, n_r, n, cfg.odometry_drift_m)
    )
    mission = NoisyMission(
        schedule=rounds,
        positions_xy=positions,
        estimate_xy=est_xy,
        estimate_cov_m2=est_cov,
        status=tuple(status),
        moved=moved,
        dropped=tuple(dropped),
        config=cfg,
        seed=seed,
    )
    return IdentifyingMission(mission, right, wrong, ambiguous, resolved, partials)
