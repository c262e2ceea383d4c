"""Benchmark: accuracy under noisy bearings, closed loop, against the Cramer-Rao bound.

Table 9 start, the golden seed-1 predict schedule (30 rounds, ``/work/golden/plan-predict-1.json``
or, without it, ``emitcon-simhost plan --explore predict --seed 1 --float32``'s schedule), every
receiver running ``companion.estimation`` (``simhost.planner.noisy``). For each case the median
over seeds of the final max formation error, next to the worst drone's CRLB
(``companion.estimation.crlb_rms_m``, emitters exact) and the issue's target; "today" is the
single-snapshot predict step (``companion.peje.predict_step``) on the same bearings.

    .venv/bin/python benchmarks/noise_accuracy.py [--seeds 11,12,13] [--crlb] [--plan]
        [--plan-seeds 100-109] [--ga-seeds 0,1,2] [--cases all|quick|none] [--ablations]
        [--sigma-table] [--mc]

``--crlb`` prints the bound for the golden and a round-robin schedule; ``--plan`` plans for
noise at 0.5 degrees as ``emcon-simhost plan --noise-deg 0.5`` does (the GA on the covariance
model, then the polish; ``simhost.planner.noise_search``) with the GA seeds ``--ga-seeds`` and
flies each schedule against the golden one on the sensor seeds ``--plan-seeds``;
``--sigma-table`` prints the final error against sigma (probe, today's predict step, the fused
estimator with 1 and 10 snapshots, on the golden schedules and on noise-aware ones) beside the
worst drone's bound, on the sensor seeds ``--seeds`` (``simhost.experiments.noise_vs_sigma``);
``--mc`` measures a Monte Carlo fitness (the closed loop itself on a few planning seeds, common
random numbers) against the covariance model: its cost and whether its ranking of schedules
carries over to other seeds; ``--ablations`` flies the design alternatives of ``docs/noise.md``
(independent emitter errors, no linearisation term, deadbands...).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.estimation import (
    ControlConfig,
    EstimatorConfig,
    crlb_rms_m,
    network_crlb_rms_m,
    snapshot_bound_m,
)
from companion.estimation.network import NetworkModel
from companion.peje.params import SearchParams
from protocol.geometry import PAPER_FORMATION
from simhost.experiments.noise_vs_sigma import SigmaSetup, run_sigma_table, sigma_table_markdown
from simhost.planner import plan
from simhost.planner.encoding import gene_table
from simhost.planner.ga import GAConfig, round_robin_codes, run_ga
from simhost.planner.metrics import position_errors_m
from simhost.planner.noise_fitness import NoiseEvaluator, expected_final_error_m
from simhost.planner.noise_plan import NoiseSpec
from simhost.planner.noise_search import polish_codes
from simhost.planner.noisy import NoisyMissionConfig, simulate_noisy_mission
from simhost.planner.starts import table9_xy
from simhost.planner.today_noisy import simulate_today_noisy

GOLDEN = Path("/work/golden/plan-predict-1.json")
GOLDEN_PROBE = Path("/work/golden/plan-probe-1.json")


def golden_schedule(explore: str = "predict") -> list[tuple[int, ...]]:
    """The schedule of ``emcon-simhost plan --explore M --seed 1 --float32`` (a default
    mission's), from /work/golden when it is there."""
    path = GOLDEN if explore == "predict" else GOLDEN_PROBE
    if path.is_file():
        return [tuple(r) for r in json.loads(path.read_text())["schedule"]]
    return list(plan(table9_xy(), explore=explore, seed=1, float32_transport=True).schedule)


def today_predict(
    start: np.ndarray, schedule: list[tuple[int, ...]], noise_rad: float, seed: int
) -> float:
    """Final max error of today's predict mode: one snapshot a round, no fusion."""
    traj = simulate_today_noisy(start, schedule, noise_rad, seed, PAPER_FORMATION)
    return float(position_errors_m(traj[-1], PAPER_FORMATION).max())


@dataclass(frozen=True)
class Case:
    name: str
    sigma_deg: float
    snapshots: int = 1
    hover_m: float = 0.0
    wrong: float = 0.0
    miss: float = 0.0
    drift_rad: float | None = None
    target: str = ""
    today: bool = False


CASES = (
    Case("noise-free", 0.0, target="~1e-9 m (predict)", today=True),
    Case("0.01 deg", 0.01, today=True),
    Case("0.1 deg", 0.1, target="<= 3x bound (goal 2x)", today=True),
    Case("0.1 deg, K=10", 0.1, snapshots=10, target="<= 3x bound"),
    Case("0.5 deg", 0.5, target="NEES 1.4-3.0, 2-sigma 76-96 %", today=True),
    Case("1 deg", 1.0, target="<= 3x bound", today=True),
    Case("2 deg", 2.0, target="< start error, every seed"),
    Case("0.1 deg, hover 0.05 m", 0.1, hover_m=0.05, target="<= 0.35 m"),
    Case("0.1 deg, 10 % wrong tracks", 0.1, wrong=0.1),
    Case("0.1 deg, 20 % missed", 0.1, miss=0.2),
    Case("0.1 deg, K=10, heading drift", 0.1, snapshots=10, drift_rad=0.01),
)


def run_case(case: Case, schedule: list[tuple[int, ...]], seeds: list[int]) -> dict:
    start = table9_xy()
    cfg = NoisyMissionConfig(
        noise_std_rad=math.radians(case.sigma_deg),
        snapshots=case.snapshots,
        hover_std_m=case.hover_m,
        wrong_track_probability=case.wrong,
        miss_probability=case.miss,
        heading_drift_rad=case.drift_rad,
    )
    finals, nees, worst_round = [], [], []
    t0 = time.perf_counter()
    for s in seeds:
        m = simulate_noisy_mission(start, schedule, cfg, s)
        finals.append(m.final_max_error_m)
        worst_round.append(float(m.max_error_per_round_m[1:].max()))
        nees.append(m.nees())
    el = (time.perf_counter() - t0) / len(seeds)
    a = np.concatenate([x[np.isfinite(x)] for x in nees])
    bound = (
        float(np.max(crlb_rms_m(schedule, math.radians(case.sigma_deg), case.snapshots)[2:]))
        if case.sigma_deg > 0
        else 0.0
    )
    today = (
        statistics.median(
            today_predict(start, schedule, math.radians(case.sigma_deg), s) for s in seeds
        )
        if case.today
        else None
    )
    return {
        "case": case.name,
        "median_final_m": statistics.median(finals),
        "max_final_m": max(finals),
        "bound_m": bound,
        "ratio": statistics.median(finals) / bound if bound > 0 else None,
        "nees": float(np.mean(a)),
        "in_2sigma": float(np.mean(a <= 4.0)),
        "n_estimates": int(a.size),
        "worst_round_m": max(worst_round),
        "today_m": today,
        "target": case.target,
        "s_per_mission": el,
    }


def print_table(rows: list[dict], seeds: list[int]) -> None:
    start_err = float(position_errors_m(table9_xy(), PAPER_FORMATION).max())
    print(
        f"Table 9 (start max error {start_err:.2f} m), golden seed-1 schedule, 30 rounds, "
        f"seeds {seeds}; median over seeds of the final max error"
    )
    hdr = (
        f"{'case':<30} {'final m':>10} {'worst seed':>10} {'bound m':>9} {'x bound':>7} "
        f"{'NEES':>5} {'in 2s':>6} {'n':>5} {'today m':>9}  target"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        ratio = f"{r['ratio']:.2f}" if r["ratio"] is not None else "-"
        today = f"{r['today_m']:.3g}" if r["today_m"] is not None else "-"
        print(
            f"{r['case']:<30} {r['median_final_m']:>10.3g} {r['max_final_m']:>10.3g} "
            f"{r['bound_m']:>9.3g} {ratio:>7} {r['nees']:>5.2f} {100 * r['in_2sigma']:>5.1f}% "
            f"{r['n_estimates']:>5} {today:>9}  {r['target']}"
        )
    mean_s = statistics.mean(r["s_per_mission"] for r in rows)
    print(f"(mean time per simulated mission {mean_s:.2f} s)")


def print_crlb(schedule: list[tuple[int, ...]]) -> None:
    f = PAPER_FORMATION
    table = gene_table(f)
    rr = list(table.schedule(round_robin_codes(table, 30, 1)))
    print("\nCRLB (emitters and receivers at their desired places), per-drone RMS bound, m")
    for name, sc in (("golden seed-1", schedule), ("round-robin, 1 a round", rr)):
        for sig, k in ((0.1, 1), (0.1, 10), (1.0, 1)):
            b = crlb_rms_m(sc, math.radians(sig), k)[2:]
            print(
                f"  {name:<24} sigma {sig:>4} deg K={k:<3} worst {b.max():.4f}  "
                f"median {np.median(b):.4f}  per drone {np.round(b, 3).tolist()}"
            )
    des = f.all_desired_xy()
    worst = max(
        (snapshot_bound_m(des[k], des[[0, 1, x]], math.radians(0.1)), k, x)
        for k in f.non_reference_ids
        for x in f.non_reference_ids
        if x != k
    )
    print(
        f"  one snapshot, three emitters, 0.1 deg: worst {worst[0]:.3f} m "
        f"(receiver FY0{worst[1]}, emitters FY00, FY01, FY0{worst[2]})"
    )
    cen = network_crlb_rms_m(schedule, math.radians(0.1))[2:]
    print(
        f"  centralised (all bearings pooled, every origin unknown), golden, 0.1 deg: worst "
        f"{cen.max():.4f}  per drone {np.round(cen, 3).tolist()}"
    )
    model = NetworkModel(f, math.radians(0.1))
    tab = table.codes(schedule)[None]
    print(
        f"  formation covariance model (emitters' own errors included), golden, 0.1 deg: "
        f"soft-max final RMS {float(expected_final_error_m(tab, model)[0]):.4f} m"
    )


def _finals(schedule: list[tuple[int, ...]], seeds: list[int], sigma_deg: float) -> list[float]:
    cfg = NoisyMissionConfig(noise_std_rad=math.radians(sigma_deg))
    return [simulate_noisy_mission(table9_xy(), schedule, cfg, s).final_max_error_m for s in seeds]


def run_plan(
    schedule: list[tuple[int, ...]], seeds: list[int], sigma_deg: float, ga_seeds: list[int]
) -> None:
    """Noise-aware plans (as ``plan --noise-deg`` makes them) against the golden schedule."""
    f = PAPER_FORMATION
    table = gene_table(f)
    spec = NoiseSpec(math.radians(sigma_deg))
    model = spec.network_model(f)
    golden_codes = table.codes(schedule)
    print(
        f"\nNoise-aware planning at {sigma_deg} deg (K=1), flown closed loop on sensor seeds "
        f"{seeds[0]}..{seeds[-1]} ({len(seeds)} seeds); model = soft-max final RMS of the "
        "covariance model (the fitness)"
    )
    ref = _finals(schedule, seeds, sigma_deg)
    ref_med = statistics.median(ref)
    print(
        f"  {'golden seed-1 (noise-free plan)':<44} model "
        f"{float(expected_final_error_m(golden_codes[None], model)[0]):.3f} m  median "
        f"{ref_med:.3f} m  mean {statistics.mean(ref):.3f} m"
    )
    for gs in ga_seeds:
        for sweeps in (0, spec.polish_sweeps, 6):
            t0 = time.perf_counter()
            res = plan(
                table9_xy(),
                explore="predict",
                seed=gs,
                float32_transport=True,
                noise=NoiseSpec(spec.noise_std_rad, polish_sweeps=sweeps),
            )
            el = time.perf_counter() - t0
            assert res.noise is not None
            fin = _finals(list(res.schedule), seeds, sigma_deg)
            med = statistics.median(fin)
            label = f"GA seed {gs}, 20x20 + {res.noise.polish_sweeps} polish sweeps"
            print(
                f"  {label:<44} model {res.noise.expected_error_m:.3f} m  median {med:.3f} m  "
                f"mean {statistics.mean(fin):.3f} m  reduction {100 * (1 - med / ref_med):5.1f} %"
                f"  (plan {el:.1f} s)"
            )
    t0 = time.perf_counter()
    cfg = GAConfig(population=60, generations=150, mutation_p=0.05)
    out = run_ga(NoiseEvaluator(model), 30, cfg, np.random.default_rng(2))
    el = time.perf_counter() - t0
    fin = _finals(list(table.schedule(out.best_codes)), seeds, sigma_deg)
    print(
        f"  {'GA 60x150 alone (seed 2, mutation 0.05)':<44} model "
        f"{1 / math.sqrt(out.best_fitness[-1]):.3f} m  median {statistics.median(fin):.3f} m  "
        f"mean {statistics.mean(fin):.3f} m  reduction "
        f"{100 * (1 - statistics.median(fin) / ref_med):5.1f} %  (GA {el:.1f} s)"
    )
    for name, codes in (
        ("round-robin", round_robin_codes(table, 30, 1)),
        ("golden", golden_codes),
    ):
        t0 = time.perf_counter()
        _, e, n = polish_codes(codes, model, 6)
        el = time.perf_counter() - t0
        print(f"  polish of {name:<12} alone: model {e:.3f} m after {n} sweeps ({el:.1f} s)")


def run_mc(schedule: list[tuple[int, ...]], sigma_deg: float, eval_seeds: list[int]) -> None:
    """A Monte Carlo fitness (closed-loop median final max error on planning seeds, the same
    seeds for every schedule) against the covariance model: cost, and whether its ranking of
    schedules the model rates alike carries over to the evaluation seeds."""
    plan_seeds = list(range(2000, 2000 + len(eval_seeds)))
    print(
        f"\nMonte Carlo fitness at {sigma_deg} deg: planning seeds {plan_seeds[0]}.."
        f"{plan_seeds[-1]}, evaluation seeds {eval_seeds[0]}..{eval_seeds[-1]}"
    )
    f = PAPER_FORMATION
    table = gene_table(f)
    model = NoiseSpec(math.radians(sigma_deg)).network_model(f)
    cands = {"golden": schedule}
    for gs in range(4):
        res = plan(
            table9_xy(), explore="predict", seed=gs, noise=NoiseSpec(math.radians(sigma_deg))
        )
        cands[f"noise-aware, GA seed {gs}"] = list(res.schedule)
    t0 = time.perf_counter()
    a = {k: statistics.median(_finals(v, plan_seeds, sigma_deg)) for k, v in cands.items()}
    per_mission = (time.perf_counter() - t0) / (len(cands) * len(plan_seeds))
    t0 = time.perf_counter()
    n_model = 200
    codes = np.repeat(table.codes(schedule)[None], n_model, axis=0)
    expected_final_error_m(codes, model)
    per_model = (time.perf_counter() - t0) / n_model
    b = {k: statistics.median(_finals(v, eval_seeds, sigma_deg)) for k, v in cands.items()}
    for k in cands:
        m = float(expected_final_error_m(table.codes(cands[k])[None], model)[0])
        print(f"  {k:<26} model {m:.3f} m  MC planning seeds {a[k]:.3f} m  eval seeds {b[k]:.3f} m")
    aware = [k for k in cands if k != "golden"]
    ra = {k: i for i, k in enumerate(sorted(aware, key=a.__getitem__))}
    rb = {k: i for i, k in enumerate(sorted(aware, key=b.__getitem__))}
    n = len(aware)
    rho = 1 - 6 * sum((ra[k] - rb[k]) ** 2 for k in aware) / (n * (n * n - 1))
    print(
        f"  rank correlation (Spearman) of the noise-aware schedules, planning vs evaluation "
        f"seeds: {rho:+.2f}; MC cost {per_mission:.2f} s a mission ({len(plan_seeds)} per "
        f"fitness), model {1e3 * per_model:.2f} ms a schedule"
    )


def run_sigma(seeds: list[int]) -> None:
    """The final error against sigma (docs/results.md's table) on the golden schedules."""
    table = gene_table(PAPER_FORMATION)
    setup = SigmaSetup(
        start_xy=table9_xy(),
        probe_codes=table.codes(golden_schedule("probe")),
        predict_codes=table.codes(golden_schedule("predict")),
        params=SearchParams(),
        ga=GAConfig(),
        plan_seed=1,
        seeds=tuple(seeds),
    )
    print(
        f"\nFinal max error against sigma: golden seed-1 probe and predict schedules, noise-aware "
        f"schedules planned with seed 1, sensor seeds {seeds}; median [25 %, 75 %] over seeds"
    )
    rows = run_sigma_table(setup, progress=lambda line: print("  " + line, flush=True))
    print()
    print("\n".join(sigma_table_markdown(rows)))


ABLATIONS: tuple[tuple[str, float, dict, dict, dict], ...] = (
    # name, sigma_deg, NoisyMissionConfig kw, EstimatorConfig kw, ControlConfig kw
    ("network model (default)", 0.1, {}, {}, {}),
    ("independent emitter errors", 0.1, {"beliefs": "independent"}, {}, {}),
    ("broadcast positions", 0.1, {"beliefs": "broadcast"}, {}, {}),
    ("exact emitters (oracle)", 0.1, {"beliefs": "exact"}, {}, {}),
    ("no linearisation term", 0.1, {}, {"linearisation_factor": 0.0}, {}),
    ("deadband 0", 0.1, {}, {}, {"deadband_sigma": 0.0}),
    ("deadband 1 sigma", 0.1, {}, {}, {"deadband_sigma": 1.0}),
    ("deadband 0 at 1 deg", 1.0, {}, {}, {"deadband_sigma": 0.0}),
    ("deadband 0.5 at 1 deg (default)", 1.0, {}, {}, {}),
    ("deadband 1 sigma at 1 deg", 1.0, {}, {}, {"deadband_sigma": 1.0}),
    ("noise-free, linearisation term", 0.0, {}, {}, {}),
    ("noise-free, no linearisation term", 0.0, {}, {"linearisation_factor": 0.0}, {}),
    ("0.01 deg, no linearisation term", 0.01, {}, {"linearisation_factor": 0.0}, {}),
)


def run_ablations(schedule: list[tuple[int, ...]], seeds: list[int]) -> None:
    print(f"\nDesign ablations (seeds {seeds[0]}..{seeds[-1]}): median final max error, NEES")
    for name, sig, world, est, ctl in ABLATIONS:
        sigma = math.radians(sig)
        cfg = NoisyMissionConfig(
            noise_std_rad=sigma,
            estimator=EstimatorConfig(noise_std_rad=sigma, **est) if est else None,
            control=ControlConfig(**ctl),
            **world,
        )
        fin, nees = [], []
        for s in seeds:
            m = simulate_noisy_mission(table9_xy(), schedule, cfg, s)
            fin.append(m.final_max_error_m)
            n = m.nees()
            nees.append(n[np.isfinite(n)])
        a = np.concatenate(nees)
        inside = 100 * float(np.mean(a <= 4))
        print(
            f"  {name:<36} sigma {sig:>4} deg  final {statistics.median(fin):>9.3g} m  "
            f"worst seed {max(fin):>9.3g} m  NEES {np.mean(a):6.2f}  in 2s {inside:5.1f} %"
        )


def _seeds(text: str) -> list[int]:
    if "-" in text and "," not in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="11,12,13", help="e.g. 11,12,13 or 20-29")
    ap.add_argument("--cases", default="all", choices=("all", "quick", "none"))
    ap.add_argument("--crlb", action="store_true")
    ap.add_argument("--plan", action="store_true")
    ap.add_argument("--plan-seeds", default="100-109")
    ap.add_argument("--plan-sigma-deg", type=float, default=0.5)
    ap.add_argument("--ga-seeds", default="1", help="GA seeds of the noise-aware plans")
    ap.add_argument("--ablations", action="store_true")
    ap.add_argument("--sigma-table", action="store_true")
    ap.add_argument("--mc", action="store_true")
    args = ap.parse_args()
    schedule = golden_schedule()
    seeds = _seeds(args.seeds)
    if args.cases != "none":
        cases = CASES if args.cases == "all" else CASES[:3]
        print_table([run_case(c, schedule, seeds) for c in cases], seeds)
    if args.crlb:
        print_crlb(schedule)
    if args.plan:
        run_plan(schedule, _seeds(args.plan_seeds), args.plan_sigma_deg, _seeds(args.ga_seeds))
    if args.mc:
        run_mc(schedule, args.plan_sigma_deg, _seeds(args.plan_seeds))
    if args.sigma_table:
        run_sigma(seeds)
    if args.ablations:
        run_ablations(schedule, seeds)


if __name__ == "__main__":
    main()
