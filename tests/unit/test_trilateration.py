"""Trilateration (§4.1): seeded round trips against synthesised truth, Table 4/5 cases, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.localization import DegenerateGeometry, InvalidAngle, trilaterate, trilaterate_many
from companion.localization.trilateration import interior_angles
from protocol.geometry import (
    PAPER_FORMATION,
    Formation,
    InvalidDroneId,
    bearing_angle,
    polar_to_xy,
)

pytestmark = pytest.mark.unit


def _disk(rng: np.random.Generator, centre: np.ndarray, radius_m: float, n: int) -> np.ndarray:
    r = radius_m * np.sqrt(rng.uniform(size=n))
    t = rng.uniform(0.0, 2.0 * math.pi, size=n)
    return centre + np.stack([r * np.cos(t), r * np.sin(t)], axis=-1)


@pytest.mark.parametrize("radius_m", [20.0, 30.0])
@pytest.mark.parametrize("formation", [PAPER_FORMATION, Formation(100.0, 6), Formation(250.0, 12)])
def test_round_trip_every_emitter_choice(
    rng: np.random.Generator, radius_m: float, formation: Formation
) -> None:
    o, a = formation.desired_xy(0), formation.desired_xy(1)
    n_cases = 0
    worst = 0.0
    for y in range(2, formation.n_drones):
        for x in range(2, formation.n_drones):
            if x == y:
                continue
            p = _disk(rng, formation.desired_xy(y), radius_m * formation.radius_m / 100.0, 250)
            a1 = bearing_angle(p, o, a)
            a2 = bearing_angle(p, o, formation.desired_xy(x))
            rho, theta = trilaterate_many(a1, a2, x, formation)
            err = np.hypot(*(polar_to_xy(rho, theta) - p).T)
            worst = max(worst, float(err.max()))
            n_cases += len(p)
    assert n_cases >= 250 * (formation.n_circle - 1) * (formation.n_circle - 2)
    assert worst < 1e-9 * formation.radius_m / 100.0


def test_at_least_10000_cases_paper_formation(rng: np.random.Generator) -> None:
    f = PAPER_FORMATION
    ys = rng.integers(2, 10, size=12000)
    off = rng.integers(1, 8, size=12000)
    xs = (ys - 1 + off) % 9 + 1
    keep = xs != 1
    ys, xs = ys[keep], xs[keep]
    p = np.stack([f.desired_xy(int(y)) for y in ys]) + _disk(rng, np.zeros(2), 30.0, len(ys))
    a1 = bearing_angle(p, f.desired_xy(0), f.desired_xy(1))
    a2 = bearing_angle(p, f.desired_xy(0), np.stack([f.desired_xy(int(x)) for x in xs]))
    assert len(ys) >= 10000
    for polish in (False, True):  # the bare closed form already holds 1e-9 m here
        rho, theta = trilaterate_many(a1, a2, xs, f, polish=polish)
        assert np.hypot(*(polar_to_xy(rho, theta) - p).T).max() < 1e-9


def test_scalar_matches_table9_like_case() -> None:
    f = PAPER_FORMATION
    p = polar_to_xy(112.0, math.radians(199.96))  # FY06's start in Table 9
    a1 = float(bearing_angle(p, f.desired_xy(0), f.desired_xy(1)))
    a2 = float(bearing_angle(p, f.desired_xy(0), f.desired_xy(4)))
    rho, theta = trilaterate(a1, a2, 4)
    assert rho == pytest.approx(112.0, abs=1e-10)
    assert theta == pytest.approx(math.radians(199.96), abs=1e-12)


def test_table4_interior_angles_are_the_triangle_angles(rng: np.random.Generator) -> None:
    """Table 4's theta_i is the interior angle at K of triangle FY00-K-FY0X (from alpha only)."""
    f = PAPER_FORMATION
    for x in range(1, 10):
        if x == 7:
            continue
        p = _disk(rng, f.desired_xy(7), 30.0, 500)
        u = f.desired_xy(0) - p
        v = f.desired_xy(x) - p
        cos_t = np.sum(u * v, axis=1) / (np.hypot(*u.T) * np.hypot(*v.T))
        want = np.arccos(np.clip(cos_t, -1.0, 1.0))
        got = interior_angles(bearing_angle(p, f.desired_xy(0), f.desired_xy(x)))
        assert np.abs(got - want).max() < 1e-7


def test_degenerate_on_emitters_circle() -> None:
    f = PAPER_FORMATION
    # A point on the circle through FY00, FY01, FY03 (not an emitter): both circles coincide.
    o, a, b = f.desired_xy(0), f.desired_xy(1), f.desired_xy(3)
    # circumcentre of (o, a, b)
    ax, ay, bx, by = a[0], a[1], b[0], b[1]
    d = 2 * (ax * by - ay * bx)
    ux = (by * (ax * ax + ay * ay) - ay * (bx * bx + by * by)) / d
    uy = (ax * (bx * bx + by * by) - bx * (ax * ax + ay * ay)) / d
    centre = np.array([ux, uy])
    p = centre + np.hypot(ux, uy) * np.array([math.cos(4.0), math.sin(4.0)])
    a1 = float(bearing_angle(p, o, a))
    a2 = float(bearing_angle(p, o, b))
    with pytest.raises(DegenerateGeometry, match="coincide"):
        trilaterate(a1, a2, 3)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", None])
def test_bad_angles_named(bad: object) -> None:
    with pytest.raises(InvalidAngle, match="alpha2_rad"):
        trilaterate(1.0, bad, 3)  # type: ignore[arg-type]


@pytest.mark.parametrize("emitter", [0, 1, 10, -1, 2.5, True])
def test_bad_emitter_named(emitter: object) -> None:
    with pytest.raises(InvalidDroneId, match=repr(emitter)):
        trilaterate(1.0, 2.0, emitter)  # type: ignore[arg-type]
