"""The paper's hierarchical emitter identification (§4.2.1-4.2.4, Fig. 12).

1. First unknown emitter FY0X1 (the third emitter): look its angle ``alpha2`` up in the interval
   database (Table 8 for the assumed deviation). One interval -> X1 is known; locate with
   :func:`trilaterate` (``alpha1``, ``alpha2``, X1).
2. In an overlap band (two intervals, e.g. [55.9, 60.5] deg: X1 in {Y-1, Y-2}) use the second
   unknown emitter's angle ``alpha3`` the same way (§4.2.3).
3. Still ambiguous (X1 + X2 = 2Y, Eq. 17: ``alpha1`` cannot separate the two cases, Fig. 11): use
   the third unknown emitter ``alpha4`` (§4.2.4), which the paper shows is never ambiguous.

Once one track is identified and the receiver located, the remaining tracks are labelled by the
candidate whose predicted angle at the fix matches the measured one (ours; the paper only needs
the position). Nothing is guessed: an unresolved track is reported with its candidates.

Noise (``noise_std_rad``, per bearing; ours, the paper gives no rule): the intervals are widened
by ``N_SIGMA`` times the std of one angle (``sigma*sqrt(2)``). Matching a predicted angle at the
two-angle fix is then unsafe (that fix can be tens of metres off at 1-2 deg where the receiver is
near the circle through FY00, FY01 and FY0X), so the angles are tested together instead, with the
all-angles method's exact test (``identification.disk_min_chi2``: the smallest correlated χ² over
the deviation disk, at most chi2(n) at the truth): the level-1 emitter must explain ``alpha1`` too
(else the next track is tried), and each remaining track is labelled with the candidate (of its
widened intervals) that, with ``alpha1`` and the tracks labelled so far, passes the chi2
``1 - SIGNIFICANCE`` quantile, provided every other candidate is worse by ``MARGIN_CHI2``
(:func:`_label_by_chi2`). Noise-free, all of this is as before (1e-7 rad tolerances).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping

import numpy as np
from scipy.stats import chi2

from companion.localization.angle_table import (
    DeviationIntervals,
    deviation_intervals,
    emitter_at_offset,
    require_circle,
)
from companion.localization.errors import DegenerateGeometry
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
from companion.localization.locate import linear_start
from companion.localization.trilateration import trilaterate
from protocol.geometry import PAPER_FORMATION, Formation, bearing_angle, polar_to_xy, wrap_pi

#: With stated noise: the probability with which each test may reject the true emitter (the
#: interval lookup and the χ² tests alike; see docs/localization.md for the choice).
SIGNIFICANCE = 1e-6
#: Interval tolerance for rounding, and the number of angle-noise sigmas the intervals are widened
#: by: the two-sided normal 1 - SIGNIFICANCE quantile (4.89; it was 4, i.e. 6.3e-5).
ROUNDING_TOL_RAD = 1e-9
N_SIGMA = math.sqrt(float(chi2.ppf(1.0 - SIGNIFICANCE, 1)))

_INTERVAL_CACHE: dict[tuple[Formation, float], DeviationIntervals] = {}


def cached_intervals(formation: Formation, deviation_m: float) -> DeviationIntervals:
    key = (formation, float(deviation_m))
    if key not in _INTERVAL_CACHE:
        _INTERVAL_CACHE[key] = deviation_intervals(formation, deviation_m)
    return _INTERVAL_CACHE[key]


def candidate_emitters(
    formation: Formation,
    intervals: DeviationIntervals,
    receiver: int,
    alpha_rad: float,
    tol_rad: float,
) -> tuple[int, ...]:
    """Emitters FY0X (not FY01, not the receiver) whose Table 8 interval holds ``alpha_rad``."""
    ids = (
        emitter_at_offset(formation, receiver, k)
        for k in intervals.candidate_offsets(alpha_rad, tol_rad)
    )
    return tuple(sorted(x for x in ids if x != 1))


def _fix(
    formation: Formation, obs: AngleObservation, alpha: float, emitter: int
) -> tuple[float, float] | None:
    try:
        rho, theta = trilaterate(obs.alpha1_rad, alpha, emitter, formation)
    except DegenerateGeometry:
        return None
    xy = polar_to_xy(rho, theta)
    return float(xy[0]), float(xy[1])


def track_chi2(
    formation: Formation,
    obs: AngleObservation,
    alphas_rad: tuple[float, ...],
    emitters: tuple[tuple[int, ...], ...],
    deviation_m: float,
    noise_std_rad: float,
) -> np.ndarray:
    """Disk χ² (``disk_min_chi2``) of ``alpha1`` plus ``alphas_rad`` read as the emitters of each
    row of ``emitters``: how well the best point within ``deviation_m`` explains them."""
    ref = formation.desired_xy(0)
    em = np.stack([np.stack([formation.desired_xy(k) for k in (1, *row)]) for row in emitters])
    al = np.tile(np.array([obs.alpha1_rad, *alphas_rad]), (len(emitters), 1))
    start = linear_start(ref, em, al)[0]
    centre = formation.desired_xy(obs.receiver)
    return disk_min_chi2(ref, em, al, start, centre, deviation_m, noise_std_rad)


def _label_by_chi2(
    formation: Formation,
    obs: AngleObservation,
    intervals: DeviationIntervals,
    cands: dict[int, tuple[int, ...]],
    first: tuple[int, float, int],
    tol: float,
    deviation_m: float,
    noise_std_rad: float,
) -> tuple[list[tuple[int, int]], list[tuple[int, tuple[int, ...]]]]:
    """With stated noise: label the tracks other than ``first`` (track, alpha, emitter).

    A track's candidates are the emitters whose widened Table 8 interval holds its angle; each is
    tested with ``track_chi2`` on ``alpha1``, the labelled tracks' angles and its own, against the
    chi2 ``1 - SIGNIFICANCE`` quantile. Exactly one passing, and every other worse by
    ``MARGIN_CHI2``, labels the track, which then joins the angles the remaining ones are tested
    with; passes repeat until none is settled. Returns ``(labels, unresolved)``.
    """
    known = [first]
    todo = [(t2, a2) for t2, a2 in obs.unknown if t2 != first[0]]
    fits_of: dict[int, tuple[int, ...]] = {}
    progress = True
    while todo and progress:
        progress = False
        for t2, a2 in list(todo):
            used = {k for _, _, k in known}
            found = cands.get(t2) or candidate_emitters(formation, intervals, obs.receiver, a2, tol)
            pool = tuple(k for k in found if k not in used)
            angles = (*(ak for _, ak, _ in known), a2)
            rows = tuple((*(k for _, _, k in known), k2) for k2 in pool)
            stat = (
                track_chi2(formation, obs, angles, rows, deviation_m, noise_std_rad)
                if pool
                else np.zeros(0)
            )
            q = chi2.ppf(1.0 - SIGNIFICANCE, len(angles) + 1)
            best = float(stat.min()) if pool else math.inf
            fits = tuple(
                k
                for k, c in sorted(zip(pool, stat, strict=True), key=lambda kc: kc[1])
                if best <= q and (c <= q or c < best + MARGIN_CHI2)
            )
            fits_of[t2] = fits or pool
            if len(fits) == 1:
                known.append((t2, a2, fits[0]))
                todo.remove((t2, a2))
                progress = True
    return [(t2, k) for t2, _, k in known], [(t2, fits_of[t2]) for t2, _ in todo]


def identify_hierarchical(
    obs: AngleObservation,
    formation: Formation = PAPER_FORMATION,
    deviation_m: float = DEFAULT_DEVIATION_M,
    noise_std_rad: float = 0.0,
    max_unknown: int = 3,
) -> Identification:
    """Fig. 12 on a validated observation; uses at most ``max_unknown`` tracks, in given order.

    Circles only (Tables 7-8): :class:`protocol.geometry.NotACircle` for other formations."""
    require_circle(formation, "identify_hierarchical")
    sigma = alpha_noise_std(noise_std_rad)
    tol = ROUNDING_TOL_RAD + N_SIGMA * sigma
    intervals = cached_intervals(formation, deviation_m)
    y = obs.receiver
    desired = formation.desired_xy(y)
    tracks = obs.unknown[:max_unknown]
    cands = {t: candidate_emitters(formation, intervals, y, a, tol) for t, a in tracks}
    alpha_of = dict(tracks)

    for level, (t, a) in enumerate(tracks, start=1):
        if len(cands[t]) != 1:
            continue
        x = cands[t][0]
        xy = _fix(formation, obs, a, x)
        if xy is None:
            continue
        if sigma > 0.0:
            stat_x = track_chi2(formation, obs, (a,), ((x,),), deviation_m, noise_std_rad)[0]
            if stat_x > chi2.ppf(1.0 - SIGNIFICANCE, 2):
                cands[t] = ()  # no point within the deviation explains alpha1 with FY0X
                continue
        labels = [(t, x)]
        unresolved = []
        p = np.array(xy)
        label_tol = 1e-7 + 2.0 * N_SIGMA * sigma
        if sigma > 0.0:
            labels, unresolved = _label_by_chi2(
                formation, obs, intervals, cands, (t, a, x), tol, deviation_m, noise_std_rad
            )
        for t2, a2 in () if sigma > 0.0 else obs.unknown:
            if t2 == t:
                continue
            pool = cands.get(t2) or candidate_emitters(formation, intervals, y, a2, tol)
            fits = [
                k
                for k in pool
                if k != x
                and abs(float(wrap_pi(bearing_angle(p, np.zeros(2), formation.desired_xy(k)) - a2)))
                <= label_tol
            ]
            if len(fits) == 1:
                labels.append((t2, fits[0]))
            else:
                unresolved.append((t2, tuple(fits or pool)))
        dist = float(math.dist(xy, desired))
        return Identification(
            status="identified",
            method="hierarchical",
            receiver=y,
            labels=tuple(sorted(labels)),
            position_xy=xy,
            used_tracks=(t,),
            candidates=(Candidate(((t, x),), xy, 0.0, dist),),
            reason=f"track {t} (unknown emitter {level}) fits one Table 8 interval: FY0{x}",
            unresolved=tuple(unresolved),
        )

    if any(len(c) == 0 for c in cands.values()) and all(len(c) != 1 for c in cands.values()):
        empty = [t for t, c in cands.items() if not c]
        return Identification(
            status="inconsistent",
            method="hierarchical",
            receiver=y,
            labels=(),
            position_xy=None,
            used_tracks=(),
            candidates=(),
            reason=f"tracks {empty} fit no interval for a {deviation_m} m deviation"
            + (" (or none that also explains alpha1)" if sigma > 0.0 else ""),
            unresolved=tuple((t, c) for t, c in cands.items()),
        )
    # Ambiguous: list every distinct labelling of the examined tracks, fixed with the first one.
    out = []
    t0 = tracks[0][0]
    for combo in itertools.product(*(cands[t] for t, _ in tracks)):
        if len(set(combo)) != len(combo):
            continue
        xy = _fix(formation, obs, alpha_of[t0], combo[0])
        dist = None if xy is None else float(math.dist(xy, desired))
        out.append(
            Candidate(tuple(zip((t for t, _ in tracks), combo, strict=True)), xy, None, dist)
        )
    return Identification(
        status="ambiguous",
        method="hierarchical",
        receiver=y,
        labels=shared_labels([t for t, _ in tracks], out),
        position_xy=None,
        used_tracks=tuple(t for t, _ in tracks),
        candidates=tuple(out),
        reason=(
            f"every examined track ({len(tracks)}) lies in an overlap band of Table 8 "
            f"for a {deviation_m} m deviation"
        ),
        unresolved=tuple((t, cands[t]) for t, _ in tracks),
    )


def identify(
    receiver: int,
    bearing_fy00_rad: float,
    bearing_fy01_rad: float,
    unknown_bearings_rad: Mapping[int, float],
    formation: Formation = PAPER_FORMATION,
    deviation_m: float = DEFAULT_DEVIATION_M,
    noise_std_rad: float = 0.0,
) -> Identification:
    """The paper's hierarchical method from raw body-frame bearings.

    ``unknown_bearings_rad`` maps each track (signal slot) of an unnamed emitter to its bearing;
    the order of the mapping is the order tracks are examined (Fig. 12).
    """
    obs = observation_from_bearings(
        formation, receiver, bearing_fy00_rad, bearing_fy01_rad, unknown_bearings_rad
    )
    return identify_hierarchical(obs, formation, deviation_m, noise_std_rad)


def identify_from_alphas(
    receiver: int,
    alpha1_rad: float,
    unknown_alphas_rad: Mapping[int, float],
    formation: Formation = PAPER_FORMATION,
    deviation_m: float = DEFAULT_DEVIATION_M,
    noise_std_rad: float = 0.0,
) -> Identification:
    """The paper's hierarchical method from bearing angles (alpha measured from FY00's line)."""
    obs = observation_from_alphas(formation, receiver, alpha1_rad, unknown_alphas_rad)
    return identify_hierarchical(obs, formation, deviation_m, noise_std_rad)
