"""The noisy mission's part of ``report.json`` and ``report.md`` (docs/noise.md, "Live missions").

* ``"estimates"``: one record per receiver-round whose report carried the fused estimate:
  ``{"round", "uav", "estimate_xy", "covariance_xy", "true_xy"}`` (formation frame, m, m^2;
  ``true_xy`` where the vehicle really was while the sensor measured);
* ``"crlb"``: ``{"sigma_deg", "snapshots", "per_drone_rms_m"}``, the Cramer-Rao bound of the
  flown schedule (:func:`companion.estimation.crlb_rms_m`; null for FY00 and FY01);
* ``"estimation"``: the consistency of those estimates: receiver-rounds, mean NEES (2 degrees
  of freedom, ideal 2), the fraction inside the 2-sigma ellipse (NEES <= 4, ideal 86.5 %), and
  per drone the final error, the last reported 1-sigma (``sqrt(trace cov)``) and the bound.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from companion.estimation import crlb_rms_m


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def estimate_records(results: Sequence[Any]) -> list[dict[str, Any]]:
    """Every receiver-round's fused estimate with the truth (rounds with ``start_xy``)."""
    out = []
    for res in results:
        true = res.start_xy
        for k, st in sorted(res.reports.items()):
            if st.estimate_xy is None or st.covariance_xy is None or true is None:
                continue
            if k not in res.receivers or st.state == "emitting":
                continue
            out.append(
                {
                    "round": int(res.round),
                    "uav": int(k),
                    "estimate_xy": [float(v) for v in st.estimate_xy],
                    "covariance_xy": [[float(v) for v in row] for row in st.covariance_xy],
                    "true_xy": [float(v) for v in np.asarray(true)[k]],
                }
            )
    return out


def nees(record: Mapping[str, Any]) -> float:
    """Normalised estimation error squared of one estimate record."""
    e = np.asarray(record["estimate_xy"], dtype=float) - np.asarray(record["true_xy"], dtype=float)
    cov = np.asarray(record["covariance_xy"], dtype=float)
    return float(e @ np.linalg.solve(cov, e))


def noise_report(
    cfg: Any, schedule: Sequence[Sequence[int]], results: Sequence[Any], live_final: Any
) -> dict[str, Any]:
    """``estimates``, ``crlb`` and ``estimation`` of a noisy mission (module docstring)."""
    f = cfg.formation
    flown = [list(r.emitters) for r in results] or [list(r) for r in schedule]
    sigma = math.radians(cfg.sensor.noise_deg)
    bound = crlb_rms_m(flown, sigma, cfg.sensor.snapshots, f)
    est = estimate_records(results)
    values = np.array([nees(r) for r in est]) if est else np.zeros(0)
    desired = f.all_desired_xy()
    final = np.asarray(live_final, dtype=float)
    last: dict[int, dict[str, Any]] = {}
    for r in est:
        last[r["uav"]] = r
    per_drone = []
    for k in range(f.n_drones):
        err = float(np.hypot(*(final[k] - desired[k])))
        one_sigma = None
        if k in last:
            one_sigma = float(math.sqrt(max(np.trace(np.asarray(last[k]["covariance_xy"])), 0)))
        per_drone.append(
            {
                "uav": k,
                "final_error_m": err,
                "reported_1sigma_m": one_sigma,
                "crlb_rms_m": _finite_or_none(float(bound[k])),
            }
        )
    finite = [float(b) for b in bound if math.isfinite(b)]
    return {
        "estimates": est,
        "crlb": {
            "sigma_deg": float(cfg.sensor.noise_deg),
            "snapshots": int(cfg.sensor.snapshots),
            "per_drone_rms_m": [_finite_or_none(float(b)) for b in bound],
            "worst_m": max(finite) if finite else None,
        },
        "estimation": {
            "receiver_rounds": len(est),
            "nees_mean": float(values.mean()) if len(values) else None,
            "in_2sigma_fraction": float(np.mean(values <= 4.0)) if len(values) else None,
            "per_drone": per_drone,
        },
    }


def noise_markdown(report: Mapping[str, Any]) -> list[str]:
    """``report.md``'s noisy-bearings section (empty for a noise-free mission)."""
    crlb, est = report.get("crlb"), report.get("estimation")
    if not crlb or not est:
        return []

    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:.3g}"

    out = [
        f"## Noisy bearings: {crlb['sigma_deg']:g}°, {crlb['snapshots']} snapshot(s) a round",
        "",
        f"Receiver-rounds with a fused estimate: {est['receiver_rounds']}; mean NEES "
        f"{f(est['nees_mean'])} (ideal 2); inside the 2σ ellipse "
        + ("-" if est["in_2sigma_fraction"] is None else f"{100 * est['in_2sigma_fraction']:.1f} %")
        + " (ideal 86.5 %); worst drone's bound "
        + f"{f(crlb.get('worst_m'))} m.",
        "",
        "| UAV | final error (m) | reported 1σ (m) | CRLB (m) |",
        "|---|---:|---:|---:|",
    ]
    for d in est["per_drone"]:
        out.append(
            f"| FY{d['uav']:02d} | {d['final_error_m']:.3g} | {f(d['reported_1sigma_m'])} "
            f"| {f(d['crlb_rms_m'])} |"
        )
    out.append("")
    return out
