"""simhost.planner: encoding, starts, the mission simulator and the prefix cache."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from companion.peje import SearchParams, adns_round, eq22_weights, float32_quantize, measure_alpha
from protocol.geometry import PAPER_FORMATION, Formation, xy_to_polar
from simhost.planner import InvalidStart, simulate_mission, start_positions, table9_xy
from simhost.planner.encoding import gene_table
from simhost.planner.ga import Evaluator
from simhost.planner.metrics import delta_d_m2, fitness
from simhost.planner.mission import simulate_codes

pytestmark = pytest.mark.unit

SMALL = SearchParams(n_inter=3, n_adj=6)


def test_gene_table_has_every_ots_with_at_most_two_ones() -> None:
    t = gene_table(PAPER_FORMATION)
    assert t.n_codes == 1 + 8 + 28
    assert t.emitters(0) == (0, 1)
    for c in range(t.n_codes):
        assert t.code_of(t.emitters(c)) == c
    with pytest.raises(ValueError, match="at most 2"):
        t.code_of((0, 1, 2, 3, 4))
    with pytest.raises(ValueError, match="FY00 and FY01"):
        t.code_of((0, 2))


def test_table9_start_matches_the_paper() -> None:
    rho, theta = xy_to_polar(table9_xy())
    assert rho[3] == pytest.approx(112.0) and np.degrees(theta[3]) == pytest.approx(80.21)
    assert np.allclose(table9_xy()[1], [100.0, 0.0])


def test_random_start_is_seeded_and_inside_the_disk() -> None:
    a = start_positions("random:0.2:7")
    assert np.array_equal(a, start_positions("random:0.2:7"))
    assert not np.array_equal(a, start_positions("random:0.2:8"))
    des = PAPER_FORMATION.all_desired_xy()
    d = np.hypot(*(a - des).T)
    assert d[0] == 0 and d[1] == 0 and np.all(d[2:] <= 20.0) and np.all(d[2:] > 0)


def test_json_start_and_bad_specs(tmp_path: Path) -> None:
    f = tmp_path / "s.json"
    f.write_text(json.dumps({"polar_deg": [[0, 0], *[[100, 40 * k] for k in range(9)]]}))
    assert np.allclose(start_positions(str(f)), PAPER_FORMATION.all_desired_xy(), atol=1e-12)
    f.write_text(json.dumps({"xy": [[0, 0]]}))
    with pytest.raises(InvalidStart, match="10 rows"):
        start_positions(str(f))
    with pytest.raises(InvalidStart, match="random"):
        start_positions("random:0.2")
    with pytest.raises(InvalidStart, match="table9"):
        start_positions("table9", Formation(n_circle=6))


@pytest.mark.parametrize("explore", ["probe", "predict"])
def test_emitters_stay_put_and_receivers_move(explore: str) -> None:
    start = table9_xy()
    sched = [(0, 1, 3, 7), (0, 1), (0, 1, 5)]
    traj = simulate_mission(start, sched, explore, SMALL, PAPER_FORMATION, False)
    assert traj.shape == (4, 10, 2)
    for r, em in enumerate(sched):
        moved = np.any(traj[r + 1] != traj[r], axis=1)
        assert not np.any(moved[list(em)])
        assert np.all(moved[[k for k in range(2, 10) if k not in em]])


def test_simulated_probe_round_is_adns_round_with_exact_geometry() -> None:
    start = table9_xy()
    em = (0, 1, 4, 9)
    traj = simulate_mission(start, [em], "probe", SMALL, PAPER_FORMATION, True)
    ids = [1, 4, 9]
    for k in (2, 3, 5, 6, 7, 8):

        def measure(c: np.ndarray, k: int = k) -> np.ndarray:
            return measure_alpha(start[k] + c, start[0], start[ids])

        des = measure_alpha(
            PAPER_FORMATION.desired_xy(k), [0, 0], PAPER_FORMATION.all_desired_xy()[ids]
        )
        new, _ = adns_round(
            np.zeros((1, 2)), measure, des, eq22_weights(2), 0, SMALL, float32_quantize
        )
        assert np.allclose(traj[1, k], start[k] + new[0], atol=1e-12, rtol=0)


@pytest.mark.parametrize("explore", ["probe", "predict"])
def test_float32_transport_keeps_local_targets_float32_exact(explore: str) -> None:
    start = start_positions("random:0.1:3")
    sched = [(0, 1, 2), (0, 1, 5, 8), (0, 1, 9)]
    t32 = simulate_mission(start, sched, explore, SMALL, PAPER_FORMATION, True)
    t64 = simulate_mission(start, sched, explore, SMALL, PAPER_FORMATION, False)
    local = t32 - start[None]
    assert np.array_equal(local.astype(np.float32).astype(np.float64), local)
    assert np.max(np.abs(t32 - t64)) < 1e-3  # same mission within float32 resolution
    assert not np.array_equal(t32, t64)


def test_batched_chromosomes_equal_single_missions() -> None:
    start = table9_xy()
    rng = np.random.default_rng(5)
    codes = rng.integers(0, 37, (5, 6))
    batch = simulate_codes(start, codes, "probe", SMALL, PAPER_FORMATION, False)
    t = gene_table(PAPER_FORMATION)
    for i in range(5):
        one = simulate_mission(start, t.schedule(codes[i]), "probe", SMALL, PAPER_FORMATION, False)
        assert np.allclose(batch[i], one, atol=1e-12, rtol=0)


def test_prefix_cache_scores_equal_fresh_simulation() -> None:
    start = table9_xy()
    rng = np.random.default_rng(9)
    a = rng.integers(0, 37, (4, 6))
    b = a.copy()
    b[:, 3:] = rng.integers(0, 37, (4, 3))  # share 3-gene prefixes with a
    ev = Evaluator(start, "probe", SMALL, PAPER_FORMATION, False, "final")
    ev.score(a)
    before = ev.cache.simulated_rounds
    got = ev.score(b)
    assert ev.cache.simulated_rounds - before <= 4 * 3  # only the differing suffixes ran
    fresh = simulate_codes(start, b, "probe", SMALL, PAPER_FORMATION, False, keep_rounds=False)
    assert np.allclose(got, fitness(delta_d_m2(fresh, PAPER_FORMATION)), rtol=1e-9)
