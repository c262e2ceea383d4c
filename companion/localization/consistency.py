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
already be plausible), so the search stays small for any number of tracks.

With stated noise (``noise_std_rad > 0``) the two tests above are replaced by one exact test
(:func:`disk_min_chi2`): a labelling is plausible if some point within ``deviation_m`` of the
desired place explains its ``n = m + 1`` angles, i.e. the smallest correlated χ²
(:func:`~companion.localization.identification.angle_chi2`) over that disk is below the
chi2(n) ``1 - significance`` quantile. At the true position that χ² is exactly chi2(n) (Gaussian
bearings, no linearisation), and the disk minimum is no larger, so the true labelling is rejected
with probability at most ``significance`` whatever the geometry. A unique survivor must also beat
the runner-up by ``MARGIN_CHI2`` (a likelihood ratio of ``exp(MARGIN_CHI2 / 2)``), otherwise the
result is ambiguous with both. Noise-free, the tests above stay as they were.
"""

from __future__ import annotations

import itertools
import math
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
    angle_chi2,
    observation_from_alphas,
    observation_from_bearings,
    shared_labels,
)
from companion.localization.locate import BatchFix, _predicted, linear_start, solve_batch
from protocol.geometry import PAPER_FORMATION, TWO_PI, Formation, wrap_pi

ROUNDING_STD_RAD = 1e-9
N_SIGMA = 4.0
DEFAULT_SIGNIFICANCE = 1e-4
#: Boundary samples of the deviation circle and golden-section steps of :func:`disk_min_chi2`.
BOUNDARY_SAMPLES = 128
GOLDEN_STEPS = 10
GLS_STEPS = 8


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


def _chi2_at(
    p: np.ndarray, ref: np.ndarray, em: np.ndarray, alphas: np.ndarray, noise_std_rad: float
) -> np.ndarray:
    """Correlated χ² of each problem's angles at points ``p`` (B, K, 2) -> (B, K); inf if NaN."""
    b, k = p.shape[:2]
    pred, _ = _predicted(p.reshape(b * k, 2), ref, np.repeat(em, k, axis=0))
    r = wrap_pi(pred - np.repeat(alphas, k, axis=0))
    c = angle_chi2(r, noise_std_rad).reshape(b, k)
    return np.where(np.isfinite(c), c, np.inf)


def _gls(
    ref: np.ndarray, em: np.ndarray, alphas: np.ndarray, p0: np.ndarray, noise_std_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton on the correlated χ² from ``p0`` (B, 2): points and their χ² (inf if none)."""
    n = alphas.shape[1]
    p = np.where(np.isfinite(p0), p0, 0.0)
    pred, jac = _predicted(p, ref, em)
    r = wrap_pi(pred - alphas)
    cost = angle_chi2(r, noise_std_rad)
    cost = np.where(np.isfinite(cost) & np.isfinite(p0).all(axis=1), cost, np.inf)
    for _ in range(GLS_STEPS):
        sj, sr = jac.sum(axis=1), r.sum(axis=1)
        jtj = np.einsum("bmi,bmj->bij", jac, jac) - sj[:, :, None] * sj[:, None, :] / (n + 1)
        jtr = np.einsum("bmi,bm->bi", jac, r) - sj * sr[:, None] / (n + 1)
        det = jtj[:, 0, 0] * jtj[:, 1, 1] - jtj[:, 0, 1] ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            step = -np.stack(
                [
                    (jtj[:, 1, 1] * jtr[:, 0] - jtj[:, 0, 1] * jtr[:, 1]) / det,
                    (jtj[:, 0, 0] * jtr[:, 1] - jtj[:, 1, 0] * jtr[:, 0]) / det,
                ],
                axis=-1,
            )
        step[~(np.isfinite(step).all(axis=1) & np.isfinite(cost))] = 0.0
        p_new = p + step
        pred_n, jac_n = _predicted(p_new, ref, em)
        r_n = wrap_pi(pred_n - alphas)
        c_new = angle_chi2(r_n, noise_std_rad)
        better = c_new < cost
        p[better], cost[better], r[better], jac[better] = (
            p_new[better],
            c_new[better],
            r_n[better],
            jac_n[better],
        )
        if not (better & (np.hypot(step[:, 0], step[:, 1]) > 1e-9)).any():
            break
    return p, cost


def disk_min_chi2(
    reference_xy: np.ndarray,
    emitter_xys: np.ndarray,
    alphas_rad: np.ndarray,
    start_xy: np.ndarray,
    centre_xy: np.ndarray,
    radius_m: float,
    noise_std_rad: float,
) -> np.ndarray:
    """Smallest correlated χ² of each problem's angles over the disk ``|p - centre| <= radius``.

    ``emitter_xys`` (B, m, 2), ``alphas_rad`` (B, m), ``start_xy`` (B, 2) a start for the interior
    minimum (the least-squares fix; NaN allowed). The interior candidate is the Gauss-Newton
    minimum from the start if it lies in the disk; the boundary minimum comes from
    ``BOUNDARY_SAMPLES`` samples of the circle polished by golden-section search. Any error only
    makes the result larger than the true minimum (it is the χ² at a point of the disk).
    """
    ref = np.asarray(reference_xy, dtype=float)
    em = np.asarray(emitter_xys, dtype=float)
    al = np.asarray(alphas_rad, dtype=float)
    c = np.asarray(centre_xy, dtype=float)
    p_in, c_in = _gls(ref, em, al, np.asarray(start_xy, dtype=float), noise_std_rad)
    inside = np.hypot(*(p_in - c).T) <= radius_m
    best = np.where(inside, c_in, np.inf)
    if radius_m <= 0.0:
        return np.minimum(
            best,
            _chi2_at(np.broadcast_to(c, (len(al), 1, 2)).copy(), ref, em, al, noise_std_rad)[:, 0],
        )

    def on_circle(theta: np.ndarray) -> np.ndarray:
        return c + radius_m * np.stack([np.cos(theta), np.sin(theta)], axis=-1)

    theta = np.linspace(0.0, TWO_PI, BOUNDARY_SAMPLES, endpoint=False)
    grid = _chi2_at(
        np.broadcast_to(on_circle(theta), (len(al), BOUNDARY_SAMPLES, 2)).copy(),
        ref,
        em,
        al,
        noise_std_rad,
    )
    i = np.argmin(grid, axis=1)
    edge = grid[np.arange(len(al)), i]
    dt = TWO_PI / BOUNDARY_SAMPLES
    lo, hi = theta[i] - dt, theta[i] + dt
    g = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(GOLDEN_STEPS):
        ab = np.stack([hi - g * (hi - lo), lo + g * (hi - lo)], axis=-1)
        f = _chi2_at(on_circle(ab), ref, em, al, noise_std_rad)
        left = f[:, 0] < f[:, 1]
        hi = np.where(left, ab[:, 1], hi)
        lo = np.where(left, lo, ab[:, 0])
        edge = np.minimum(edge, f.min(axis=1))
    return np.minimum(best, edge)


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
        stat = disk_min_chi2(
            ref, em, al, linear_start(ref, em, al)[0], desired, deviation_m, noise_std_rad
        )
        ok = stat <= q_full + MARGIN_CHI2
    else:
        fix = solve_batch(ref, em, al)
        ok, _, _ = _plausible(fix, desired, deviation_m, sigma, significance)
    per_track = [
        [k for k, keep in zip(pool, ok[i * n_pool : (i + 1) * n_pool], strict=True) if keep]
        for i in range(len(alphas))
    ]

    combos = [c for c in itertools.product(*per_track) if len(set(c)) == len(c)]
    survivors: list[Candidate] = []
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
                ok |= stat < stat.min() + MARGIN_CHI2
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
        reason=f"{len(survivors)} labellings fit all angles",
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
