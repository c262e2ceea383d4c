"""Result types, input handling and the noise model shared by the two emitter-identification
methods (:func:`angle_chi2`, :func:`disk_min_chi2`: see docs/localization.md, "Identification
under bearing noise")."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from companion.localization.errors import DuplicateEmitter
from companion.localization.locate import _predicted
from companion.localization.validation import check_angle, check_receiver
from protocol.geometry import TWO_PI, Formation, wrap_2pi, wrap_pi

Status = Literal["identified", "ambiguous", "inconsistent"]

#: Default assumed maximum deviation of a receiver from its desired place (paper: 20 % of R).
DEFAULT_DEVIATION_M = 20.0
#: Decision rule under stated noise (both methods): a unique answer must beat the runner-up by
#: this much χ² (a likelihood ratio of exp(2) ~ 7.4), otherwise the result is ambiguous.
MARGIN_CHI2 = 4.0
#: Boundary samples of the deviation circle, then ``REFINE_LEVELS`` finer grids of
#: ``REFINE_SAMPLES`` around the best one, and Gauss-Newton steps inside (:func:`disk_min_chi2`).
BOUNDARY_SAMPLES = 128
REFINE_SAMPLES = 17
REFINE_LEVELS = 2
GLS_STEPS = 8


@dataclass(frozen=True)
class Candidate:
    """One labelling hypothesis: ``labels`` are ``(track, emitter id)`` pairs."""

    labels: tuple[tuple[int, int], ...]
    position_xy: tuple[float, float] | None
    residual_rad: float | None = None
    distance_m: float | None = None  # from the receiver's desired place


@dataclass(frozen=True)
class Identification:
    """What an identification method concluded. It never guesses silently:

    * ``identified``: ``labels`` names the emitter of each resolved track and ``position_xy`` is
      the receiver's fix (formation frame) from ``used_tracks`` plus FY00 and FY01;
    * ``ambiguous``: ``candidates`` lists every hypothesis that fits (``labels`` holds only the
      tracks on which all candidates agree, ``position_xy`` is None);
    * ``inconsistent``: no hypothesis fits (receiver outside the assumed deviation, bad data).
    """

    status: Status
    method: str
    receiver: int
    labels: tuple[tuple[int, int], ...]
    position_xy: tuple[float, float] | None
    used_tracks: tuple[int, ...]
    candidates: tuple[Candidate, ...]
    reason: str
    unresolved: tuple[tuple[int, tuple[int, ...]], ...] = field(default=())

    @property
    def identified(self) -> bool:
        return self.status == "identified"

    def label_of(self, track: int) -> int | None:
        for t, k in self.labels:
            if t == track:
                return k
        return None

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (for ``CompanionStatus.identification``)."""
        return {
            "status": self.status,
            "method": self.method,
            "receiver": self.receiver,
            "labels": {str(t): k for t, k in self.labels},
            "position_xy": list(self.position_xy) if self.position_xy else None,
            "used_tracks": list(self.used_tracks),
            "candidates": [
                {
                    "labels": {str(t): k for t, k in c.labels},
                    "position_xy": list(c.position_xy) if c.position_xy else None,
                    "residual_rad": c.residual_rad,
                    "distance_m": c.distance_m,
                }
                for c in self.candidates
            ],
            "reason": self.reason,
        }


@dataclass(frozen=True)
class AngleObservation:
    """Validated input: ``alpha1`` (FY00->FY01) and ``(track, alpha)`` of each unknown emitter."""

    receiver: int
    alpha1_rad: float
    unknown: tuple[tuple[int, float], ...]


def observation_from_alphas(
    formation: Formation, receiver: int, alpha1_rad: float, unknown_alphas_rad: Mapping[int, float]
) -> AngleObservation:
    y = check_receiver(formation, receiver)
    a1 = check_angle("alpha1_rad", alpha1_rad)
    if not unknown_alphas_rad:
        raise ValueError("no unknown-emitter angles given (need at least one track)")
    unknown = []
    for track, a in unknown_alphas_rad.items():
        if isinstance(track, bool) or not isinstance(track, int):
            raise ValueError(f"track must be an int, got {track!r}")
        unknown.append((track, float(wrap_2pi(check_angle(f"alpha of track {track}", a)))))
    n_unknown = len(formation.non_reference_ids) - 1  # every drone but FY00, FY01, the receiver
    if len(unknown) > n_unknown:
        raise DuplicateEmitter(
            [t for t, _ in unknown],
            f"cannot all be distinct: only {n_unknown} unknown emitters exist",
        )
    return AngleObservation(y, float(wrap_2pi(a1)), tuple(unknown))


def observation_from_bearings(
    formation: Formation,
    receiver: int,
    bearing_fy00_rad: float,
    bearing_fy01_rad: float,
    unknown_bearings_rad: Mapping[int, float],
) -> AngleObservation:
    """Body-frame bearings (unknown common offset, counter-clockwise) to bearing angles."""
    b0 = check_angle("bearing_fy00_rad", bearing_fy00_rad)
    b1 = check_angle("bearing_fy01_rad", bearing_fy01_rad)
    alphas = {
        t: float(wrap_2pi(check_angle(f"bearing of track {t}", b) - b0))
        for t, b in unknown_bearings_rad.items()
    }
    return observation_from_alphas(formation, receiver, float(wrap_2pi(b1 - b0)), alphas)


def shared_labels(
    tracks: tuple[int, ...] | list[int], candidates: tuple[Candidate, ...] | list[Candidate]
) -> tuple[tuple[int, int], ...]:
    """The ``(track, emitter)`` labels every candidate agrees on (``candidates[i].labels`` are in
    ``tracks`` order): what an ambiguous identification still settles."""
    common = []
    for i, t in enumerate(tracks):
        values = {c.labels[i][1] for c in candidates}
        if len(values) == 1:
            common.append((t, values.pop()))
    return tuple(common)


def alpha_noise_std(noise_std_rad: float) -> float:
    """Std of a bearing *angle* (difference of two bearings) for a per-bearing noise std.

    This is the marginal std of one angle. Angles of one observation are correlated (each carries
    FY00's bearing noise): use :func:`angle_chi2` for a joint test, not this std per angle.
    """
    if not (math.isfinite(noise_std_rad) and noise_std_rad >= 0):
        raise ValueError(f"noise_std_rad must be finite and >= 0, got {noise_std_rad!r}")
    return math.sqrt(2.0) * noise_std_rad


def angle_chi2(residuals_rad: np.ndarray, noise_std_rad: float) -> np.ndarray:
    """Mahalanobis χ² of bearing-angle residuals (last axis: the ``n`` angles of one observation).

    The angles are ``alpha_j = b_j - b_0`` with independent per-bearing noise of std ``sigma``, so
    their covariance is ``sigma^2 (I + 1 1^T)`` (std ``sigma*sqrt(2)`` each, correlation 1/2 through
    FY00's shared bearing) and its inverse ``(I - 1 1^T / (n + 1)) / sigma^2``:
    ``chi2 = (sum r^2 - (sum r)^2 / (n + 1)) / sigma^2``. At the true position it is exactly
    chi2(n)-distributed (Gaussian bearings); treating the angles as independent with std
    ``sigma*sqrt(2)`` (``sum r^2 / (2 sigma^2)``) is not.
    """
    r = np.asarray(residuals_rad, dtype=float)
    n = r.shape[-1]
    return (np.sum(r * r, axis=-1) - np.sum(r, axis=-1) ** 2 / (n + 1)) / noise_std_rad**2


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
    ``BOUNDARY_SAMPLES`` samples of the circle refined twice by finer local grids. Any error only
    makes the result larger than the true minimum (it is the χ² at a point of the disk).
    """
    ref = np.asarray(reference_xy, dtype=float)
    em = np.asarray(emitter_xys, dtype=float)
    al = np.asarray(alphas_rad, dtype=float)
    c = np.asarray(centre_xy, dtype=float)
    p_in, c_in = _gls(ref, em, al, np.asarray(start_xy, dtype=float), noise_std_rad)
    inside = np.hypot(*(p_in - c).T) <= radius_m
    best = np.where(inside, c_in, np.inf)
    if not radius_m >= 0.0:  # a negative (or NaN) deviation: no point qualifies
        return np.full(len(al), np.inf)
    if radius_m == 0.0:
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
    centre_t, half = theta[i], TWO_PI / BOUNDARY_SAMPLES
    for _ in range(REFINE_LEVELS):  # a finer grid around the best sample, twice
        local = centre_t[:, None] + np.linspace(-half, half, REFINE_SAMPLES)[None]
        f = _chi2_at(on_circle(local), ref, em, al, noise_std_rad)
        j = np.argmin(f, axis=1)
        edge = np.minimum(edge, f[np.arange(len(al)), j])
        centre_t, half = local[np.arange(len(al)), j], 2.0 * half / (REFINE_SAMPLES - 1)
    return np.minimum(best, edge)
