"""The mission's plan: start positions, the schedule (planned or loaded) and the planner's
float32-transport prediction of every round, which a live mission must reproduce."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from protocol.geometry import PAPER_FORMATION, Formation
from simhost.mission.config import MissionError, PlanConfig


@dataclass
class MissionPlan:
    start_xy: np.ndarray
    schedule: list[tuple[int, ...]]
    predicted_xy: np.ndarray  # (R+1, N, 2), index 0 = start
    info: dict[str, Any]


def load_schedule(path: str | Path) -> list[tuple[int, ...]]:
    """A schedule file: JSON, either a list of emitter lists or ``{"schedule": [...]}``."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise MissionError(f"cannot read schedule file {p}: {exc}") from exc
    rows = data.get("schedule") if isinstance(data, dict) else data
    if not isinstance(rows, list) or not all(isinstance(r, list) for r in rows):
        raise MissionError(f"schedule file {p}: expected a list of emitter lists")
    return [tuple(sorted({0, 1, *(int(e) for e in r)})) for r in rows]


def make_plan(
    cfg: PlanConfig,
    formation: Formation = PAPER_FORMATION,
    noise: Any = None,
    hide_emitter_ids: bool = False,
) -> MissionPlan:
    """Start positions, the schedule (planned or loaded) and the float32-transport prediction.

    ``noise`` (a :class:`simhost.planner.noise_plan.NoiseSpec`): plan as ``emcon-simhost plan
    --noise-deg`` does (the noise-aware schedule, the seeded noisy prediction; its ``"noise"``
    record in ``info["noise"]``); a loaded schedule is predicted with the same seeded noisy
    simulation (predict) or noise-free (other modes). With ``hide_emitter_ids`` a noisy predict
    mission's trajectory is :func:`simhost.planner.noisy_identify.simulate_identifying_mission`'s
    (the companions identify, hold or resolve as live; ``info["noise"]`` stays the record of
    the numbers-given prediction the schedule was chosen on)."""
    from companion.peje.params import SearchParams
    from simhost.planner import GAConfig, plan, simulate_mission, start_positions
    from simhost.planner.plan import DEFAULT_GA_STEP_M, search_params_for
    from simhost.planner.starts import default_start_spec

    start = start_positions(
        cfg.start if cfg.start is not None else default_start_spec(formation), formation
    )
    params = SearchParams(**dict(cfg.search))
    if cfg.rounds is not None:
        params = dataclasses.replace(params, n_adj=cfg.rounds)
    info: dict[str, Any] = {"algorithm": cfg.algorithm}
    if cfg.schedule_file:
        schedule = load_schedule(cfg.schedule_file)
        info["algorithm"] = "file"
        info["schedule_file"] = str(cfg.schedule_file)
        predicted = simulate_mission(
            start, tuple(schedule), cfg.explore, params, formation, float32_transport=True
        )
        if noise is not None and cfg.explore == "predict":
            from simhost.planner.noisy import simulate_noisy_mission

            seed = cfg.seed if noise.sensor_seed is None else noise.sensor_seed
            mission = simulate_noisy_mission(
                start, schedule, noise.mission_config(formation, True), seed
            )
            predicted = mission.positions_xy
            info["noise_prediction"] = "simulate_noisy_mission"
        search = params
    else:
        ga_kw: dict[str, int] = {}
        if cfg.generations is not None:
            ga_kw["generations"] = cfg.generations
        if cfg.population is not None:
            ga_kw["population"] = cfg.population
        result = plan(
            start,
            algorithm=cfg.algorithm,
            explore=cfg.explore,
            seed=cfg.seed,
            params=params,
            ga=GAConfig(**ga_kw),
            formation=formation,
            float32_transport=True,
            noise=noise,
        )
        if result.noise is not None:
            info["noise"] = result.noise.to_json_dict()
        schedule = [tuple(int(e) for e in row) for row in result.schedule]
        predicted = result.positions_xy
        search = search_params_for(cfg.algorithm, params, DEFAULT_GA_STEP_M)
        info["fitness_history"] = list(result.best_fitness)
        info["planner_elapsed_s"] = result.elapsed_s
        info["planned_max_error_m"] = result.max_error_m
    if noise is not None and hide_emitter_ids and cfg.explore == "predict":
        from simhost.planner.noisy_identify import simulate_identifying_mission

        seed = cfg.seed if noise.sensor_seed is None else noise.sensor_seed
        ident = simulate_identifying_mission(
            start, schedule, noise.mission_config(formation, True), seed
        )
        predicted = ident.mission.positions_xy
        info["noise_prediction"] = "simulate_identifying_mission"
        info["identifying_prediction"] = {
            "right": ident.right,
            "wrong": ident.wrong,
            "ambiguous": ident.ambiguous,
            "resolved_by_prior": ident.resolved,
            "agreed_labels_only": ident.partial,
        }
    info["search_params"] = dataclasses.asdict(search)
    return MissionPlan(start, list(schedule), np.asarray(predicted), info)
