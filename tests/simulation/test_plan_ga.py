"""Tiny seeded GA runs, the plan CLI and the quick reproduce."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from companion.peje import SearchParams
from simhost.cli import main as simhost_main
from simhost.experiments import reproduce
from simhost.planner import GAConfig, plan, simulate_mission, start_positions, table9_xy

pytestmark = pytest.mark.simulation

TINY_GA = GAConfig(population=6, generations=4)
TINY = SearchParams(n_inter=6, n_adj=12)


@pytest.mark.parametrize("explore", ["probe", "predict"])
def test_plan_is_reproducible_from_its_seed(explore: str) -> None:
    a = plan(table9_xy(), explore=explore, seed=3, params=TINY, ga=TINY_GA)
    b = plan(table9_xy(), explore=explore, seed=3, params=TINY, ga=TINY_GA)
    c = plan(table9_xy(), explore=explore, seed=4, params=TINY, ga=TINY_GA)
    assert a.schedule == b.schedule and np.array_equal(a.positions_xy, b.positions_xy)
    assert a.mean_fitness == b.mean_fitness
    assert a.schedule != c.schedule


def test_elitism_keeps_best_fitness_non_decreasing_and_plan_matches_simulation() -> None:
    r = plan(table9_xy(), seed=1, params=TINY, ga=TINY_GA)
    assert len(r.best_fitness) == TINY_GA.generations
    assert all(b2 >= b1 for b1, b2 in zip(r.best_fitness, r.best_fitness[1:], strict=False))
    assert all(e[:2] == (0, 1) and len(e) <= 4 for e in r.schedule)
    again = simulate_mission(table9_xy(), r.schedule, "probe", TINY, r.formation, False)
    assert np.array_equal(again, r.positions_xy)
    assert r.max_error_m < r.max_error_per_round_m[0]


def test_ga_iadns_beats_fixed_step_ga_and_round_robin_runs() -> None:
    start = start_positions("random:0.1:11")
    iadns = plan(start, seed=2, params=TINY, ga=TINY_GA)
    ga = plan(start, seed=2, algorithm="ga", params=TINY, ga=TINY_GA)
    rr = plan(start, algorithm="round-robin", params=TINY)
    assert iadns.max_error_m < ga.max_error_m
    assert rr.best_fitness == () and len(rr.schedule) == TINY.n_adj


def test_float32_plan_targets_are_transport_exact() -> None:
    start = table9_xy()
    r = plan(start, explore="predict", seed=0, params=TINY, ga=TINY_GA, float32_transport=True)
    local = r.positions_xy - start[None]
    assert np.array_equal(local.astype(np.float32).astype(np.float64), local)
    assert r.max_error_m < 1e-3


def test_plan_cli_writes_the_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.json"
    rc = simhost_main(
        [
            "plan",
            "--start",
            "random:0.2:5",
            "--explore",
            "predict",
            "--seed",
            "2",
            "-S",
            "4",
            "-G",
            "2",
            "--n-adj",
            "8",
            "--n-inter",
            "4",
            "--json",
            str(out),
        ]
    )
    assert rc == 0
    d = json.loads(out.read_text())
    for key in (
        "schedule",
        "final_xy",
        "max_error_m",
        "max_radial_error_m",
        "max_angular_error_deg",
        "max_error_per_round_m",
        "mean_fitness_per_generation",
        "best_fitness_per_generation",
        "config",
        "seed",
        "elapsed_s",
    ):
        assert key in d
    assert len(d["schedule"]) == 8 and len(d["max_error_per_round_m"]) == 9
    assert d["seed"] == 2 and len(d["mean_fitness_per_generation"]) == 2
    assert "max error" in capsys.readouterr().out
    assert simhost_main(["plan", "--grid-w", "3"]) == 2


def test_quick_reproduce_writes_tables_figures_and_summary(tmp_path: Path) -> None:
    p = argparse.ArgumentParser()
    reproduce.add_arguments(p)
    args = p.parse_args(["--out", str(tmp_path), "--quick"])
    assert reproduce.run(args) == 0
    for name in (
        "table11.md",
        "table12.csv",
        "fig21_rho_theta.png",
        "fig24_sensitivity.png",
        "fig27_fitness_box.png",
        "fig28_probe_box.png",
        "fig29_ga_vs_gaiadns.csv",
        "fig30_31_gaiadns.png",
        "summary.md",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    text = (tmp_path / "summary.md").read_text()
    assert "Table" in text and "Fig. 29" in text
