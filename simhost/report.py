"""Mission report: the ``report.json`` dictionary, its summary figures and ``report.md``.

The report is a plain JSON-able dict built by :func:`simhost.mission.reporting.build_report`
from a finished :class:`simhost.mission.Mission`; this module reads it and knows nothing of the
mission that made it. Keys used here:

* ``formation``: :func:`protocol.formation_spec.formation_record` (``{"radius_m", "n_circle"}``
  for a circle, ``{"desired_xy"}`` otherwise), read back by :func:`formation_of`;
* ``desired_xy``, ``initial_xy``, ``planned_final_xy``, ``live_final_xy``: lists of ``[x, y]``
  (formation frame, metres), row k is FY0k;
* ``rounds``: list of ``{"round", "emitters", "receivers", "live_xy", "planned_xy",
  "max_live_vs_planned_m", "max_error_m", "live_alt_m", ...}``;
* ``mission_altitude_m``: the altitude every vehicle must hold (within
  :data:`ALTITUDE_TOLERANCE_M`, checked on ``live_alt_m`` of every round except the drones a
  fault sent away, ``altitude_exempt``: ``{uav: from round}``);
* ``config``, ``timings``, ``counters``, ``identifications``, ``summary`` (free-form dicts).

No I/O except the two ``write_*`` helpers.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from protocol.formation_spec import formation_from_record, formation_spec
from protocol.geometry import Formation, wrap_pi, xy_to_polar
from simhost.rounds import max_distance_m

REPORT_SCHEMA = 1
ALTITUDE_TOLERANCE_M = 0.1  # every vehicle within this of the mission altitude, every round


def run_title(report: Mapping[str, Any]) -> str:
    """The run as the titles of the report and its plots name it, for any run name: ``run
    “mission”``, ``run “demo-predict”``, ``an unnamed run``. The name is quoted, never read as a
    word of the sentence (the default run ``mission`` gave "Live mission mission")."""
    run = str(report.get("run") or "").strip()
    return f"run “{run}”" if run else "an unnamed run"


def formation_of(report: Mapping[str, Any]) -> Formation:
    """The report's formation (the paper's when the report has none, as old reports)."""
    return formation_from_record(report.get("formation", {}), "report formation")


def is_circle_report(report: Mapping[str, Any]) -> bool:
    """True when the report's formation is a circle (polar figures apply)."""
    return formation_of(report).is_circle


def deviations(xy: ArrayLike, desired_xy: ArrayLike) -> dict[str, list[float]]:
    """Per-drone deviations of ``xy`` from ``desired_xy``: distance, radial, angular, x, y.

    Angular deviations are in degrees (report edge); FY00's angle is 0 by convention.
    """
    p = np.asarray(xy, dtype=float)
    d = np.asarray(desired_xy, dtype=float)
    rho, theta = xy_to_polar(p)
    rho_d, theta_d = xy_to_polar(d)
    dtheta = np.degrees(np.asarray(wrap_pi(theta - theta_d)))
    dtheta = np.where(rho_d > 0, dtheta, 0.0)
    return {
        "distance_m": np.hypot(*(p - d).T).tolist(),
        "radial_m": (rho - rho_d).tolist(),
        "angular_deg": dtheta.tolist(),
        "x_m": (p[:, 0] - d[:, 0]).tolist(),
        "y_m": (p[:, 1] - d[:, 1]).tolist(),
    }


def summarise(report: Mapping[str, Any]) -> dict[str, Any]:
    """Headline figures of a report (used for ``report["summary"]`` and the markdown header).

    The polar deviations (radial, angular) are those of a circle (Table 11); on any other
    formation they are None."""
    desired = report["desired_xy"]
    live = report["live_final_xy"]
    dev = deviations(live, desired)
    circle = is_circle_report(report)
    out: dict[str, Any] = {
        "final_max_error_m": float(np.max(dev["distance_m"])),
        "final_max_radial_dev_m": float(np.max(np.abs(dev["radial_m"]))) if circle else None,
        "final_max_angular_dev_deg": float(np.max(np.abs(dev["angular_deg"]))) if circle else None,
    }
    planned = report.get("planned_final_xy")
    if planned is not None:
        out["planned_final_max_error_m"] = max_distance_m(planned, desired)
        out["final_live_vs_planned_m"] = max_distance_m(live, planned)
    per_round = [
        r["max_live_vs_planned_m"]
        for r in report.get("rounds", [])
        if r.get("max_live_vs_planned_m") is not None
    ]
    out["max_live_vs_planned_m"] = float(max(per_round)) if per_round else None
    out["rounds_completed"] = len(report.get("rounds", []))
    out["late_reports"] = sum(len(r.get("late", [])) for r in report.get("rounds", []))
    out.update(altitude_check(report))
    return out


def altitude_check(report: Mapping[str, Any]) -> dict[str, Any]:
    """Every vehicle within :data:`ALTITUDE_TOLERANCE_M` of ``mission_altitude_m`` at the end
    of every round (``live_alt_m``), except drones in ``altitude_exempt`` from their round on.

    ``altitude_ok`` is None when the report has no altitudes (nothing to check), else a bool;
    ``max_altitude_error_m`` the largest deviation; ``altitude_problem`` names the worst drone and
    round when the check fails."""
    target = report.get("mission_altitude_m")
    exempt = {int(k): int(r) for k, r in (report.get("altitude_exempt") or {}).items()}
    worst: tuple[float, int, int, float] | None = None  # (error, round, uav, altitude)
    for r in report.get("rounds", []):
        alts = r.get("live_alt_m")
        if target is None or alts is None:
            continue
        for k, a in enumerate(alts):
            if k in exempt and r["round"] >= exempt[k]:
                continue
            err = abs(float(a) - float(target))
            if worst is None or err > worst[0]:
                worst = (err, int(r["round"]), k, float(a))
    if worst is None:
        return {"max_altitude_error_m": None, "altitude_ok": None, "altitude_problem": None}
    tol = float(report.get("altitude_tolerance_m", ALTITUDE_TOLERANCE_M))  # PX4: GPS grade
    ok = worst[0] <= tol
    problem = None
    if not ok:
        problem = (
            f"wrong altitude: FY{worst[2]:02d} at {worst[3]:.3f} m after round {worst[1]}, "
            f"the mission altitude is {float(target):g} m (tolerance {tol:g} m)"
        )
    return {"max_altitude_error_m": worst[0], "altitude_ok": ok, "altitude_problem": problem}


def report_passed(report: Mapping[str, Any]) -> bool:
    """All rounds ran, no round report was lost (nor, in a silent mission, a slot missed), and
    no vehicle left the mission altitude."""
    s = report.get("summary") or summarise(report)
    return (
        bool(report.get("complete"))
        and s["late_reports"] == 0
        and s.get("missed_reports", 0) == 0
        and s["altitude_ok"] is not False
    )


def _fmt(value: float, digits: int = 6) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}"


def _arrow(dev: float, tol: float = 5e-7) -> str:
    if abs(dev) <= tol:
        return ""
    return " ↑" if dev > 0 else " ↓"


def polar_table(live_xy: Sequence[Sequence[float]], desired_xy: Sequence[Sequence[float]]) -> str:
    """Table 11 style: ρ and θ of the live final positions against the desired ones."""
    rho, theta = xy_to_polar(np.asarray(live_xy, dtype=float))
    rho_d, theta_d = xy_to_polar(np.asarray(desired_xy, dtype=float))
    lines = [
        "| UAV | ρ live (m) | ρ desired (m) | Δρ (m) | θ live (°) | θ desired (°) | Δθ (°) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for k in range(len(rho)):
        th = math.degrees(float(theta[k])) if rho_d[k] > 0 or rho[k] > 1e-9 else 0.0
        th_d = math.degrees(float(theta_d[k])) if rho_d[k] > 0 else 0.0
        dth = math.degrees(float(wrap_pi(theta[k] - theta_d[k]))) if rho_d[k] > 0 else 0.0
        if rho_d[k] > 0 and th - th_d > 180:
            th -= 360.0
        drho = float(rho[k] - rho_d[k])
        lines.append(
            f"| FY{k:02d} | {_fmt(rho[k])} | {_fmt(rho_d[k])} | {abs(drho):.6f}{_arrow(drho)} "
            f"| {_fmt(th)} | {_fmt(th_d)} | {abs(dth):.6f}{_arrow(dth)} |"
        )
    return "\n".join(lines)


def cartesian_table(
    live_xy: Sequence[Sequence[float]], desired_xy: Sequence[Sequence[float]]
) -> str:
    """Table 12 style: x and y of the live final positions against the desired ones."""
    p = np.asarray(live_xy, dtype=float)
    d = np.asarray(desired_xy, dtype=float)
    lines = [
        "| UAV | x live (m) | x desired (m) | Δx (m) | y live (m) | y desired (m) | Δy (m) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for k in range(len(p)):
        dx, dy = float(p[k, 0] - d[k, 0]), float(p[k, 1] - d[k, 1])
        lines.append(
            f"| FY{k:02d} | {_fmt(p[k, 0])} | {_fmt(d[k, 0])} | {abs(dx):.6f}{_arrow(dx)} "
            f"| {_fmt(p[k, 1])} | {_fmt(d[k, 1])} | {abs(dy):.6f}{_arrow(dy)} |"
        )
    return "\n".join(lines)


def render_markdown(report: Mapping[str, Any]) -> str:
    """``report.md``: headline, Table 11/12 style tables, per-round errors, counters."""
    summary = report.get("summary") or summarise(report)
    cfg = report.get("config", {})
    timings = report.get("timings", {})
    formation = formation_of(report)
    polar = ""
    if summary.get("final_max_radial_dev_m") is not None:
        polar = (
            f" (radial {summary['final_max_radial_dev_m']:.3e} m, "
            f"angular {summary['final_max_angular_dev_deg']:.3e}°)"
        )
    spec = formation_spec(formation)
    shown = spec if len(spec) <= 80 else f"{formation.n_drones} drones (report.json: formation)"
    out = [
        f"# Mission report: {run_title(report)}",
        "",
        f"Formation: `{shown}`"
        + ("" if formation.is_circle else " (not a circle: cartesian table only)"),
        "",
        "Configuration: "
        + ", ".join(f"{k} = `{v}`" for k, v in cfg.items() if not isinstance(v, dict | list)),
        "",
        "## Result",
        "",
        f"- rounds completed: {summary.get('rounds_completed')}",
        f"- live final max error against desired: {summary['final_max_error_m']:.3e} m{polar}",
    ]
    if summary.get("planned_final_max_error_m") is not None:
        out.append(f"- planned final max error: {summary['planned_final_max_error_m']:.3e} m")
    if summary.get("max_live_vs_planned_m") is not None:
        out.append(
            f"- live against planned, max over all rounds: {summary['max_live_vs_planned_m']:.3e} m"
            f" (final {summary.get('final_live_vs_planned_m', float('nan')):.3e} m)"
        )
    out.append(f"- late or missing round reports: {summary.get('late_reports', 0)}")
    if summary.get("altitude_ok") is not None:
        if summary["altitude_ok"]:
            out.append(
                f"- altitude: every vehicle within {ALTITUDE_TOLERANCE_M:g} m of "
                f"{report.get('mission_altitude_m'):g} m after every round (largest deviation "
                f"{summary['max_altitude_error_m']:.3e} m)"
            )
        else:
            out.append(f"- **altitude: FAILED**, {summary['altitude_problem']}")
    if timings:
        out.append("- timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in timings.items()))
    out.append("")
    if formation.is_circle:
        out += [
            "## Live final against desired positions, polar (Table 11 style)",
            "",
            polar_table(report["live_final_xy"], report["desired_xy"]),
            "",
        ]
    out += [
        "## Live final against desired positions, cartesian (Table 12 style)",
        "",
        cartesian_table(report["live_final_xy"], report["desired_xy"]),
        "",
    ]
    rounds = report.get("rounds", [])
    if rounds:
        out += [
            "## Rounds",
            "",
            "| round | emitters | max error (m) | live vs planned (m) | wall (s) | late |",
            "|---:|---|---:|---:|---:|---|",
        ]
        for r in rounds:
            lvp = r.get("max_live_vs_planned_m")
            out.append(
                f"| {r['round']} | {','.join(str(e) for e in r['emitters'])} "
                f"| {r.get('max_error_m', float('nan')):.3e} "
                f"| {'-' if lvp is None else f'{lvp:.3e}'} | {r.get('wall_s', 0.0):.3f} "
                f"| {','.join(str(k) for k in r.get('late', [])) or '-'} |"
            )
        out.append("")
    from simhost.report_noise import noise_markdown

    out += noise_markdown(report)
    from simhost.sitl.report import markdown_lines as sitl_markdown

    out += sitl_markdown(report)
    idents = report.get("identifications") or {}
    if idents:
        out += [
            "## Emitter identification per companion",
            "",
            "| UAV | identifications | right | held ambiguous (rounds) |",
            "|---|---:|---:|---:|",
        ]
        for k, v in sorted(idents.items(), key=lambda kv: int(kv[0])):
            out.append(
                f"| FY{int(k):02d} | {v.get('count', 0)} | {v.get('right', 0)} "
                f"| {v.get('held_ambiguous_rounds', 0)} |"
            )
        out.append("")
    setpoints = (report.get("counters") or {}).get("setpoints_per_sysid") or {}
    if setpoints:
        out += ["## Setpoints received per vehicle (sysid: count)", ""]
        out.append(", ".join(f"{s}: {n}" for s, n in sorted(setpoints.items(), key=_int_key)))
        out.append("")
    return "\n".join(out)


def _int_key(kv: tuple[str, Any]) -> int:
    return int(kv[0])


def write_json(report: Mapping[str, Any], path: Path) -> None:
    Path(path).write_text(json.dumps(report, indent=1, sort_keys=False, default=_jsonable) + "\n")


def write_markdown(report: Mapping[str, Any], path: Path) -> None:
    Path(path).write_text(render_markdown(report))


def _jsonable(obj: object) -> object:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, tuple | set | frozenset):
        return list(obj)
    raise TypeError(f"not JSON serialisable in the report: {type(obj).__name__}")
