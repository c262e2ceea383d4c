"""Mission plots from a report dict: ``trajectories.png`` (Fig. 21 style) and ``fitness.png``.

``trajectories.png`` is cartesian for any formation (top view and distance per round); on a circle
it adds Fig. 21 of the paper: per round, each drone's polar radius ρ and its polar angle θ offset
so that every desired angle is 0. ``fitness.png`` shows the planner's best fitness per generation
when the plan has a history, and the live max error per round (log scale) in every case.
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
from simhost.report import run_title


def _track(report: Mapping[str, Any], key: str) -> np.ndarray:
    """Positions per round, shape (rounds + 1, n, 2), starting with the initial positions."""
    rows = [report["initial_xy"]] + [r[key] for r in report.get("rounds", []) if r.get(key)]
    return np.asarray(rows, dtype=float)


#: Legends list every drone up to this many; larger formations get none (unreadable).
MAX_LEGEND_DRONES = 12


def plot_trajectories(report: Mapping[str, Any], path: Path) -> None:
    """Cartesian panels for any formation: (a) the top view (x east, y north) of every drone's
    path from its start (dot) to its last place, desired places as crosses; (b) each drone's
    distance to its desired place per round (log scale). A circle adds Fig. 21's polar panels:
    (c) ρ and (d) θ offset so that every desired angle is 0."""
    from simhost.report import formation_of

    live = _track(report, "live_xy")
    desired = np.asarray(report["desired_xy"], dtype=float)
    n = live.shape[1]
    circle = formation_of(report).is_circle
    rounds = np.arange(live.shape[0])
    nrows = 2 if circle else 1
    fig, axes = plt.subplots(nrows, 2, figsize=(12, 4.8 * nrows), squeeze=False)
    ax_xy, ax_d = axes[0]
    dist = np.hypot(*(live - desired[None]).transpose(2, 0, 1))
    for k in range(n):
        (line,) = ax_xy.plot(live[:, k, 0], live[:, k, 1], lw=0.8, label=f"FY{k:02d}")
        ax_xy.plot(live[0, k, 0], live[0, k, 1], ".", color=line.get_color())
        if k >= 2:  # FY00 and FY01 never move
            ax_d.semilogy(rounds, np.maximum(dist[:, k], 1e-12), marker=".", lw=0.8)
    ax_xy.plot(desired[:, 0], desired[:, 1], "kx", ms=5, label="desired")
    ax_xy.set(xlabel="x east (m)", ylabel="y north (m)", title="(a) top view: paths, desired ×")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_d.set(xlabel="round", ylabel="distance to desired (m)", title="(b) distance per drone")
    if circle:
        rho, theta = xy_to_polar(live)
        _, theta_d = xy_to_polar(desired)
        dtheta_deg = np.degrees(np.asarray(wrap_pi(theta - theta_d[None, :])))
        ax_r, ax_t = axes[1]
        for k in range(1, n):
            ax_r.plot(rounds, rho[:, k], marker=".", label=f"FY{k:02d}")
            ax_t.plot(rounds, dtheta_deg[:, k], marker=".", label=f"FY{k:02d}")
        ax_r.set(xlabel="round", ylabel="ρ (m)", title="(c) polar radius ρ (Fig. 21a)")
        ax_t.set(xlabel="round", ylabel="θ − θ desired (°)", title="(d) polar angle θ, offset")
    for ax in axes.flat:
        ax.grid(True, which="both", alpha=0.3)
    if n <= MAX_LEGEND_DRONES:
        ax_xy.legend(fontsize=7, ncol=3)
    fig.suptitle(f"Live mission, {run_title(report)}: {n} drones, positions after each round")
    # fixed margins, not tight_layout: its extra draw was a third of a mission's plotting CPU
    # (1.6 -> 1.0 s for the two figures, measured), and every mission plots
    top, bottom = (0.92, 0.07) if circle else (0.86, 0.12)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=bottom, top=top, wspace=0.25, hspace=0.3)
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
    left = 0.07 if history else 0.13  # fixed margins (see plot_trajectories)
    fig.subplots_adjust(left=left, right=0.98, bottom=0.12, top=0.92, wspace=0.25)
    fig.savefig(path, dpi=110)
    plt.close(fig)
