"""A schedule fitness under noisy bearings, cheap and vectorised over chromosomes (pure).

The formation covariance model (:mod:`companion.estimation.network`) gives, for any schedule,
the covariance of every drone's final estimation error under the companions' estimator: the
start offsets, the bearing noise, the hover and the emitters' own errors (and how they correlate)
all enter, linearised at the desired geometry. A drone ends where its last estimate put it, so
its expected final error is ``sqrt(trace(P_k) + 2 hover^2)``.

:func:`expected_final_error_m` is that, aggregated over drones with a soft maximum (the
``p``-norm, p = 8, which tracks the worst drone but still rewards the others), for C schedules at
once (one batched covariance update per round). :class:`NoiseEvaluator` wraps it for
:func:`simhost.planner.ga.run_ga` (fitness ``1 / error^2``, maximised).

Cost (``benchmarks/noise_accuracy.py --plan``): ~1 ms per round for 20 chromosomes, so a 20 x 20
GA over 30 rounds takes well under a second.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from companion.estimation.network import NetworkModel, advance_covariances, own_covariances
from simhost.planner.encoding import GeneTable, gene_table

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SOFT_MAX_P = 8.0


def code_emitters(table: GeneTable) -> tuple[IntArray, NDArray[np.bool_]]:
    """Emitters of every gene code, padded: ``(idx (n_codes, 4), mask (n_codes, 4))``."""
    width = 2 + max(len(e) for e in table.extras)
    idx = np.zeros((table.n_codes, width), dtype=np.int64)
    mask = np.zeros((table.n_codes, width), dtype=bool)
    for c in range(table.n_codes):
        em = table.emitters(c)
        idx[c, : len(em)] = em
        mask[c, : len(em)] = True
    return idx, mask


def final_covariances(codes: IntArray, model: NetworkModel) -> FloatArray:
    """Modelled final error covariance of every drone, (C, N, 2, 2), for gene codes (C, R)."""
    table = gene_table(model.formation)
    codes = np.atleast_2d(np.asarray(codes, dtype=np.int64))
    c = codes.shape[0]
    idx, mask = code_emitters(table)
    cov = np.broadcast_to(model.initial_covariance(), (c, *model.initial_covariance().shape))
    cov = cov.copy()
    des = model.formation.all_desired_xy()
    for r in range(codes.shape[1]):
        cov, _ = advance_covariances(cov, idx[codes[:, r]], mask[codes[:, r]], model, des)
    return own_covariances(model, cov)


def soft_max_error_m(own_cov: FloatArray, model: NetworkModel, p: float = SOFT_MAX_P) -> FloatArray:
    """Soft-max (``p``-norm) over the circle drones of ``sqrt(trace P_k + 2 hover^2)`` for
    per-drone covariances ``own_cov`` (C, N, 2, 2); (C,)."""
    circle = list(model.circle)
    tr = own_cov[:, circle, 0, 0] + own_cov[:, circle, 1, 1] + 2 * model.hover_std_m**2
    rms = np.sqrt(np.maximum(tr, 0.0))
    return np.mean(rms**p, axis=1) ** (1.0 / p)


def expected_final_error_m(
    codes: IntArray, model: NetworkModel, p: float = SOFT_MAX_P
) -> FloatArray:
    """Soft-max over drones of the expected final error ``sqrt(trace P_k + 2 hover^2)``, (C,)."""
    return soft_max_error_m(final_covariances(codes, model), model, p)


@dataclass
class _Counter:
    simulated_rounds: int = 0


@dataclass
class NoiseEvaluator:
    """Duck-types :class:`simhost.planner.ga.Evaluator` for :func:`simhost.planner.ga.run_ga`:
    ``score(pop)`` is ``1 / expected_final_error_m^2`` (higher is better)."""

    model: NetworkModel
    table: GeneTable = field(init=False)
    cache: _Counter = field(default_factory=_Counter)
    _memo: dict[bytes, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.table = gene_table(self.model.formation)

    def score(self, pop: IntArray) -> FloatArray:
        pop = np.atleast_2d(np.asarray(pop, dtype=np.int64))
        keys = [row.tobytes() for row in pop]
        todo = sorted({i for i, k in enumerate(keys) if k not in self._memo}, key=keys.__getitem__)
        uniq: dict[bytes, int] = {}
        for i in todo:
            uniq.setdefault(keys[i], i)
        if uniq:
            rows = np.array(list(uniq.values()))
            err = expected_final_error_m(pop[rows], self.model)
            self.cache.simulated_rounds += rows.size * pop.shape[1]
            for key, e in zip(uniq, err, strict=True):
                self._memo[key] = float(e)
        return np.array([1.0 / max(self._memo[k], 1e-300) ** 2 for k in keys])
