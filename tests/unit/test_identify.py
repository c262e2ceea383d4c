"""Emitter identification: the paper's hierarchical method and our all-angles method."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.localization import (
    DuplicateEmitter,
    InvalidAngle,
    InvalidEmitter,
    identify,
    identify_by_consistency,
    identify_from_alphas,
)
from protocol.geometry import PAPER_FORMATION, InvalidDroneId, bearing_angle, direction_rad

pytestmark = pytest.mark.unit
F = PAPER_FORMATION


def _case(rng: np.random.Generator, m: int, radius_m: float) -> tuple:
    y = int(rng.integers(2, 10))
    pool = [k for k in range(2, 10) if k != y]
    xs = [int(v) for v in rng.choice(pool, m, replace=False)]
    r, t = radius_m * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
    p = F.desired_xy(y) + r * np.array([math.cos(t), math.sin(t)])
    offset = rng.uniform(0, 2 * math.pi)

    def b(k: int) -> float:
        return float(direction_rad(p, F.desired_xy(k))) - offset

    tracks = {int(t): b(x) for t, x in zip(rng.permutation(20)[:m], xs, strict=True)}
    truth = dict(zip(tracks, xs, strict=True))
    return y, p, b(0), b(1), tracks, truth


def _check(res, p: np.ndarray, truth: dict[int, int]) -> str:
    if res.status == "identified":
        assert res.labels, res
        for t, k in res.labels:
            assert truth[t] == k, (res, truth)  # never wrong
        assert math.dist(res.position_xy, p) < 1e-9
    else:
        assert res.status == "ambiguous", res
        assert res.position_xy is None
        assert len(res.candidates) >= 2
        truth_labels = tuple(sorted(truth.items()))
        assert any(tuple(sorted(c.labels)) == truth_labels for c in res.candidates) or any(
            set(c.labels) <= set(truth_labels) for c in res.candidates
        )
    return res.status


@pytest.mark.parametrize("m", [1, 2, 3])
def test_hierarchical_never_wrong(rng: np.random.Generator, m: int) -> None:
    statuses = [
        _check(identify(y, b0, b1, tr), p, truth)
        for y, p, b0, b1, tr, truth in (_case(rng, m, 20.0) for _ in range(1000))
    ]
    if m == 1:
        assert 0 < statuses.count("ambiguous") < len(statuses) * 0.2
    if m == 3:
        # §4.2.4: a third unknown emitter always resolves it
        assert statuses.count("identified") == len(statuses)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_consistency_never_wrong(rng: np.random.Generator, m: int) -> None:
    statuses = [
        _check(identify_by_consistency(y, b0, b1, tr), p, truth)
        for y, p, b0, b1, tr, truth in (_case(rng, m, 20.0) for _ in range(300))
    ]
    if m >= 2:
        assert statuses.count("identified") == len(statuses)


def test_paper_example_fy07_resolved_by_second_emitter() -> None:
    """Fig. 6: FY07 at W on its 20 m circle sees FY05 at ~60 deg, inside the 50/70 overlap."""
    y = 7
    t = np.linspace(0, 2 * math.pi, 3600, endpoint=False)
    ring = F.desired_xy(y) + 20.0 * np.stack([np.cos(t), np.sin(t)], -1)
    a = bearing_angle(ring, F.desired_xy(0), F.desired_xy(5))
    w = ring[int(np.argmax(a))]
    assert math.degrees(float(a.max())) == pytest.approx(60.5, abs=0.6)
    a1 = float(bearing_angle(w, F.desired_xy(0), F.desired_xy(1)))
    a5 = float(bearing_angle(w, F.desired_xy(0), F.desired_xy(5)))
    one = identify_from_alphas(y, a1, {0: a5})
    assert one.status == "ambiguous"
    assert {c.labels[0][1] for c in one.candidates} == {5, 6}
    a3 = float(bearing_angle(w, F.desired_xy(0), F.desired_xy(3)))
    two = identify_from_alphas(y, a1, {0: a5, 1: a3})
    assert two.status == "identified"
    assert dict(two.labels) == {0: 5, 1: 3}
    assert math.dist(two.position_xy, w) < 1e-9


def test_outside_assumed_deviation_not_silently_wrong(rng: np.random.Generator) -> None:
    """Receivers 20-30 m off with a 30 m assumption: still never wrong."""
    for _ in range(300):
        y, p, b0, b1, tr, truth = _case(rng, 2, 30.0)
        _check(identify(y, b0, b1, tr, deviation_m=30.0), p, truth)
        _check(identify_by_consistency(y, b0, b1, tr, deviation_m=30.0), p, truth)


def test_result_dict_and_label_of(rng: np.random.Generator) -> None:
    y, _p, b0, b1, tr, truth = _case(rng, 3, 20.0)
    res = identify_by_consistency(y, b0, b1, tr)
    d = res.to_dict()
    assert d["status"] == res.status
    t = next(iter(tr))
    assert res.label_of(t) == truth[t]
    assert res.label_of(999) is None


@pytest.mark.parametrize("method", [identify, identify_by_consistency])
def test_bad_input_named(method) -> None:
    with pytest.raises(InvalidAngle, match="bearing_fy00_rad"):
        method(7, math.nan, 0.0, {0: 1.0})
    with pytest.raises(InvalidAngle, match="track 4"):
        method(7, 0.0, 0.1, {4: math.inf})
    with pytest.raises(InvalidDroneId, match="12"):
        method(12, 0.0, 0.1, {0: 1.0})
    with pytest.raises(InvalidEmitter, match="receiver"):
        method(1, 0.0, 0.1, {0: 1.0})
    with pytest.raises(DuplicateEmitter):
        method(7, 0.0, 0.1, {k: 0.1 * k for k in range(8)})
    with pytest.raises(ValueError, match="at least one track"):
        method(7, 0.0, 0.1, {})
    with pytest.raises(ValueError, match="noise_std_rad"):
        method(7, 0.0, 0.1, {0: 1.0}, noise_std_rad=-1.0)
