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

Noise (``noise_std_rad``, per bearing): the intervals are widened by ``N_SIGMA`` times the std of
one angle (``sigma*sqrt(2)``). The match of a remaining track is a z-test whose variance carries
the fix's own error: the predicted angle at the two-angle fix depends on the noise of FY00, FY01
and the identified track's bearings, the measured one on FY00's and the track's (see
:func:`angle_z2`); a track is labelled only if exactly one candidate passes (``z^2 <= N_SIGMA^2``)
and every other is worse by ``MARGIN_CHI2``. Noise-free, the match is the fixed 1e-7 rad tolerance.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping

import numpy as np

from companion.localization.angle_table import (
    DeviationIntervals,
    deviation_intervals,
    emitter_at_offset,
)
from companion.localization.errors import DegenerateGeometry
from companion.localization.identification import (
    DEFAULT_DEVIATION_M,
    MARGIN_CHI2,
    AngleObservation,
    Candidate,
    Identification,
    alpha_noise_std,
    observation_from_alphas,
    observation_from_bearings,
    shared_labels,
)
from companion.localization.locate import _predicted
from companion.localization.trilateration import trilaterate
from protocol.geometry import PAPER_FORMATION, Formation, bearing_angle, polar_to_xy, wrap_pi

#: Interval tolerance for rounding, and the number of noise sigmas the intervals are widened by.
ROUNDING_TOL_RAD = 1e-9
N_SIGMA = 4.0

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


def angle_z2(
    formation: Formation,
    fix_xy: np.ndarray,
    emitter: int,
    candidates: tuple[int, ...] | list[int],
    alpha_rad: float,
    noise_std_rad: float,
) -> np.ndarray:
    """z^2 of ``alpha_rad`` (a track's measured angle) against each candidate's predicted angle at
    the two-angle fix ``fix_xy`` (from ``alpha1`` and FY0``emitter``'s angle).

    Linearised: the fix moves by ``J2^-1 (d alpha1, d alpha_X)``, so the difference
    ``predicted - measured`` is ``c1 (n1 - n0) + c2 (nX - n0) - (nk - n0)`` in the bearing noises
    ``n`` (``(c1, c2) = grad alpha_k^T J2^-1``) with variance
    ``sigma^2 ((c1 + c2 - 1)^2 + c1^2 + c2^2 + 1)``. inf where the fix is singular.
    """
    ref = formation.desired_xy(0)
    em = np.stack([formation.desired_xy(k) for k in (1, emitter, *candidates)])
    pred, jac = _predicted(np.asarray(fix_xy, dtype=float)[None], ref, em[None])
    j2 = jac[0, :2]
    det = float(j2[0, 0] * j2[1, 1] - j2[0, 1] * j2[1, 0])
    if not (math.isfinite(det) and det != 0.0):
        return np.full(len(candidates), np.inf)
    c = jac[0, 2:] @ np.linalg.inv(j2)
    var = noise_std_rad**2 * ((c.sum(axis=1) - 1.0) ** 2 + (c**2).sum(axis=1) + 1.0)
    d = wrap_pi(pred[0, 2:] - alpha_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        z2 = d**2 / var
    return np.where(np.isfinite(z2), z2, np.inf)


def identify_hierarchical(
    obs: AngleObservation,
    formation: Formation = PAPER_FORMATION,
    deviation_m: float = DEFAULT_DEVIATION_M,
    noise_std_rad: float = 0.0,
    max_unknown: int = 3,
) -> Identification:
    """Fig. 12 on a validated observation; uses at most ``max_unknown`` tracks, in given order."""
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
        labels = [(t, x)]
        unresolved = []
        p = np.array(xy)
        label_tol = 1e-7 + 2.0 * N_SIGMA * sigma
        for t2, a2 in obs.unknown:
            if t2 == t:
                continue
            if sigma > 0.0:
                pool = tuple(k for k in formation.non_reference_ids if k not in (y, x))
                z2 = angle_z2(formation, p, x, pool, a2, noise_std_rad)
                best = float(z2.min())
                fits = [
                    k
                    for k, z in sorted(zip(pool, z2, strict=True), key=lambda kz: kz[1])
                    if best <= N_SIGMA**2 and (z <= N_SIGMA**2 or z < best + MARGIN_CHI2)
                ]
            else:
                pool = cands.get(t2) or candidate_emitters(formation, intervals, y, a2, tol)
                fits = [
                    k
                    for k in pool
                    if k != x
                    and abs(
                        float(wrap_pi(bearing_angle(p, np.zeros(2), formation.desired_xy(k)) - a2))
                    )
                    <= label_tol
                ]
            if len(fits) == 1:
                labels.append((t2, fits[0]))
            else:
                unresolved.append((t2, tuple(fits or pool)))
        taken = [k for _, k in labels]
        if len(set(taken)) < len(taken):  # two tracks matched one emitter: neither is settled
            twice = {k for k in taken if taken.count(k) > 1}
            unresolved += [(t2, (k,)) for t2, k in labels[1:] if k in twice]
            labels = [(t2, k) for t2, k in labels if t2 == t or k not in twice]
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
            reason=f"tracks {empty} fit no interval for a {deviation_m} m deviation",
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
