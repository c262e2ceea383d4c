"""Mission plots from a report dict: ``trajectories.png`` (Fig. 21 style) and ``fitness.png``.

Fig. 21 of the paper shows, per round, each drone's polar radius ρ and its polar angle θ offset so
that every desired angle is 0. ``fitness.png`` shows the planner's best fitness per generation when
the plan has a history, and the live max error per round (log scale) in every case.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from protocol.geometry import wrap_pi, xy_to_polar


def _track(report: Mapping[str, Any], key: str) -> np.ndarray:
    """Positions per round, shape (rounds + 1, n, 2), starting with the initial positions."""
    rows = [report["initial_xy"]] + [r[key] for r in report.get("rounds", []) if r.get(key)]
    return np.asarray(rows, dtype=float)


def plot_trajectories(report: Mapping[str, Any], path: Path) -> None:
    live = _track(report, "live_xy")
    desired = np.asarray(report["desired_xy"], dtype=float)
    rho, theta = xy_to_polar(live)
    _, theta_d = xy_to_polar(desired)
    dtheta_deg = np.degrees(np.asarray(wrap_pi(theta - theta_d[None, :])))
    rounds = np.arange(live.shape[0])
    fig, (ax_r, ax_t) = plt.subplots(1, 2, figsize=(12, 4.5))
    for k in range(1, live.shape[1]):
        ax_r.plot(rounds, rho[:, k], marker=".", label=f"FY{k:02d}")
        ax_t.plot(rounds, dtheta_deg[:, k], marker=".", label=f"FY{k:02d}")
    ax_r.set(xlabel="round", ylabel="ρ (m)", title="(a) polar radius ρ")
    ax_t.set(xlabel="round", ylabel="θ − θ desired (°)", title="(b) polar angle θ, offset")
    for ax in (ax_r, ax_t):
        ax.grid(True, alpha=0.3)
    ax_t.legend(fontsize=7, ncol=3)
    fig.suptitle(f"Live mission {report.get('run', '')}: positions after each round")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_fitness(report: Mapping[str, Any], path: Path) -> None:
    history = [float(v) for v in (report.get("plan") or {}).get("fitness_history") or []]
    rounds = report.get("rounds", [])
    ncols = 2 if history else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6 * ncols, 4.5), squeeze=False)
    ax = axes[0, 0]
    errors = [r.get("max_error_m", math.nan) for r in rounds]
    planned = [r.get("planned_max_error_m", math.nan) for r in rounds]
    x = [r["round"] for r in rounds]
    ax.semilogy(x, errors, marker="o", label="live")
    if any(math.isfinite(p) for p in planned):
        ax.semilogy(x, planned, linestyle="--", marker="x", label="planned")
    ax.set(xlabel="round", ylabel="max distance to desired (m)", title="error per round")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    if history:
        ax2 = axes[0, 1]
        ax2.semilogy(np.arange(len(history)), history, marker=".")
        ax2.set(xlabel="generation", ylabel="best fitness 1/Δd²", title="planner fitness")
        ax2.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
