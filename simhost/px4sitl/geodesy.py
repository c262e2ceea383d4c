"""Latitude/longitude against the formation frame the way PX4's SIH does it.

PX4 works on a sphere of radius ``CONSTANTS_RADIUS_OF_EARTH`` = 6 371 000 m (ArduPilot's
``LOCATION_SCALING_FACTOR`` is 6 378 137 m: using it here would misplace a 100 m formation by
11 cm). SIH stores its home in ``SIH_LOC_LAT0`` / ``SIH_LOC_LON0`` as **integers in 1e-7
degree** (measured: ``PX4_HOME_LAT=47.398`` boots at latitude 47e-7 degree), and reports its
truth (HIL_STATE_QUATERNION) on the same 1e-7 degree grid (1.1 cm north, 0.75 cm east at
47.4 N). Over a formation's size the flat-earth tangent plane used here and PX4's azimuthal
equidistant projection differ by far less than a millimetre.

Pure: numbers in, numbers out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PX4_EARTH_RADIUS_M = 6_371_000.0
#: PX4 SIH's default site (SIH_LOC_LAT0/LON0/H0 defaults of v1.15, etc/extras/parameters.json)
PX4_DEFAULT_SITE = (45.467116, -73.757837, 32.34)
M_PER_E7 = PX4_EARTH_RADIUS_M * math.radians(1e-7)


@dataclass(frozen=True)
class Px4Geo:
    """The mission origin (FY00's desired place) on PX4's sphere."""

    lat_deg: float = PX4_DEFAULT_SITE[0]
    lon_deg: float = PX4_DEFAULT_SITE[1]
    alt_m: float = PX4_DEFAULT_SITE[2]

    @property
    def lat_e7(self) -> float:
        return self.lat_deg * 1e7

    @property
    def lon_e7(self) -> float:
        return self.lon_deg * 1e7

    @property
    def _cos(self) -> float:
        return math.cos(math.radians(self.lat_deg))

    def latlon_e7_of_xy(self, x_east_m: float, y_north_m: float) -> tuple[float, float]:
        return (
            self.lat_e7 + y_north_m / M_PER_E7,
            self.lon_e7 + x_east_m / (M_PER_E7 * self._cos),
        )

    def xy_of_latlon_e7(self, lat_e7: float, lon_e7: float) -> tuple[float, float]:
        """(x east, y north) metres of a point given in degE7."""
        return (
            (lon_e7 - self.lon_e7) * M_PER_E7 * self._cos,
            (lat_e7 - self.lat_e7) * M_PER_E7,
        )

    def home_e7(self, x_east_m: float, y_north_m: float) -> tuple[int, int]:
        """SIH_LOC_LAT0, SIH_LOC_LON0 (integers, 1e-7 degree) of a start at (x, y)."""
        lat, lon = self.latlon_e7_of_xy(x_east_m, y_north_m)
        return round(lat), round(lon)

    def snap(self, x_east_m: float, y_north_m: float) -> tuple[float, float]:
        """(x, y) moved onto the 1e-7 degree grid SIH's home lives on."""
        return self.xy_of_latlon_e7(*self.home_e7(x_east_m, y_north_m))
