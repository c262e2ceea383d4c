"""Choosing a schedule for noisy bearings: the GA on the covariance-model fitness, then a
coordinate-descent polish (pure).

:func:`polish_codes` takes a schedule and, round after round, tries every gene code in that round
with the other rounds fixed, keeping the one with the lowest modelled final error
(:func:`simhost.planner.noise_fitness.soft_max_error_m`); a sweep visits every round once, and
sweeps repeat until none improves or ``max_sweeps``. The covariance before round r is shared by
all the codes tried there, so a sweep costs ``sum_r (R - r)`` batched model rounds of
``n_codes`` schedules (465 for 30 rounds), not ``R^2``.

:func:`noise_aware_codes` is what ``plan`` runs for a noisy predict plan: the GA
(:func:`simhost.planner.ga.run_ga` with :class:`~simhost.planner.noise_fitness.NoiseEvaluator`,
seeded) and the polish of its best chromosome. Deterministic for a given seed.

Measured (Table 9, 0.5 degrees, ``benchmarks/noise_accuracy.py --plan``, docs/noise.md): the
polish reaches the same modelled error (0.615-0.616 m soft max, against 0.680 m for the golden
noise-free schedule) from the GA's best, round-robin, the golden schedule or a random one, in
3-5 sweeps; the GA alone (20 x 20) stops near 0.64 m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.estimation.network import NetworkModel, advance_covariances, own_covariances
from simhost.planner.encoding import gene_table
from simhost.planner.ga import GAConfig, ProgressFn, run_ga
from simhost.planner.noise_fitness import (
    SOFT_MAX_P,
    NoiseEvaluator,
    code_emitters,
    soft_max_error_m,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Formations with more gene codes than this are not polished (every code is tried per round):
#: the paper's has 37, ``circle:200:400`` 19,702.
MAX_POLISH_CODES = 256
DEFAULT_POLISH_SWEEPS = 2


@dataclass(frozen=True, eq=False)
class NoiseSearch:
    """Outcome of :func:`noise_aware_codes`: the chosen ``codes`` (R,), the modelled soft-max
    final error of the GA's best (``ga_error_m``) and after the polish (``error_m``), the sweeps
    the polish ran, and the GA's fitness histories (``1 / error^2``)."""

    codes: IntArray
    ga_error_m: float
    error_m: float
    polish_sweeps: int
    best_fitness: tuple[float, ...]
    mean_fitness: tuple[float, ...]


def _advance(cov: FloatArray, codes: IntArray, model: NetworkModel) -> FloatArray:
    """The model covariance (C, 2M, 2M) after the rounds ``codes`` (C, r) from ``cov``."""
    idx, mask = code_emitters(gene_table(model.formation))
    des = model.formation.all_desired_xy()
    for r in range(codes.shape[1]):
        cov, _ = advance_covariances(cov, idx[codes[:, r]], mask[codes[:, r]], model, des)
    return cov


def _error(cov: FloatArray, model: NetworkModel, p: float) -> FloatArray:
    return soft_max_error_m(own_covariances(model, cov), model, p)


def polish_codes(
    codes: IntArray,
    model: NetworkModel,
    max_sweeps: int = DEFAULT_POLISH_SWEEPS,
    p: float = SOFT_MAX_P,
) -> tuple[IntArray, float, int]:
    """Coordinate descent on the modelled final error (module docstring).

    Returns ``(codes (R,), error_m, sweeps run)``; the codes are unchanged (and 0 sweeps run)
    when the formation has more than :data:`MAX_POLISH_CODES` gene codes or ``max_sweeps`` is 0.
    Ties keep the earlier code, so the result is deterministic.
    """
    table = gene_table(model.formation)
    best_codes = np.array(codes, dtype=np.int64).reshape(-1)
    cov0 = model.initial_covariance()[None]
    best = float(_error(_advance(cov0, best_codes[None], model), model, p)[0])
    if table.n_codes > MAX_POLISH_CODES or max_sweeps <= 0 or best_codes.size == 0:
        return best_codes, best, 0
    n_rounds = best_codes.size
    trial = np.arange(table.n_codes)
    sweeps = 0
    for _ in range(max_sweeps):
        sweeps += 1
        improved = False
        prefix = cov0
        for r in range(n_rounds):
            cand = np.repeat(best_codes[None], table.n_codes, axis=0)
            cand[:, r] = trial
            err = _error(
                _advance(np.repeat(prefix, table.n_codes, axis=0), cand[:, r:], model), model, p
            )
            i = int(np.argmin(err))
            if err[i] < best * (1.0 - 1e-9):
                best, best_codes, improved = float(err[i]), cand[i].copy(), True
            prefix = _advance(prefix, best_codes[None, r : r + 1], model)
        if not improved:
            break
    return best_codes, best, sweeps


def noise_aware_codes(
    model: NetworkModel,
    n_rounds: int,
    ga: GAConfig,
    rng: np.random.Generator,
    *,
    max_sweeps: int = DEFAULT_POLISH_SWEEPS,
    progress: ProgressFn | None = None,
) -> NoiseSearch:
    """The GA on the covariance-model fitness, then :func:`polish_codes` of its best."""
    out = run_ga(NoiseEvaluator(model), n_rounds, ga, rng, progress)  # type: ignore[arg-type]
    ga_err = float(1.0 / np.sqrt(out.best_fitness[-1]))
    codes, err, sweeps = polish_codes(out.best_codes, model, max_sweeps)
    return NoiseSearch(
        codes=codes,
        ga_error_m=ga_err,
        error_m=err,
        polish_sweeps=sweeps,
        best_fitness=out.best_fitness,
        mean_fitness=out.mean_fitness,
    )
