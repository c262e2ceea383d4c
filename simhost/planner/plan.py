"""``plan(...)``: choose a schedule with GA-IADNS, the standard GA or round-robin, and predict
the mission it gives (the reference a live mission is checked against)."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.explore import DEFAULT_PLAN_EXPLORE, ExploreMode, PredictMode, get_explore_mode
from companion.peje.params import SearchParams
from protocol.formation_spec import formation_record
from protocol.geometry import PAPER_FORMATION, Formation
from simhost.planner.encoding import gene_table
from simhost.planner.ga import Evaluator, GAConfig, ProgressFn, round_robin_codes, run_ga
from simhost.planner.metrics import (
    angular_errors_rad,
    position_errors_m,
    radial_errors_m,
)
from simhost.planner.mission import simulate_codes
from simhost.planner.noise_plan import NoisePrediction, NoiseSpec, predict_noisy
from simhost.planner.noise_search import NoiseSearch, noise_aware_codes

FloatArray = NDArray[np.float64]
ALGORITHMS = ("ga-iadns", "ga", "round-robin")
# The standard GA of §6.7 searches with a fixed step (no η decay): this spacing, in metres.
DEFAULT_GA_STEP_M = 0.5


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned schedule and the mission it predicts.

    ``positions_xy`` (R+1, N, 2): formation-frame positions at the start (index 0) and after every
    round. ``max_error_per_round_m`` (R+1,) the max over drones of |p - p*| at each of those.
    """

    algorithm: str
    explore: str
    schedule: tuple[tuple[int, ...], ...]
    positions_xy: FloatArray
    max_error_per_round_m: tuple[float, ...]
    best_fitness: tuple[float, ...]
    mean_fitness: tuple[float, ...]
    config: dict[str, Any]
    seed: int
    elapsed_s: float
    formation: Formation = PAPER_FORMATION
    noise: NoisePrediction | None = None  # planned for noise: what else the plan predicts

    @property
    def final_xy(self) -> FloatArray:
        return self.positions_xy[-1]

    @property
    def max_error_m(self) -> float:
        return float(self.max_error_per_round_m[-1])

    @property
    def max_radial_error_m(self) -> float | None:
        """Largest |rho - rho*| (circles; None for other formations)."""
        if not self.formation.is_circle:
            return None
        return float(np.max(radial_errors_m(self.final_xy, self.formation)))

    @property
    def max_angular_error_deg(self) -> float | None:
        """Largest polar-angle error (circles; None for other formations)."""
        if not self.formation.is_circle:
            return None
        return float(np.degrees(np.max(angular_errors_rad(self.final_xy, self.formation))))

    def first_round_within(self, tol_m: float) -> int | None:
        """First round r (1-based: after r rounds) at which every drone is within ``tol_m``."""
        for r, e in enumerate(self.max_error_per_round_m):
            if e <= tol_m:
                return r
        return None

    def to_json_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "algorithm": self.algorithm,
            "explore": self.explore,
            "seed": self.seed,
            "elapsed_s": self.elapsed_s,
            "config": self.config,
            "formation": formation_record(self.formation),
            "schedule": [list(e) for e in self.schedule],
            "start_xy": self.positions_xy[0].tolist(),
            "final_xy": self.final_xy.tolist(),
            "max_error_m": self.max_error_m,
            "max_radial_error_m": self.max_radial_error_m,
            "max_angular_error_deg": self.max_angular_error_deg,
            "max_error_per_round_m": list(self.max_error_per_round_m),
            "round_within_1mm": self.first_round_within(1e-3),
            "best_fitness_per_generation": list(self.best_fitness),
            "mean_fitness_per_generation": list(self.mean_fitness),
        }
        if self.noise is not None:
            d["noise"] = self.noise.to_json_dict()
        return d


def search_params_for(algorithm: str, params: SearchParams, ga_step_m: float) -> SearchParams:
    """The search the algorithm's missions use: the standard GA has a fixed step (η = 1)."""
    if algorithm == "ga":
        return dataclasses.replace(params, step0_m=ga_step_m, eta_inter=1.0, eta_outer=1.0)
    return params


def plan(
    start_xy: ArrayLike,
    *,
    algorithm: str = "ga-iadns",
    explore: str | ExploreMode = DEFAULT_PLAN_EXPLORE,
    seed: int = 0,
    params: SearchParams | None = None,
    ga: GAConfig | None = None,
    formation: Formation = PAPER_FORMATION,
    float32_transport: bool = False,
    objective: str | None = None,
    ga_step_m: float = DEFAULT_GA_STEP_M,
    round_robin_per_round: int = 1,
    progress: ProgressFn | None = None,
    noise: NoiseSpec | None = None,
) -> PlanResult:
    """Plan a schedule of ``params.n_adj`` rounds and predict its mission.

    ``explore``: a registered mode name or an :class:`companion.explore.ExploreMode`.
    ``objective``: "final" (Eq. 29 on the final positions, the paper's) or "trajectory" (Eq. 29
    on the geometric mean of Δd over the rounds); default the mode's ``default_objective``
    ("final" for probe, "trajectory" for predict). Deterministic for a given seed.

    ``noise``: plan for noisy bearings (:mod:`simhost.planner.noise_plan`): in predict mode
    the GA scores the expected final error under noise and its best is polished; the
    trajectory is the seeded noisy simulation (probe: the noise-free choice of schedule, flown
    with noisy probes) and :attr:`PlanResult.noise` holds the bound and the estimates.
    """
    t0 = time.perf_counter()
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    mode = get_explore_mode(explore)  # UnknownExploreMode is a ValueError
    if algorithm == "ga" and not mode.uses_search_step:
        raise ValueError(
            "the standard GA baseline (fixed-step search) is defined for explore modes that "
            f"search with the ADNS step (probe), not {mode.name}"
        )
    if not (math.isfinite(ga_step_m) and ga_step_m > 0):
        raise ValueError(f"ga_step_m must be > 0, got {ga_step_m}")
    params = params or SearchParams()
    ga = ga or GAConfig()
    objective = objective or mode.default_objective
    start = np.asarray(start_xy, dtype=float)
    if start.shape != (formation.n_drones, 2) or not np.all(np.isfinite(start)):
        raise ValueError(f"start_xy must be finite with shape {(formation.n_drones, 2)}")
    search = search_params_for(algorithm, params, ga_step_m)
    table = gene_table(formation)
    best_hist: tuple[float, ...] = ()
    mean_hist: tuple[float, ...] = ()
    chosen: NoiseSearch | None = None
    if algorithm == "round-robin":
        codes = round_robin_codes(table, params.n_adj, round_robin_per_round)
    elif noise is not None and mode.name == PredictMode.name:
        model = noise.network_model(formation)
        chosen = noise_aware_codes(
            model,
            params.n_adj,
            ga,
            np.random.default_rng(seed),
            max_sweeps=noise.polish_sweeps,
            progress=progress,
        )
        codes = chosen.codes
        best_hist, mean_hist = chosen.best_fitness, chosen.mean_fitness
    else:
        ev = Evaluator(start, mode, search, formation, float32_transport, objective)
        out = run_ga(ev, params.n_adj, ga, np.random.default_rng(seed), progress)
        codes = out.best_codes
        best_hist, mean_hist = out.best_fitness, out.mean_fitness
    prediction = None
    if noise is None:
        traj = simulate_codes(start, codes[None], mode, search, formation, float32_transport)[0]
    else:
        traj, prediction = predict_noisy(
            start, codes, mode.name, search, formation, float32_transport, noise, seed, chosen
        )
    errs = position_errors_m(traj, formation).max(axis=-1)
    config: dict[str, Any] = {
        "search": dataclasses.asdict(search),
        "ga": dataclasses.asdict(ga),
        "objective": objective,
        "float32_transport": float32_transport,
        "ga_step_m": ga_step_m,
        "round_robin_per_round": round_robin_per_round,
    }
    return PlanResult(
        algorithm=algorithm,
        explore=mode.name,
        schedule=table.schedule(codes),
        positions_xy=traj,
        max_error_per_round_m=tuple(float(e) for e in errs),
        best_fitness=best_hist,
        mean_fitness=mean_hist,
        config=config,
        seed=seed,
        elapsed_s=time.perf_counter() - t0,
        formation=formation,
        noise=prediction,
    )
