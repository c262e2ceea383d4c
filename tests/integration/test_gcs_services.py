"""The ground-station services of a simulated vehicle over real loopback TCP, with pymavlink
(through protocol.mavlink) as the client: parameters, missions, TIMESYNC, PING, STATUSTEXT,
global targets, DO_REPOSITION, velocity setpoints refused explicitly, LAND that flies, routing
between a vehicle's clients."""

from __future__ import annotations

import math
import queue
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest

from protocol import mavlink as mav
from simhost.vehicle import Fleet
from simhost.vehicle.gcs_services import global_to_local_ned
from tests.support.ports import free_base_port

pytestmark = pytest.mark.integration


class Client:
    """A MavlinkLink with a queue of everything it receives."""

    def __init__(self, url: str, sysid: int, compid: int, **kw: Any) -> None:
        self.inbox: queue.Queue[Any] = queue.Queue()
        self.link = mav.MavlinkLink(url, source_system=sysid, source_component=compid, **kw)
        self.link.add_listener(self.inbox.put)
        self.link.start()
        self.link.wait_vehicle(3.0)

    def send(self, name: str, **fields: Any) -> None:
        self.link.send_bytes(self.link.encoder.pack(name, **fields))

    def expect(self, mtype: str, timeout_s: float = 3.0, **match: Any) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            assert left > 0, f"no {mtype} {match}"
            try:
                m = self.inbox.get(timeout=left)
            except queue.Empty:
                continue
            if m.get_type() == mtype and all(getattr(m, k) == v for k, v in match.items()):
                return m


@pytest.fixture
def fleet() -> Iterator[Fleet]:
    f = Fleet([(0.0, 0.0), (100.0, 50.0)], base_port=free_base_port(2), dynamics="kinematic")
    f.start()
    try:
        yield f
    finally:
        f.close()


@pytest.fixture
def gcs(fleet: Fleet) -> Iterator[Client]:
    c = Client(fleet.url(1), 255, 190, is_gcs=True, target_system=2)
    try:
        yield c
    finally:
        c.link.close()


def _airborne(gcs: Client, fleet: Fleet, altitude_m: float = 10.0) -> None:
    assert gcs.link.set_mode("GUIDED") == 0 and gcs.link.arm() == 0
    assert gcs.link.takeoff(altitude_m) == 0
    assert fleet[1].wait_until(lambda v: v.altitude_m == altitude_m, 10.0)


def test_parameters_read_by_index_and_name_set_and_refused(gcs: Client, fleet: Fleet) -> None:
    n = len(fleet[1].params)
    gcs.send("param_request_read", target_system=2, target_component=1, param_id=b"", param_index=0)
    m = gcs.expect("PARAM_VALUE", param_index=0)
    assert (m.param_id, m.param_count) == ("FORMAT_VERSION", n)
    gcs.send("param_request_read", target_system=2, target_component=1, param_id=b"RTL_ALT",
             param_index=-1)  # fmt: skip
    m = gcs.expect("PARAM_VALUE", param_id="RTL_ALT")
    assert m.param_value == 1500.0 and m.param_type == 6  # INT32, sent as its float value
    gcs.send("param_set", target_system=2, target_component=1, param_id=b"WPNAV_SPEED",
             param_value=450.0, param_type=9)  # fmt: skip
    assert gcs.expect("PARAM_VALUE", param_id="WPNAV_SPEED").param_value == 450.0
    assert fleet[1].max_speed_mps == pytest.approx(4.5)
    gcs.send("param_set", target_system=2, target_component=1, param_id=b"WPNAV_SPEED",
             param_value=-5.0, param_type=9)  # fmt: skip
    assert gcs.expect("PARAM_VALUE", param_id="WPNAV_SPEED").param_value == 450.0  # refused
    gcs.send("param_set", target_system=2, target_component=1, param_id=b"SYSID_THISMAV",
             param_value=9.0, param_type=4)  # fmt: skip
    assert gcs.expect("PARAM_VALUE", param_id="SYSID_THISMAV").param_value == 2.0  # read-only
    gcs.send("param_request_list", target_system=2, target_component=1)
    got = {gcs.expect("PARAM_VALUE").param_index for _ in range(n)}
    assert got == set(range(n))


def test_missions_are_honestly_empty(gcs: Client) -> None:
    for mtype in (0, 1, 2):
        gcs.send("mission_request_list", target_system=2, target_component=1, mission_type=mtype)
        m = gcs.expect("MISSION_COUNT", mission_type=mtype)
        assert m.count == 0 and m.target_system == 255
    gcs.send("mission_count", target_system=2, target_component=1, count=3, mission_type=0)
    assert gcs.expect("MISSION_ACK").type == mav.MAV_MISSION_UNSUPPORTED
    assert "refused" in gcs.expect("STATUSTEXT").text
    gcs.send("mission_count", target_system=2, target_component=1, count=0, mission_type=1)
    assert gcs.expect("MISSION_ACK", mission_type=1).type == mav.MAV_MISSION_ACCEPTED
    assert gcs.link.set_mode("AUTO") == mav.MAV_RESULT_FAILED


def test_timesync_ping_and_telemetry(gcs: Client) -> None:
    gcs.send("timesync", tc1=0, ts1=123456789)
    m = gcs.expect("TIMESYNC", ts1=123456789)
    assert m.tc1 > 0
    gcs.send("ping", time_usec=42, seq=7, target_system=0, target_component=0)
    m = gcs.expect("PING", seq=7)
    assert (m.time_usec, m.target_system, m.target_component) == (42, 255, 190)
    gps = gcs.expect("GPS_RAW_INT")
    assert gps.fix_type == 3 and gps.satellites_visible == 10 and gps.lat != 0
    assert gcs.expect("BATTERY_STATUS").battery_remaining == 90
    assert gcs.expect("SYSTEM_TIME").time_unix_usec > 1_600_000_000 * 10**6
    assert gcs.expect("VFR_HUD").alt == pytest.approx(584.0)


def test_statustext_on_arming_and_mode(gcs: Client, fleet: Fleet) -> None:
    _airborne(gcs, fleet)
    texts = []
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline and len(texts) < 2:
        texts.append(gcs.expect("STATUSTEXT").text)
    assert texts == ["Mode GUIDED", "Arming motors"]


def test_global_targets_and_reposition_fly_there(gcs: Client, fleet: Fleet) -> None:
    v = fleet[1]
    _airborne(gcs, fleet)
    lat0, lon0 = v.home_global()
    lat = lat0 + math.degrees(20.0 / 6_378_137.0)
    gcs.send("set_position_target_global_int", time_boot_ms=0, target_system=2,
             target_component=1, coordinate_frame=6, type_mask=0x0DF8,
             lat_int=round(lat * 1e7), lon_int=round(lon0 * 1e7), alt=12.0,
             vx=0, vy=0, vz=0, afx=0, afy=0, afz=0, yaw=0, yaw_rate=0)  # fmt: skip
    assert v.wait_until(lambda s: s.arrived and abs(s.position_ned[0] - 20.0) < 0.02, 10.0)
    assert v.altitude_m == pytest.approx(12.0, abs=1e-4)
    # DO_REPOSITION (COMMAND_INT, AMSL frame) back over the start point at 584 + 8 m
    gcs.send("command_int", target_system=2, target_component=1, frame=5,
             command=mav.MAV_CMD_DO_REPOSITION, current=0, autocontinue=0, param1=-1,
             param2=1, param3=0, param4=0, x=round(lat0 * 1e7), y=round(lon0 * 1e7),
             z=592.0)  # fmt: skip
    assert gcs.expect("COMMAND_ACK", command=192).result == mav.MAV_RESULT_ACCEPTED
    assert v.wait_until(lambda s: s.arrived and abs(s.position_ned[0]) < 0.02, 10.0)
    assert v.altitude_m == pytest.approx(8.0, abs=1e-3)
    local = global_to_local_ned(v, 6, lat, lon0, 12.0)
    assert local is not None and local[0] == pytest.approx(20.0, abs=0.02)


def test_velocity_setpoints_are_refused_explicitly(gcs: Client, fleet: Fleet) -> None:
    v = fleet[1]
    _airborne(gcs, fleet)
    before = v.position_ned
    gcs.link.send_bytes(
        gcs.link.encoder.encode(
            gcs.link.encoder.mav.set_position_target_local_ned_encode(
                0, 2, 1, 1, 0x0DC7, 0, 0, 0, 2.0, 0.0, 0.0, 0, 0, 0, 0, 0
            )
        )
    )
    m = gcs.expect("STATUSTEXT")
    while "Velocity" not in m.text:
        m = gcs.expect("STATUSTEXT")
    assert m.severity == mav.MAV_SEVERITY_WARNING
    assert v.counters["setpoints_refused_velocity"] == 1
    time.sleep(0.3)
    assert (v.position_ned == before).all()  # not silently flown, not silently ignored


def test_land_flies_down_and_disarms(gcs: Client, fleet: Fleet) -> None:
    v = fleet[1]
    _airborne(gcs, fleet, 3.0)
    t0 = time.monotonic()
    assert gcs.link.command_long(mav.MAV_CMD_NAV_LAND) == mav.MAV_RESULT_ACCEPTED
    assert gcs.expect("EXTENDED_SYS_STATE", landed_state=4)  # LANDING
    assert v.wait_until(lambda s: not s.armed, 15.0)
    assert v.altitude_m == 0.0 and time.monotonic() - t0 > 3.0 / 0.5 * 0.9  # LAND_SPEED 50 cm/s
    assert gcs.expect("EXTENDED_SYS_STATE", landed_state=1)  # ON_GROUND


def test_messages_are_routed_between_a_vehicles_clients(gcs: Client, fleet: Fleet) -> None:
    comp = Client(fleet.url(1), 2, 191)
    raw = socket.create_connection(("127.0.0.1", fleet.servers[1].port), timeout=3.0)
    try:
        enc = mav.MavEncoder(250, 190)
        raw.sendall(enc.heartbeat(mav.MAV_TYPE_GCS, 8, 0, 0, 4))  # seen: a route to 250/190
        parser = mav.FrameParser()
        seen: set[tuple[int, int, str]] = set()
        deadline = time.monotonic() + 3.0
        want = {(2, 191, "HEARTBEAT"), (255, 190, "HEARTBEAT")}  # both at 1 Hz
        while time.monotonic() < deadline and not want <= seen:
            for m in parser.feed(raw.recv(65536)):
                if not isinstance(m, mav.BadPacket):
                    seen.add((m.get_srcSystem(), m.get_srcComponent(), m.get_type()))
        assert (2, 191, "HEARTBEAT") in seen  # the companion's heartbeat reaches a GCS
        assert (255, 190, "HEARTBEAT") in seen  # and so does the other GCS's
        # a command the GCS addresses to the companion reaches it, not the vehicle
        before = fleet[1].counters.get("commands", 0)
        gcs.link.send_bytes(gcs.link.encoder.command_long(2, 191, 31000, (1.0,)))
        got = comp.expect("COMMAND_LONG", command=31000)
        assert got.target_component == 191
        assert fleet[1].counters.get("commands", 0) == before
    finally:
        raw.close()
        comp.link.close()
