"""The pure core on formations that are not circles: localization, identification, PEJE.

Bearings are synthesised from known positions, solved, and compared with the truth (seeded).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from companion.localization import DegenerateGeometry as LocalizationDegenerate
from companion.localization import (
    angle_table,
    deviation_intervals,
    identify,
    identify_by_consistency_from_alphas,
    identify_from_alphas,
    locate_in_formation,
    trilaterate,
    trilaterate_many,
)
from companion.peje import (
    alpha_and_gradient,
    angle_emitters,
    eq22_weights,
    fix_amplification,
    gauss_newton_fix,
    measure_alpha,
    predict_step,
    predict_targets_batch,
    wrap_angle_diff,
)
from protocol.conditioning import MAX_FIX_AMPLIFICATION
from protocol.formation_spec import parse_formation
from protocol.geometry import PAPER_FORMATION, Formation, NotACircle, bearing_angle, polar_to_xy

pytestmark = pytest.mark.unit

DOCS = Path(__file__).resolve().parents[2] / "docs" / "formations"
SHIPPED = {p.stem: parse_formation(str(p)) for p in sorted(DOCS.glob("*.json"))}
#: an assumed deviation well inside each shipped formation's spacing (20, 25, 30 m)
DEVIATION_M = {"triangle15": 4.0, "v11": 5.0, "grid3x4": 5.0}


def _disk(rng: np.random.Generator, centre: np.ndarray, radius_m: float) -> np.ndarray:
    r = radius_m * np.sqrt(rng.random())
    phi = rng.uniform(0.0, 2 * np.pi)
    return centre + r * np.array([np.cos(phi), np.sin(phi)])


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_two_angle_fix_off_the_circle_uses_the_general_solver(
    name: str, rng: np.random.Generator
) -> None:
    f = SHIPPED[name]
    des = f.all_desired_xy()
    worst = 0.0
    n_cases = degenerate = 0
    for y in f.non_reference_ids:
        for x in f.non_reference_ids:
            if x == y:
                continue
            for _ in range(8):
                p = _disk(rng, des[y], DEVIATION_M[name])
                a1 = float(bearing_angle(p, des[0], des[1]))
                a2 = float(bearing_angle(p, des[0], des[x]))
                try:
                    rho, theta = trilaterate(a1, a2, x, f)
                except LocalizationDegenerate:
                    degenerate += 1
                    continue
                fix = locate_in_formation({0: 0.0, 1: a1, x: a2}, f, receiver=y)
                # ill-conditioned pairs lose digits in float64; compare within what they allow
                tol = 1e-9 + 1e-13 * fix.position_std_per_rad_m
                err = float(np.hypot(*(polar_to_xy(rho, theta) - p)))
                assert err <= tol, (y, x, p, err, tol)
                worst = max(worst, err)
                n_cases += 1
                last = (a1, a2, x, rho)
    m = len(f.non_reference_ids)
    assert n_cases == 8 * m * (m - 1) and worst < 1e-6
    # degenerate only where the receiver can be exactly concyclic: never for random points
    assert degenerate == 0
    # batched form agrees
    a1, a2, x, rho = last
    rho_b, _ = trilaterate_many([a1, a1], [a2, a2], [x, x], f)
    assert np.allclose(rho_b, rho, rtol=1e-12)


def test_exactly_degenerate_two_angle_fix_raises() -> None:
    grid = SHIPPED["grid3x4"]
    des = grid.all_desired_xy()
    p = des[2]  # FY02 at its place, on the line FY00-FY01-FY03
    a1 = float(bearing_angle(p, des[0], des[1]))
    a2 = float(bearing_angle(p, des[0], des[3]))
    with pytest.raises(LocalizationDegenerate, match="coincide"):
        trilaterate(a1, a2, 3, grid)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_hierarchical_identifier_refuses_other_formations(name: str) -> None:
    f = SHIPPED[name]
    with pytest.raises(NotACircle, match="Tables 7-8"):
        angle_table(f)
    with pytest.raises(NotACircle, match="Tables 7-8"):
        deviation_intervals(f, 1.0)
    with pytest.raises(NotACircle, match="identify_by_consistency"):
        identify(3, 0.0, 0.5, {0: 1.0}, f)
    with pytest.raises(NotACircle):
        identify_from_alphas(3, 0.5, {0: 1.0}, f)
    # ... while every circle still has its tables
    assert len(angle_table(Formation(50.0, 7)).entries) == 6 * 5


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_consistency_identifier_on_any_formation(name: str, rng: np.random.Generator) -> None:
    f = SHIPPED[name]
    des = f.all_desired_xy()
    dev = DEVIATION_M[name]
    outcome: Counter[tuple[int, str]] = Counter()
    for _ in range(240):
        y = int(rng.integers(2, f.n_drones))
        pool = [k for k in f.non_reference_ids if k != y]
        m = int(rng.integers(1, 4))
        hidden = [int(e) for e in rng.choice(pool, m, replace=False)]
        p = _disk(rng, des[y], dev)
        a1 = float(bearing_angle(p, des[0], des[1]))
        tracks = {t: float(bearing_angle(p, des[0], des[e])) for t, e in enumerate(hidden)}
        ident = identify_by_consistency_from_alphas(y, a1, tracks, f, deviation_m=dev)
        if ident.status == "identified":
            assert dict(ident.labels) == dict(enumerate(hidden))
            assert ident.position_xy is not None
            assert np.hypot(*(np.array(ident.position_xy) - p)) < 1e-6
            outcome[(m, "identified")] += 1
        else:
            assert ident.status == "ambiguous"  # never "none fits" for a receiver within dev
            assert any(dict(c.labels) == dict(enumerate(hidden)) for c in ident.candidates)
            outcome[(m, "ambiguous")] += 1
    # two or more unknown emitters: every case identified (as on the paper's circle)
    assert outcome[(2, "ambiguous")] == outcome[(3, "ambiguous")] == 0
    assert outcome[(2, "identified")] > 50 and outcome[(1, "identified")] > 40


def _usable_cases(
    f: Formation, rng: np.random.Generator, n: int
) -> list[tuple[tuple[int, ...], int]]:
    cases = []
    while len(cases) < n:
        extra = rng.choice(np.arange(2, f.n_drones), size=int(rng.integers(0, 3)), replace=False)
        emitters = (0, 1, *sorted(int(e) for e in extra))
        receiver = int(rng.choice([k for k in range(2, f.n_drones) if k not in emitters]))
        if fix_amplification(f, receiver, emitters) <= MAX_FIX_AMPLIFICATION:
            cases.append((emitters, receiver))
    return cases


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_predict_with_emitters_in_place_goes_to_the_desired_place(
    name: str, rng: np.random.Generator
) -> None:
    """Emitters at their places, any usable set of >= 2 angles: the target is the true move."""
    f = SHIPPED[name]
    des = f.all_desired_xy()
    worst = 0.0
    for emitters, k in _usable_cases(f, rng, 300):
        ids = list(angle_emitters(emitters, f))
        if len(ids) < 2:
            continue
        p = _disk(rng, des[k], DEVIATION_M[name])
        current = rng.normal(scale=5.0, size=2)
        step = predict_step(current, measure_alpha(p, des[0], des[ids]), emitters, k, f)
        worst = max(worst, float(np.hypot(*(step.target_local_xy - (current + des[k] - p)))))
    assert worst < 1e-8


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_scalar_predict_step_is_bit_identical_to_the_batched_form(
    name: str, rng: np.random.Generator
) -> None:
    f = SHIPPED[name]
    des = f.all_desired_xy()
    for emitters, k in _usable_cases(f, rng, 400):
        ids = list(angle_emitters(emitters, f))
        pos = des + rng.normal(scale=float(rng.choice([1e-3, 1.0, 3.0])), size=des.shape)
        meas = measure_alpha(pos[k], pos[0], pos[ids])
        current = rng.normal(scale=5.0, size=2)
        step = predict_step(current, meas, emitters, k, f)
        target, p_hat = predict_targets_batch(
            current[None],
            meas[None],
            measure_alpha(des[k], des[0], des[ids])[None],
            eq22_weights(len(ids) - 1)[None],
            des[0][None],
            des[ids][None],
            des[k][None],
        )
        assert step.target_local_xy.tolist() == target[0].tolist()
        assert step.position_estimate_xy.tolist() == p_hat[0].tolist()


def test_papers_circle_keeps_its_closed_form() -> None:
    """The circle's fast path is Eq. 4-9 (bare closed form, polish off), not the general solver."""
    p = PAPER_FORMATION.desired_xy(5) + np.array([3.0, -4.0])
    des = PAPER_FORMATION.all_desired_xy()
    a1 = float(bearing_angle(p, des[0], des[1]))
    a2 = float(bearing_angle(p, des[0], des[7]))
    rho, theta = trilaterate(a1, a2, 7, PAPER_FORMATION, polish=False)
    assert np.hypot(*(polar_to_xy(rho, theta) - p)) < 1e-9


def _gauss_newton_reference(
    tgt: np.ndarray, f0: np.ndarray, em: np.ndarray, w: np.ndarray, start: np.ndarray
) -> np.ndarray:
    """The (B, E, 2) form the per-slot batched Gauss-Newton replaced (8 iterations; rank-1
    normal equations take the min-norm step b / trace)."""
    p = start.copy()
    for _ in range(8):
        alpha, g = alpha_and_gradient(p, f0, em)
        r = wrap_angle_diff(tgt - alpha)
        wg = w[..., None] * g
        a11 = np.sum(wg[..., 0] * g[..., 0], axis=-1)
        a12 = np.sum(wg[..., 0] * g[..., 1], axis=-1)
        a22 = np.sum(wg[..., 1] * g[..., 1], axis=-1)
        b1 = np.sum(wg[..., 0] * r, axis=-1)
        b2 = np.sum(wg[..., 1] * r, axis=-1)
        tr = a11 + a22
        rank1 = (a11 * a22 - a12 * a12 <= 1e-10 * (tr * tr))[..., None]
        lam = 1e-12 * tr
        a11 = a11 + lam
        a22 = a22 + lam
        det = a11 * a22 - a12 * a12
        with np.errstate(divide="ignore", invalid="ignore"):
            full = np.stack([(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det], axis=-1)
            step = np.where(rank1, np.stack([b1 / tr, b2 / tr], axis=-1), full)
        p = p + np.where(np.isfinite(step), step, 0.0)
    return p


def test_batched_gauss_newton_is_bit_identical_to_the_array_form(
    rng: np.random.Generator,
) -> None:
    for trial in range(200):
        b, e = int(rng.integers(1, 2000)), int(rng.integers(1, 5))
        f0 = np.zeros((1, 2)) if trial % 2 else rng.normal(size=(b, 2))
        em = rng.normal(scale=100, size=(b, e, 2))
        start = rng.normal(scale=100, size=(b, 2))
        p = start + rng.normal(scale=10.0 ** float(rng.integers(-6, 2)), size=(b, 2))
        tgt = measure_alpha(p, np.broadcast_to(f0, (b, 2)), em)
        w = np.broadcast_to(eq22_weights(e - 1), (b, e)).copy()
        if trial % 3 == 0:
            em[0, 0] = start[0]  # a receiver on an emitter: non-finite terms are skipped alike
        with np.errstate(divide="ignore", invalid="ignore"):
            want = _gauss_newton_reference(tgt, f0, em, w, start)
        got = gauss_newton_fix(tgt, f0, em, w, start)
        assert np.array_equal(got, want, equal_nan=True)
