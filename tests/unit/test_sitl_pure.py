"""The SITL backend's pure parts: ArduPilot's flat earth, homes on the 1e-7 degree grid, the
hold trim, the backend interface, the SITL command line (no process is started here)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companion.hold_trim import DEADBAND_M, MAX_TRIM_M, HoldTrim
from simhost.backends import backends
from simhost.sitl.backend import VehicleBackend
from simhost.sitl.fleet import SitlFleet, snap_to_e7
from simhost.sitl.geodesy import LOCATION_SCALING_FACTOR, GeoOrigin
from simhost.sitl.process import SitlSpec

pytestmark = pytest.mark.unit


def test_formation_xy_round_trips_through_latlon() -> None:
    geo = GeoOrigin()
    for x, y in [(0.0, 0.0), (100.0, 0.0), (-76.6, 64.3), (12.345, -98.7)]:
        lat, lon = geo.latlon_of_xy(x, y)
        back = geo.xy_of_latlon_e7(lat * 1e7, lon * 1e7)
        assert np.allclose(back, (x, y), atol=1e-6), (x, y, back)


def test_one_degE7_step_north_is_arduPilots_scaling() -> None:
    geo = GeoOrigin()
    e, n = geo.xy_of_latlon_e7(geo.lat_e7 + 1, geo.lon_e7)
    assert e == 0.0 and n == pytest.approx(LOCATION_SCALING_FACTOR)


def test_homes_snap_to_the_degE7_grid_within_a_centimetre() -> None:
    geo = GeoOrigin()
    for xy in [(3.3, 4.4), (100.0, 0.0), (-50.1, 20.2)]:
        s = snap_to_e7(geo, xy)
        assert np.hypot(*(s - np.asarray(xy))) < 0.008
        lat, lon = geo.latlon_of_xy(*s)
        assert abs(lat * 1e7 - round(lat * 1e7)) < 1e-3 and abs(lon * 1e7 - round(lon * 1e7)) < 1e-3


def test_sitl_command_line_ports() -> None:
    spec = SitlSpec(Path("/x/arducopter"), Path("/tmp/w"), 3, 4, 40030, "1,2,3,0", speedup=2)
    cmd = spec.command()
    assert cmd[cmd.index("--base-port") + 1] == "40030"
    assert cmd.index("--base-port") < cmd.index("-I")  # SERIAL0 = B exactly only then
    assert cmd[cmd.index("--rc-in-port") + 1] == "40034"
    assert cmd[cmd.index("--sysid") + 1] == "4" and cmd[cmd.index("--speedup") + 1] == "2"
    assert cmd[cmd.index("--serial0") + 1] == "tcp:0"  # no :wait


def test_hold_trim_moves_the_estimate_onto_the_point_and_stays_bounded() -> None:
    trim, t = HoldTrim(), 0.0
    offset = np.array([0.02, -0.015])  # the autopilot rests this far off what it is sent
    for _ in range(40):
        for _ in range(20):
            t += 0.1
            est = np.array(trim.trim) + offset  # rests at (sent = intended + trim) + offset
            trim.observe(t, float(est[0]), float(est[1]), 0.01)
        trim.step(t, (0.0, 0.0))
    assert np.hypot(*(np.array(trim.trim) + offset)) < DEADBAND_M
    assert np.hypot(*trim.trim) <= MAX_TRIM_M
    moving = HoldTrim()
    for i in range(20):
        moving.observe(i * 0.1, 0.05, 0.0, 0.5)  # not at rest: no step
    assert moving.step(2.0, (0.0, 0.0)) is None


def test_sitl_fleet_implements_the_backend_interface() -> None:
    assert backends()["sitl"] is SitlFleet
    for name in [n for n in dir(VehicleBackend) if not n.startswith("_")] + list(
        VehicleBackend.__annotations__
    ):
        instance_attrs = {"personality", "speedup", "timings", "vehicles", "name"}
        assert hasattr(SitlFleet, name) or name in instance_attrs, name
