"""Maximum-likelihood fix of a receiver's local origin from one round's K snapshots.

:func:`ml_fix` minimises, over the origin ``o``, every snapshot's heading offset ``psi_s`` and the
offsets of uncertain emitters (Gaussian priors from their :class:`EmitterBelief`), the whitened
sum of squared bearing residuals (``companion.estimation.solver``). Headings enter linearly, so
estimating them is the exact Schur complement of the nuisance; the returned covariance is the
inverse Fisher information of ``o`` at the solution (Gauss-Newton, i.e. the Cramer-Rao bound at
the estimate). Unbiased and efficient to within Monte Carlo error at 0.1-1 degrees
(``tests/unit/test_estimation_fix.py``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.estimation.errors import DegenerateFix, InvalidSnapshot
from companion.estimation.model import EmitterBelief, Snapshot
from companion.estimation.solver import origin_information, solve

FloatArray = NDArray[np.float64]

#: Information eigenvalue ratio (smallest / largest) below which a fix is degenerate: the
#: origin is then unobservable along one direction. The worst Table 9 single snapshot with three
#: emitters has a ratio of 4e-3, a receiver hearing only FY00 and FY01 ~1e-30.
DEGENERATE_EIGEN_RATIO = 1e-8

#: Smallest variance (m^2) a belief's covariance is floored to when whitened (1e-10 m).
_COV_FLOOR_M2 = 1e-20


@dataclass(frozen=True, eq=False)
class Fix:
    """The ML origin ``origin_xy`` (formation frame) with covariance ``cov_m2`` (2, 2).

    ``heading_rad`` (K,) the estimated heading offset of each snapshot; ``chi2`` the minimum
    whitened cost and ``dof`` its degrees of freedom (bearings - snapshots - 2); ``information``
    the Fisher information of the origin (2, 2); ``iterations`` Gauss-Newton steps.
    """

    origin_xy: FloatArray
    cov_m2: FloatArray
    heading_rad: FloatArray
    chi2: float
    dof: int
    information: FloatArray
    n_bearings: int
    iterations: int

    def position_xy(self, local_xy: ArrayLike) -> FloatArray:
        """The formation-frame position at vehicle-local ``local_xy``."""
        return self.origin_xy + np.asarray(local_xy, dtype=float)

    @property
    def rms_m(self) -> float:
        """sqrt(trace(cov)): the RMS position error the covariance predicts."""
        return float(math.sqrt(max(float(np.trace(self.cov_m2)), 0.0)))


def as_beliefs(
    emitters: Mapping[int, EmitterBelief] | Mapping[int, ArrayLike],
) -> dict[int, EmitterBelief]:
    """Accept beliefs or bare positions (then exact)."""
    out: dict[int, EmitterBelief] = {}
    for j, v in emitters.items():
        out[int(j)] = v if isinstance(v, EmitterBelief) else EmitterBelief(tuple(np.ravel(v)))
    return out


def sqrt_information(cov_m2: FloatArray) -> FloatArray:
    """S with ``S^T S = cov^-1`` (eigen-decomposition; variances floored at 1e-20 m^2)."""
    lam, vec = np.linalg.eigh(0.5 * (cov_m2 + cov_m2.T))
    lam = np.maximum(lam, _COV_FLOOR_M2)
    return (vec / np.sqrt(lam)).T


def usable_snapshots(snapshots: Sequence[Snapshot]) -> tuple[Snapshot, ...]:
    """Snapshots with at least two bearings (one bearing only fixes its own heading)."""
    return tuple(s for s in snapshots if len(s.emitters) >= 2)


def check_beliefs(snapshots: Sequence[Snapshot], beliefs: Mapping[int, EmitterBelief]) -> None:
    missing = sorted({j for s in snapshots for j in s.emitters} - set(beliefs))
    if missing:
        raise InvalidSnapshot("no belief (assumed position) for emitters", emitters=missing)


def initial_origin(
    snapshots: Sequence[Snapshot], beliefs: Mapping[int, EmitterBelief]
) -> FloatArray:
    """A starting origin from the closed-form fix (``companion.localization.locate``) of the
    snapshot with the most bearings (at least three); raises :class:`DegenerateFix`."""
    from companion.localization.locate import locate

    best = max(snapshots, key=lambda s: len(s.emitters), default=None)
    if best is None or len(best.emitters) < 3:
        raise DegenerateFix(
            "no snapshot has three bearings: give initial_origin_xy",
            bearings_per_snapshot=[len(s.emitters) for s in snapshots],
        )
    ref, *others = best.emitters
    b = dict(zip(best.emitters, best.bearings_rad, strict=True))
    alphas = [b[j] - b[ref] for j in others]
    try:
        fix = locate(beliefs[ref].xy, [beliefs[j].xy for j in others], alphas)
    except ValueError as exc:
        raise DegenerateFix(f"closed-form start failed: {exc}", emitters=best.emitters) from None
    return np.array(fix.xy) - np.array(best.local_xy)


def effective_sigma(noise_std_rad: float, floor_rad: float) -> float:
    if not (math.isfinite(noise_std_rad) and noise_std_rad >= 0):
        raise ValueError(f"noise_std_rad must be finite and >= 0, got {noise_std_rad!r}")
    return max(float(noise_std_rad), float(floor_rad))


def ml_fix(
    snapshots: Sequence[Snapshot],
    emitters: Mapping[int, EmitterBelief] | Mapping[int, ArrayLike],
    noise_std_rad: float,
    *,
    initial_origin_xy: ArrayLike | None = None,
    hover_std_m: float = 0.0,
    min_noise_std_rad: float = 1e-9,
) -> Fix:
    """ML origin of one round from its snapshots (module docstring).

    ``emitters`` maps every emitter heard to an :class:`EmitterBelief` (or a bare position,
    exact). ``hover_std_m``: each emitter's position also wanders ``N(0, hover^2 I)`` during the
    round (common to the round's snapshots). ``noise_std_rad`` 0 is floored to
    ``min_noise_std_rad``. Raises :class:`DegenerateFix` when the snapshots do not fix the origin
    (fewer than three emitters, a rank-deficient geometry) and :class:`InvalidSnapshot` for an
    emitter without a belief.
    """
    beliefs = as_beliefs(emitters)
    shots = usable_snapshots(snapshots)
    if not shots:
        raise DegenerateFix(
            "no snapshot has two bearings",
            bearings_per_snapshot=[len(s.emitters) for s in snapshots],
        )
    check_beliefs(shots, beliefs)
    sigma = effective_sigma(noise_std_rad, min_noise_std_rad)
    heard = sorted({j for s in shots for j in s.emitters})
    offset_ids = tuple(j for j in heard if not beliefs[j].exact)
    n_x = 2 + 2 * len(offset_ids)
    s_prior = np.zeros((2 * len(offset_ids), n_x))
    for i, j in enumerate(offset_ids):
        s_prior[2 * i : 2 * i + 2, 2 + 2 * i : 4 + 2 * i] = sqrt_information(beliefs[j].cov_m2)
    x0 = np.zeros(n_x)
    x0[:2] = (
        initial_origin(shots, beliefs)
        if initial_origin_xy is None
        else np.asarray(initial_origin_xy, dtype=float).reshape(2)
    )
    sol = solve(
        shots,
        {j: beliefs[j].xy for j in heard},
        sigma,
        x0,
        np.zeros(n_x),
        s_prior,
        offset_ids=offset_ids,
        hover_ids=tuple(heard) if hover_std_m > 0 else (),
        hover_std_m=hover_std_m,
    )
    info = origin_information(sol.jtj)
    lam = np.linalg.eigvalsh(info)
    if not (lam[-1] > 0 and lam[0] > DEGENERATE_EIGEN_RATIO * lam[-1]):
        raise DegenerateFix(
            "the snapshots do not fix the origin (rank-deficient information)",
            eigenvalues=lam.tolist(),
            emitters=heard,
            n_bearings=sol.n_bearings,
        )
    cov = np.linalg.inv(info)
    return Fix(
        origin_xy=sol.x[:2].copy(),
        cov_m2=0.5 * (cov + cov.T),
        heading_rad=sol.heading_rad,
        chi2=sol.cost,
        dof=sol.n_bearings - sol.n_snapshots - 2,
        information=info,
        n_bearings=sol.n_bearings,
        iterations=sol.iterations,
    )
