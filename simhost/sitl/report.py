"""What a SITL mission adds to ``report.json`` and ``report.md``.

* ``report["sitl"]``: one record per vehicle (``"0"``, ``"1"``, ...): ``start_to_ready_s`` (process
  start to at the mission altitude), ``ekf_ready_s``, ``heartbeat_s``, ``armed_s``,
  ``ekf_minus_truth_m`` / ``ekf_vs_truth_m`` (the EKF's position less the simulator's truth at the
  end, formation frame), ``max_overshoot_m`` (largest excursion past a target along its move,
  truth) with the move's length, ``true_altitude_m`` / ``ekf_altitude_m``, ``pid``, ``workdir``.
* ``report["sitl_summary"]``: the worst of those, and why live differs from the plan.

Every round's ``live_xy``, ``max_error_m`` and the report's ``live_final_xy`` are the truth
(SIMSTATE) on SITL: :class:`simhost.sitl.vehicle.SitlVehicle.position_xy`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

LIVE_VS_PLAN_WHY = (
    "the planner flies ideal vehicles; ArduCopter holds each target only to its EKF's estimate "
    "(EKF vs truth: centimetres), wanders in hover, overshoots and is read on SIMSTATE's 1e-7 "
    "degree grid (1.1 cm north), so the live positions leave the plan's after the first round "
    "and the next rounds correct from where the vehicles truly are"
)


def shape_error_m(live_xy: Any, desired_xy: Any) -> float:
    """Max distance of the live positions from the desired formation placed on the references'
    *true* places (the similarity mapping desired FY00, FY01 onto live FY00, FY01): the shape
    error, without the references' own offsets (which no bearing can see: the formation frame
    is defined by them). A diagnostic beside the true error, never instead of it."""
    live, des = np.asarray(live_xy, float), np.asarray(desired_xy, float)
    a, b = complex(*des[0]), complex(*des[1])
    la, lb = complex(*live[0]), complex(*live[1])
    s = (lb - la) / (b - a)
    placed = [la + s * (complex(*p) - a) for p in des]
    return float(max(abs(complex(*q) - p) for q, p in zip(live, placed, strict=True)))


def add_sitl_report(rep: dict[str, Any], records: dict[str, dict[str, Any]], cfg: Any) -> None:
    rep["sitl"] = records
    recs = list(records.values())

    def worst(key: str) -> float | None:
        vals = [float(r[key]) for r in recs if r.get(key) is not None]
        return max(vals) if vals else None

    rounds = rep.get("rounds") or []
    lvp = [r["max_live_vs_planned_m"] for r in rounds if r.get("max_live_vs_planned_m") is not None]
    rep["sitl_summary"] = {
        "vehicles": len(recs),
        "speedup": cfg.fleet.sitl.speedup,
        "max_start_to_ready_s": worst("start_to_ready_s"),
        "max_ekf_ready_s": worst("ekf_ready_s"),
        "max_ekf_vs_truth_m": worst("ekf_vs_truth_m"),
        "max_overshoot_m": worst("max_overshoot_m"),
        "max_live_vs_planned_m": max(lvp) if lvp else None,
        "final_reference_offsets_m": _reference_offsets(rep),
        "final_max_shape_error_m": (
            shape_error_m(rep["live_final_xy"], rep["desired_xy"])
            if rep.get("live_final_xy") is not None
            else None
        ),
        "live_vs_planned_why": LIVE_VS_PLAN_WHY,
        "final_hold_s": getattr(
            cfg.fleet.sitl, "final_hold_s", None
        ),  # ArduCopter only (PX4: its wander hold)
        "max_final_hold_truth_wander_m": _worst_hold(recs, "truth_wander_m"),
        "max_final_hold_ekf_vs_truth_m": _worst_hold(recs, "ekf_vs_truth_max_m"),
    }


def _worst_hold(recs: list[dict[str, Any]], key: str) -> float | None:
    vals = [float(r["final_hold"][key]) for r in recs if r.get("final_hold")]
    return max(vals) if vals else None


def _reference_offsets(rep: dict[str, Any]) -> list[float] | None:
    if rep.get("live_final_xy") is None:
        return None
    live, des = np.asarray(rep["live_final_xy"]), np.asarray(rep["desired_xy"])
    return [float(np.hypot(*(live[k] - des[k]))) for k in (0, 1)]


def markdown_lines(rep: dict[str, Any]) -> list[str]:
    """The SITL section of ``report.md`` (empty for a built-in mission)."""
    s = rep.get("sitl_summary")
    if not s:
        return []
    out = [
        "",
        "## ArduCopter SITL",
        "",
        f"{s['vehicles']} real ArduCopter SITL processes at speedup {s['speedup']:g}; positions "
        "and errors are the simulator's truth (SIMSTATE).",
        "",
        f"- start to all ready (EKF, GUIDED, armed, at altitude): {s['max_start_to_ready_s']} s",
        f"- largest EKF-vs-truth offset at the end: {s['max_ekf_vs_truth_m']:.4f} m",
        f"- largest overshoot: {s['max_overshoot_m']:.3f} m",
        f"- references FY00, FY01 off their places by {s['final_reference_offsets_m']} m (truth); "
        f"shape error on the references' true places: {s['final_max_shape_error_m']} m",
        f"- live against plan: up to {s['max_live_vs_planned_m']} m: {s['live_vs_planned_why']}",
        "",
        "| drone | start to ready (s) | EKF ready (s) | EKF - truth (m) | max overshoot (m) |",
        "|---|---:|---:|---:|---:|",
    ]
    for k, r in sorted(rep["sitl"].items(), key=lambda kv: int(kv[0])):
        out.append(
            f"| FY{int(k):02d} | {r.get('start_to_ready_s')} | {r.get('ekf_ready_s')} | "
            f"{r['ekf_vs_truth_m']:.4f} | {r['max_overshoot_m']:.3f} |"
        )
    return out
