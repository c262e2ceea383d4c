"""``emcon-simhost reproduce``: Tables 11-12, Fig. 21, 24-31 of the paper's §6, regenerated.

Writes PNG + CSV/markdown into ``--out`` and a summary markdown (``--summary``, default
``<out>/summary.md``). ``--quick`` runs a small seeded version (CI).

``--formation SPEC`` runs the same experiments on any formation (``circle:N:R``, a JSON file,
inline JSON; default the paper's ``circle:10:100``) from ``--start`` (default Table 9 on the
paper's formation, ``random:0.1:0`` elsewhere). The polar tables and figures (Table 11, Fig. 21's
ρ/θ, Fig. 28's ρ/θ errors) exist on circles only; every formation gets the cartesian ones
(Table 12, the distance of every drone to its place per round, Fig. 28's x/y errors).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from companion.explore import PredictMode, ProbeMode, explore_mode_names
from companion.peje.params import SearchParams
from protocol.formation_cli import add_formation_arguments, formation_from_args
from protocol.formation_spec import formation_spec
from protocol.geometry import PAPER_FORMATION, Formation, wrap_pi, xy_to_polar
from simhost.experiments.noise_vs_sigma import reproduce_noise_section
from simhost.planner.ga import GAConfig
from simhost.planner.plan import PlanResult, plan
from simhost.planner.starts import default_start_spec, random_start_xy, start_positions

PAPER_MODE = ProbeMode.name  # the paper's explore mode (Tables 11-12, Fig. 21, 27, 29-31)
#: One run of a sensitivity grid (Fig. 24-26): its curve's label, GA and search parameters.
_Setting = tuple[str, GAConfig, SearchParams]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="directory for PNG/CSV/markdown")
    parser.add_argument("--summary", type=Path, default=None, help="summary markdown path")
    parser.add_argument("--image-prefix", default="", help="prefix of image links in the summary")
    parser.add_argument("--quick", action="store_true", help="small seeded version for CI")
    parser.add_argument("--seed", type=int, default=0, help="the documented seed")
    add_formation_arguments(parser)
    parser.add_argument(
        "--start",
        default=None,
        help="table9 (circle:10:100 only; its default) | random:<fraction>:<seed> (default "
        "random:0.1:0 elsewhere) | FILE | inline JSON",
    )


def _plot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def _plateau_generation(mean_fitness: tuple[float, ...], frac: float = 0.05) -> int:
    """First generation (1-based) after which log10(mean fitness) stays within ``frac`` of its
    total range from its final value."""
    lg = np.log10(np.asarray(mean_fitness))
    span = max(float(lg.max() - lg.min()), 1e-12)
    ok = np.abs(lg - lg[-1]) <= frac * span
    g = len(lg)
    while g > 0 and ok[g - 1]:
        g -= 1
    return g + 1


def _tables(res: PlanResult, out: Path, F: Formation) -> str:
    fin = res.final_xy
    des = F.all_desired_xy()
    t11 = ""
    if F.is_circle:
        t11 = _table11(res, out, F) + "\n\nTable 12 (Cartesian):\n\n"
    lines = [
        "| UAV | x final (m) | x desired | Δx (m) | y final (m) | y desired | Δy (m) |",
        "|---|---|---|---|---|---|---|",
    ]
    rows12 = []
    for k in F.ids:
        d = fin[k] - des[k]
        rows12.append([f"FY{k:02d}", fin[k, 0], des[k, 0], d[0], fin[k, 1], des[k, 1], d[1]])
        lines.append(
            f"| FY{k:02d} | {fin[k, 0]:.6f} | {des[k, 0]:.5f} | {d[0]:+.2e} | {fin[k, 1]:.6f} | "
            f"{des[k, 1]:.5f} | {d[1]:+.2e} |"
        )
    _write_csv(
        out / "table12.csv", ["uav", "x_m", "x_des_m", "dx_m", "y_m", "y_des_m", "dy_m"], rows12
    )
    t12 = "\n".join(lines)
    (out / "table12.md").write_text(t12 + "\n")
    return t11 + t12


def _table11(res: PlanResult, out: Path, F: Formation) -> str:
    fin = res.final_xy
    rho, th = xy_to_polar(fin)
    lines = [
        "| UAV | ρ final (m) | ρ desired | Δρ (m) | θ final (°) | θ desired | Δθ (°) |",
        "|---|---|---|---|---|---|---|",
    ]
    rows11 = []
    for k in F.ids:
        rd, td = F.desired_polar(k)
        dth = 0.0 if k == 0 else float(np.degrees(wrap_pi(th[k] - td)))
        t_deg = 0.0 if k == 0 else float(np.degrees(th[k]))
        rows11.append([f"FY{k:02d}", rho[k], rd, rho[k] - rd, t_deg, math.degrees(td), dth])
        lines.append(
            f"| FY{k:02d} | {rho[k]:.6f} | {rd:.3f} | {rho[k] - rd:+.2e} | {t_deg:.6f} | "
            f"{math.degrees(td):.2f} | {dth:+.2e} |"
        )
    _write_csv(
        out / "table11.csv",
        ["uav", "rho_m", "rho_des_m", "d_rho_m", "theta_deg", "theta_des_deg", "d_theta_deg"],
        rows11,
    )
    t11 = "\n".join(lines)
    (out / "table11.md").write_text(t11 + "\n")
    return t11


def _trajectory_plot(res: PlanResult, path: Path, title: str, F: Formation) -> str:
    """Fig. 21 style ρ/θ per round on a circle (``path``), else each drone's distance to its
    desired place and its x/y offsets per round (``path`` with ``_rho_theta`` -> ``_xy``); the
    file name written."""
    if F.is_circle:
        _rho_theta_plot(res, path, title, F)
        return path.name
    path = path.with_name(path.name.replace("_rho_theta", "_xy"))
    plt = _plot()
    d = res.positions_xy - F.all_desired_xy()[None]
    dist = np.hypot(d[..., 0], d[..., 1])
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    r = np.arange(dist.shape[0])
    for k in F.non_reference_ids:
        ax[0].semilogy(r, np.maximum(dist[:, k], 1e-12), label=f"FY{k:02d}")
        ax[1].plot(res.positions_xy[:, k, 0], res.positions_xy[:, k, 1], lw=0.8)
    des = F.all_desired_xy()
    ax[1].plot(des[:, 0], des[:, 1], "kx", ms=5)
    ax[0].set(xlabel="round", ylabel="distance to desired (m)", title=f"{title}: error per drone")
    ax[1].set(xlabel="x east (m)", ylabel="y north (m)", title=f"{title}: top view, desired ×")
    ax[1].set_aspect("equal", adjustable="datalim")
    if F.n_drones <= 12:
        ax[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    rows = [[i, k, dist[i, k], d[i, k, 0], d[i, k, 1]] for i in r for k in F.ids]
    _write_csv(path.with_suffix(".csv"), ["round", "uav", "distance_m", "dx_m", "dy_m"], rows)
    return path.name


def _rho_theta_plot(res: PlanResult, path: Path, title: str, F: Formation) -> None:
    plt = _plot()
    rho, th = xy_to_polar(res.positions_xy)
    th_des = np.array([F.desired_polar(k)[1] for k in F.ids])
    dth = np.degrees(wrap_pi(th - th_des))
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    r = np.arange(rho.shape[0])
    for k in range(1, F.n_drones):
        ax[0].plot(r, rho[:, k], label=f"FY{k:02d}")
        ax[1].plot(r, dth[:, k], label=f"FY{k:02d}")
    ax[0].set(xlabel="round", ylabel="ρ (m)", title=f"{title}: polar radius")
    ax[1].set(xlabel="round", ylabel="θ − θ* (°)", title=f"{title}: polar angle (offset)")
    ax[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    rows = [[i, k, rho[i, k], dth[i, k]] for i in r for k in F.ids]
    _write_csv(path.with_suffix(".csv"), ["round", "uav", "rho_m", "dtheta_deg"], rows)


def run(args: argparse.Namespace) -> int:
    t_all = time.perf_counter()
    try:
        F = formation_from_args(args)
        start_spec = args.start if args.start is not None else default_start_spec(F)
        start = start_positions(start_spec, F)
    except ValueError as exc:
        print(f"emcon-simhost reproduce: {exc}", file=sys.stderr)
        return 2
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    quick = bool(args.quick)
    seed = int(args.seed)
    pre = args.image_prefix
    plt = _plot()
    params = SearchParams()
    ga = GAConfig(population=6, generations=3) if quick else GAConfig()
    if quick:
        params = dataclasses.replace(params, n_adj=10)
    paper = F == PAPER_FORMATION
    start_name = "Table 9" if start_spec == "table9" else f"start {start_spec}"
    spec = formation_spec(F)
    on = "" if paper else f" --formation {spec if len(spec) <= 60 else '<file>'}"
    if start_spec != default_start_spec(F):
        on += f" --start {start_spec}"
    md: list[str] = [
        "# Results: the paper's §6 regenerated"
        + ("" if paper else f" on a {F.n_drones}-drone formation"),
        "",
        f"Command: `emcon-simhost reproduce --out {out}{' --quick' if quick else ''}{on}` "
        f"(seed {seed}). Search: w = h = {params.w}, ΔS0 = {params.step0_m} m, "
        f"N_inter = {params.n_inter}, η_inter = {params.eta_inter}, η_outer = {params.eta_outer},"
        f" N_adj = {params.n_adj}; GA: S = {ga.population}, G = {ga.generations}, "
        f"P = {ga.mutation_p}. All positions float64 (no float32 transport).",
        "",
    ]

    # --- Tables 11, 12 and Fig. 21 (probe, documented seed) ---------------------------------
    def plan_on(st: np.ndarray, **kw: Any) -> PlanResult:
        return plan(st, formation=F, **kw)

    best = plan_on(start, seed=seed, explore=PAPER_MODE, params=params, ga=ga)
    polar = (
        f", max radial {best.max_radial_error_m:.3e} m (paper: 1.0e-4 m), max angular "
        f"{best.max_angular_error_deg:.3e}° (paper: 1.3e-4°)"
        if F.is_circle
        else ""
    )
    md += [
        f"## {'Tables 11 and 12' if F.is_circle else 'Table 12'} (probe mode, {start_name}, "
        f"seed {seed})",
        "",
        f"Max error {best.max_error_m:.3e} m{polar}; plan took {best.elapsed_s:.2f} s.",
        "",
        _tables(best, out, F),
        "",
    ]
    n_seeds = 3 if quick else 10
    probe_runs = [
        plan_on(start, seed=s, explore=PAPER_MODE, params=params, ga=ga) for s in range(n_seeds)
    ]
    polar = (
        f"median max radial error "
        f"{statistics.median(r.max_radial_error_m for r in probe_runs):.3e} m (worst "
        f"{max(r.max_radial_error_m for r in probe_runs):.3e}), median max angular error "
        f"{statistics.median(r.max_angular_error_deg for r in probe_runs):.3e}° (worst "
        f"{max(r.max_angular_error_deg for r in probe_runs):.3e}°), "
        if F.is_circle
        else ""
    )
    md += [
        f"Over seeds 0..{n_seeds - 1}: {polar}median max error "
        f"{statistics.median(r.max_error_m for r in probe_runs):.3e} m.",
        "",
    ]
    name = _trajectory_plot(best, out / "fig21_rho_theta.png", "GA-IADNS probe", F)
    what = "ρ and θ" if F.is_circle else "distance to the desired place"
    md += [f"## Fig. 21: {what} per round", "", f"![Fig. 21]({pre}{name})", ""]

    # --- predict mode on Table 9 ------------------------------------------------------------
    pred = [
        plan_on(start, seed=s, explore=PredictMode.name, params=params, ga=ga)
        for s in range(n_seeds)
    ]
    p0 = pred[0]
    md += [
        f"## Predict mode (ours), {start_name}",
        "",
        f"Seed {seed}: max error {p0.max_error_m:.3e} m after {len(p0.schedule)} rounds, "
        f"every drone within 1 mm after round {p0.first_round_within(1e-3)}, within 1e-9 m "
        f"after round {p0.first_round_within(1e-9)}. Over seeds 0..{n_seeds - 1}: 1 mm after "
        f"rounds {[r.first_round_within(1e-3) for r in pred]}, final max errors "
        f"median {statistics.median(r.max_error_m for r in pred):.3e} m, worst "
        f"{max(r.max_error_m for r in pred):.3e} m.",
        "",
    ]
    name = _trajectory_plot(p0, out / "predict_rho_theta.png", "GA-IADNS predict", F)
    md += [f"![predict]({pre}{name})", ""]

    # --- Fig. 24-26 sensitivity ---------------------------------------------------------------
    s_vals = [6, 10] if quick else [10, 20, 30, 40]
    p_vals = [0.01, 0.1] if quick else [0.001, 0.005, 0.01, 0.1]
    e_vals = [0.5, 0.8] if quick else [0.1, 0.3, 0.5, 0.8]

    def sensitivity(
        settings: list[_Setting], shape: tuple[int, int]
    ) -> tuple[np.ndarray, dict[str, tuple[float, ...]]]:
        """The paper's plan on ``start`` for each setting, row-major: the grid of mean log10
        fitness of that ``shape``, and each run's curve by its label."""
        curves = {
            label: plan_on(start, seed=seed, explore=PAPER_MODE, params=p, ga=g).mean_fitness
            for label, g, p in settings
        }
        grid = np.array([float(np.mean(np.log10(c))) for c in curves.values()]).reshape(shape)
        return grid, curves

    grid_sp, curves_sp = sensitivity(
        [
            (f"S={sv}, P={pv}", dataclasses.replace(ga, population=sv, mutation_p=pv), params)
            for sv in s_vals
            for pv in p_vals
        ],
        (len(s_vals), len(p_vals)),
    )
    grid_eta, curves_eta = sensitivity(
        [
            (
                f"η_inter={ei}, η_outer={eo}",
                ga,
                dataclasses.replace(params, eta_inter=ei, eta_outer=eo),
            )
            for ei in e_vals
            for eo in e_vals
        ],
        (len(e_vals), len(e_vals)),
    )
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for a, g, xl, yl, xv, yv, t in (
        (ax[0], grid_sp, "P", "S", p_vals, s_vals, "(a) mean log10 fitness vs S, P"),
        (ax[1], grid_eta, "η_outer", "η_inter", e_vals, e_vals, "(b) vs η_inter, η_outer"),
    ):
        im = a.imshow(g, origin="lower", cmap="viridis")
        a.set_xticks(range(len(xv)), [str(v) for v in xv])
        a.set_yticks(range(len(yv)), [str(v) for v in yv])
        a.set(xlabel=xl, ylabel=yl, title=t)
        for (ii, jj), v in np.ndenumerate(g):
            a.text(jj, ii, f"{v:.1f}", ha="center", va="center", color="w", fontsize=8)
        fig.colorbar(im, ax=a)
    fig.tight_layout()
    fig.savefig(out / "fig24_sensitivity.png", dpi=90)
    plt.close(fig)
    _write_csv(
        out / "fig24a_S_P.csv",
        ["S", *[f"P={p}" for p in p_vals]],
        [[s, *row] for s, row in zip(s_vals, grid_sp.tolist(), strict=True)],
    )
    _write_csv(
        out / "fig24b_eta.csv",
        ["eta_inter", *[f"eta_outer={e}" for e in e_vals]],
        [[e, *row] for e, row in zip(e_vals, grid_eta.tolist(), strict=True)],
    )
    for name, curves in (("fig25_S_P_curves", curves_sp), ("fig26_eta_curves", curves_eta)):
        fig, a = plt.subplots(figsize=(7, 4.5))
        for lab, c in curves.items():
            a.plot(range(1, len(c) + 1), np.log10(c), label=lab)
        a.set(xlabel="generation", ylabel="log10 mean fitness")
        a.legend(fontsize=6, ncol=2)
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=90)
        plt.close(fig)
        _write_csv(
            out / f"{name}.csv",
            ["curve", "generation", "mean_fitness"],
            [[lab, g + 1, v] for lab, c in curves.items() for g, v in enumerate(c)],
        )
    bi = np.unravel_index(np.argmax(grid_sp), grid_sp.shape)
    be = np.unravel_index(np.argmax(grid_eta), grid_eta.shape)
    md += [
        "## Fig. 24-26: sensitivity (mean over generations of log10 mean fitness)",
        "",
        f"Best S, P: S = {s_vals[bi[0]]}, P = {p_vals[bi[1]]} (paper: S = 20, P = 0.01). "
        f"Best η: η_inter = {e_vals[be[0]]}, η_outer = {e_vals[be[1]]} (paper: 0.5, 0.8). "
        "Single seed per cell.",
        "",
        f"![Fig. 24]({pre}fig24_sensitivity.png)",
        "",
        f"![Fig. 25]({pre}fig25_S_P_curves.png) ![Fig. 26]({pre}fig26_eta_curves.png)",
        "",
    ]

    # --- Fig. 27-28 robustness ---------------------------------------------------------------
    n_rand = 2 if quick else 50
    levels = [0.1, 0.2, 0.3]
    rows = []
    stats_md = [
        "| mode | deviation | runs | converged (< 1e-3 m) | median max error (m) | "
        "worst (m) | median radial (m) | median angular (°) | median 1 mm round |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    modes = explore_mode_names()  # Fig. 28 for every registered explore mode
    box: dict[str, dict[float, list[np.ndarray]]] = {m: {} for m in modes}
    fit27: dict[float, list[float]] = {}
    for mode in modes:
        for lev in levels:
            res = []
            for s in range(n_rand):
                st = random_start_xy(lev, 1000 * int(lev * 100) + s, F)
                r = plan_on(st, seed=s, explore=mode, params=params, ga=ga)
                res.append(r)
                fin = r.final_xy
                rho, th = xy_to_polar(fin)
                d = fin - F.all_desired_xy()
                th_des = np.array([F.desired_polar(k)[1] for k in F.ids])
                rho_des = np.array(
                    [F.radius_m if F.is_circle else F.desired_polar(k)[0] for k in F.ids]
                )
                for k in F.non_reference_ids:
                    rows.append(
                        [
                            mode,
                            lev,
                            s,
                            k,
                            rho[k] - rho_des[k],
                            float(np.degrees(wrap_pi(th[k] - th_des[k]))),
                            d[k, 0],
                            d[k, 1],
                        ]
                    )
                if mode == PAPER_MODE:
                    fit27.setdefault(lev, []).append(float(np.log10(r.mean_fitness[-1])))
            box[mode][lev] = [
                np.array([row[4:] for row in rows if row[0] == mode and row[1] == lev])
            ]
            errs = [r.max_error_m for r in res]
            w1 = [r.first_round_within(1e-3) for r in res]
            w1v = [w for w in w1 if w is not None]
            radial = angular = "n/a"
            if F.is_circle:
                radial = f"{statistics.median(r.max_radial_error_m for r in res):.2e}"
                angular = f"{statistics.median(r.max_angular_error_deg for r in res):.2e}"
            stats_md.append(
                f"| {mode} | {int(lev * 100)}% R | {len(res)} | {sum(e < 1e-3 for e in errs)} | "
                f"{statistics.median(errs):.2e} | {max(errs):.2e} | {radial} | {angular} | "
                f"{statistics.median(w1v) if w1v else 'n/a'} |"
            )
    _write_csv(
        out / "fig28_final_errors.csv",
        ["mode", "deviation_fraction", "seed", "uav", "d_rho_m", "d_theta_deg", "dx_m", "dy_m"],
        rows,
    )
    fig, a = plt.subplots(figsize=(5, 4))
    a.boxplot([fit27[lv] for lv in levels], tick_labels=[f"{int(lv * 100)}% R" for lv in levels])
    a.set(ylabel="log10 final mean fitness", title="Fig. 27 (probe)")
    fig.tight_layout()
    fig.savefig(out / "fig27_fitness_box.png", dpi=90)
    plt.close(fig)
    titles = ["(a) ρ error (m)", "(b) θ error (°)", "(c) x error (m)", "(d) y error (m)"]
    panels = range(4) if F.is_circle else range(2, 4)  # polar errors on circles only
    for mode in modes:
        fig, axs_all = plt.subplots(1, len(panels), figsize=(3.5 * len(panels), 3.8))
        axs = dict(zip(panels, np.atleast_1d(axs_all), strict=True))
        for q in panels:
            axs[q].boxplot(
                [box[mode][lv][0][:, q] for lv in levels],
                tick_labels=[f"{int(lv * 100)}%" for lv in levels],
            )
            axs[q].set(title=titles[q])
            axs[q].ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
        fig.suptitle(f"Fig. 28 ({mode} mode): final errors per drone")
        fig.tight_layout()
        fig.savefig(out / f"fig28_{mode}_box.png", dpi=90)
        plt.close(fig)
    md += [
        f"## Fig. 27-28: robustness ({n_rand} seeded random starts per level)",
        "",
        "Start seed of level f and run s: `random:<f>:<1000*100f + s>`, GA seed s.",
        "",
        *stats_md,
        "",
        f"![Fig. 27]({pre}fig27_fitness_box.png)",
        "",
        *(line for mode in modes for line in (f"![Fig. 28 {mode}]({pre}fig28_{mode}_box.png)", "")),
    ]

    # --- Fig. 29-31 GA vs GA-IADNS --------------------------------------------------------------
    n_cmp = 3 if quick else 10
    cmp_rows = []
    runs = {"ga": [], "ga-iadns": []}
    for s in range(n_cmp):
        for alg in ("ga", "ga-iadns"):
            r = plan_on(start, seed=s, algorithm=alg, explore=PAPER_MODE, params=params, ga=ga)
            runs[alg].append(r)
            cmp_rows.append(
                [
                    alg,
                    s,
                    _plateau_generation(r.mean_fitness),
                    r.max_error_m,
                    r.max_radial_error_m,
                    r.max_angular_error_deg,
                ]
            )
    _write_csv(
        out / "fig29_ga_vs_gaiadns.csv",
        [
            "algorithm",
            "seed",
            "plateau_generation",
            "max_error_m",
            "max_radial_m",
            "max_angular_deg",
        ],
        cmp_rows,
    )
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for alg, c in (("ga", "tab:red"), ("ga-iadns", "tab:blue")):
        r0 = runs[alg][0]
        ax[0].plot(range(1, len(r0.mean_fitness) + 1), np.log10(r0.mean_fitness), c=c, label=alg)
        dd = [float(np.sum((p - F.all_desired_xy()) ** 2)) for p in r0.positions_xy[1:]]
        ax[1].plot(range(1, len(dd) + 1), -2 * np.log10(np.maximum(dd, 1e-30)), c=c, label=alg)
    ax[0].set(xlabel="generation", ylabel="log10 mean fitness", title="(a) mean fitness")
    ax[1].set(xlabel="round", ylabel="log10 fitness of best", title="(b) best scheme per round")
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(out / "fig29_ga_vs_gaiadns.png", dpi=90)
    plt.close(fig)
    name_ga = _trajectory_plot(runs["ga"][0], out / "fig30_31_ga.png", "GA", F)
    name_gi = _trajectory_plot(runs["ga-iadns"][0], out / "fig30_31_gaiadns.png", "GA-IADNS", F)
    cmp_md = [
        "| algorithm | seeds | median plateau generation | median max error (m) | "
        "median radial (m) | median angular (°) |",
        "|---|---|---|---|---|---|",
    ]
    for alg in ("ga", "ga-iadns"):
        rr = [row for row in cmp_rows if row[0] == alg]
        radial = angular = "n/a"
        if F.is_circle:
            radial = f"{statistics.median(x[4] for x in rr):.2e}"
            angular = f"{statistics.median(x[5] for x in rr):.2e}"
        cmp_md.append(
            f"| {alg} | {len(rr)} | {statistics.median(x[2] for x in rr)} | "
            f"{statistics.median(x[3] for x in rr):.2e} | {radial} | {angular} |"
        )
    md += [
        "## Fig. 29-31: standard GA against GA-IADNS (same seeds, same S, G, grid, N_inter)",
        "",
        "Standard GA: the same encoding and fitness, fixed-step search (spacing "
        f"{r.config['ga_step_m']} m, η_inter = η_outer = 1). Plateau generation: first "
        "generation after which log10 mean fitness stays within 5% of its range from the "
        "final value. Paper: GA-IADNS plateaus near generation 6, GA shows no clear plateau.",
        "",
        *cmp_md,
        "",
        f"![Fig. 29]({pre}fig29_ga_vs_gaiadns.png)",
        "",
        f"![Fig. 30-31 GA]({pre}{name_ga})",
        "",
        f"![Fig. 30-31 GA-IADNS]({pre}{name_gi})",
        "",
    ]
    # --- noisy bearings: error vs sigma, noise-aware planning (simhost.experiments) ----------
    md += reproduce_noise_section(start, seed, quick, params, ga, best, p0, out, pre)
    md += [f"Total time of this run: {time.perf_counter() - t_all:.0f} s.", ""]
    summary = args.summary or (out / "summary.md")
    summary.parent.mkdir(parents=True, exist_ok=True)
    summary.write_text("\n".join(md))
    print(f"wrote {summary} and figures in {out} ({time.perf_counter() - t_all:.0f} s)")
    return 0
