"""Final error against bearing noise: probe mode, today's predict step, the fused estimator with
1 and 10 snapshots a round (on the noise-free and on the noise-aware schedule), beside the
Cramér-Rao bound (worst drone); and noise-aware planning against the noise-free schedule.

Used by ``emcon-simhost reproduce`` (docs/results.md, "Noisy bearings") and
``benchmarks/noise_accuracy.py --sigma-table``; alone::

    .venv/bin/python -m simhost.experiments.noise_vs_sigma --out docs/img/results [--quick]

writes ``noise_vs_sigma.csv`` (median, quartiles, range, bound per method, sigma and K),
``noise_vs_sigma_seeds.csv`` (every seed's final max error), ``noise_vs_sigma.png``,
``noise_aware_plan.csv`` and the markdown section (``noise_vs_sigma.md``).

Every mission starts from the same start, flies one schedule per method (planned once, with the
plan seed; the noise-aware ones for each sigma and K) and is measured on the sensor seeds
``seeds`` (the noisy simulations' seeding, :mod:`simhost.planner.noisy`); the schedules never
see those seeds (the noise-aware planner uses the covariance model, no sensor draws).
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from companion.estimation import crlb_rms_m
from companion.peje.params import SearchParams
from protocol.geometry import PAPER_FORMATION, Formation
from simhost.planner.encoding import gene_table
from simhost.planner.ga import GAConfig
from simhost.planner.metrics import position_errors_m
from simhost.planner.noise_fitness import expected_final_error_m
from simhost.planner.noise_plan import NoiseSpec
from simhost.planner.noise_search import noise_aware_codes
from simhost.planner.noisy import simulate_noisy_mission
from simhost.planner.probe_noisy import ProbeNoise, simulate_noisy_probe
from simhost.planner.today_noisy import simulate_today_noisy

IntArray = NDArray[np.int64]
SIGMAS_DEG = (0.01, 0.1, 0.5, 1.0, 2.0)
QUICK_SIGMAS_DEG = (0.1, 1.0)
SNAPSHOTS = (1, 10)
SEEDS = tuple(range(100, 110))
QUICK_SEEDS = (100, 101)
COMPARE_SIGMA_DEG = 0.5
METHODS = ("probe", "today", "fused", "fused-noise-aware")
LABELS = {
    "probe": "probe (paper)",
    "today": "today (predict step)",
    "fused": "fused",
    "fused-noise-aware": "fused, noise-aware schedule",
}


@dataclass(frozen=True)
class SigmaRow:
    """One method at one sigma and K: every seed's final max error and the schedule's bound."""

    method: str
    sigma_deg: float
    snapshots: int
    finals_m: tuple[float, ...]
    bound_m: float
    seconds_per_mission: float

    @property
    def median_m(self) -> float:
        return float(statistics.median(self.finals_m))

    def quantile_m(self, q: float) -> float:
        return float(np.quantile(self.finals_m, q))


@dataclass(frozen=True, eq=False)
class SigmaSetup:
    """What the table flies: the start, the probe and the predict (noise-free) schedules as gene
    codes, the search and GA parameters and plan seed (noise-aware plans), the sensor seeds."""

    start_xy: NDArray[np.float64]
    probe_codes: IntArray
    predict_codes: IntArray
    params: SearchParams
    ga: GAConfig
    plan_seed: int
    seeds: tuple[int, ...] = SEEDS
    sigmas_deg: tuple[float, ...] = SIGMAS_DEG
    snapshots: tuple[int, ...] = SNAPSHOTS
    noise_aware: bool = True
    formation: Formation = PAPER_FORMATION
    _chosen: dict[tuple[float, int], tuple[IntArray, float]] = field(default_factory=dict)

    def noise_aware_codes(self, sigma_deg: float, snapshots: int) -> IntArray:
        """The noise-aware schedule for sigma and K (planned once, as ``plan`` plans it)."""
        key = (sigma_deg, snapshots)
        if key not in self._chosen:
            t0 = time.perf_counter()
            model = NoiseSpec(math.radians(sigma_deg), snapshots).network_model(self.formation)
            out = noise_aware_codes(
                model, self.params.n_adj, self.ga, np.random.default_rng(self.plan_seed)
            )
            self._chosen[key] = (out.codes, time.perf_counter() - t0)
        return self._chosen[key][0]

    def planning_s(self, sigma_deg: float, snapshots: int) -> float:
        """How long :meth:`noise_aware_codes` took to plan for sigma and K."""
        self.noise_aware_codes(sigma_deg, snapshots)
        return self._chosen[(sigma_deg, snapshots)][1]


def _final_max(positions_xy: NDArray[np.float64], formation: Formation) -> float:
    return float(position_errors_m(positions_xy[-1], formation).max())


def _bound(schedule: Sequence[Sequence[int]], sigma_rad: float, k: int, f: Formation) -> float:
    b = crlb_rms_m(schedule, sigma_rad, k, f)
    return float(np.max(b[np.isfinite(b)]))


def run_sigma_table(
    setup: SigmaSetup, progress: Callable[[str], None] | None = None
) -> list[SigmaRow]:
    """Every method at every sigma and K (probe and today: K = 1 only, their measurement)."""
    f = setup.formation
    table = gene_table(f)
    start = setup.start_xy
    rows: list[SigmaRow] = []
    for sigma_deg in setup.sigmas_deg:
        sigma = math.radians(sigma_deg)
        cases: list[tuple[str, int]] = [("probe", 1), ("today", 1)]
        for k in setup.snapshots:
            cases.append(("fused", k))
            if setup.noise_aware:
                cases.append(("fused-noise-aware", k))
        for method, k in cases:
            if method == "fused-noise-aware":
                setup.noise_aware_codes(sigma_deg, k)  # planned before the missions are timed
            t0 = time.perf_counter()
            if method == "probe":
                codes = setup.probe_codes
                traj = simulate_noisy_probe(
                    start, codes, setup.params, f, setup.seeds, ProbeNoise(sigma)
                )
                finals = [_final_max(t, f) for t in traj]
            elif method == "today":
                codes = setup.predict_codes
                sched = table.schedule(codes)
                finals = [
                    _final_max(simulate_today_noisy(start, sched, sigma, s, f), f)
                    for s in setup.seeds
                ]
            else:
                codes = (
                    setup.predict_codes
                    if method == "fused"
                    else setup.noise_aware_codes(sigma_deg, k)
                )
                cfg = NoiseSpec(sigma, k).mission_config(f, False)
                sched = table.schedule(codes)
                finals = [
                    simulate_noisy_mission(start, sched, cfg, s).final_max_error_m
                    for s in setup.seeds
                ]
            el = (time.perf_counter() - t0) / len(setup.seeds)
            row = SigmaRow(
                method, sigma_deg, k, tuple(finals), _bound(table.schedule(codes), sigma, k, f), el
            )
            rows.append(row)
            if progress is not None:
                progress(
                    f"{LABELS[method]:<28} {sigma_deg:>5} deg K={k:<2} median "
                    f"{row.median_m:.3g} m  bound {row.bound_m:.3g} m  {el:.2f} s/mission"
                )
    return rows


def _cell(rows: dict[tuple[str, float, int], SigmaRow], key: tuple[str, float, int]) -> str:
    r = rows.get(key)
    if r is None:
        return "-"
    return f"{r.median_m:.3g} [{r.quantile_m(0.25):.3g}, {r.quantile_m(0.75):.3g}]"


def sigma_table_markdown(rows: Sequence[SigmaRow]) -> list[str]:
    """One line per sigma: the bound and every method's median [25 %, 75 %] over seeds."""
    by = {(r.method, r.sigma_deg, r.snapshots): r for r in rows}
    ks = sorted({r.snapshots for r in rows})
    aware = any(r.method == "fused-noise-aware" for r in rows)
    head = ["σ (°)"]
    for k in ks:
        head.append(f"bound K={k} (m)")
        if k == 1:
            head += [LABELS["probe"], LABELS["today"]]
        head.append(f"fused K={k}")
        if aware:
            head.append(f"fused K={k}, noise-aware schedule")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for sigma in sorted({r.sigma_deg for r in rows}):
        cells = [f"{sigma:g}"]
        for k in ks:
            ref = by.get(("fused", sigma, k))
            cells.append(f"{ref.bound_m:.3g}" if ref else "-")
            if k == 1:
                cells += [_cell(by, ("probe", sigma, 1)), _cell(by, ("today", sigma, 1))]
            cells.append(_cell(by, ("fused", sigma, k)))
            if aware:
                cells.append(_cell(by, ("fused-noise-aware", sigma, k)))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def write_sigma_outputs(rows: Sequence[SigmaRow], out: Path, name: str = "noise_vs_sigma") -> None:
    """``<name>.csv``, ``<name>_seeds.csv`` and ``<name>.png`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    with (out / f"{name}.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "method",
                "sigma_deg",
                "snapshots",
                "seeds",
                "median_m",
                "q25_m",
                "q75_m",
                "min_m",
                "max_m",
                "crlb_worst_m",
                "median_over_bound",
            ]
        )
        for r in rows:
            w.writerow(
                [
                    r.method,
                    r.sigma_deg,
                    r.snapshots,
                    len(r.finals_m),
                    r.median_m,
                    r.quantile_m(0.25),
                    r.quantile_m(0.75),
                    min(r.finals_m),
                    max(r.finals_m),
                    r.bound_m,
                    r.median_m / r.bound_m,
                ]
            )
    with (out / f"{name}_seeds.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["method", "sigma_deg", "snapshots", "seed_index", "final_max_error_m"])
        for r in rows:
            for i, v in enumerate(r.finals_m):
                w.writerow([r.method, r.sigma_deg, r.snapshots, i, v])
    _plot(rows, out / f"{name}.png")


def _plot(rows: Sequence[SigmaRow], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5))
    styles = {
        ("probe", 1): ("tab:red", "o", "probe (paper), K=1"),
        ("today", 1): ("tab:orange", "s", "today: predict step, K=1"),
        ("fused", 1): ("tab:blue", "^", "fused, K=1"),
        ("fused-noise-aware", 1): ("tab:cyan", "v", "fused, noise-aware schedule, K=1"),
        ("fused", 10): ("tab:green", "^", "fused, K=10"),
        ("fused-noise-aware", 10): ("tab:olive", "v", "fused, noise-aware schedule, K=10"),
    }
    for (method, k), (color, marker, label) in styles.items():
        sel = sorted(
            (r for r in rows if r.method == method and r.snapshots == k), key=lambda r: r.sigma_deg
        )
        if not sel:
            continue
        x = np.array([r.sigma_deg for r in sel])
        med = np.array([r.median_m for r in sel])
        lo = med - np.array([r.quantile_m(0.25) for r in sel])
        hi = np.array([r.quantile_m(0.75) for r in sel]) - med
        ax.errorbar(x, med, yerr=[lo, hi], color=color, marker=marker, capsize=3, label=label)
    for k, ls in ((1, "--"), (10, ":")):
        sel = sorted(
            (r for r in rows if r.method == "fused" and r.snapshots == k), key=lambda r: r.sigma_deg
        )
        if sel:
            ax.plot(
                [r.sigma_deg for r in sel],
                [r.bound_m for r in sel],
                "k" + ls,
                label=f"CRLB worst drone, K={k}",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set(
        xlabel="bearing noise σ (°)",
        ylabel="final max error (m)",
        title="Final max formation error vs bearing noise (median, quartiles over seeds)",
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


@dataclass(frozen=True)
class PlanComparison:
    """Noise-aware schedule against the noise-free one at one sigma: modelled soft-max final
    error, every seed's closed-loop final max error and the planning time."""

    sigma_deg: float
    seeds: tuple[int, ...]
    free_model_m: float
    aware_model_m: float
    free_finals_m: tuple[float, ...]
    aware_finals_m: tuple[float, ...]
    planning_s: float

    @property
    def reduction(self) -> float:
        """1 - median(aware) / median(noise-free)."""
        return 1.0 - statistics.median(self.aware_finals_m) / statistics.median(self.free_finals_m)


def compare_noise_aware(setup: SigmaSetup, sigma_deg: float = COMPARE_SIGMA_DEG) -> PlanComparison:
    """The fused estimator (K=1) on the noise-free and the noise-aware schedule, same seeds."""
    f = setup.formation
    table = gene_table(f)
    spec = NoiseSpec(math.radians(sigma_deg))
    model = spec.network_model(f)
    aware = setup.noise_aware_codes(sigma_deg, 1)
    planning = setup.planning_s(sigma_deg, 1)
    cfg = spec.mission_config(f, False)
    finals = {}
    for name, codes in (("free", setup.predict_codes), ("aware", aware)):
        sched = table.schedule(codes)
        finals[name] = tuple(
            simulate_noisy_mission(setup.start_xy, sched, cfg, s).final_max_error_m
            for s in setup.seeds
        )
    err = expected_final_error_m(np.stack([setup.predict_codes, aware]), model)
    return PlanComparison(
        sigma_deg, setup.seeds, float(err[0]), float(err[1]), finals["free"], finals["aware"],
        planning,
    )  # fmt: skip


def write_comparison(cmp: PlanComparison, out: Path, name: str = "noise_aware_plan") -> None:
    with (out / f"{name}.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["schedule", "sigma_deg", "seed", "final_max_error_m", "modelled_error_m"])
        for sched, finals, model in (
            ("noise-free", cmp.free_finals_m, cmp.free_model_m),
            ("noise-aware", cmp.aware_finals_m, cmp.aware_model_m),
        ):
            for s, v in zip(cmp.seeds, finals, strict=True):
                w.writerow([sched, cmp.sigma_deg, s, v, model])


def noise_section(
    setup: SigmaSetup,
    out: Path,
    image_prefix: str = "",
    progress: Callable[[str], None] | None = None,
) -> list[str]:
    """Run the table and the comparison, write their files, return the markdown section."""
    t0 = time.perf_counter()
    rows = run_sigma_table(setup, progress)
    write_sigma_outputs(rows, out)
    cmp = compare_noise_aware(setup)
    write_comparison(cmp, out)
    seeds = setup.seeds
    seed_text = f"{seeds[0]}..{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    r = setup.params.n_adj
    probes = setup.params.n_inter * (setup.params.w + 1) * (setup.params.h + 1)
    fm = statistics.median
    md = [
        "## Noisy bearings: final error against σ",
        "",
        f"Start as above, {r} rounds, sensor seeds {seed_text} ({len(seeds)} seeds); median "
        "[25 %, 75 %] over seeds of the final max error (m). Probe: the probe plan above flown "
        f"with noisy probes ({probes} a receiver-round, `simhost.planner.probe_noisy`); today: "
        "the predict plan above, one snapshot a round, the predict step; fused: the same "
        "schedule, every receiver running `companion.estimation` (`simhost.planner.noisy`) "
        "with K snapshots a round; noise-aware schedule: planned for that σ and K "
        f"(`plan --noise-deg`, plan seed {setup.plan_seed}). Bound: the worst drone's CRLB of "
        "the predict schedule (emitters exact). Files: `noise_vs_sigma.csv` (quartiles, range, "
        "bound of every row), `noise_vs_sigma_seeds.csv`.",
        "",
        *sigma_table_markdown(rows),
        "",
        f"![error vs sigma]({image_prefix}noise_vs_sigma.png)",
        "",
        f"Noise-aware planning at {cmp.sigma_deg}° (K=1), the same {len(seeds)} seeds: "
        f"noise-free schedule modelled {cmp.free_model_m:.3f} m, median final max error "
        f"{fm(cmp.free_finals_m):.3f} m; noise-aware schedule modelled {cmp.aware_model_m:.3f} m "
        f"(planned in {cmp.planning_s:.1f} s), {fm(cmp.aware_finals_m):.3f} m: "
        f"{abs(100 * cmp.reduction):.1f} % {'lower' if cmp.reduction >= 0 else 'higher'} "
        "(`noise_aware_plan.csv`; docs/noise.md discusses "
        "the 20 % target and the spread of a 10-seed median).",
        "",
        f"Noise section: {time.perf_counter() - t0:.0f} s.",
        "",
    ]
    (out / "noise_vs_sigma.md").write_text("\n".join(md))
    return md


def reproduce_setup(
    start_xy: NDArray[np.float64],
    seed: int,
    quick: bool,
    params: SearchParams,
    ga: GAConfig,
    probe_codes: IntArray,
    predict_codes: IntArray,
) -> SigmaSetup:
    """The setup ``reproduce`` uses: its search and GA parameters and its probe and predict plans
    of the documented seed; ``quick``: sigmas 0.1 and 1 degree, seeds 100-101, no noise-aware
    column (the comparison at 0.5 degrees still plans one)."""
    return SigmaSetup(
        start_xy=np.asarray(start_xy, dtype=float),
        probe_codes=np.asarray(probe_codes, dtype=np.int64),
        predict_codes=np.asarray(predict_codes, dtype=np.int64),
        params=params,
        ga=ga,
        plan_seed=seed,
        seeds=QUICK_SEEDS if quick else SEEDS,
        sigmas_deg=QUICK_SIGMAS_DEG if quick else SIGMAS_DEG,
        noise_aware=not quick,
    )


def reproduce_noise_section(
    start_xy: NDArray[np.float64],
    seed: int,
    quick: bool,
    params: SearchParams,
    ga: GAConfig,
    probe_plan: object,
    predict_plan: object,
    out: Path,
    image_prefix: str = "",
) -> list[str]:
    """``reproduce``'s noise section from its probe and predict :class:`PlanResult` s."""
    table = gene_table(PAPER_FORMATION)
    setup = reproduce_setup(
        start_xy,
        seed,
        quick,
        params,
        ga,
        table.codes(probe_plan.schedule),  # type: ignore[attr-defined]
        table.codes(predict_plan.schedule),  # type: ignore[attr-defined]
    )
    return noise_section(setup, out, image_prefix)


def main(argv: Sequence[str] | None = None) -> int:
    """The section alone, with reproduce's parameters (``--quick``: 10 rounds, GA 6 x 3)."""
    from simhost.planner.plan import plan
    from simhost.planner.starts import table9_xy

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=0, help="plan seed (reproduce's documented one)")
    ap.add_argument("--image-prefix", default="")
    args = ap.parse_args(argv)
    params = SearchParams(n_adj=10) if args.quick else SearchParams()
    ga = GAConfig(population=6, generations=3) if args.quick else GAConfig()
    start = table9_xy()
    table = gene_table(PAPER_FORMATION)
    codes = {
        m: table.codes(plan(start, seed=args.seed, explore=m, params=params, ga=ga).schedule)
        for m in ("probe", "predict")
    }
    setup = reproduce_setup(
        start, args.seed, args.quick, params, ga, codes["probe"], codes["predict"]
    )
    noise_section(setup, args.out, args.image_prefix, progress=print)
    print(f"wrote {args.out / 'noise_vs_sigma.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
