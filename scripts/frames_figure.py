"""Figures for docs/frames.md and docs/localization.md (PNG, matplotlib, degrees only here).

    .venv/bin/python scripts/frames_figure.py

Writes docs/img/frames.png (formation frame, NED, bearing angle) and
docs/img/localization_ambiguity_fy07.png (where FY07 cannot name one hidden emitter, Fig. 8-9).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from companion.localization import identify_by_consistency_from_alphas, identify_from_alphas
from protocol.geometry import PAPER_FORMATION, bearing_angle

IMG = Path(__file__).resolve().parents[1] / "docs" / "img"


def frames_figure(path: Path) -> None:
    f = PAPER_FORMATION
    xy = f.all_desired_xy()
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    t = np.linspace(0, 2 * math.pi, 400)
    ax.plot(100 * np.cos(t), 100 * np.sin(t), color="0.8", lw=1)
    for k, (x, y) in enumerate(xy):
        ax.plot(x, y, "o", color="tab:red" if k in (0, 1) else "tab:blue")
        ax.annotate(f"FY0{k}", (x, y), textcoords="offset points", xytext=(6, 6))
        if k >= 1:
            ax.plot(x + 20 * np.cos(t), y + 20 * np.sin(t), color="0.85", lw=0.8, ls="--")
    # axes of the formation frame = local ENU-like (x east, y north)
    ax.annotate("", (140, 0), (0, 0), arrowprops={"arrowstyle": "->", "lw": 1.5})
    ax.annotate("", (0, 140), (0, 0), arrowprops={"arrowstyle": "->", "lw": 1.5})
    ax.text(142, -8, "x = east\n(NED: E)", fontsize=9)
    ax.text(4, 142, "y = north (NED: N)\nNED down = -altitude", fontsize=9)
    # polar angle of FY03
    arc = np.linspace(0, math.radians(80), 50)
    ax.plot(30 * np.cos(arc), 30 * np.sin(arc), color="tab:green")
    ax.text(24, 14, "θ = 80° (FY03)", color="tab:green", fontsize=9)
    # bearing angle at FY03 from FY00 to FY02 (Table 7 check value 70 deg)
    p, lo, hi = xy[3], xy[0], xy[2]
    for q in (lo, hi):
        ax.plot([p[0], q[0]], [p[1], q[1]], color="tab:orange", lw=1)
    a0 = math.atan2(*(lo - p)[::-1])
    alpha = float(bearing_angle(p, lo, hi))
    arc = np.linspace(a0, a0 + alpha, 50)
    ax.plot(p[0] + 25 * np.cos(arc), p[1] + 25 * np.sin(arc), color="tab:orange", lw=2)
    ax.annotate(
        "",
        p + 25 * np.array([math.cos(a0 + alpha), math.sin(a0 + alpha)]),
        p + 25 * np.array([math.cos(arc[-3]), math.sin(arc[-3])]),
        arrowprops={"arrowstyle": "->", "color": "tab:orange"},
    )
    ax.text(
        p[0] + 8, p[1] - 38, f"α = {math.degrees(alpha):.0f}°\nccw FY00→FY02", color="tab:orange"
    )
    ax.set_aspect("equal")
    ax.set_xlim(-160, 175)
    ax.set_ylim(-150, 175)
    ax.set_title(
        "Formation frame (origin FY00's place, x east, y north, θ ccw from x);\n"
        "dashed: 20 m deviation disks; bearing angle at FY03 (Table 7: 70°)"
    )
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def ambiguity_figure(path: Path, step_m: float = 0.6) -> None:
    f = PAPER_FORMATION
    y = 7
    c = f.desired_xy(y)
    g = np.arange(-20.0, 20.0 + 1e-9, step_m)
    gx, gy = np.meshgrid(g, g)
    inside = gx**2 + gy**2 <= 400.0
    pts = np.stack([gx[inside], gy[inside]], -1) + c
    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    for ax, x in zip(axes, (6, 5), strict=True):
        a1 = bearing_angle(pts, f.desired_xy(0), f.desired_xy(1))
        ax_ = bearing_angle(pts, f.desired_xy(0), f.desired_xy(x))
        hier = np.array(
            [identify_from_alphas(y, a, {0: b}).status for a, b in zip(a1, ax_, strict=True)]
        )
        ours = np.array(
            [
                identify_by_consistency_from_alphas(y, a, {0: b}).status
                for a, b in zip(a1, ax_, strict=True)
            ]
        )
        ax.scatter(pts[:, 0], pts[:, 1], s=2, color="0.85")
        m1 = hier != "identified"
        m2 = ours != "identified"
        ax.scatter(
            pts[m1, 0],
            pts[m1, 1],
            s=3,
            color="tab:red",
            label=f"Table 8 alone ambiguous ({m1.mean():.1%})",
        )
        ax.scatter(
            pts[m2, 0],
            pts[m2, 1],
            s=3,
            color="tab:blue",
            label=f"with α1 too ambiguous ({m2.mean():.1%})",
        )
        ax.plot(*c, "k+")
        ax.set_aspect("equal")
        ax.set_title(f"FY07 within 20 m, one hidden emitter FY0{x} (X = Y-{y - x})")
        ax.legend(loc="upper right", fontsize=8)
        ax.set_xlabel("x east (m)")
        ax.set_ylabel("y north (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    IMG.mkdir(parents=True, exist_ok=True)
    frames_figure(IMG / "frames.png")
    ambiguity_figure(IMG / "localization_ambiguity_fy07.png")
    print(f"wrote {IMG / 'frames.png'} and {IMG / 'localization_ambiguity_fy07.png'}")


if __name__ == "__main__":
    main()
