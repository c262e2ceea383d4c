"""Degenerate emitter sets: the fix amplification, where it holds receivers and where it raises.

The amplification is checked against a direct dense computation (numpy's SVD of the weighted
pseudo-inverse), the degenerate sets of a grid are found and held by the planner, and the
companion's pure functions raise :class:`DegenerateGeometry` for exactly those receivers, where the
unchecked predict step would fly to a wild target.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companion.localization import DegenerateGeometry as LocalizationDegenerate
from companion.peje import (
    DegenerateGeometry,
    alpha_and_gradient,
    check_fix_geometry,
    desired_alpha,
    eq22_weights,
    fix_amplification,
    measure_alpha,
    predict_step,
    predict_targets_batch,
)
from protocol.conditioning import MAX_FIX_AMPLIFICATION, fix_amplification_at
from protocol.formation_spec import parse_formation
from protocol.geometry import PAPER_FORMATION, Formation
from simhost.planner.encoding import GeneTable

pytestmark = pytest.mark.unit

DOCS = Path(__file__).resolve().parents[2] / "docs" / "formations"
GRID = parse_formation(str(DOCS / "grid3x4.json"))


def _dense(receiver: np.ndarray, fy00: np.ndarray, em: np.ndarray, w: np.ndarray) -> float:
    """||(J^T W J)^-1 J^T W D||_2 by numpy linear algebra (pseudo-inverse for one angle)."""
    _, g = alpha_and_gradient(receiver, fy00, em)
    d = np.hypot(*(em - receiver).T)
    if len(w) == 1:
        k = np.linalg.pinv(g)
    else:
        k = np.linalg.solve(g.T @ np.diag(w) @ g, g.T @ np.diag(w))
    return float(np.linalg.svd(k / d[None, :], compute_uv=False)[0])


def test_amplification_matches_the_dense_computation(rng: np.random.Generator) -> None:
    worst = 0.0
    for _ in range(3000):
        pts = rng.uniform(-100, 100, (5, 2))
        m = int(rng.integers(1, 4))
        w = eq22_weights(m - 1)
        want = _dense(pts[4], pts[0], pts[1 : 1 + m], w)
        got = float(fix_amplification_at(pts[4], pts[0], pts[1 : 1 + m], w))
        if want < 100.0:  # where it matters (the limit is 50) the two agree to rounding
            worst = max(worst, abs(got - want) / want)
    assert worst < 1e-9


def test_one_angle_is_the_min_norm_ratio() -> None:
    f = PAPER_FORMATION
    des = f.all_desired_xy()
    for k in range(2, 10):
        a = fix_amplification(f, k, (0, 1))
        assert a == pytest.approx(np.hypot(*des[k]) / f.baseline_m, rel=1e-12)  # = 1 on a circle


def test_collinear_and_concyclic_sets_are_infinite() -> None:
    # FY02 on the line FY00-FY01-FY03; FY00, FY01, FY05, FY04 are a rectangle's corners.
    assert fix_amplification(GRID, 2, (0, 1, 3)) == np.inf
    assert fix_amplification(GRID, 5, (0, 1, 4)) == np.inf
    assert (
        fix_amplification(GRID, 2, (0, 1, 3, 6)) < MAX_FIX_AMPLIFICATION
    )  # a third angle fixes it


@pytest.mark.parametrize(
    ("formation", "worst"), [(PAPER_FORMATION, 4.0721), (Formation(150, 24), 10.8115)]
)
def test_no_circle_gene_of_moderate_size_is_held(formation: Formation, worst: float) -> None:
    t = GeneTable(formation)
    amp = np.array([t.fix_amplification(c) for c in range(t.n_codes)])
    assert np.nanmax(amp) == pytest.approx(worst, abs=1e-4)
    assert not t.held.any()
    assert np.array_equal(t.receiver_mask, t.can_receive)


@pytest.mark.parametrize(
    "formation",
    [GRID, parse_formation(str(DOCS / "triangle15.json")), Formation(400.0, 120)],
    ids=["grid3x4", "triangle15", "circle:121:400"],
)
def test_the_gene_table_holds_exactly_the_receivers_the_companion_refuses(
    formation: Formation,
) -> None:
    t = GeneTable(formation)
    held = t.held
    assert held.any()
    for c in range(t.n_codes):
        amp = t.fix_amplification(c)
        assert np.array_equal(held[c], t.can_receive[c] & ~(amp <= MAX_FIX_AMPLIFICATION))
    # spot-check the companion side bit for bit on held and unheld pairs
    rng = np.random.default_rng(4)
    for c in rng.choice(t.n_codes, size=min(60, t.n_codes), replace=False):
        for k in np.nonzero(t.can_receive[c])[0][:5]:
            a = fix_amplification(formation, int(k), t.emitters(int(c)))
            assert a == t.fix_amplification(int(c))[k] or (np.isinf(a) and held[c, k])
    for c, k in zip(*np.nonzero(held), strict=True):
        with pytest.raises(DegenerateGeometry):
            check_fix_geometry(formation, int(k), t.emitters(int(c)))


def test_predict_step_raises_instead_of_flying_to_a_wild_target() -> None:
    des = GRID.all_desired_xy()
    pos = des.copy()
    pos[2] += [0.5, -0.4]  # FY02 a little off its place, FY03 too
    pos[3] += [-0.3, 0.6]
    em = [1, 3]
    meas = measure_alpha(pos[2], pos[0], pos[em])
    # unchecked, the batched step (the planner's, strict=False) flies far away or nowhere sane
    target, _ = predict_targets_batch(
        np.zeros((1, 2)),
        meas[None],
        measure_alpha(des[2], des[0], des[em])[None],
        eq22_weights(1)[None],
        des[0][None],
        des[em][None],
        des[2][None],
        strict=False,
    )
    true_move = des[2] - pos[2]
    assert not np.all(np.isfinite(target)) or np.hypot(*(target[0] - true_move)) > 10.0
    with pytest.raises(DegenerateGeometry, match="collinear or concyclic") as info:
        predict_step(np.zeros(2), meas, (0, 1, 3), 2, GRID)
    assert isinstance(info.value, LocalizationDegenerate)  # one except clause catches both
    assert info.value.context["receiver"] == 2 and info.value.context["emitters"] == (0, 1, 3)
    with pytest.raises(DegenerateGeometry):
        desired_alpha(2, (0, 1, 3), GRID)  # probe mode: the judge's desired angles
    assert desired_alpha(2, (0, 1, 3), GRID, check_geometry=False).shape == (2,)
    # a usable set for the same receiver still predicts
    ok = predict_step(np.zeros(2), measure_alpha(pos[2], pos[0], pos[[1, 6]]), (0, 1, 6), 2, GRID)
    assert np.all(np.isfinite(ok.target_local_xy))
