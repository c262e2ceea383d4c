"""Geometry, angle convention and frames: protocol.geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.geometry import (
    Formation,
    InvalidDroneId,
    bearing_angle,
    direction_rad,
    local_xy_to_ned,
    ned_to_local_xy,
    polar_to_xy,
    wrap_2pi,
    wrap_pi,
    xy_to_polar,
)

pytestmark = pytest.mark.unit


def test_paper_formation_positions(formation: Formation) -> None:
    assert formation.n_drones == 10
    np.testing.assert_allclose(formation.desired_xy(0), [0.0, 0.0])
    np.testing.assert_allclose(formation.desired_xy(1), [100.0, 0.0])
    np.testing.assert_allclose(formation.desired_polar(3), (100.0, math.radians(80)))
    np.testing.assert_allclose(formation.all_desired_xy()[4], polar_to_xy(100.0, math.radians(120)))


def test_table7_check_value(formation: Formation) -> None:
    # Receiver FY03, emitters FY00 (lo) and FY02 (hi): 70 degrees (DESIGN.md, Table 7).
    a = bearing_angle(formation.desired_xy(3), formation.desired_xy(0), formation.desired_xy(2))
    assert math.degrees(float(a)) == pytest.approx(70.0, abs=1e-12)


def test_bearing_angle_is_ccw_difference_of_directions(rng: np.random.Generator) -> None:
    p, lo, hi = (rng.uniform(-200, 200, size=(1000, 2)) for _ in range(3))
    expected = wrap_2pi(direction_rad(p, hi) - direction_rad(p, lo))
    got = bearing_angle(p, lo, hi)
    assert np.all((got >= 0) & (got < 2 * math.pi))
    np.testing.assert_allclose(wrap_pi(got - expected), 0.0, atol=1e-12)


def test_wraps() -> None:
    assert float(wrap_2pi(-1e-18)) == 0.0
    assert float(wrap_2pi(2 * math.pi)) == 0.0
    assert float(wrap_pi(math.pi)) == pytest.approx(-math.pi)
    assert float(wrap_pi(3 * math.pi / 2)) == pytest.approx(-math.pi / 2)


def test_polar_round_trip(rng: np.random.Generator) -> None:
    rho = rng.uniform(0.1, 200, 500)
    theta = rng.uniform(0, 2 * math.pi, 500)
    r2, t2 = xy_to_polar(polar_to_xy(rho, theta))
    np.testing.assert_allclose(r2, rho, rtol=1e-12)
    np.testing.assert_allclose(wrap_pi(t2 - theta), 0.0, atol=1e-12)


def test_ned_is_north_east_down() -> None:
    assert local_xy_to_ned([3.0, 4.0], altitude_m=10.0) == (4.0, 3.0, -10.0)
    np.testing.assert_allclose(ned_to_local_xy(4.0, 3.0), [3.0, 4.0])


@pytest.mark.parametrize("bad", [-1, 10, 2.0, True, "3", None])
def test_bad_ids_name_the_value(formation: Formation, bad: object) -> None:
    with pytest.raises(InvalidDroneId, match=repr(bad).replace("(", r"\(")):
        formation.check_id(bad)


@pytest.mark.parametrize("n_circle", [4, 5, 12, 20])
def test_general_n(n_circle: int) -> None:
    f = Formation(radius_m=50.0, n_circle=n_circle)
    xy = f.all_desired_xy()
    assert xy.shape == (n_circle + 1, 2)
    np.testing.assert_allclose(np.hypot(*xy[1:].T), 50.0)


def test_formation_rejects_small_n() -> None:
    with pytest.raises(ValueError, match="n_circle"):
        Formation(n_circle=3)
