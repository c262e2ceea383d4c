"""Latitude/longitude against the formation frame, the way ArduPilot itself converts them.

ArduPilot's SITL physics integrates the vehicle in NED metres and turns that into latitude and
longitude with ``Location::offset`` (``AP_Common/Location.cpp``); its EKF and every
``LOCAL_POSITION_NED`` use the inverse, ``Location::get_distance_NE``. Both use a sphere:
``LOCATION_SCALING_FACTOR`` metres per 1e-7 degree of latitude and that times the cosine of the
latitude per 1e-7 degree of longitude. Using the same flat-earth tangent plane here keeps the
simulator's truth, the vehicles' local frames and the formation frame (x east, y north, origin at
the mission origin: FY00's desired place, docs/frames.md) consistent to well below a millimetre
over a formation's size; a WGS84 tangent plane would differ from ArduPilot's by 0.3 % in north
(4 cm over a 12 m move), which is more than the accuracy a mission reaches.

Pure: numbers in, numbers out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: metres per 1e-7 degree of latitude (ArduPilot ``LOCATION_SCALING_FACTOR``)
LOCATION_SCALING_FACTOR = 0.011131884502145034
LOCATION_SCALING_FACTOR_INV = 89.83204953368922

#: ArduPilot SITL's default site (``--home 0,0,0,0`` and Tools/autotest/locations.txt CMAC)
DEFAULT_ORIGIN = (-35.363261, 149.165230, 584.0)


def longitude_scale(lat_e7: float) -> float:
    """cos(latitude), never below 0.01 (ArduPilot ``Location::longitude_scale``)."""
    return max(0.01, math.cos(math.radians(lat_e7 * 1e-7)))


@dataclass(frozen=True)
class GeoOrigin:
    """The mission origin: latitude and longitude in degrees, altitude in metres AMSL."""

    lat_deg: float = DEFAULT_ORIGIN[0]
    lon_deg: float = DEFAULT_ORIGIN[1]
    alt_m: float = DEFAULT_ORIGIN[2]

    @property
    def lat_e7(self) -> float:
        return self.lat_deg * 1e7

    @property
    def lon_e7(self) -> float:
        return self.lon_deg * 1e7

    def latlon_of_xy(self, x_east_m: float, y_north_m: float) -> tuple[float, float]:
        """(lat, lon) degrees of a formation-frame point (``Location::offset``)."""
        dlat = y_north_m * LOCATION_SCALING_FACTOR_INV
        dlng = x_east_m * LOCATION_SCALING_FACTOR_INV / longitude_scale(self.lat_e7 + dlat / 2)
        return (self.lat_e7 + dlat) * 1e-7, (self.lon_e7 + dlng) * 1e-7

    def xy_of_latlon_e7(self, lat_e7: float, lon_e7: float) -> tuple[float, float]:
        """(x east, y north) metres of a point given in degE7 (``Location::get_distance_NE``)."""
        north = (lat_e7 - self.lat_e7) * LOCATION_SCALING_FACTOR
        east = (
            (lon_e7 - self.lon_e7)
            * LOCATION_SCALING_FACTOR
            * longitude_scale((lat_e7 + self.lat_e7) / 2)
        )
        return east, north

    def home_arg(self, x_east_m: float, y_north_m: float, yaw_deg: float = 0.0) -> str:
        """ArduPilot SITL's ``--home LAT,LON,ALT,YAW`` of a vehicle starting at (x, y)."""
        lat, lon = self.latlon_of_xy(x_east_m, y_north_m)
        return f"{lat:.9f},{lon:.9f},{self.alt_m:.2f},{yaw_deg:g}"


#: one 1e-7 degree step of SIMSTATE's latitude, metres (its truth resolution in north)
LAT_STEP_M = LOCATION_SCALING_FACTOR
