"""GA-IADNS (paper §5), the standard GA baseline (§6.7) and a round-robin schedule.

Chromosome: N_adj genes, each an OTS (index into :class:`GeneTable`). Fitness: Eq. 29,
f = 1/Δd² with Δd = Σ_k |p_k - p_k*|² (Eq. 28, m²) of the positions after the whole mission
("final" objective, the paper's). For predict mode, whose missions all end at the float64 floor,
the "trajectory" objective uses Δd_traj = exp(mean_r log Δd_r) over the positions after every
round, so faster convergence scores higher.

Operators (seeded ``numpy.random.Generator``): initial genes uniform over the valid OTS codes;
binary tournament selection; single-point crossover at a gene boundary with probability
``crossover_p``; gene-level mutation (each gene, with probability P, replaced by another valid
code); the ``elites`` best carried over unchanged. S chromosomes, G evaluated generations
(the initial population is generation 1).

Speed: the whole population is simulated at once (numpy over chromosomes and receivers) and the
state after every chromosome prefix is cached, so a child is simulated only from the first gene
where it differs from every chromosome seen so far; elites and duplicates cost nothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from companion.explore import ExploreMode, get_explore_mode
from companion.peje.params import SearchParams
from protocol.geometry import Formation
from simhost.planner.encoding import GeneTable, gene_table
from simhost.planner.metrics import DELTA_D_FLOOR_M2, delta_d_m2, fitness
from simhost.planner.mission import simulate_round_batch

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
OBJECTIVES = ("final", "trajectory")


@dataclass(frozen=True)
class GAConfig:
    """Genetic algorithm parameters (paper §6.1 defaults)."""

    population: int = 20  # S
    generations: int = 20  # G
    mutation_p: float = 0.01  # P
    crossover_p: float = 0.9
    elites: int = 2
    tournament: int = 2

    def __post_init__(self) -> None:
        if self.population < 2:
            raise ValueError(f"population must be >= 2, got {self.population}")
        if self.generations < 1:
            raise ValueError(f"generations must be >= 1, got {self.generations}")
        for name in ("mutation_p", "crossover_p"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 <= v <= 1):
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        if not 0 <= self.elites < self.population:
            raise ValueError(f"elites must be in [0, population), got {self.elites}")
        if self.tournament < 1:
            raise ValueError(f"tournament must be >= 1, got {self.tournament}")


@dataclass
class PrefixCache:
    """Local xy (N, 2) after every simulated chromosome prefix, keyed by the prefix bytes."""

    start_xy: FloatArray
    states: dict[bytes, FloatArray] = field(default_factory=dict)
    delta_d: dict[bytes, float] = field(default_factory=dict)
    simulated_rounds: int = 0

    def longest_prefix(self, codes: IntArray) -> int:
        for n in range(codes.shape[0], 0, -1):
            if codes[:n].tobytes() in self.states:
                return n
        return 0


class Evaluator:
    """Simulates chromosomes (with the prefix cache) and scores them."""

    def __init__(
        self,
        start_xy: FloatArray,
        explore: str | ExploreMode,
        params: SearchParams,
        formation: Formation,
        float32_transport: bool,
        objective: str,
    ) -> None:
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
        self.start = np.asarray(start_xy, dtype=float)
        self.explore = get_explore_mode(explore)
        self.params = params
        self.formation = formation
        self.float32 = float32_transport
        self.objective = objective
        self.table: GeneTable = gene_table(formation)
        self.cache = PrefixCache(self.start)

    def _simulate(self, pop: IntArray) -> None:
        cache = self.cache
        todo = []
        for i in range(pop.shape[0]):
            if pop[i].tobytes() not in cache.states:
                todo.append(i)
        if not todo:
            return
        # unique chromosomes only
        uniq: dict[bytes, int] = {}
        for i in todo:
            uniq.setdefault(pop[i].tobytes(), i)
        rows = np.array(list(uniq.values()))
        chrom = pop[rows]
        c, r_total = chrom.shape
        n = self.formation.n_drones
        starts = np.array([cache.longest_prefix(chrom[i]) for i in range(c)])
        local = np.zeros((c, n, 2))
        for i in range(c):
            if starts[i] > 0:
                local[i] = cache.states[chrom[i, : starts[i]].tobytes()]
        for r in range(int(starts.min()), r_total):
            act = np.nonzero(starts <= r)[0]
            sub = simulate_round_batch(
                local[act],
                self.start,
                chrom[act, r],
                r,
                self.explore,
                self.params,
                self.table,
                self.float32,
            )
            local[act] = sub
            cache.simulated_rounds += act.size
            dd = delta_d_m2(self.start[None] + sub, self.formation)
            for a, i in enumerate(act):
                key = chrom[i, : r + 1].tobytes()
                cache.states[key] = sub[a]
                cache.delta_d[key] = float(dd[a])

    def score(self, pop: IntArray) -> FloatArray:
        """Fitness of every chromosome (S,)."""
        self._simulate(pop)
        out = np.empty(pop.shape[0])
        for i in range(pop.shape[0]):
            if self.objective == "final":
                out[i] = self.cache.delta_d[pop[i].tobytes()]
            else:
                logs = [
                    math.log(max(self.cache.delta_d[pop[i, : r + 1].tobytes()], DELTA_D_FLOOR_M2))
                    for r in range(pop.shape[1])
                ]
                out[i] = math.exp(sum(logs) / len(logs))
        return fitness(out)


@dataclass(frozen=True)
class GAOutcome:
    best_codes: IntArray
    best_fitness: tuple[float, ...]
    mean_fitness: tuple[float, ...]
    simulated_rounds: int


ProgressFn = Callable[[int, float, float], None]


def run_ga(
    evaluator: Evaluator,
    n_genes: int,
    config: GAConfig,
    rng: np.random.Generator,
    progress: ProgressFn | None = None,
) -> GAOutcome:
    """The GA loop shared by GA-IADNS and the standard GA (they differ in the search params)."""
    n_codes = evaluator.table.n_codes
    s = config.population
    pop = rng.integers(0, n_codes, size=(s, n_genes), dtype=np.int64)
    best_hist: list[float] = []
    mean_hist: list[float] = []
    best_codes = pop[0]
    for g in range(config.generations):
        fit = evaluator.score(pop)
        order = np.argsort(-fit, kind="stable")
        best_codes = pop[order[0]].copy()
        best_hist.append(float(fit[order[0]]))
        mean_hist.append(float(np.mean(fit)))
        if progress is not None:
            progress(g + 1, best_hist[-1], mean_hist[-1])
        if g == config.generations - 1:
            break
        children = [pop[order[e]].copy() for e in range(config.elites)]
        while len(children) < s:
            p1 = pop[_tournament(fit, config.tournament, rng)]
            p2 = pop[_tournament(fit, config.tournament, rng)]
            if n_genes > 1 and rng.random() < config.crossover_p:
                cut = int(rng.integers(1, n_genes))
                child = np.concatenate([p1[:cut], p2[cut:]])
            else:
                child = p1.copy()
            mut = rng.random(n_genes) < config.mutation_p
            if np.any(mut):
                shift = rng.integers(1, n_codes, size=int(mut.sum()))
                child[mut] = (child[mut] + shift) % n_codes
            children.append(child)
        pop = np.stack(children)
    return GAOutcome(
        best_codes=best_codes,
        best_fitness=tuple(best_hist),
        mean_fitness=tuple(mean_hist),
        simulated_rounds=evaluator.cache.simulated_rounds,
    )


def _tournament(fit: FloatArray, k: int, rng: np.random.Generator) -> int:
    idx = rng.integers(0, fit.shape[0], size=k)
    return int(idx[np.argmax(fit[idx])])


def round_robin_codes(table: GeneTable, n_rounds: int, per_round: int = 1) -> IntArray:
    """Round r: FY00, FY01 and ``per_round`` circle drones taken in turn from FY02.. (cyclic)."""
    if per_round not in (0, 1, 2):
        raise ValueError(f"per_round must be 0, 1 or 2, got {per_round}")
    others = list(table.formation.non_reference_ids)
    m = len(others)
    codes = []
    for r in range(n_rounds):
        ex = sorted({others[(per_round * r + i) % m] for i in range(per_round)})
        codes.append(table.code_of((0, 1, *ex)))
    return np.array(codes, dtype=np.int64)
