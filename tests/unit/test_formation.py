"""protocol.geometry.Formation: any desired points, the circle as a special case."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.geometry import (
    PAPER_FORMATION,
    TWO_PI,
    Formation,
    InvalidDroneId,
    InvalidFormation,
    NotACircle,
    polar_to_xy,
)

pytestmark = pytest.mark.unit

TRIANGLE = [[0, 0], [20, 0], [40, 0], [10, 17.3], [30, 17.3], [20, 34.6]]


@pytest.mark.parametrize("n_circle", [4, 9, 24, 199, 249])
def test_circle_places_are_bit_identical_to_the_circle_formula(n_circle: int) -> None:
    """What the circle-only Formation computed, drone by drone (so existing plans are unchanged)."""
    f = Formation(radius_m=123.4, n_circle=n_circle)
    spacing = TWO_PI / n_circle
    want = [polar_to_xy(0.0, 0.0)] + [
        polar_to_xy(123.4, (k - 1) * spacing) for k in range(1, n_circle + 1)
    ]
    assert f.all_desired_xy().tolist() == np.stack(want).tolist()
    assert f.desired_polar(3) == (123.4, 2 * spacing)
    assert f.spacing_rad == spacing and f.baseline_m == 123.4 and f.is_circle


def test_points_formation_api() -> None:
    f = Formation.from_points(TRIANGLE)
    assert not f.is_circle
    assert f.n_drones == 6 and list(f.ids) == list(range(6))
    assert f.references == (0, 1) and list(f.non_reference_ids) == [2, 3, 4, 5]
    assert list(f.circle_ids) == [1, 2, 3, 4, 5]  # every drone but FY00
    assert f.desired_xy(4).tolist() == [30.0, 17.3]
    rho, theta = f.desired_polar(3)
    assert rho == pytest.approx(math.hypot(10, 17.3)) and theta == pytest.approx(
        math.atan2(17.3, 10)
    )
    assert f.desired_polar(0) == (0.0, 0.0)
    assert f.baseline_m == 20.0 and f.size_m == 40.0
    assert f.min_separation_m == pytest.approx(math.hypot(10, 17.3))
    with pytest.raises(InvalidDroneId):
        f.check_id(6)


@pytest.mark.parametrize("attribute", ["radius_m", "n_circle", "spacing_rad"])
def test_circle_only_attributes_raise_on_other_formations(attribute: str) -> None:
    f = Formation.from_points(TRIANGLE)
    with pytest.raises(NotACircle, match=attribute) as info:
        getattr(f, attribute)
    assert isinstance(info.value, ValueError) and info.value.formation is f


def test_results_are_fresh_arrays_and_the_formation_is_immutable() -> None:
    f = Formation.from_points(TRIANGLE)
    xy = f.all_desired_xy()
    xy[2] = 99.0
    f.desired_xy(3)[0] = 99.0
    assert f.all_desired_xy().tolist() == np.array(TRIANGLE, dtype=float).tolist()
    with pytest.raises(AttributeError):
        f.radius = 3.0  # type: ignore[attr-defined]
    with pytest.raises(AttributeError):
        PAPER_FORMATION._xy = xy  # type: ignore[misc]


def test_equality_and_hash() -> None:
    a = Formation.from_points(TRIANGLE)
    b = Formation.from_points(np.array(TRIANGLE, dtype=float))
    assert a == b and hash(a) == hash(b) and len({a, b, PAPER_FORMATION}) == 2
    assert Formation(100, 9) == PAPER_FORMATION == Formation.circle(10, 100.0)
    assert Formation.from_points(PAPER_FORMATION.all_desired_xy()) == PAPER_FORMATION
    moved = np.array(TRIANGLE, dtype=float)
    moved[5, 1] += 1e-9
    assert Formation.from_points(moved) != a
    assert a != "triangle"


def test_a_circle_rotated_or_rescaled_in_one_place_is_not_a_circle() -> None:
    xy = PAPER_FORMATION.all_desired_xy()
    xy[4] *= 1.0 + 1e-12
    f = Formation.from_points(xy)
    assert not f.is_circle and f != PAPER_FORMATION


def test_legacy_constructor_errors() -> None:
    for bad in (3, 9.0, True, 250):
        with pytest.raises(InvalidFormation, match="n_circle"):
            Formation(n_circle=bad)  # type: ignore[arg-type]
    for bad_r in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InvalidFormation, match="radius_m"):
            Formation(radius_m=bad_r)
    with pytest.raises(InvalidFormation, match="n_drones"):
        Formation.circle(4, 100.0)


def test_repr_names_the_kind() -> None:
    assert repr(PAPER_FORMATION) == "Formation(radius_m=100.0, n_circle=9)"
    assert repr(Formation.from_points(TRIANGLE)).startswith("Formation.from_points([[0.0, 0.0]")
    assert "6 drones" in repr(Formation.from_points(TRIANGLE))
