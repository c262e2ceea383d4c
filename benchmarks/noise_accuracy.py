"""Benchmark: accuracy under noisy bearings, closed loop, against the Cramer-Rao bound.

Table 9 start, the golden seed-1 predict schedule (30 rounds, ``/work/golden/plan-predict-1.json``
or, without it, ``emitcon-simhost plan --explore predict --seed 1 --float32``'s schedule), every
receiver running ``companion.estimation`` (``simhost.planner.noisy``). For each case the median
over seeds of the final max formation error, next to the worst drone's CRLB
(``companion.estimation.crlb_rms_m``, emitters exact) and the issue's target; "today" is the
single-snapshot predict step (``companion.peje.predict_step``) on the same bearings.

    .venv/bin/python benchmarks/noise_accuracy.py [--seeds 11,12,13] [--crlb] [--plan]
        [--plan-seeds 100-109] [--cases all|quick|none] [--ablations]

``--crlb`` prints the bound for the golden and a round-robin schedule; ``--plan`` runs the GA
with the noise-aware fitness (``simhost.planner.noise_fitness``) at 0.5 degrees and flies its
schedule against the golden one; ``--ablations`` flies the design alternatives of
``docs/noise.md`` (independent emitter errors, no linearisation term, deadbands...).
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
from companion.peje import angle_emitters, predict_step
from companion.round_logic import hold_refused
from protocol.geometry import PAPER_FORMATION, wrap_2pi
from simhost.planner.encoding import gene_table
from simhost.planner.ga import GAConfig, round_robin_codes, run_ga
from simhost.planner.metrics import position_errors_m
from simhost.planner.noise_fitness import NoiseEvaluator, expected_final_error_m
from simhost.planner.noisy import NoisyMissionConfig, simulate_noisy_mission
from simhost.planner.starts import table9_xy
from simhost.sensor import SensorModel

GOLDEN = Path("/work/golden/plan-predict-1.json")


def golden_schedule() -> list[tuple[int, ...]]:
    if GOLDEN.is_file():
        return [tuple(r) for r in json.loads(GOLDEN.read_text())["schedule"]]
    from simhost.planner import plan

    return list(plan(table9_xy(), explore="predict", seed=1, float32_transport=True).schedule)


def today_predict(
    start: np.ndarray, schedule: list[tuple[int, ...]], noise_rad: float, seed: int
) -> float:
    """Final max error of today's predict mode: one snapshot a round, no fusion."""
    f = PAPER_FORMATION
    model = SensorModel(noise_std_rad=noise_rad, seed=seed)
    local = np.zeros_like(start)
    for r, em in enumerate(schedule):
        pos = start + local
        tracks = model.tracks(r, em)
        new = local.copy()
        for k in f.non_reference_ids:
            if k in em:
                continue
            rd = model.observe(k, pos[k], {j: pos[j] for j in em}, tracks)
            b = {tracks.emitters_by_track[x.track]: x.bearing_rad for x in rd}
            ang = angle_emitters(em, f)
            alpha = wrap_2pi(np.array([b[j] - b[0] for j in ang]))
            try:
                step = predict_step(local[k], alpha, em, k, f)
            except ValueError:
                continue
            new[k] = hold_refused(step.target_local_xy, local[k])
        local = new
    return float(position_errors_m(start + local, f).max())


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


def run_plan(schedule: list[tuple[int, ...]], seeds: list[int], sigma_deg: float) -> None:
    f = PAPER_FORMATION
    table = gene_table(f)
    model = NetworkModel(f, math.radians(sigma_deg))
    t0 = time.perf_counter()
    cfg = GAConfig(population=60, generations=150, mutation_p=0.05)
    out = run_ga(NoiseEvaluator(model), 30, cfg, np.random.default_rng(2))
    el = time.perf_counter() - t0
    chosen = list(table.schedule(out.best_codes))
    pred = {
        name: float(expected_final_error_m(table.codes(sc)[None], model)[0])
        for name, sc in (("golden", schedule), ("noise-aware", chosen))
    }
    print(
        f"\nNoise-aware planning at {sigma_deg} deg: GA {cfg.population}x{cfg.generations} "
        f"(seed 2, mutation {cfg.mutation_p}) on the covariance-model fitness, {el:.1f} s"
    )
    print(f"  chosen schedule: {[list(e) for e in chosen]}")
    ncfg = NoisyMissionConfig(noise_std_rad=math.radians(sigma_deg))
    res = {}
    for name, sc in (("golden", schedule), ("noise-aware", chosen)):
        fin = [simulate_noisy_mission(table9_xy(), sc, ncfg, s).final_max_error_m for s in seeds]
        res[name] = statistics.median(fin)
        print(
            f"  {name:<12} model {pred[name]:.3f} m   closed loop median final max error "
            f"{res[name]:.3f} m over seeds {seeds[0]}..{seeds[-1]}"
        )
    print(f"  reduction: {100 * (1 - res['noise-aware'] / res['golden']):.1f} % (target >= 20 %)")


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
    ap.add_argument("--ablations", action="store_true")
    args = ap.parse_args()
    schedule = golden_schedule()
    seeds = _seeds(args.seeds)
    if args.cases != "none":
        cases = CASES if args.cases == "all" else CASES[:3]
        print_table([run_case(c, schedule, seeds) for c in cases], seeds)
    if args.crlb:
        print_crlb(schedule)
    if args.plan:
        run_plan(schedule, _seeds(args.plan_seeds), args.plan_sigma_deg)
    if args.ablations:
        run_ablations(schedule, seeds)


if __name__ == "__main__":
    main()
