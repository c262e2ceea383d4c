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

Formations
----------
:class:`Formation` holds every drone's desired place: a circle (the paper's, FY00 at the centre;
its closed forms and tables apply) or any points with FY00 at the origin and FY01 on +x
(:meth:`Formation.from_points`). Text forms: :mod:`protocol.formation_spec`.

Bearing angle (paper assumption 2)
----------------------------------
At receiver p, the angle turned counter-clockwise from the line p->lo (the lower-numbered emitter)
to the line p->hi (the higher-numbered one), in [0, 2*pi).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from protocol.ids import MAX_DRONES, REFERENCE_IDS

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


#: A formation has at least FY00, FY01 and two more drones (one to emit while another receives).
MIN_DRONES = 4
#: A circle has FY00 and at least four drones on it (``Formation(n_circle >= 4)``, as always).
MIN_CIRCLE_DRONES = 5
#: Two desired places closer than this fraction of the formation's size (the largest distance of a
#: drone from FY00) are refused as duplicates: 0.1 m for a 100 m formation.
MIN_SEPARATION_FRACTION = 1e-3


class InvalidFormation(ValueError):
    """Desired places that do not make a formation.

    ``entry`` names what was wrong as a path: ``"desired_xy[3]"`` for one drone's place,
    ``"desired_xy"`` for the list as a whole, ``"n_circle"`` / ``"radius_m"`` for a circle's
    parameters; ``reason`` says why; ``source`` (optional) is the file or spec it came from.
    """

    def __init__(self, entry: str, reason: str, source: str | None = None) -> None:
        self.entry = entry
        self.reason = reason
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{entry}: {reason}")


class NotACircle(ValueError):
    """A circle-only quantity (radius, spacing, ``n_circle``, the paper's Tables 7-8, polar
    errors) asked of a formation that is not a circle. Callers check :attr:`Formation.is_circle`."""

    def __init__(self, what: str, formation: Formation) -> None:
        self.what = what
        self.formation = formation
        super().__init__(
            f"{what} is defined for circle formations only, and {formation!r} is not a circle"
        )


PointError = Callable[[str, str], Exception]


def check_points(
    value: object, name: str, count: int | None = None, error: PointError = InvalidFormation
) -> FloatArray:
    """``value`` as an (N, 2) float array of finite (x, y) points, else ``error(entry, reason)``
    naming the first bad entry (``f"{name}[3]"``) or the list (``name``). ``count`` (optional) is
    the required N. Booleans and strings are not numbers here."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise error(name, f"must be a list of [x, y] points, got {_short(value)}")
    rows = list(value)
    if count is not None and len(rows) != count:
        raise error(name, f"needs {count} rows of [x, y] (one per drone FY00..), got {len(rows)}")
    out = np.empty((len(rows), 2))
    for i, row in enumerate(rows):
        entry = f"{name}[{i}]"
        if isinstance(row, str | bytes) or not isinstance(row, Sequence | np.ndarray):
            raise error(entry, f"must be a point [x, y], got {_short(row)}")
        if len(row) != 2:
            raise error(entry, f"must be a point [x, y] (two numbers), got {_short(row)}")
        for j, v in enumerate(row):
            if isinstance(v, bool | np.bool_) or not isinstance(
                v, int | float | np.integer | np.floating
            ):
                raise error(entry, f"{'xy'[j]} must be a number in metres, got {_short(v)}")
            try:
                x = float(v)
            except OverflowError:  # an integer beyond float range
                x = math.inf
            if not math.isfinite(x):
                raise error(entry, f"{'xy'[j]} must be finite, got {_short(v)}")
            out[i, j] = x
    return out + 0.0  # -0.0 -> 0.0, so equal places print and hash alike


def _short(value: object, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _circle_places(radius_m: float, n_circle: int) -> FloatArray:
    """FY00 at the origin, FY0k at ``radius_m`` and ``(k - 1) * 2*pi/n_circle``: each row computed
    exactly as the circle-only Formation always did (one scalar ``polar_to_xy`` per drone), so its
    places are bit-identical to it."""
    spacing = TWO_PI / n_circle
    rows = [polar_to_xy(0.0, 0.0)]
    rows += [polar_to_xy(radius_m, (k - 1) * spacing) for k in range(1, n_circle + 1)]
    return np.stack(rows)


class Formation:
    """The desired formation: the place of every drone FY0k (k = 0..n_drones-1) in the formation
    frame (origin FY00, x east, y north, metres). Immutable and hashable (a cache key).

    * **Circle** (the paper's kind): ``Formation(radius_m, n_circle)`` or ``Formation.circle(
      n_drones, radius_m)``: FY00 at the centre, FY0k (k = 1..n_circle) at radius ``radius_m``
      and polar angle ``2*pi*(k-1)/n_circle``. :data:`PAPER_FORMATION` is ``Formation(100.0, 9)``
      = spec ``circle:10:100``. Circle-only attributes (:attr:`radius_m`, :attr:`n_circle`,
      :attr:`spacing_rad`) and the paper's closed forms and tables apply.
    * **Any points**: ``Formation.from_points(desired_xy)``, row k = FY0k. FY00 must be at
      (0, 0) and FY01 on the +x axis (the two always-on references define the frame); 4 to
      :data:`~protocol.ids.MAX_DRONES` drones, finite, no two closer than
      :data:`MIN_SEPARATION_FRACTION` of :attr:`size_m`. Points that are exactly a circle's (as
      ``Formation(radius_m, n_circle)`` computes them) give that circle. Circle-only attributes
      raise :class:`NotACircle`.

    The textual forms (``circle:N:R``, ``{"desired_xy": ...}``) are in
    :mod:`protocol.formation_spec`.
    """

    __slots__ = ("_hash", "_key", "_n_circle", "_radius_m", "_xy")

    _xy: FloatArray
    _radius_m: float | None
    _n_circle: int | None
    _key: tuple[object, ...]
    _hash: int

    def __init__(self, radius_m: float = 100.0, n_circle: int = 9) -> None:
        if not (isinstance(n_circle, int) and n_circle >= MIN_CIRCLE_DRONES - 1):
            raise InvalidFormation("n_circle", f"must be an integer >= 4, got {n_circle!r}")
        if n_circle + 1 > MAX_DRONES:
            raise InvalidFormation(
                "n_circle", f"{n_circle} + 1 drones exceed MAX_DRONES = {MAX_DRONES}"
            )
        if not (
            isinstance(radius_m, int | float)
            and not isinstance(radius_m, bool)
            and math.isfinite(radius_m)
            and radius_m > 0
        ):
            raise InvalidFormation("radius_m", f"must be finite and > 0, got {radius_m!r}")
        r = float(radius_m)
        self._set(_circle_places(r, n_circle), r, n_circle)

    def _set(self, xy: FloatArray, radius_m: float | None, n_circle: int | None) -> None:
        xy.setflags(write=False)
        if radius_m is not None:
            key: tuple[object, ...] = ("circle", radius_m, n_circle)
        else:
            key = ("points", tuple(xy.ravel().tolist()))
        for name, value in (
            ("_xy", xy),
            ("_radius_m", radius_m),
            ("_n_circle", n_circle),
            ("_key", key),
            ("_hash", hash(key)),
        ):
            object.__setattr__(self, name, value)

    @classmethod
    def circle(cls, n_drones: int, radius_m: float) -> Formation:
        """The circle of ``n_drones`` drones in all (FY00 at the centre, ``n_drones - 1`` on the
        circle): spec ``circle:N:R``. ``Formation.circle(10, 100.0) == PAPER_FORMATION``."""
        if isinstance(n_drones, bool) or not isinstance(n_drones, int):
            raise InvalidFormation("n_drones", f"must be an integer, got {n_drones!r}")
        if not MIN_CIRCLE_DRONES <= n_drones <= MAX_DRONES:
            raise InvalidFormation(
                "n_drones",
                f"a circle has {MIN_CIRCLE_DRONES}..{MAX_DRONES} drones (FY00 and at least 4 on "
                f"the circle), got {n_drones}",
            )
        return cls(radius_m=radius_m, n_circle=n_drones - 1)

    @classmethod
    def from_points(cls, desired_xy: object) -> Formation:
        """A formation of any desired places, row k = FY0k (see the class docstring); raises
        :class:`InvalidFormation` naming the entry (``desired_xy[3]``)."""
        name = "desired_xy"
        xy = check_points(desired_xy, name)
        n = xy.shape[0]
        if n < MIN_DRONES:
            raise InvalidFormation(
                name, f"needs at least {MIN_DRONES} drones (FY00, FY01 and two more), got {n}"
            )
        if n > MAX_DRONES:
            raise InvalidFormation(name, f"at most MAX_DRONES = {MAX_DRONES} drones, got {n}")
        if xy[0, 0] != 0.0 or xy[0, 1] != 0.0:
            raise InvalidFormation(
                f"{name}[0]",
                f"FY00 is the formation's origin: must be [0, 0], got {xy[0].tolist()}",
            )
        if xy[1, 1] != 0.0 or not xy[1, 0] > 0.0:
            raise InvalidFormation(
                f"{name}[1]",
                f"FY01 sets the +x axis: must be [d, 0] with d > 0, got {xy[1].tolist()}",
            )
        _check_separation(xy, name)
        if n >= MIN_CIRCLE_DRONES:
            circle = cls(radius_m=float(xy[1, 0]), n_circle=n - 1)
            if np.array_equal(circle._xy, xy):
                return circle
        f = cls.__new__(cls)
        f._set(xy, None, None)
        return f

    # -- identity -------------------------------------------------------------------------------

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Formation is immutable (cannot set {name!r})")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"Formation is immutable (cannot delete {name!r})")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Formation):
            return NotImplemented
        return self._key == other._key

    def __hash__(self) -> int:
        return self._hash

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        if self._radius_m is not None:
            return (Formation, (self._radius_m, self._n_circle))
        return (Formation.from_points, (self._xy.tolist(),))

    def __repr__(self) -> str:
        if self._radius_m is not None:
            return f"Formation(radius_m={self._radius_m!r}, n_circle={self._n_circle!r})"
        rows = ", ".join(f"[{x!r}, {y!r}]" for x, y in self._xy[:3].tolist())
        return f"Formation.from_points([{rows}, ... {self.n_drones} drones])"

    # -- kind and circle-only attributes ---------------------------------------------------------

    @property
    def is_circle(self) -> bool:
        """True for the paper's kind (FY00 at the centre of a circle of evenly spaced drones)."""
        return self._radius_m is not None

    @property
    def radius_m(self) -> float:
        """Circle radius; :class:`NotACircle` otherwise."""
        if self._radius_m is None:
            raise NotACircle("radius_m", self)
        return self._radius_m

    @property
    def n_circle(self) -> int:
        """Drones on the circle (``n_drones - 1``); :class:`NotACircle` otherwise."""
        if self._n_circle is None:
            raise NotACircle("n_circle", self)
        return self._n_circle

    @property
    def spacing_rad(self) -> float:
        """Central angle between neighbouring circle drones (the paper's 2*pi/9)."""
        if self._n_circle is None:
            raise NotACircle("spacing_rad", self)
        return TWO_PI / self._n_circle

    # -- every formation --------------------------------------------------------------------------

    @property
    def n_drones(self) -> int:
        """Number of drones, FY00 included."""
        return int(self._xy.shape[0])

    @property
    def baseline_m(self) -> float:
        """|FY01 - FY00|, the reference baseline (the radius of a circle): the unit of
        ``random:<fraction>`` starts."""
        return float(self._xy[1, 0])

    @property
    def size_m(self) -> float:
        """Largest distance of a desired place from FY00."""
        return float(np.max(np.sqrt(self._xy[:, 0] ** 2 + self._xy[:, 1] ** 2)))

    @property
    def min_separation_m(self) -> float:
        """Smallest distance between two desired places."""
        return _min_separation(self._xy)[0]

    @property
    def ids(self) -> range:
        return range(self.n_drones)

    @property
    def circle_ids(self) -> range:
        """Every drone but FY00 (the circle's drones for a circle)."""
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
        """Desired ``(rho_m, theta_rad)`` of a drone, theta in [0, 2*pi); FY00 is ``(0, 0)``."""
        k = self.check_id(drone_id)
        if k == 0:
            return 0.0, 0.0
        if self._radius_m is not None:
            return self._radius_m, (k - 1) * self.spacing_rad
        x, y = self._xy[k].tolist()
        return math.hypot(x, y), float(wrap_2pi(math.atan2(y, x)))

    def desired_xy(self, drone_id: int) -> FloatArray:
        """Desired position of a drone in the formation frame, shape (2,) (a fresh array)."""
        return self._xy[self.check_id(drone_id)].copy()

    def all_desired_xy(self) -> FloatArray:
        """Desired positions of every drone, shape (n_drones, 2), row k is FY0k (a fresh array)."""
        return self._xy.copy()


def _min_separation(xy: FloatArray) -> tuple[float, int, int]:
    """Smallest pairwise distance and its pair ``(j, k)``, j < k, the first such k."""
    d = xy[:, None, :] - xy[None, :, :]
    dist = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    dist[np.tril_indices(len(xy))] = np.inf  # keep j < k
    j, k = np.unravel_index(int(np.argmin(dist)), dist.shape)
    return float(dist[j, k]), int(j), int(k)


def _check_separation(xy: FloatArray, name: str) -> None:
    size = float(np.max(np.sqrt(xy[:, 0] ** 2 + xy[:, 1] ** 2)))
    limit = MIN_SEPARATION_FRACTION * size
    d = xy[:, None, :] - xy[None, :, :]
    dist = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    dist[np.triu_indices(len(xy))] = np.inf  # row k: only j < k
    close = np.nonzero(np.min(dist, axis=1) < limit)[0]
    if close.size == 0:
        return
    k = int(close[0])
    j = int(np.argmin(dist[k]))
    if dist[k, j] == 0.0:
        raise InvalidFormation(f"{name}[{k}]", f"duplicates {name}[{j}] ({xy[j].tolist()})")
    raise InvalidFormation(
        f"{name}[{k}]",
        f"is {dist[k, j]:.3g} m from {name}[{j}]; desired places must be at least {limit:.3g} m "
        f"apart ({MIN_SEPARATION_FRACTION:g} of the formation's size, {size:.6g} m)",
    )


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


PAPER_FORMATION = Formation(radius_m=100.0, n_circle=9)
"""The paper's formation, spec ``circle:10:100``: FY00 and nine drones on a 100 m circle."""
