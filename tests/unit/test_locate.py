"""General locate: exact with two angles, least squares with more, moved emitters, degeneracy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.localization import (
    DegenerateGeometry,
    DuplicateEmitter,
    InvalidAngle,
    InvalidEmitter,
    locate,
    locate_from_bearings,
    locate_in_formation,
    solve_batch,
)
from protocol.geometry import PAPER_FORMATION, Formation, bearing_angle, direction_rad

pytestmark = pytest.mark.unit

#: Cases whose 1-sigma position error per radian of angle error exceeds this are ill-conditioned:
#: float64 angles (~1e-16 rad) cannot fix them to 1e-9 m. They exist only with moved emitters.
ILL_CONDITIONED_M_PER_RAD = 1e6


def _disk(rng: np.random.Generator, n: int, radius_m: float) -> np.ndarray:
    r = radius_m * np.sqrt(rng.uniform(size=n))
    t = rng.uniform(0.0, 2.0 * math.pi, size=n)
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=-1)


@pytest.mark.parametrize("radius_m", [20.0, 30.0])
@pytest.mark.parametrize("n_emitters", [2, 3, 4])
def test_round_trip_desired_emitters(
    rng: np.random.Generator, radius_m: float, n_emitters: int
) -> None:
    f = PAPER_FORMATION
    n = 12000
    ys = rng.integers(2, 10, size=n)
    p = np.stack([f.desired_xy(int(y)) for y in ys]) + _disk(rng, n, radius_m)
    em = np.empty((n, n_emitters, 2))
    for i, y in enumerate(ys):
        pool = [k for k in range(2, 10) if k != y]
        others = rng.choice(pool, size=n_emitters - 1, replace=False)
        em[i] = [f.desired_xy(k) for k in (1, *others)]
    al = bearing_angle(p[:, None, :], f.desired_xy(0), em)
    fix = solve_batch(f.desired_xy(0), em, al)
    assert not fix.degenerate.any()
    assert np.hypot(*(fix.xy - p).T).max() < 1e-9
    assert np.abs(fix.residuals_rad).max() < 1e-12


@pytest.mark.parametrize("move_m", [2.0, 10.0])
def test_round_trip_moved_emitters(rng: np.random.Generator, move_m: float) -> None:
    f = PAPER_FORMATION
    n = 12000
    ys = rng.integers(2, 10, size=n)
    p = np.stack([f.desired_xy(int(y)) for y in ys]) + _disk(rng, n, 30.0)
    ref = f.desired_xy(0)
    em = np.empty((n, 2, 2))
    for i, y in enumerate(ys):
        x = rng.choice([k for k in range(2, 10) if k != y])
        em[i] = [f.desired_xy(1), f.desired_xy(int(x))]
    em += _disk(rng, 2 * n, move_m).reshape(n, 2, 2)
    al = bearing_angle(p[:, None, :], ref, em)
    fix = solve_batch(ref, em, al)
    err = np.hypot(*(fix.xy - p).T)
    well = fix.position_std_per_rad_m < ILL_CONDITIONED_M_PER_RAD
    assert well.mean() > 0.99  # the excluded ill-conditioned set is small ...
    assert err[well].max() < 1e-9
    # ... and even there the error is what float64 angles allow.
    assert (err[~well] <= 1e-15 * fix.position_std_per_rad_m[~well] * 10).all()


def test_other_formation_and_public_api(rng: np.random.Generator) -> None:
    f = Formation(radius_m=80.0, n_circle=5)
    for _ in range(200):
        y = int(rng.integers(2, f.n_drones))
        p = f.desired_xy(y) + _disk(rng, 1, 16.0)[0]
        ids = [k for k in range(1, f.n_drones) if k != y]
        em = np.stack([f.desired_xy(k) for k in ids])
        al = bearing_angle(p, f.desired_xy(0), em)
        res = locate(f.desired_xy(0), em, al)
        assert res.n_angles == len(ids)
        assert math.dist(res.xy, p) < 1e-9
        assert res.residual_rad < 1e-12


def test_least_squares_with_noise_has_residual(rng: np.random.Generator) -> None:
    f = PAPER_FORMATION
    p = f.desired_xy(5) + np.array([7.0, -9.0])
    em = np.stack([f.desired_xy(k) for k in (1, 2, 3, 7, 8)])
    al = bearing_angle(p, f.desired_xy(0), em) + rng.normal(0.0, 1e-3, size=5)
    res = locate(f.desired_xy(0), em, al, initial_xy=f.desired_xy(5))
    assert 1e-5 < res.residual_rad < 5e-3
    assert math.dist(res.xy, p) < 1.0


def test_from_body_bearings_unknown_offset(rng: np.random.Generator) -> None:
    f = PAPER_FORMATION
    p = f.desired_xy(4) + np.array([-12.0, 5.0])
    offset = 2.345
    ids = (0, 1, 6, 8)
    b = {k: float(direction_rad(p, f.desired_xy(k))) - offset for k in ids}
    res = locate_from_bearings(
        f.desired_xy(0), b[0], np.stack([f.desired_xy(k) for k in ids[1:]]), [b[k] for k in ids[1:]]
    )
    assert math.dist(res.xy, p) < 1e-9
    res2 = locate_in_formation(b, f, receiver=4)
    assert math.dist(res2.xy, p) < 1e-9
    moved = {6: f.desired_xy(6) + np.array([3.0, 1.0])}
    b6 = dict(b)
    b6[6] = float(direction_rad(p, moved[6])) - offset
    res3 = locate_in_formation(b6, f, receiver=4, emitter_xys=moved)
    assert math.dist(res3.xy, p) < 1e-9


def test_degenerate_receiver_on_emitters_circle() -> None:
    ref = np.zeros(2)
    em = np.array([[100.0, 0.0], [0.0, 100.0]])
    # circle through (0,0), (100,0), (0,100): centre (50, 50), radius 50*sqrt(2)
    p = np.array([50.0, 50.0]) + 50.0 * math.sqrt(2.0) * np.array([math.cos(4.0), math.sin(4.0)])
    al = bearing_angle(p, ref, em)
    with pytest.raises(DegenerateGeometry, match="do not fix a point") as info:
        locate(ref, em, al)
    assert "alphas_rad" in info.value.context


def test_degenerate_collinear_receiver() -> None:
    ref = np.zeros(2)
    em = np.array([[100.0, 0.0], [200.0, 0.0]])
    p = np.array([-50.0, 0.0])
    with pytest.raises(DegenerateGeometry):
        locate(ref, em, bearing_angle(p, ref, em))


def test_collinear_emitters_receiver_off_line_is_fine() -> None:
    ref = np.zeros(2)
    em = np.array([[100.0, 0.0], [200.0, 0.0]])
    p = np.array([40.0, 70.0])
    assert math.dist(locate(ref, em, bearing_angle(p, ref, em)).xy, p) < 1e-9


def test_bad_inputs_named() -> None:
    ref = np.zeros(2)
    em = np.array([[100.0, 0.0], [0.0, 100.0]])
    with pytest.raises(InvalidAngle, match=r"alphas_rad\[1\]"):
        locate(ref, em, [0.3, math.nan])
    with pytest.raises(InvalidAngle, match="inf"):
        locate(ref, em, [math.inf, 0.3])
    with pytest.raises(DuplicateEmitter, match="twice"):
        locate(ref, np.array([[100.0, 0.0], [100.0, 0.0]]), [0.3, 0.4])
    with pytest.raises(DuplicateEmitter, match="reference"):
        locate(ref, np.array([[0.0, 0.0], [100.0, 0.0]]), [0.3, 0.4])
    with pytest.raises(DegenerateGeometry, match="at least two"):
        locate(ref, em[:1], [0.3])
    with pytest.raises(ValueError, match="one angle per emitter"):
        locate(ref, em, [0.3])
    with pytest.raises(ValueError, match="finite"):
        locate(ref, np.array([[100.0, math.nan], [0.0, 100.0]]), [0.3, 0.4])
    with pytest.raises(InvalidEmitter, match="receiver"):
        locate_in_formation({0: 0.0, 1: 1.0, 3: 2.0}, receiver=3)
    with pytest.raises(InvalidAngle, match="emitter 3"):
        locate_in_formation({0: 0.0, 1: 1.0, 3: math.nan}, receiver=4)
    with pytest.raises(ValueError, match="12"):
        locate_in_formation({0: 0.0, 1: 1.0, 12: 2.0}, PAPER_FORMATION)
