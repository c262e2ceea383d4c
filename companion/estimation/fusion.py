"""Fusion across rounds: a Gaussian on the receiver's local origin, updated by each round.

State: the formation-frame position ``o`` of the vehicle's local origin (its start) and its
covariance (:class:`OriginEstimate`). ``o`` is constant when LOCAL_POSITION_NED is exact, a
random walk of ``odometry_drift_m`` per round otherwise. The drone's own displacement links the
rounds exactly: every snapshot is taken at a known local position, so every round's likelihood
is a function of the same ``o``.

One round (:func:`fuse_round`):

1. predict: ``cov += odometry_drift_m^2 I``;
2. prior on ``x = [o, d_j...]`` (``d_j`` the offsets of this round's uncertain emitters from
   their assumed places): mean ``[o_hat, 0]``, covariance from a :class:`JointPrior` (the
   formation covariance model, :mod:`companion.estimation.network`, which carries the
   correlation between this drone's error and its emitters'), or, without one, the emitters'
   belief covariances as independent of ``o``. The origin block is widened if this drone's own
   covariance says it knows less than the model (a rejected round, a reset);
3. solve the MAP of the prior and the round's snapshots (``companion.estimation.solver``) and,
   apart, the round's likelihood alone (flat prior on ``o``);
4. consistency: ``chi2_round`` (the likelihood's minimum, ``bearings - snapshots - rank`` dof;
   with no redundancy an exact fit must still exist) tests the bearings against each other: a
   failure that passes with one emitter dropped is a wrong track (another drone's bearing under
   this emitter's label; FY00 and FY01 are never mislabelled) and that emitter's bearings are
   dropped. ``chi2_innovation = cost_MAP - cost_round`` (dof = rank of the round's information
   on ``o``) and the MAP's whole cost test the round against the prior;
5. a round that fails is not fused, but its FY00/FY01 bearings are if they agree with the prior
   ("partial"); its round-alone fix is kept (``OriginEstimate.pending``). When the last
   ``reset_after`` rejected rounds agree with each other (chi-square of their fixes about their
   mean), the prior is what is wrong: it is widened to ``reset_std_m`` and the round fused
   ("reset"). Rejected rounds that disagree among themselves were outliers and reset nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.estimation.errors import DegenerateFix, InvalidSnapshot
from companion.estimation.fix import (
    as_beliefs,
    check_beliefs,
    effective_sigma,
    initial_origin,
    usable_snapshots,
)
from companion.estimation.information import linearisation_variance_m2
from companion.estimation.model import EmitterBelief, JointPrior, Snapshot
from companion.estimation.solver import Solution, origin_information, solve
from protocol.geometry import Formation
from protocol.ids import REFERENCE_IDS

FloatArray = NDArray[np.float64]

#: Relative eigenvalue of the round's information on ``o`` above which a direction counts as
#: observed (rank of the innovation test).
_RANK_RATIO = 1e-8

STATUSES = ("fused", "partial", "rejected", "reset", "no_data")


def chi2_survival(x: float, dof: int) -> float:
    """P(chi2_dof > x) for an integer ``dof`` >= 1, exact (no scipy: a daemon's first round
    should not pay its 1 s import): ``Q(x; 1) = erfc(sqrt(x/2))``, ``Q(x; 2) = exp(-x/2)`` and
    ``Q(x; k + 2) = Q(x; k) + (x/2)^(k/2) exp(-x/2) / Gamma(k/2 + 1)``."""
    if x <= 0:
        return 1.0
    half = 0.5 * x
    if dof % 2:
        q, k = math.erfc(math.sqrt(half)), 1
    else:
        q, k = math.exp(-half), 2
    while k < dof:
        q += math.exp((0.5 * k) * math.log(half) - half - math.lgamma(0.5 * k + 1.0))
        k += 2
    return min(q, 1.0)


@lru_cache(maxsize=256)
def chi2_gate(dof: int, probability: float) -> float:
    """The ``probability`` quantile of a chi-square with ``dof`` degrees of freedom (bisection
    on :func:`chi2_survival`, to 1e-10 relative); ``inf`` for ``dof`` <= 0."""
    if dof <= 0:
        return math.inf
    tail = 1.0 - probability
    lo, hi = 0.0, max(1.0, float(dof))
    while chi2_survival(hi, dof) > tail:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_survival(mid, dof) > tail:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-10 * hi:
            break
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class EstimatorConfig:
    """What the estimator assumes (SI units).

    ``noise_std_rad`` the bearing noise (configured; 0 is floored to ``min_noise_std_rad``);
    ``hover_std_m`` each emitter's position wander per round (per axis), used when no
    :class:`JointPrior` is given (the network model carries it otherwise); ``odometry_drift_m``
    the random walk of the local origin per round (per axis); ``gate_probability`` the
    chi-square gates; ``reset_after`` consecutive rejections before the prior is widened to
    ``reset_std_m``; ``robust`` enables dropping a wrong-track emitter (any but
    ``trusted_emitters``, whose labels the sensor always gives: FY00, FY01);
    ``linearisation_factor`` scales the offset variance that covers linearisation errors
    (:func:`companion.estimation.information.linearisation_variance_m2`; 0 disables).
    """

    noise_std_rad: float = 0.0
    min_noise_std_rad: float = 1e-9
    hover_std_m: float = 0.0
    odometry_drift_m: float = 0.0
    gate_probability: float = 0.9999
    reset_after: int = 3
    reset_std_m: float = 10.0
    robust: bool = True
    linearisation_factor: float = 1.0
    trusted_emitters: tuple[int, ...] = REFERENCE_IDS

    def __post_init__(self) -> None:
        for name in ("noise_std_rad", "hover_std_m", "odometry_drift_m", "linearisation_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        for name in ("min_noise_std_rad", "reset_std_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not 0.5 < self.gate_probability < 1.0:
            raise ValueError(f"gate_probability must be in (0.5, 1), got {self.gate_probability}")
        if self.reset_after < 1:
            raise ValueError(f"reset_after must be >= 1, got {self.reset_after}")

    @property
    def sigma_rad(self) -> float:
        return effective_sigma(self.noise_std_rad, self.min_noise_std_rad)


@dataclass(frozen=True, eq=False)
class OriginEstimate:
    """The fused state: ``origin_xy`` (2,), the estimated formation-frame position of the
    vehicle's local origin, with covariance ``cov_m2`` (2, 2); ``rounds_fused``,
    ``rejected_in_row`` and ``last_round`` its history; ``pending`` the round-alone fixes
    ``(origin_xy, information)`` of the rounds rejected since the last accepted one (the
    evidence a reset needs)."""

    origin_xy: FloatArray
    cov_m2: FloatArray
    rounds_fused: int = 0
    rejected_in_row: int = 0
    last_round: int | None = None
    pending: tuple[tuple[FloatArray, FloatArray], ...] = ()

    def __post_init__(self) -> None:
        o = np.array(self.origin_xy, dtype=float).reshape(-1)
        c = np.array(self.cov_m2, dtype=float)
        if o.shape != (2,) or c.shape != (2, 2):
            raise ValueError(f"OriginEstimate needs origin (2,) and cov (2, 2), got {o}, {c}")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(c))):
            raise ValueError("OriginEstimate must be finite")
        o.setflags(write=False)
        c = 0.5 * (c + c.T)
        c.setflags(write=False)
        object.__setattr__(self, "origin_xy", o)
        object.__setattr__(self, "cov_m2", c)

    @property
    def rms_m(self) -> float:
        """sqrt(trace(cov)): the RMS error the covariance predicts."""
        return float(math.sqrt(max(float(np.trace(self.cov_m2)), 0.0)))

    def position_xy(self, local_xy: ArrayLike) -> FloatArray:
        """Estimated formation-frame position at vehicle-local ``local_xy``."""
        return self.origin_xy + np.asarray(local_xy, dtype=float)

    def nees(self, true_origin_xy: ArrayLike) -> float:
        """Normalised estimation error squared of the origin (chi-square, 2 dof, if consistent)."""
        e = self.origin_xy - np.asarray(true_origin_xy, dtype=float)
        return float(e @ np.linalg.solve(self.cov_m2, e))

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary."""
        return {
            "origin_xy": self.origin_xy.tolist(),
            "cov_m2": self.cov_m2.tolist(),
            "rms_m": self.rms_m,
            "rounds_fused": self.rounds_fused,
            "rejected_in_row": self.rejected_in_row,
            "last_round": self.last_round,
        }


def initial_estimate(origin_xy: ArrayLike, std_m: float) -> OriginEstimate:
    """A prior ``N(origin_xy, std_m^2 I)`` on the local origin."""
    o = np.asarray(origin_xy, dtype=float).reshape(2)
    if not (math.isfinite(std_m) and std_m > 0) or not np.all(np.isfinite(o)):
        raise ValueError(f"initial estimate needs a finite origin and std_m > 0, got {o}, {std_m}")
    return OriginEstimate(origin_xy=o, cov_m2=np.eye(2) * std_m**2)


def initial_estimate_at_desired(
    formation: Formation, uav: int, local_xy: ArrayLike = (0.0, 0.0), std_m: float = 10.0
) -> OriginEstimate:
    """The companion's prior before any bearing (paper assumption 1: near its desired place):
    ``o ~ N(desired_xy - local_xy, std_m^2 I)``."""
    return initial_estimate(
        formation.desired_xy(uav) - np.asarray(local_xy, dtype=float).reshape(2), std_m
    )


@dataclass(frozen=True, eq=False)
class FusionResult:
    """One round's outcome: the new ``estimate`` and what happened.

    ``status``: "fused", "partial" (the round disagreed; only its FY00/FY01 bearings were
    fused), "rejected" (estimate = prior after the predict step), "reset" (the prior was
    widened and the round fused), "no_data" (no snapshot with two bearings).
    ``chi2_round``/``dof_round`` the round's internal consistency,
    ``chi2_innovation``/``dof_innovation`` its agreement with the prior; ``dropped_emitters``
    emitters whose bearings were rejected as a wrong track; ``reason`` a human-readable why.
    """

    estimate: OriginEstimate
    status: str
    reason: str = ""
    chi2_round: float | None = None
    dof_round: int = 0
    chi2_innovation: float | None = None
    dof_innovation: int = 0
    dropped_emitters: tuple[int, ...] = ()

    @property
    def accepted(self) -> bool:
        """Did the estimate take (some of) the round in?"""
        return self.status in ("fused", "partial", "reset")


@dataclass(frozen=True, eq=False)
class _Prior:
    """The MAP prior of one attempt: offsets for ``ids``, covariance ``cov`` of ``[o, d...]``."""

    ids: tuple[int, ...]
    cov: FloatArray


@dataclass(frozen=True, eq=False)
class _Attempt:
    shots: tuple[Snapshot, ...]
    full: Solution
    chi2_round: float
    dof_round: int
    chi2_innovation: float
    dof_innovation: int
    round_origin: FloatArray  # the round alone: ML origin and its information
    round_info: FloatArray


def _sqrt_info(cov: FloatArray) -> FloatArray:
    """S with ``S^T S = cov^-1`` (diagonally scaled eigen-decomposition, floored)."""
    d = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    corr = cov / d[:, None] / d[None, :]
    lam, vec = np.linalg.eigh(0.5 * (corr + corr.T))
    lam = np.maximum(lam, 1e-15 * max(float(lam[-1]), 1e-300))
    return (vec / np.sqrt(lam)).T / d[None, :]


def _pos_part(a: FloatArray) -> FloatArray:
    lam, vec = np.linalg.eigh(0.5 * (a + a.T))
    return (vec * np.maximum(lam, 0.0)) @ vec.T


def _prior(
    est: OriginEstimate,
    beliefs: Mapping[int, EmitterBelief],
    heard: list[int],
    joint: JointPrior | None,
    cfg: EstimatorConfig,
) -> _Prior:
    hover2 = cfg.hover_std_m**2 if joint is None else 0.0
    lin = cfg.linearisation_factor > 0
    if joint is not None:
        extra = [j for j in heard if j not in joint.offset_ids and not beliefs[j].exact]
        if extra:
            raise InvalidSnapshot(
                "JointPrior lacks uncertain emitters heard this round",
                missing=extra,
                offset_ids=joint.offset_ids,
            )
    ids = tuple(
        j
        for j in heard
        if not beliefs[j].exact
        or hover2 > 0
        or lin
        or (joint is not None and j in joint.offset_ids)
    )
    n = 2 + 2 * len(ids)
    cov = np.zeros((n, n))
    if joint is None:
        cov[:2, :2] = est.cov_m2
    else:
        pos = {j: i for i, j in enumerate(joint.offset_ids)}
        src = [0, 1] + [
            c for j in ids for c in ((2 + 2 * pos[j], 3 + 2 * pos[j]) if j in pos else (-1, -1))
        ]
        have = np.array([i >= 0 for i in src])
        sel = np.ix_(np.nonzero(have)[0], np.nonzero(have)[0])
        srci = np.array(src)[have]
        cov[sel] = joint.cov[np.ix_(srci, srci)]
        # this drone knows less than the model says (a rejected round, a reset): widen o's block
        cov[:2, :2] += _pos_part(est.cov_m2 - cov[:2, :2])
    for i, j in enumerate(ids):
        blk = slice(2 + 2 * i, 4 + 2 * i)
        if joint is None or j not in joint.offset_ids:
            cov[blk, blk] = beliefs[j].cov_m2 + np.eye(2) * hover2
    if lin:
        t_o = float(np.trace(cov[:2, :2]))
        p = est.origin_xy  # the local origin: distances to 100 m emitters barely depend on l
        for i, j in enumerate(ids):
            blk = slice(2 + 2 * i, 4 + 2 * i)
            rho = float(np.hypot(*(np.asarray(beliefs[j].xy) - p)))
            lam = linearisation_variance_m2(
                t_o, float(np.trace(cov[blk, blk])), max(rho, 1.0), cfg.linearisation_factor
            )
            cov[blk, blk] += np.eye(2) * float(lam)
    return _Prior(ids, cov)


def _attempt(
    est: OriginEstimate,
    shots: tuple[Snapshot, ...],
    beliefs: Mapping[int, EmitterBelief],
    joint: JointPrior | None,
    cfg: EstimatorConfig,
) -> _Attempt:
    heard = sorted({j for s in shots for j in s.emitters})
    pr = _prior(est, beliefs, heard, joint, cfg)
    xy = {j: beliefs[j].xy for j in heard}
    sigma = cfg.sigma_rad
    n_x = 2 + 2 * len(pr.ids)
    mean = np.zeros(n_x)
    mean[:2] = est.origin_xy
    full = solve(shots, xy, sigma, mean, mean, _sqrt_info(pr.cov), offset_ids=pr.ids)
    # the round alone: flat prior on o, the offsets' own prior
    s_lik = np.zeros((n_x - 2, n_x))
    if n_x > 2:
        s_lik[:, 2:] = _sqrt_info(pr.cov[2:, 2:])
    x0 = np.zeros(n_x)
    x0[:2] = full.x[:2]
    lik = solve(shots, xy, sigma, x0, np.zeros(n_x), s_lik, offset_ids=pr.ids)
    dof_max = lik.n_bearings - lik.n_snapshots
    if lik.cost > chi2_gate(max(dof_max, 1), cfg.gate_probability):
        # no fit near the prior: the round alone may sit far from it, start from its closed form
        try:
            x0[:2] = initial_origin(shots, beliefs)
        except DegenerateFix:
            pass
        else:
            alt = solve(shots, xy, sigma, x0, np.zeros(n_x), s_lik, offset_ids=pr.ids)
            if alt.cost < lik.cost:
                lik = alt
    info = origin_information(lik.jtj)
    lam = np.linalg.eigvalsh(info)
    rank = int(np.sum(lam > _RANK_RATIO * float(lam[-1]))) if lam[-1] > 0 else 0
    return _Attempt(
        shots=shots,
        full=full,
        chi2_round=lik.cost,
        dof_round=lik.n_bearings - lik.n_snapshots - rank,
        chi2_innovation=max(full.cost - lik.cost, 0.0),
        dof_innovation=rank,
        round_origin=lik.x[:2].copy(),
        round_info=info,
    )


def _round_ok(a: _Attempt, cfg: EstimatorConfig) -> bool:
    """The bearings agree with each other. With no redundancy (dof 0) an exact fit must exist:
    a wrong track can make the arcs meet nowhere near (or at infinity), and no fit is found."""
    return a.chi2_round <= chi2_gate(max(a.dof_round, 1), cfg.gate_probability)


def _prior_ok(a: _Attempt, cfg: EstimatorConfig) -> bool:
    """The round agrees with the prior: the innovation and, as a guard against a round-alone
    solve that missed its minimum, the MAP's whole cost (``bearings - snapshots`` dof)."""
    p = cfg.gate_probability
    total_dof = a.dof_round + a.dof_innovation
    return a.chi2_innovation <= chi2_gate(a.dof_innovation, p) and a.full.cost <= chi2_gate(
        max(total_dof, 1), p
    )


def _predict(est: OriginEstimate, cfg: EstimatorConfig) -> OriginEstimate:
    if cfg.odometry_drift_m <= 0:
        return est
    return replace(est, cov_m2=est.cov_m2 + np.eye(2) * cfg.odometry_drift_m**2)


def _accepted(prior: OriginEstimate, a: _Attempt, round_index: int | None) -> OriginEstimate:
    return OriginEstimate(
        origin_xy=a.full.x[:2].copy(),
        cov_m2=a.full.cov_x[:2, :2],
        rounds_fused=prior.rounds_fused + 1,
        rejected_in_row=0,
        last_round=round_index if round_index is not None else prior.last_round,
    )


def fuse_round(
    estimate: OriginEstimate,
    snapshots: Sequence[Snapshot],
    beliefs: Mapping[int, EmitterBelief] | Mapping[int, ArrayLike],
    config: EstimatorConfig,
    *,
    joint: JointPrior | None = None,
    round_index: int | None = None,
) -> FusionResult:
    """Fuse one round's snapshots into ``estimate`` (module docstring).

    ``beliefs`` maps every emitter heard to an :class:`EmitterBelief` (bare positions: exact);
    ``joint`` (optional) the formation model's prior covariance for this receiver and round.
    Never raises for noisy or inconsistent bearings (those are rejected and reported in the
    result); raises :class:`companion.estimation.InvalidSnapshot` for an emitter without a
    belief or missing from ``joint``.
    """
    bel = as_beliefs(beliefs)
    prior = _predict(estimate, config)
    shots = usable_snapshots(snapshots)
    if not shots:
        return FusionResult(prior, "no_data", "no snapshot with two bearings")
    check_beliefs(shots, bel)
    # a wrong track can only carry a label the sensor does not give itself
    uncertain = sorted({j for s in shots for j in s.emitters if j not in config.trusted_emitters})
    why = ""
    att: _Attempt | None = None
    dropped: tuple[int, ...] = ()
    try:
        att = _attempt(prior, shots, bel, joint, config)
    except DegenerateFix as exc:
        why = f"degenerate: {exc}"
    if att is not None and not _round_ok(att, config):
        why = f"bearings inconsistent: chi2 {att.chi2_round:.3g} over {att.dof_round} dof"
        best: _Attempt | None = None
        best_j = -1
        for j in uncertain if config.robust else []:
            reduced = usable_snapshots([s.without(j) for s in shots])
            if not reduced:
                continue
            try:
                cand = _attempt(prior, reduced, bel, joint, config)
            except DegenerateFix:
                continue
            if _round_ok(cand, config) and (best is None or cand.full.cost < best.full.cost):
                best, best_j = cand, j
        att, dropped = (best, (best_j,)) if best is not None else (None, ())
    if att is not None:
        if _prior_ok(att, config):
            return _result(_accepted(prior, att, round_index), "fused", "", att, dropped)
        why = (
            f"disagrees with the prior: innovation chi2 {att.chi2_innovation:.3g} over "
            f"{att.dof_innovation} dof, MAP cost {att.full.cost:.3g}"
        )
        pending = (*prior.pending, (att.round_origin, att.round_info))[-config.reset_after :]
        if len(pending) >= config.reset_after and _consistent(pending, config):
            return _reset(prior, att, bel, joint, config, round_index, dropped)
        prior = replace(prior, pending=pending)
    # the round, as a whole, cannot be trusted; FY00 and FY01 are never mislabelled
    return _fallback(prior, shots, bel, joint, config, round_index, uncertain, why, att)


def _consistent(pending: tuple[tuple[FloatArray, FloatArray], ...], cfg: EstimatorConfig) -> bool:
    """Do the rejected rounds agree with each other (then the prior is what is wrong)?"""
    info_sum = sum(i for _, i in pending)
    vec = sum(i @ x for x, i in pending)
    mean = np.linalg.pinv(info_sum, hermitian=True) @ vec
    chi2 = float(sum((x - mean) @ i @ (x - mean) for x, i in pending))

    def rank(a: FloatArray) -> int:
        lam = np.linalg.eigvalsh(a)
        return int(np.sum(lam > _RANK_RATIO * float(lam[-1]))) if lam[-1] > 0 else 0

    dof = sum(rank(i) for _, i in pending) - rank(info_sum)
    return chi2 <= chi2_gate(dof, cfg.gate_probability) if dof > 0 else True


def _reset(
    prior: OriginEstimate,
    att: _Attempt,
    bel: Mapping[int, EmitterBelief],
    joint: JointPrior | None,
    cfg: EstimatorConfig,
    round_index: int | None,
    dropped: tuple[int, ...],
) -> FusionResult:
    widened = replace(
        initial_estimate(prior.origin_xy, cfg.reset_std_m),
        rounds_fused=prior.rounds_fused,
        last_round=prior.last_round,
    )
    try:
        again = _attempt(widened, att.shots, bel, joint, cfg)
    except DegenerateFix as exc:
        return _rejected(prior, f"degenerate after reset: {exc}", att)
    return _result(
        _accepted(widened, again, round_index),
        "reset",
        f"{cfg.reset_after} rounds in a row agreed with each other and not with the prior: "
        f"widened to {cfg.reset_std_m:g} m",
        again,
        dropped,
    )


def _fallback(
    prior: OriginEstimate,
    shots: tuple[Snapshot, ...],
    bel: Mapping[int, EmitterBelief],
    joint: JointPrior | None,
    cfg: EstimatorConfig,
    round_index: int | None,
    uncertain: list[int],
    why: str,
    att: _Attempt | None,
) -> FusionResult:
    """Fuse only the trusted emitters' bearings (FY00, FY01) if they agree with the prior;
    the rejection still counts towards a reset."""
    exact_only = usable_snapshots(
        [Snapshot(s.local_xy, *_keep(s, uncertain)) for s in shots] if uncertain else []
    )
    if exact_only:
        try:
            ref = _attempt(prior, exact_only, bel, joint, cfg)
        except DegenerateFix:
            ref = None
        if ref is not None and _round_ok(ref, cfg) and _prior_ok(ref, cfg):
            est = replace(
                _accepted(prior, ref, round_index),
                rounds_fused=prior.rounds_fused,
                rejected_in_row=prior.rejected_in_row + 1,
                pending=prior.pending,
            )
            return _result(est, "partial", f"{why}; fused FY00/FY01 only", ref, tuple(uncertain))
    return _rejected(prior, why, att)


def _keep(s: Snapshot, drop: list[int]) -> tuple[tuple[int, ...], tuple[float, ...]]:
    keep = [i for i, j in enumerate(s.emitters) if j not in drop]
    return tuple(s.emitters[i] for i in keep), tuple(s.bearings_rad[i] for i in keep)


def _result(
    est: OriginEstimate, status: str, reason: str, a: _Attempt, dropped: tuple[int, ...]
) -> FusionResult:
    return FusionResult(
        estimate=est,
        status=status,
        reason=reason,
        chi2_round=a.chi2_round,
        dof_round=a.dof_round,
        chi2_innovation=a.chi2_innovation,
        dof_innovation=a.dof_innovation,
        dropped_emitters=dropped,
    )


def _rejected(
    prior: OriginEstimate, reason: str, a: _Attempt | None = None, dropped: tuple[int, ...] = ()
) -> FusionResult:
    est = replace(prior, rejected_in_row=prior.rejected_in_row + 1)
    if a is None:
        return FusionResult(est, "rejected", reason)
    return _result(est, "rejected", reason, a, dropped)
