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
from companion.perceive import Ambiguous, identify_tracks
from simhost.hover import hover_offsets, odometry_offsets
from simhost.planner.noisy import (
    MissionRecord,
    NoisyMission,
    NoisyMissionConfig,
    mission_inputs,
)
from simhost.sensor import observe_snapshots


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
    start, rounds, model = mission_inputs(cfg, start_xy, schedule, seed)
    est_cfg = cfg.estimator_config()
    nets = [initial_network_state(cfg.network_model())] * n
    estimates = [initial_estimate_at_desired(f, k, (0.0, 0.0), cfg.start_std_m) for k in range(n)]
    target = np.zeros((n, 2))
    n_r = len(rounds)
    rec = MissionRecord(n_r, n)
    right = wrong = ambiguous = resolved = partials = 0
    for r, emitters in enumerate(rounds):
        local = target + hover_offsets(seed, r, n, cfg.hover_std_m)
        pos = start + local - odometry_offsets(seed, r, n, cfg.odometry_drift_m)
        rec.positions[r] = pos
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
            new_estimates[k] = rec.take(step, r, k, row, target, cfg)
        estimates = new_estimates
        rec.status.append(tuple(row))
        nets = [advance_network(nets[k], noted[k], r, fusers[k]) for k in range(n)]
    rec.positions[n_r] = (
        start
        + target
        + hover_offsets(seed, n_r, n, cfg.hover_std_m)
        - odometry_offsets(seed, n_r, n, cfg.odometry_drift_m)
    )
    mission = rec.mission(rounds, cfg, seed)
    return IdentifyingMission(mission, right, wrong, ambiguous, resolved, partials)
