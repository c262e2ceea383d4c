"""Emitter identification under bearing noise: never wrong at 0.5°, 1°, 2°; near-ties held.

Bearings get Gaussian noise of the stated per-bearing std; both methods are told that std. A wrong
label would move the drone on a wrong fix, so "identified" must always be right; "ambiguous" and
"none fits" are allowed (the companion holds). The full-size rates are in docs/localization.md
(``scripts/identification_table.py``).
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from scipy.stats import chi2

import companion.localization.consistency as consistency
import companion.localization.hierarchical as hierarchical
from companion.localization import identify, identify_by_consistency
from companion.localization.identification import angle_chi2, disk_min_chi2
from companion.localization.locate import solve_batch
from companion.perceive import Ambiguous, identify_tracks
from protocol.geometry import PAPER_FORMATION, bearing_angle, direction_rad

pytestmark = pytest.mark.unit
F = PAPER_FORMATION
METHODS = {"hierarchical": identify, "consistency": identify_by_consistency}

#: Lower bounds on the fully identified share (measured at 2000 cases per row: see the docs).
MIN_CORRECT = {0.5: 0.85, 1.0: 0.7, 2.0: 0.3}


def _cases(seed: int, n: int, noise_deg: float, within_m: float):
    """Seeded receivers uniform within ``within_m``, 1-3 unknown emitters, noisy bearings."""
    rng = np.random.default_rng(seed)
    sigma = math.radians(noise_deg)
    for i in range(n):
        m = 1 + i % 3
        y = int(rng.integers(2, 10))
        pool = [k for k in range(2, 10) if k != y]
        xs = [int(v) for v in rng.choice(pool, m, replace=False)]
        r, t = within_m * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        p = F.desired_xy(y) + r * np.array([math.cos(t), math.sin(t)])
        heading = rng.uniform(0, 2 * math.pi)
        noisy = {
            k: float(direction_rad(p, F.desired_xy(k))) - heading + rng.normal(0, sigma)
            for k in (0, 1, *xs)
        }
        tracks = {int(tr): noisy[x] for tr, x in zip(rng.permutation(10)[:m], xs, strict=True)}
        yield y, p, noisy[0], noisy[1], tracks, dict(zip(tracks, xs, strict=True)), sigma


@pytest.mark.parametrize("noise_deg", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("method", sorted(METHODS))
def test_never_wrong_under_noise(method: str, noise_deg: float) -> None:
    """150 cases within 20 m (deviation assumed 20 m) and 60 within 2 m (assumed 5 m)."""
    fn = METHODS[method]
    counts: Counter[str] = Counter()
    for within_m, deviation_m, n in ((20.0, 20.0, 150), (2.0, 5.0, 60)):
        seed = int(noise_deg * 10) + (0 if within_m == 20.0 else 100)
        for y, _p, b0, b1, tracks, truth, sigma in _cases(seed, n, noise_deg, within_m):
            res = fn(y, b0, b1, tracks, deviation_m=deviation_m, noise_std_rad=sigma)
            for t, k in res.labels:  # every label given (also of a partial result) is right
                assert truth[t] == k, (res, truth)
            if res.status == "identified" and not res.unresolved:
                assert dict(res.labels) == truth
                assert res.position_xy is not None
                counts["correct"] += 1
            elif res.status == "ambiguous":
                assert res.position_xy is None and len(res.candidates) >= 2, res
                counts["ambiguous"] += 1
            else:
                counts[res.status] += 1  # partly labelled or none fits: the companion holds
    total = sum(counts.values())
    assert counts["correct"] >= MIN_CORRECT[noise_deg] * total, counts


def test_angle_chi2_is_the_correlated_mahalanobis_distance() -> None:
    """Angles ``b_j - b_0`` share FY00's noise: covariance ``sigma^2 (I + 1 1^T)``."""
    rng = np.random.default_rng(5)
    sigma = 0.01
    for n in (1, 2, 3, 4):
        cov = sigma**2 * (np.eye(n) + np.ones((n, n)))
        r = rng.normal(0, 0.02, (50, n))
        want = np.einsum("bi,ij,bj->b", r, np.linalg.inv(cov), r)
        np.testing.assert_allclose(angle_chi2(r, sigma), want, rtol=1e-12)
    # Monte Carlo: chi2(n) at the truth (mean n, variance 2n); the independent-angles model
    # (sum r^2 / (2 sigma^2)) has the right mean but variance 9 for n = 3, not 6.
    b = rng.normal(0, sigma, (40000, 4))
    r = b[:, 1:] - b[:, :1]
    stat = angle_chi2(r, sigma)
    assert stat.mean() == pytest.approx(3.0, abs=0.05)
    assert stat.var() == pytest.approx(6.0, rel=0.05)
    naive = np.sum(r**2, axis=1) / (2 * sigma**2)
    assert naive.var() == pytest.approx(9.0, rel=0.05)


def test_disk_min_chi2_bounds_the_truth_and_a_grid() -> None:
    """The disk minimum is never above the χ² at the true position, nor above a dense grid's."""
    rng = np.random.default_rng(9)
    sigma = math.radians(1.0)
    ref = F.desired_xy(0)
    for y, p, b0, b1, tracks, truth, _ in _cases(3, 30, 1.0, 20.0):
        ids = [1, *(truth[t] for t in tracks)]
        wrong = [1, *(int(v) for v in rng.choice([k for k in range(2, 10) if k != y], len(tracks)))]
        al = np.array([[(b - b0) % (2 * math.pi) for b in (b1, *tracks.values())]] * 2)
        em = np.array([[F.desired_xy(k) for k in ids], [F.desired_xy(k) for k in wrong]])
        fix = solve_batch(ref, em, al)
        got = disk_min_chi2(ref, em, al, fix.xy, F.desired_xy(y), 20.0, sigma)
        pred = np.array([float(bearing_angle(p, ref, F.desired_xy(k))) for k in ids])
        at_truth = angle_chi2(np.angle(np.exp(1j * (pred - al[0]))), sigma)
        assert got[0] <= at_truth + 1e-9
        rr = np.sqrt(np.linspace(0, 1, 60)) * 20.0
        th = np.linspace(0, 2 * math.pi, 180, endpoint=False)
        grid = F.desired_xy(y) + (rr[:, None, None] * np.stack([np.cos(th), np.sin(th)], -1)[None])
        grid = grid.reshape(-1, 2)
        for i in range(2):
            d = np.array([bearing_angle(grid, ref, F.desired_xy(k)) for k in (ids, wrong)[i]]).T
            grid_min = float(angle_chi2(np.angle(np.exp(1j * (d - al[i]))), sigma).min())
            assert got[i] <= grid_min + 1e-6


def _near_tie() -> tuple[float, dict[int, float], float]:
    """FY07 at its place sees FY03 (10°, one Table 8 interval) and a track at 304°, at the edge
    of the FY08/FY09 overlap band [299.48°, 304.12°]. With FY03 labelled, FY09 and FY08 explain
    the three angles almost equally (disk χ² times sigma^2: 0.00223 and 0.00233 rad^2). The
    stated noise (0.49°) puts the better one just below the chi2(3) 1 - SIGNIFICANCE quantile and
    the other just above it, inside the margin."""
    p = F.desired_xy(7)
    a1 = float(bearing_angle(p, F.desired_xy(0), F.desired_xy(1)))
    a3 = float(bearing_angle(p, F.desired_xy(0), F.desired_xy(3)))
    a_tie = math.radians(304.0)
    obs = hierarchical.observation_from_alphas(F, 7, a1, {0: a3, 1: a_tie})
    unit = hierarchical.track_chi2(F, obs, (a3, a_tie), ((3, 9), (3, 8)), 20.0, 1.0)
    q = chi2.ppf(1.0 - hierarchical.SIGNIFICANCE, 3)
    assert consistency.DEFAULT_SIGNIFICANCE == hierarchical.SIGNIFICANCE
    sigma = math.sqrt(unit.sum() / (2.0 * q))  # the two χ² straddle q, closer than the margin
    t9, t8 = unit / sigma**2
    assert t9 <= q < t8 < t9 + hierarchical.MARGIN_CHI2
    return a1, {0: a3, 1: a_tie}, sigma


@pytest.mark.parametrize("module", [consistency, hierarchical])
def test_near_tie_is_ambiguous(module, monkeypatch: pytest.MonkeyPatch) -> None:
    """A unique survivor that beats the runner-up by less than ``MARGIN_CHI2`` is not accepted."""
    a1, alphas, sigma = _near_tie()
    if module is consistency:
        res = consistency.identify_by_consistency_from_alphas(7, a1, alphas, noise_std_rad=sigma)
        assert res.status == "ambiguous" and res.position_xy is None
        assert [dict(c.labels)[1] for c in res.candidates] == [9, 8]
        assert dict(res.labels) == {0: 3}  # what both candidates agree on
        assert "margin" in res.reason
    else:
        res = hierarchical.identify_from_alphas(7, a1, alphas, noise_std_rad=sigma)
        assert res.status == "identified" and dict(res.labels) == {0: 3}
        assert res.unresolved == ((1, (9, 8)),)  # track 1 left unlabelled: the companion holds
    # the companion holds on it (hidden emitter numbers: every circle drone is allowed)
    b0 = 0.4
    unknown = {t: b0 + a for t, a in alphas.items()}
    with pytest.raises(Ambiguous):
        identify_tracks(
            {0: b0, 1: b0 + a1},
            unknown,
            (0, 1),
            F,
            7,
            method="consistency" if module is consistency else "hierarchical",
            noise_std_rad=sigma,
            hidden=True,
        )
    # without the margin the same observation would be accepted (as FY09)
    monkeypatch.setattr(module, "MARGIN_CHI2", 0.0)
    if module is consistency:
        res = consistency.identify_by_consistency_from_alphas(7, a1, alphas, noise_std_rad=sigma)
    else:
        res = hierarchical.identify_from_alphas(7, a1, alphas, noise_std_rad=sigma)
    assert res.status == "identified" and dict(res.labels) == {0: 3, 1: 9}
    assert not res.unresolved


@pytest.mark.parametrize("method", sorted(METHODS))
def test_single_interval_that_contradicts_alpha1_is_none_fits(method: str) -> None:
    """FY03 at 10° fits one Table 8 interval for FY07, but alpha1 is 20° off anything a point
    within 20 m could see: no identification, and not an "ambiguous" with a single candidate
    that the companion's announcement check would then accept."""
    p = F.desired_xy(7)
    a1 = float(bearing_angle(p, F.desired_xy(0), F.desired_xy(1))) + math.radians(20.0)
    a3 = float(bearing_angle(p, F.desired_xy(0), F.desired_xy(3)))
    sigma = math.radians(0.5)
    b0 = 1.0
    res = METHODS[method](7, b0, b0 + a1, {4: b0 + a3}, noise_std_rad=sigma)
    assert res.status == "inconsistent" and not res.labels and not res.candidates, res
    with pytest.raises(Ambiguous):
        identify_tracks(
            {0: b0, 1: b0 + a1}, {4: b0 + a3}, (0, 1), F, 7, method=method,
            noise_std_rad=sigma, hidden=True,
        )  # fmt: skip
