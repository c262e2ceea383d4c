"""Our identification method: every angle at once (labelling hypotheses tested with ``locate``).

For each labelling of the unknown tracks (distinct emitters, not FY00/FY01, not the receiver),
solve the fix with all angles (``alpha1`` to FY01 plus one per track) and keep the labellings that
are plausible:

* the fit is consistent: with ``m`` tracks there are ``m + 1`` angles and 2 unknowns, so the sum of
  squared residuals over ``sigma_alpha^2`` is ~ chi2(m - 1); keep it below the
  ``1 - significance`` quantile (sigma floored at ``ROUNDING_STD_RAD`` when noise-free);
* the fix is within ``deviation_m`` of the receiver's desired place, plus ``N_SIGMA`` times the
  fix's own 1-sigma error (from the Jacobian) under the stated noise.

Unique survivor -> identified; several -> ambiguous with every candidate; none -> inconsistent.
Hypotheses are pruned per track first (the two-angle fix with FY00, FY01 and that track alone must
already be plausible, or be degenerate), so the search stays small for any number of tracks.

Any formation: only desired places are used (no circle table), so this is the identifier for
grids, lattices and V formations as well as circles (``docs/localization.md``).

With stated noise (``noise_std_rad > 0``, per bearing) the two tests above are replaced by one
test (``identification.disk_min_chi2``): a labelling is plausible if some point within
``deviation_m`` of the desired place explains its ``n = m + 1`` angles, i.e. the smallest
correlated χ² (``identification.angle_chi2``: the angles share FY00's bearing noise) over that
disk is at most the chi2(n) ``1 - significance`` quantile. At the true position that χ² is exactly
chi2(n)-distributed (Gaussian bearings, no linearisation) and the disk minimum is no larger, so
the true labelling is rejected with probability at most ``significance`` whatever the geometry.
A unique survivor must also beat the runner-up by ``MARGIN_CHI2``, otherwise the result is
ambiguous with both. Noise-free, the tests above are unchanged.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping

import numpy as np
from scipy.stats import chi2

from companion.localization.identification import (
    DEFAULT_DEVIATION_M,
    MARGIN_CHI2,
    AngleObservation,
    Candidate,
    Identification,
    alpha_noise_std,
    disk_min_chi2,
    observation_from_alphas,
    observation_from_bearings,
    shared_labels,
)
from companion.localization.locate import BatchFix, linear_start, solve_batch
from protocol.geometry import PAPER_FORMATION, Formation

ROUNDING_STD_RAD = 1e-9
N_SIGMA = 4.0
#: Probability with which a test may reject the true labelling (1e-4 before noise was handled).
DEFAULT_SIGNIFICANCE = 1e-6


def _plausible(
    fix: BatchFix,
    desired: np.ndarray,
    deviation_m: float,
    sigma: float,
    significance: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which fixes are plausible (χ² of the residuals, distance from the desired place), with
    their χ² statistics and distances."""
    fix_xy, residuals, degenerate = fix.xy, fix.residuals_rad, fix.degenerate
    std_per_rad = fix.position_std_per_rad_m
    dof = residuals.shape[1] - 2
    ok = ~degenerate
    stat = np.full(len(ok), np.inf)
    stat[ok] = np.sum(residuals[ok] ** 2, axis=1) / sigma**2
    if dof > 0:
        ok &= stat <= chi2.ppf(1.0 - significance, dof)
    else:
        # Exact fit: only a wrong directed solution (an angle off by pi) leaves a residual.
        ok &= np.max(np.abs(np.where(np.isfinite(residuals), residuals, np.inf)), axis=1) <= (
            N_SIGMA * sigma + 1e-9
        )
    dist = np.full(len(ok), np.inf)
    dist[~degenerate] = np.hypot(*(fix_xy[~degenerate] - desired).T)
    if sigma > ROUNDING_STD_RAD:
        margin = np.where(np.isfinite(std_per_rad), N_SIGMA * sigma * std_per_rad, np.inf)
    else:
        margin = np.full(len(ok), 1e-6)
    ok &= dist <= deviation_m + margin
    return ok, stat, dist


def identify_consistent(
    obs: AngleObservation,
    formation: Formation = PAPER_FORMATION,
    deviation_m: float = DEFAULT_DEVIATION_M,
    noise_std_rad: float = 0.0,
    significance: float = DEFAULT_SIGNIFICANCE,
) -> Identification:
    """All-angles labelling search on a validated observation (see the module docstring)."""
    sigma = max(alpha_noise_std(noise_std_rad), ROUNDING_STD_RAD)
    y = obs.receiver
    desired = formation.desired_xy(y)
    ref = formation.desired_xy(0)
    fy01 = formation.desired_xy(1)
    pool = [k for k in formation.non_reference_ids if k != y]
    tracks = [t for t, _ in obs.unknown]
    alphas = np.array([a for _, a in obs.unknown])
    noisy = sigma > ROUNDING_STD_RAD
    # With stated noise: the chi2(m + 1) quantile, and a prune no labelling within the margin of
    # a survivor can fail (a sub-vector's χ² never exceeds the full one's).
    q_full = float(chi2.ppf(1.0 - significance, len(alphas) + 1))

    # Per-track pruning with the exact two-angle fix.
    em1 = np.stack([np.stack([fy01, formation.desired_xy(k)]) for k in pool])
    n_pool = len(pool)
    em = np.tile(em1, (len(alphas), 1, 1))
    al = np.stack([np.full(n_pool * len(alphas), obs.alpha1_rad), np.repeat(alphas, n_pool)], -1)
    if noisy:  # the linear start is the exact two-angle fix: the interior χ² minimum
        start_xy, degenerate = linear_start(ref, em, al)
        stat = disk_min_chi2(ref, em, al, start_xy, desired, deviation_m, noise_std_rad)
        ok = stat <= q_full + MARGIN_CHI2
    else:
        fix = solve_batch(ref, em, al)
        ok, _, _ = _plausible(fix, desired, deviation_m, sigma, significance)
        degenerate = fix.degenerate
    # A two-angle fix that is degenerate (the receiver concyclic or collinear with FY00, FY01
    # and that candidate: common on grids and lattices) cannot rule the candidate out; the
    # all-angles fix below decides.
    ok |= degenerate
    per_track = [
        [k for k, keep in zip(pool, ok[i * n_pool : (i + 1) * n_pool], strict=True) if keep]
        for i in range(len(alphas))
    ]

    combos = [c for c in itertools.product(*per_track) if len(set(c)) == len(c)]
    survivors: list[Candidate] = []
    n_near = 0  # survivors kept only for coming within the margin of the best
    if combos:
        pos = {k: formation.desired_xy(k) for k in pool}
        em = np.stack([np.stack([fy01, *(pos[k] for k in c)]) for c in combos])
        al = np.tile(np.concatenate([[obs.alpha1_rad], alphas]), (len(combos), 1))
        fix = solve_batch(ref, em, al)
        ok, stat, dist = _plausible(fix, desired, deviation_m, sigma, significance)
        if noisy:
            stat = disk_min_chi2(ref, em, al, fix.xy, desired, deviation_m, noise_std_rad)
            ok = stat <= q_full
            if ok.any():  # the runner-up within the margin of the best makes it ambiguous
                near = ~ok & (stat < stat.min() + MARGIN_CHI2)
                n_near = int(near.sum())
                ok |= near
        order = np.argsort(stat)
        for i in order:
            if ok[i]:
                rms = float(np.sqrt(np.mean(fix.residuals_rad[i] ** 2)))
                survivors.append(
                    Candidate(
                        tuple(zip(tracks, combos[i], strict=True)),
                        (float(fix.xy[i, 0]), float(fix.xy[i, 1])),
                        rms,
                        float(dist[i]),
                    )
                )
    if len(survivors) == 1:
        c = survivors[0]
        return Identification(
            status="identified",
            method="consistency",
            receiver=y,
            labels=tuple(sorted(c.labels)),
            position_xy=c.position_xy,
            used_tracks=tuple(tracks),
            candidates=(c,),
            reason=f"one labelling of {len(tracks)} tracks fits all {len(tracks) + 1} angles",
        )
    if not survivors:
        return Identification(
            status="inconsistent",
            method="consistency",
            receiver=y,
            labels=(),
            position_xy=None,
            used_tracks=tuple(tracks),
            candidates=(),
            reason=f"no labelling fits within {deviation_m} m and the stated noise",
        )
    return Identification(
        status="ambiguous",
        method="consistency",
        receiver=y,
        labels=shared_labels(tracks, survivors),
        position_xy=None,
        used_tracks=tuple(tracks),
        candidates=tuple(survivors),
        reason=(
            f"{len(survivors)} labellings fit all angles"
            if not n_near
            else f"{len(survivors) - n_near} labelling(s) fit all angles and {n_near} more come "
            f"within χ² {MARGIN_CHI2:g} of the best (margin)"
        ),
    )


def identify_by_consistency(
    receiver: int,
    bearing_fy00_rad: float,
    bearing_fy01_rad: float,
    unknown_bearings_rad: Mapping[int, float],
    formation: Formation = PAPER_FORMATION,
    deviation_m: float = DEFAULT_DEVIATION_M,
    noise_std_rad: float = 0.0,
    significance: float = DEFAULT_SIGNIFICANCE,
) -> Identification:
    """Our method from raw body-frame bearings; ``noise_std_rad`` is the per-bearing noise std."""
    obs = observation_from_bearings(
        formation, receiver, bearing_fy00_rad, bearing_fy01_rad, unknown_bearings_rad
    )
    return identify_consistent(obs, formation, deviation_m, noise_std_rad, significance)


def identify_by_consistency_from_alphas(
    receiver: int,
    alpha1_rad: float,
    unknown_alphas_rad: Mapping[int, float],
    formation: Formation = PAPER_FORMATION,
    deviation_m: float = DEFAULT_DEVIATION_M,
    noise_std_rad: float = 0.0,
    significance: float = DEFAULT_SIGNIFICANCE,
) -> Identification:
    """Our method from bearing angles measured from FY00's line."""
    obs = observation_from_alphas(formation, receiver, alpha1_rad, unknown_alphas_rad)
    return identify_consistent(obs, formation, deviation_m, noise_std_rad, significance)
