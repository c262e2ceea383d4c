"""Formation geometry, the bearing-angle convention and frame conversions.

Pure numpy; no I/O. See ``docs/frames.md`` for the definitions this module implements.

Frames
------
* **Formation frame** (``*_xy``): origin at FY00's desired position, x east, y north, metres.
  Polar form ``(rho_m, theta_rad)`` with theta counter-clockwise from +x, viewed from above.
* **Vehicle local frame** (``*_local_xy``): the formation axes (x east, y north) with the origin
  moved to where the vehicle started. A drone knows its displacements exactly, its absolute place
  only roughly (paper assumption 1).
* **MAVLink local NED** (``*_ned``): north = y, east = x, down = -altitude, origin at the start
  point. Only the MAVLink adapter and the vehicle simulator use it.

Bearing angle (paper assumption 2)
----------------------------------
At receiver p, the angle turned counter-clockwise from the line p->lo (the lower-numbered emitter)
to the line p->hi (the higher-numbered one), in [0, 2*pi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from protocol.ids import REFERENCE_IDS

TWO_PI = 2.0 * math.pi

FloatArray = NDArray[np.float64]


class InvalidDroneId(ValueError):
    """A drone number outside the formation (or otherwise unusable where it was given)."""

    def __init__(self, drone_id: object, n_drones: int, why: str = "") -> None:
        self.drone_id = drone_id
        self.n_drones = n_drones
        detail = f": {why}" if why else ""
        super().__init__(
            f"drone id {drone_id!r} is not valid in a formation of {n_drones} drones "
            f"(valid: 0..{n_drones - 1}){detail}"
        )


@dataclass(frozen=True)
class Formation:
    """The desired formation: FY00 at the centre, ``n_circle`` drones evenly on a circle.

    FY0k (k = 1..n_circle) sits at radius ``radius_m`` and polar angle ``2*pi*(k-1)/n_circle``.
    The paper's case is ``Formation(radius_m=100.0, n_circle=9)`` (40 degree spacing).
    """

    radius_m: float = 100.0
    n_circle: int = 9

    def __post_init__(self) -> None:
        if not (isinstance(self.n_circle, int) and self.n_circle >= 4):
            raise ValueError(f"n_circle must be an integer >= 4, got {self.n_circle!r}")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise ValueError(f"radius_m must be finite and > 0, got {self.radius_m!r}")

    @property
    def n_drones(self) -> int:
        """Number of drones including the centre one."""
        return self.n_circle + 1

    @property
    def spacing_rad(self) -> float:
        """Central angle between neighbouring circle drones (the paper's 2*pi/9)."""
        return TWO_PI / self.n_circle

    @property
    def ids(self) -> range:
        return range(self.n_drones)

    @property
    def circle_ids(self) -> range:
        return range(1, self.n_drones)

    @property
    def references(self) -> tuple[int, int]:
        """The always-on emitters FY00 and FY01 (:data:`REFERENCE_IDS`)."""
        return REFERENCE_IDS

    @property
    def non_reference_ids(self) -> range:
        """Every drone but FY00 and FY01: the ones that may receive, or emit when scheduled."""
        return range(len(REFERENCE_IDS), self.n_drones)

    def is_reference(self, drone_id: int) -> bool:
        return drone_id in REFERENCE_IDS

    def check_id(self, drone_id: object) -> int:
        """Return ``drone_id`` as an int, or raise :class:`InvalidDroneId`."""
        if isinstance(drone_id, bool) or not isinstance(drone_id, int | np.integer):
            raise InvalidDroneId(drone_id, self.n_drones, "not an integer")
        k = int(drone_id)
        if not 0 <= k < self.n_drones:
            raise InvalidDroneId(drone_id, self.n_drones)
        return k

    def desired_polar(self, drone_id: int) -> tuple[float, float]:
        """Desired ``(rho_m, theta_rad)`` of a drone; FY00 is ``(0, 0)``."""
        k = self.check_id(drone_id)
        if k == 0:
            return 0.0, 0.0
        return self.radius_m, (k - 1) * self.spacing_rad

    def desired_xy(self, drone_id: int) -> FloatArray:
        """Desired position of a drone in the formation frame, shape (2,)."""
        rho_m, theta_rad = self.desired_polar(drone_id)
        return polar_to_xy(rho_m, theta_rad)

    def all_desired_xy(self) -> FloatArray:
        """Desired positions of every drone, shape (n_drones, 2), row k is FY0k."""
        return np.stack([self.desired_xy(k) for k in self.ids])


PAPER_FORMATION = Formation(radius_m=100.0, n_circle=9)


def wrap_2pi(angle_rad: ArrayLike) -> FloatArray:
    """Wrap angles into [0, 2*pi)."""
    a = np.mod(np.asarray(angle_rad, dtype=float), TWO_PI)
    # np.mod can return exactly 2*pi for tiny negative inputs; fold that back to 0.
    return np.where(a >= TWO_PI, 0.0, a)


def wrap_pi(angle_rad: ArrayLike) -> FloatArray:
    """Wrap angles into [-pi, pi)."""
    return wrap_2pi(np.asarray(angle_rad, dtype=float) + math.pi) - math.pi


def polar_to_xy(rho_m: ArrayLike, theta_rad: ArrayLike) -> FloatArray:
    """Formation-frame polar to cartesian; broadcasts, last axis of the result is (x, y)."""
    rho = np.asarray(rho_m, dtype=float)
    theta = np.asarray(theta_rad, dtype=float)
    return np.stack([rho * np.cos(theta), rho * np.sin(theta)], axis=-1)


def xy_to_polar(xy: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Formation-frame cartesian (last axis x, y) to ``(rho_m, theta_rad)``, theta in [0, 2*pi)."""
    p = np.asarray(xy, dtype=float)
    rho = np.hypot(p[..., 0], p[..., 1])
    theta = wrap_2pi(np.arctan2(p[..., 1], p[..., 0]))
    return rho, theta


def direction_rad(from_xy: ArrayLike, to_xy: ArrayLike) -> FloatArray:
    """Direction of the line from ``from_xy`` to ``to_xy``, CCW from +x (east), in (-pi, pi]."""
    a = np.asarray(from_xy, dtype=float)
    b = np.asarray(to_xy, dtype=float)
    d = b - a
    return np.arctan2(d[..., 1], d[..., 0])


def bearing_angle(receiver_xy: ArrayLike, lo_xy: ArrayLike, hi_xy: ArrayLike) -> FloatArray:
    """Bearing angle of assumption 2, in [0, 2*pi).

    The angle turned counter-clockwise at ``receiver_xy`` from the line to ``lo_xy`` (the
    lower-numbered emitter) to the line to ``hi_xy`` (the higher-numbered emitter). Broadcasts over
    leading axes; the last axis of each input is (x, y). Computed as one ``atan2`` of the cross and
    dot products of the two lines, which is exact to rounding and half the work of two directions.

    Check (Table 7): receiver FY03, lo FY00, hi FY02 gives 70 degrees.
    """
    p = np.asarray(receiver_xy, dtype=float)
    u = np.asarray(lo_xy, dtype=float) - p
    v = np.asarray(hi_xy, dtype=float) - p
    cross = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    dot = u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]
    return wrap_2pi(np.arctan2(cross, dot))


def local_to_formation(local_xy: ArrayLike, origin_xy: ArrayLike) -> FloatArray:
    """Vehicle-local (east, north from its start) to formation frame."""
    return np.asarray(local_xy, dtype=float) + np.asarray(origin_xy, dtype=float)


def formation_to_local(xy: ArrayLike, origin_xy: ArrayLike) -> FloatArray:
    """Formation frame to vehicle-local (east, north from its start)."""
    return np.asarray(xy, dtype=float) - np.asarray(origin_xy, dtype=float)


def local_xy_to_ned(local_xy: ArrayLike, altitude_m: float) -> tuple[float, float, float]:
    """Vehicle-local (x east, y north) and altitude to MAVLink local NED ``(north, east, down)``."""
    p = np.asarray(local_xy, dtype=float)
    return float(p[1]), float(p[0]), -float(altitude_m)


def ned_to_local_xy(north_m: float, east_m: float) -> FloatArray:
    """MAVLink local NED (north, east) to vehicle-local (x east, y north)."""
    return np.array([float(east_m), float(north_m)])
