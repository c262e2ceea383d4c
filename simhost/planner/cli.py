"""``emcon-simhost plan``: plan a schedule and print (or save) the predicted mission."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from companion.explore import DEFAULT_PLAN_EXPLORE, EXPLORE_MODES, explore_mode_names
from companion.peje.params import InvalidSearchParams, SearchParams
from protocol.formation_cli import add_formation_arguments, formation_from_args
from protocol.geometry import Formation
from simhost.planner.encoding import gene_table
from simhost.planner.ga import OBJECTIVES, GAConfig
from simhost.planner.noise_cli import add_noise_arguments, noise_from_args, noise_summary
from simhost.planner.plan import ALGORITHMS, DEFAULT_GA_STEP_M, PlanResult, plan
from simhost.planner.starts import (
    DEFAULT_RANDOM_START,
    InvalidStart,
    default_start_spec,
    start_positions,
)

__all__ = ["DEFAULT_RANDOM_START", "add_arguments", "add_search_arguments", "run"]

_D = SearchParams()
_G = GAConfig()


def add_search_arguments(parser: argparse.ArgumentParser) -> None:
    """Paper parameters and our ADNS choices (shared with ``reproduce``)."""
    a = parser.add_argument
    a("--population", "-S", type=int, default=_G.population, help="S, population size")
    a("--generations", "-G", type=int, default=_G.generations, help="G, generations")
    a("--mutation", "-P", type=float, default=_G.mutation_p, help="P, gene mutation probability")
    a("--crossover", type=float, default=_G.crossover_p, help="crossover probability")
    a("--elites", type=int, default=_G.elites, help="chromosomes carried over unchanged")
    a("--eta-inter", type=float, default=_D.eta_inter, help="η_inter")
    a("--eta-outer", type=float, default=_D.eta_outer, help="η_outer")
    a("--n-adj", type=int, default=_D.n_adj, help="N_adj, rounds per schedule")
    a("--n-inter", type=int, default=_D.n_inter, help="N_inter, refinements per round")
    a("--grid-w", type=int, default=_D.w, help="w, grid divisions east (even)")
    a("--grid-h", type=int, default=_D.h, help="h, grid divisions north (even)")
    a("--step0", type=float, default=_D.step0_m, help="ΔS0, initial grid spacing (m)")
    a("--ga-step", type=float, default=DEFAULT_GA_STEP_M, help="fixed step of the GA baseline (m)")
    add_formation_arguments(parser)


def search_from_args(args: argparse.Namespace) -> tuple[SearchParams, GAConfig, Formation]:
    params = SearchParams(
        w=args.grid_w,
        h=args.grid_h,
        step0_m=args.step0,
        n_inter=args.n_inter,
        eta_inter=args.eta_inter,
        eta_outer=args.eta_outer,
        n_adj=args.n_adj,
    )
    ga = GAConfig(
        population=args.population,
        generations=args.generations,
        mutation_p=args.mutation,
        crossover_p=args.crossover,
        elites=args.elites,
    )
    return params, ga, formation_from_args(args)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    a = parser.add_argument
    a(
        "--start",
        default=None,
        help="table9 (circle:10:100 only; its default) | random:<fraction of |FY01-FY00|>:<seed> "
        "(default random:0.1:0 for other formations) | <file.json> | inline JSON",
    )
    a("--algorithm", choices=ALGORITHMS, default="ga-iadns")
    a("--explore", choices=explore_mode_names(), default=DEFAULT_PLAN_EXPLORE)
    a("--seed", type=int, default=0)
    a(
        "--objective",
        choices=OBJECTIVES,
        default=None,
        help="fitness objective (default: the explore mode's, "
        + ", ".join(f"{m.default_objective} for {n}" for n, m in EXPLORE_MODES.items())
        + ")",
    )
    a("--float32", action="store_true", help="round every local target to float32 (MAVLink)")
    a("--round-robin-per-round", type=int, default=1, choices=(0, 1, 2))
    a("--json", type=Path, default=None, help="write the result here")
    add_search_arguments(parser)
    add_noise_arguments(parser)


def run(args: argparse.Namespace) -> int:
    try:
        params, ga, formation = search_from_args(args)
        if args.start is None:
            args.start = default_start_spec(formation)
        start = start_positions(args.start, formation)
        noise = noise_from_args(args)
    except (InvalidSearchParams, InvalidStart, ValueError) as exc:
        print(f"emcon-simhost plan: {exc}", file=sys.stderr)
        return 2
    progress = None
    if sys.stderr.isatty():

        def progress(gen: int, best: float, mean: float) -> None:
            print(
                f"\rgeneration {gen}/{ga.generations}  best fitness {best:.4g}  mean {mean:.4g}",
                end="" if gen < ga.generations else "\n",
                file=sys.stderr,
                flush=True,
            )

    try:
        result = plan(
            start,
            algorithm=args.algorithm,
            explore=args.explore,
            seed=args.seed,
            params=params,
            ga=ga,
            formation=formation,
            float32_transport=args.float32,
            objective=args.objective,
            ga_step_m=args.ga_step,
            round_robin_per_round=args.round_robin_per_round,
            progress=progress,
            noise=noise,
        )
    except ValueError as exc:
        print(f"emcon-simhost plan: {exc}", file=sys.stderr)
        return 2
    d = result.to_json_dict()
    d["start"] = args.start
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(d, indent=1))
    within = result.first_round_within(1e-3)
    polar = ""
    if result.max_radial_error_m is not None and result.max_angular_error_deg is not None:
        polar = (
            f"radial {result.max_radial_error_m:.3e} m, "
            f"angular {result.max_angular_error_deg:.3e} deg, "
        )
    held = _held_note(result)
    print(
        f"{args.algorithm} {args.explore} start={args.start} seed={args.seed}: "
        f"max error {result.max_error_m:.3e} m, {polar}1 mm after round {within}, "
        f"{result.elapsed_s:.3f} s{held}"
    )
    if (line := noise_summary(result)) is not None:
        print(line)
    table = gene_table(result.formation)
    for r, e in enumerate(result.schedule):
        held = np.nonzero(table.held_rows([table.code_of(e)])[0])[0]
        note = (
            f"  held (degenerate fix): {','.join(f'FY{k:02d}' for k in held)}" if held.size else ""
        )
        print(
            f"  round {r + 1:2d}: emitters {','.join(f'FY{k:02d}' for k in e):24s} "
            f"max error {result.max_error_per_round_m[r + 1]:.3e} m{note}"
        )
    return 0


def _held_note(result: PlanResult) -> str:
    table = gene_table(result.formation)
    held = table.held_rows(table.codes(result.schedule))
    n = int(held.sum())
    return f", {n} receiver-rounds held for a degenerate fix" if n else ""
