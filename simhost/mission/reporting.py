"""The ``report.json`` dict of a finished mission (:func:`build_report`): the mission's config,
plan and round results in the keys :mod:`simhost.report` reads, summarises and renders."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from protocol.formation_spec import formation_record
from protocol.ids import sysid_of
from simhost.mission.config import MissionConfig
from simhost.mission.planning import MissionPlan
from simhost.report import REPORT_SCHEMA, summarise
from simhost.report_noise import noise_report
from simhost.rounds import RoundResult, max_distance_m, score_identification
from simhost.sensor import SensorModel


def build_report(
    cfg: MissionConfig,
    plan: MissionPlan,
    results: list[RoundResult],
    final_live: np.ndarray | None,
    timings: dict[str, float],
    *,
    sensor_counters: dict[str, int],
    probes_per_uav: dict[int, int],
    conductor_counters: dict[str, int],
    vehicle_counters: dict[int, dict[str, int]],
    link_counters: dict[int, dict[str, int]],
    tlog_setpoints: dict[int, int],
    latest_status: dict[int, Any],
    altitude_exempt: Mapping[int, int] | None = None,
) -> dict[str, Any]:
    """The ``report.json`` dict of a mission: plan, rounds, final positions, counters, summary."""
    desired = cfg.formation.all_desired_xy()
    n_rounds_done = len(results)
    planned_final = plan.predicted_xy[n_rounds_done] if n_rounds_done else plan.start_xy
    live_final = final_live if final_live is not None else plan.start_xy
    model = SensorModel(seed=cfg.sensor.seed)
    hide_ids = cfg.sensor.hide_emitter_ids
    idents: dict[str, dict[str, int]] = {}
    hidden_all = list(cfg.formation.non_reference_ids)
    rounds_out = []
    for res in results:
        tracks = model.tracks(res.round, res.emitters)
        hidden = [e for e in res.emitters if e in hidden_all] if hide_ids else []
        for k, st in res.reports.items():
            d = idents.setdefault(str(k), {"count": 0, "right": 0, "held_ambiguous_rounds": 0})
            if st.state == "held_ambiguous":
                d["held_ambiguous_rounds"] += 1
            if hidden:
                made, right = score_identification(st.identification, tracks, hidden)
                d["count"] += made
                d["right"] += right
        pred = plan.predicted_xy[res.round + 1]
        rounds_out.append(
            {
                "round": res.round,
                "emitters": list(res.emitters),
                "receivers": list(res.receivers),
                "states": {str(k): st.state for k, st in res.reports.items()},
                "probes": {str(k): st.probes for k, st in res.reports.items()},
                "late": res.late,
                "absent": res.absent,
                "resends": res.resends,
                **({"held": res.held} if res.held else {}),
                "live_xy": res.live_xy.tolist(),
                "planned_xy": pred.tolist(),
                "max_live_vs_planned_m": res.max_live_vs_planned_m,
                "max_error_m": res.max_error_m,
                "planned_max_error_m": max_distance_m(pred, desired),
                "wall_s": res.wall_s,
                **(
                    {"live_alt_m": np.asarray(res.live_alt_m).tolist()}
                    if res.live_alt_m is not None
                    else {}
                ),
            }
        )
    setpoints = {
        str(sysid_of(k)): int(c.get("setpoints_received", 0)) for k, c in vehicle_counters.items()
    }
    rep: dict[str, Any] = {
        "schema": REPORT_SCHEMA,
        "run": cfg.network.run,
        "config": {
            k: v
            for k, v in cfg.to_dict().items()
            if k not in ("formation", "companion_args") and v is not None
        },
        "formation": formation_record(cfg.formation),
        "plan": {**plan.info, "schedule": [list(r) for r in plan.schedule]},
        "desired_xy": desired.tolist(),
        "initial_xy": plan.start_xy.tolist(),
        "planned_final_xy": np.asarray(planned_final).tolist(),
        "planned_mission_final_xy": plan.predicted_xy[-1].tolist(),
        "live_final_xy": np.asarray(live_final).tolist(),
        "mission_altitude_m": cfg.fleet.altitude_m,
        "altitude_exempt": {str(k): int(r) for k, r in sorted((altitude_exempt or {}).items())},
        "rounds": rounds_out,
        "timings": timings,
        "counters": {
            "setpoints_per_sysid": setpoints,
            "tlog_setpoints_per_sysid": {str(k): v for k, v in sorted(tlog_setpoints.items())},
            "vehicles": {str(k): v for k, v in vehicle_counters.items()},
            "gcs_links": {str(k): v for k, v in link_counters.items()},
            "sensor": sensor_counters,
            "probe_replies_per_uav": {str(k): v for k, v in sorted(probes_per_uav.items())},
            "conductor": conductor_counters,
            "companions": {str(k): dict(st.counters) for k, st in sorted(latest_status.items())},
        },
        "identifications": idents if hide_ids else {},
        "complete": n_rounds_done == len(plan.schedule),
    }
    if cfg.noisy:  # noise-free reports keep the keys they always had
        rep.update(noise_report(cfg, plan.schedule, results, live_final))
    rep["summary"] = summarise(rep)
    return rep
