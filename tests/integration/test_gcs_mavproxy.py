"""A ground station against simhost vehicles: real MAVProxy 1.8.75 as a child process.

Parameters (fetch, set, the vehicle honours WPNAV_SPEED), the mission protocol (wp, fence and
rally lists), RTL that flies home and lands, stream rates per connection, routing between a
vehicle's clients, and the fleet's two-way GCS UDP endpoint. See docs/gcs.md.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from protocol import mavlink as mav
from simhost.vehicle import Fleet, SimVehicle
from simhost.vehicle.kinematics import EARTH_RADIUS_M
from simhost.vehicle.params import ARDUCOPTER_PARAMS
from tests.support.mavproxy import MavProxy, mavproxy_available
from tests.support.ports import free_base_port, free_port

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(not mavproxy_available(), reason="MAVProxy (the test extra) missing"),
]


def wait_until(v: SimVehicle, pred: Callable[[SimVehicle], bool], timeout_s: float) -> None:
    """Poll ``pred(v)`` (parameters change without waking the vehicle's condition)."""
    deadline = time.monotonic() + timeout_s
    while not pred(v):
        assert time.monotonic() < deadline, (v.mode, v.armed, v.position_ned)
        time.sleep(0.02)


@pytest.fixture
def fleet() -> Iterator[Fleet]:
    f = Fleet([(0.0, 0.0), (100.0, 0.0)], base_port=free_base_port(2), dynamics="kinematic")
    f.start()
    try:
        yield f
    finally:
        f.close()


@pytest.fixture
def mavproxy(tmp_path: Path) -> Iterator[Callable[..., MavProxy]]:
    started: list[MavProxy] = []

    def start(master: str, *extra: str) -> MavProxy:
        mp = MavProxy(master, tmp_path, *extra)
        started.append(mp)
        return mp

    try:
        yield start
    finally:
        for mp in started:
            mp.close()


def _north_of(v: SimVehicle, north_m: float, east_m: float = 0.0) -> tuple[float, float]:
    """lat, lon (deg) of a point north/east of vehicle ``v``'s start."""
    lat0, lon0 = v.home_global()
    lat = lat0 + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(v.home_lat_deg))))
    return lat, lon


def _take_off(mp: MavProxy, v: SimVehicle, altitude_m: float = 10.0) -> None:
    mp.send("mode GUIDED")
    wait_until(v, lambda s: s.mode == "GUIDED", 5.0)
    mp.send("arm throttle")
    wait_until(v, lambda s: s.armed, 5.0)
    mp.send(f"takeoff {altitude_m:g}")
    wait_until(v, lambda s: s.altitude_m > altitude_m - 0.01, 15.0)


def test_param_fetch_completes_and_wpnav_speed_is_flown(
    fleet: Fleet, mavproxy: Callable[..., MavProxy]
) -> None:
    v = fleet[0]
    mp = mavproxy(fleet.url(0))  # MAVProxy's default modules: param fetch tries MAVLink FTP first
    mp.wait_for(r"online system 1", 10.0)
    t0 = mp.send("param fetch")
    m = mp.wait_for(r"Received (\d+) parameters", 10.0, since=t0)
    fetch_s = mp.matched_at - t0
    assert int(m[1]) == len(ARDUCOPTER_PARAMS) == len(v.params)
    assert fetch_s < 3.0, fetch_s  # the FTP NAK makes it fall back at once: no timeout
    t1 = mp.send("param set WPNAV_SPEED 300")
    wait_until(v, lambda s: s.params.get("WPNAV_SPEED") == 300.0, 5.0)
    assert v.max_speed_mps == pytest.approx(3.0)
    mp.send("param show WPNAV_SPEED")
    mp.wait_for(r"WPNAV_SPEED\s+300", 5.0, since=t1)
    mp.send("param set SYSID_THISMAV 7")  # read-only in the simulation: unchanged
    mp.send("param show SYSID_THISMAV")
    mp.wait_for(r"SYSID_THISMAV\s+1\b", 5.0, since=t1)
    _take_off(mp, v)
    lat, lon = _north_of(v, 25.0)
    mp.send(f"guided {lat:.7f} {lon:.7f} 10")  # MISSION_ITEM_INT current=2: guided fly-to
    speeds: list[float] = []
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and abs(v.position_ned[0] - 25.0) > 0.05:
        vel = v.velocity_ned
        speeds.append(float(math.hypot(vel[0], vel[1])))
        time.sleep(0.02)
    assert abs(v.position_ned[0] - 25.0) <= 0.05, v.position_ned
    assert abs(v.position_ned[1]) < 0.05 and abs(v.altitude_m - 10.0) < 0.05
    assert 2.9 < max(speeds) <= 3.0 + 1e-9, max(speeds)  # flown at WPNAV_SPEED, not 10 m/s


def test_wp_fence_and_rally_lists_answer(fleet: Fleet, mavproxy: Callable[..., MavProxy]) -> None:
    mp = mavproxy(fleet.url(1))
    mp.wait_for(r"online system 2", 10.0)
    t0 = mp.send("wp list")
    mp.wait_for(r"Requesting 0 waypoints", 5.0, since=t0)
    mp.send("fence list")
    mp.wait_for(r"Requesting 0 fence items", 5.0, since=t0)
    mp.send("rally list")
    mp.wait_for(r"Requesting 0 rally items", 5.0, since=t0)
    mp.send("mode AUTO")  # no mission: refused, and said so
    mp.wait_for(r"AUTO failed: no mission", 5.0, since=t0)
    assert fleet[1].mode == "STABILIZE"


def test_mode_rtl_flies_home_and_lands(fleet: Fleet, mavproxy: Callable[..., MavProxy]) -> None:
    v = fleet[0]
    landed: list[tuple[float, int]] = []
    with mav.MavlinkLink(fleet.url(0), source_system=250, source_component=190, is_gcs=True,
                         target_system=1) as watcher:  # fmt: skip
        watcher.add_listener(
            lambda m: (
                landed.append((time.monotonic(), int(m.landed_state)))
                if m.get_type() == "EXTENDED_SYS_STATE"
                else None
            )
        )
        mp = mavproxy(fleet.url(0))
        mp.wait_for(r"online system 1", 10.0)
        mp.send("param fetch")  # MAVProxy sets only parameters it knows
        mp.wait_for(r"Received \d+ parameters", 10.0)
        for name, value in (("RTL_LOIT_TIME", 0), ("LAND_SPEED", 200), ("WPNAV_SPEED_DN", 500)):
            mp.send(f"param set {name} {value}")
        wait_until(v, lambda s: s.params.get("WPNAV_SPEED_DN") == 500.0, 5.0)
        _take_off(mp, v)
        t_fly = mp.send("takeoff 20")  # airborne: refused (ArduCopter: not landed)
        mp.wait_for(r"NAV_TAKEOFF: FAILED", 5.0, since=t_fly)
        lat, lon = _north_of(v, 30.0, 40.0)
        mp.send(f"guided {lat:.7f} {lon:.7f} 10")
        wait_until(v, lambda s: abs(s.position_ned[0] - 30.0) < 0.05, 20.0)
        t_rtl = mp.send("mode RTL")
        max_alt = 0.0
        home_s = None
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and (v.armed or v.altitude_m > 0.0):
            pos = v.position_ned
            max_alt = max(max_alt, -float(pos[2]))
            if home_s is None and math.hypot(pos[0], pos[1]) < 0.01:
                home_s = time.monotonic() - t_rtl
            time.sleep(0.02)
        rtl_s = time.monotonic() - t_rtl
        mp.wait_for(r"Land complete", 5.0, since=t_rtl)
        time.sleep(1.2)  # one more EXTENDED_SYS_STATE (1 Hz)
    assert not v.armed and v.altitude_m == 0.0 and v.mode == "RTL"
    assert np.allclose(v.position_ned, 0.0, atol=1e-6), v.position_ned
    assert 14.99 < max_alt < 15.01  # climbed to RTL_ALT (1500 cm) first
    assert home_s is not None and home_s < rtl_s
    states = [s for t, s in landed if t > t_rtl]
    assert states[0] == mav.MAV_LANDED_STATE_IN_AIR and states[-1] == mav.MAV_LANDED_STATE_ON_GROUND
    print(f"RTL from 50 m away at 10 m: home after {home_s:.1f} s, landed after {rtl_s:.1f} s")


def test_a_gcs_stream_request_changes_only_its_own_link(
    fleet: Fleet, mavproxy: Callable[..., MavProxy]
) -> None:
    server = fleet.servers[0]
    with mav.MavlinkLink(fleet.url(0), source_system=1) as companion:  # LPN at 10 Hz, own link
        companion.wait_vehicle(3.0)
        mp = mavproxy(fleet.url(0))
        mp.wait_for(r"online system 1", 10.0)
        mp.wait_for(r"Detected vehicle 1:191", 5.0)  # the companion's HEARTBEAT is routed to it
        t0 = mp.send("set streamrate 1")
        mp.send("set streamrate 1")
        deadline = time.monotonic() + 5.0
        rates: dict[tuple[int, int], float] = {}
        while time.monotonic() < deadline:
            rates = {
                ident: server.stream_rates(cid).get(mav.MSG_ID_LOCAL_POSITION_NED, -1.0)
                for cid, idents in server.client_identities().items()
                for ident in idents
            }
            gcs = [r for (s, _), r in rates.items() if s == 255]
            if gcs and gcs[0] == 1.0:
                break
            time.sleep(0.1)
        assert rates[(1, 191)] == 10.0, rates  # the companion's SET_MESSAGE_INTERVAL stands
        assert [r for (s, _), r in rates.items() if s == 255] == [1.0], rates
        times: list[float] = []
        companion.add_listener(
            lambda m: (
                times.append(time.monotonic()) if m.get_type() == "LOCAL_POSITION_NED" else None
            )
        )
        time.sleep(1.0)
        assert 8 <= len(times) <= 12, len(times)
        assert t0 > 0


def test_gcs_udp_mavproxy_sees_every_vehicle_and_changes_one_mode(
    mavproxy: Callable[..., MavProxy],
) -> None:
    port = free_port()
    f = Fleet([(0.0, 0.0), (0.0, 100.0), (100.0, 0.0)], base_port=free_base_port(3),
              gcs_udp=("127.0.0.1", port))  # fmt: skip
    f.start()
    try:
        mp = mavproxy(f"udpin:127.0.0.1:{port}")
        for sysid in (1, 2, 3):
            mp.wait_for(rf"Detected vehicle {sysid}:1 ", 10.0)
        t0 = mp.send("vehicle 2")
        mp.send("mode GUIDED")
        mp.wait_for(r"DO_SET_MODE: ACCEPTED", 5.0, since=t0)  # the answer came back
        wait_until(f[1], lambda s: s.mode == "GUIDED", 5.0)
        assert (f[0].mode, f[2].mode) == ("STABILIZE", "STABILIZE")
        t1 = mp.send("param fetch")
        m = mp.wait_for(r"Received (\d+) parameters", 10.0, since=t1)
        assert int(m[1]) == len(ARDUCOPTER_PARAMS)
        assert f.gcs_endpoint is not None and f.gcs_endpoint.counters["datagrams_in"] > 0
    finally:
        f.close()


def test_gcs_udp_pymavlink_client_changes_one_vehicles_mode() -> None:
    port = free_port()
    f = Fleet([(0.0, 0.0), (0.0, 100.0), (100.0, 0.0)], base_port=free_base_port(3),
              gcs_udp=("127.0.0.1", port))  # fmt: skip
    f.start()
    try:
        with mav.MavlinkLink(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                             is_gcs=True, target_system=3) as gcs:  # fmt: skip
            assert gcs.wait_vehicle(3.0).sysid == 3
            assert gcs.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
            assert gcs.arm() == mav.MAV_RESULT_ACCEPTED
            assert gcs.takeoff(5.0) == mav.MAV_RESULT_ACCEPTED
            assert f[2].wait_until(lambda s: s.altitude_m == 5.0, 3.0)
            assert gcs.takeoff(8.0) == mav.MAV_RESULT_FAILED  # already flying
        assert (f[0].mode, f[1].mode, f[2].mode) == ("STABILIZE", "STABILIZE", "GUIDED")
        assert not f[0].armed and not f[1].armed
    finally:
        f.close()


def test_mavproxy_joins_a_signed_vehicle_with_the_missions_passphrase(
    tmp_path: Path, mavproxy: Callable[..., MavProxy]
) -> None:
    """``--signing`` writes a passphrase; the key is its SHA-256, as MAVProxy derives it."""
    key_file = tmp_path / "signing.key"
    key_file.write_text("4f1c0ffee2b14d2a9e3b6c7d8e9f0a1b\n")  # what the mission writes
    key = mav.load_signing_key(key_file)
    passphrase = key_file.read_text().strip()
    f = Fleet([(0.0, 0.0)], base_port=free_base_port(1), signing_key=key)
    f.start()
    try:
        mp = mavproxy(f.url(0))
        mp.wait_for(r"online system 1", 10.0)  # the vehicle's signed packets are readable
        mp.send("mode GUIDED")  # unsigned: refused
        deadline = time.monotonic() + 5.0
        while f[0].counters.get("unsigned_rejected", 0) == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert f[0].counters["unsigned_rejected"] > 0 and f[0].mode == "STABILIZE"
        t0 = mp.send(f"signing key {passphrase}")
        mp.send("mode GUIDED")
        mp.wait_for(r"DO_SET_MODE: ACCEPTED", 5.0, since=t0)
        assert f[0].mode == "GUIDED"
    finally:
        f.close()
