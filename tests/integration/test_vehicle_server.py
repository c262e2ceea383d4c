"""MavlinkLink against simulated ArduCopter-like vehicles over real loopback TCP."""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from protocol import mavlink as mav
from simhost.vehicle import Fleet, SimVehicle, VehicleServer
from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.integration


def wait_for(predicate: Callable[[], object], timeout_s: float = 3.0) -> object:
    deadline = time.monotonic() + timeout_s
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(0.01)
        value = predicate()
    return value


@pytest.fixture
def fleet() -> Iterator[Fleet]:
    f = Fleet([(0.0, 0.0), (100.0, 0.0)], base_port=free_base_port(2))
    f.start()
    try:
        yield f
    finally:
        f.close()


@pytest.fixture
def links(fleet: Fleet) -> Iterator[Callable[..., mav.MavlinkLink]]:
    opened: list[mav.MavlinkLink] = []

    def make(drone: int = 1, gcs: bool = False, **kw: object) -> mav.MavlinkLink:
        if gcs:
            kw.setdefault("source_system", 255)
            kw.setdefault("source_component", 190)
        else:
            kw.setdefault("source_system", drone + 1)
        link = mav.MavlinkLink(fleet.url(drone), is_gcs=gcs, **kw)  # type: ignore[arg-type]
        link.start()
        opened.append(link)
        return link

    try:
        yield make
    finally:
        for link in opened:
            link.close()


def _ready(gcs: mav.MavlinkLink, altitude_m: float = 10.0) -> None:
    gcs.wait_vehicle(3.0)
    assert gcs.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    assert gcs.arm() == mav.MAV_RESULT_ACCEPTED
    assert gcs.takeoff(altitude_m) == mav.MAV_RESULT_ACCEPTED


def test_heartbeat_looks_like_arducopter(
    fleet: Fleet, links: Callable[..., mav.MavlinkLink]
) -> None:
    gcs = links(1, gcs=True)
    st = gcs.wait_vehicle(3.0)
    assert (st.sysid, st.compid) == (2, 1)
    assert (st.vehicle_type, st.autopilot) == (2, 3)
    assert (st.base_mode, st.custom_mode, st.system_status) == (81, 0, 3)
    assert st.mode == "STABILIZE" and not st.armed
    _ready(gcs)
    st = gcs.wait_state(lambda s: s.armed and s.system_status == 4, 3.0)
    assert (st.base_mode, st.custom_mode, st.mode) == (217, 4, "GUIDED")
    st = gcs.wait_state(lambda s: s.position_ned is not None and s.position_ned[2] < -9.9, 3.0)
    assert st.position_ned == pytest.approx((0.0, 0.0, -10.0))
    assert fleet[1].altitude_m == pytest.approx(10.0)


def test_command_acks(fleet: Fleet, links: Callable[..., mav.MavlinkLink]) -> None:
    gcs = links(0, gcs=True)
    gcs.wait_vehicle(3.0)
    assert gcs.takeoff(5.0) == mav.MAV_RESULT_FAILED  # not armed
    assert gcs.command_long(mav.MAV_CMD_DO_SET_MODE, 0.0, 4.0) == mav.MAV_RESULT_DENIED
    assert gcs.command_long(mav.MAV_CMD_DO_SET_MODE, 1.0, 42.0) == mav.MAV_RESULT_FAILED
    assert gcs.command_long(183, 1.0, 1500.0) == mav.MAV_RESULT_UNSUPPORTED  # DO_SET_SERVO
    assert gcs.set_mode("LOITER") == mav.MAV_RESULT_ACCEPTED
    assert gcs.arm() == mav.MAV_RESULT_ACCEPTED
    assert gcs.takeoff(5.0) == mav.MAV_RESULT_FAILED  # armed but not GUIDED
    assert gcs.set_mode("GUIDED") == mav.MAV_RESULT_ACCEPTED
    assert gcs.takeoff(5.0) == mav.MAV_RESULT_ACCEPTED
    assert gcs.disarm() == mav.MAV_RESULT_FAILED  # flying
    assert gcs.disarm(force=True) == mav.MAV_RESULT_ACCEPTED
    assert not fleet[0].armed
    assert fleet[0].counters["commands_unsupported"] == 1

    acks: list[tuple[int, int]] = []
    gcs.add_listener(
        lambda m: acks.append((m.command, m.result)) if m.get_type() == "COMMAND_ACK" else None
    )
    gcs.send_bytes(gcs.encoder.set_mode(1, mav.COPTER_MODES["BRAKE"]))
    assert wait_for(lambda: (11, 0) in acks)
    assert fleet[0].mode == "BRAKE"


def test_targets_obeyed_only_armed_in_guided(
    fleet: Fleet, links: Callable[..., mav.MavlinkLink]
) -> None:
    v = fleet[1]
    gcs = links(1, gcs=True)
    comp = links(1)
    gcs.wait_vehicle(3.0)
    comp.wait_vehicle(3.0)
    comp.send_position_target(5.0, 5.0, -10.0)
    assert wait_for(lambda: v.counters["setpoints_ignored_not_guided"] == 1)
    assert np.array_equal(v.position_local_xy, [0.0, 0.0])
    _ready(gcs)
    sent = comp.send_position_target(5.123456789, -3.3, -10.0)
    assert v.wait_for_target(sent, 2.0)
    assert sent[0] == float(np.float32(5.123456789))
    assert v.position_local_xy.tolist() == [sent[1], sent[0]]  # (east, north), float32-exact
    assert v.position_xy.tolist() == pytest.approx([100.0 + sent[1], sent[0]])
    st = comp.wait_state(lambda s: s.position_ned is not None and s.position_ned[0] > 5.0, 2.0)
    assert st.position_ned == pytest.approx(sent)
    assert gcs.set_mode("LOITER") == 0
    comp.send_position_target(50.0, 50.0, -10.0)
    assert wait_for(lambda: v.counters["setpoints_ignored_not_guided"] == 2)
    assert v.position_local_xy.tolist() == [sent[1], sent[0]]
    assert v.counters["setpoints_applied"] == 1


def test_target_stream_rate(fleet: Fleet, links: Callable[..., mav.MavlinkLink]) -> None:
    gcs = links(0, gcs=True)
    comp = links(0)
    _ready(gcs)
    comp.wait_vehicle(3.0)
    comp.send_position_target(1.0, 2.0, -10.0)
    before = fleet[0].counters["setpoints_received"]
    comp.start_target_stream(8.0)
    time.sleep(1.0)
    got = fleet[0].counters["setpoints_received"] - before
    assert 6 <= got <= 11, got  # 8 Hz stream (>= 4 Hz, PX4 OFFBOARD needs > 2 Hz)


def test_companion_refuses_bad_targets(fleet: Fleet, links: Callable[..., mav.MavlinkLink]) -> None:
    gcs = links(1, gcs=True)
    comp = links(1)
    _ready(gcs)
    comp.wait_vehicle(3.0)
    for bad in ((math.nan, 0, -10), (0, math.inf, -10), (0, 0, 1e39)):
        with pytest.raises(mav.InvalidTarget):
            comp.send_position_target(*bad)
    assert comp.counters["rejected_targets"] == 3
    time.sleep(0.2)
    assert fleet[1].counters["setpoints_received"] == 0


def test_raw_bad_targets_are_ignored_and_counted(
    fleet: Fleet, links: Callable[..., mav.MavlinkLink]
) -> None:
    v = fleet[1]
    gcs = links(1, gcs=True)
    comp = links(1)
    _ready(gcs)
    comp.wait_vehicle(3.0)
    good = comp.send_position_target(3.0, 4.0, -10.0)
    assert v.wait_for_target(good, 2.0)
    enc = comp.encoder
    raw = [
        enc.set_position_target_local_ned(2, 1, (math.nan, 0.0, -10.0)),
        enc.set_position_target_local_ned(2, 1, (0.0, math.inf, -10.0)),
        enc.set_position_target_local_ned(2, 1, (0.0, 0.0, -math.inf)),
        enc.set_position_target_local_ned(2, 1, (1e30, 0.0, -10.0)),  # huge but float32-finite
        enc.set_position_target_local_ned(2, 1, (20.0, 0.0, -10.0), frame=3),  # GLOBAL_REL_ALT
        enc.set_position_target_local_ned(2, 1, (20.0, 0.0, -10.0), frame=12),
        enc.set_position_target_local_ned(2, 1, (20.0, 0.0, -10.0), type_mask=0x0DC7),  # velocity
        enc.set_position_target_local_ned(2, 1, (20.0, 0.0, -10.0), type_mask=0xFFFF),
        enc.set_position_target_local_ned(2, 1, (20.0, 0.0, -10.0), type_mask=0x0DF8 | 512),
    ]
    for pkt in raw:
        assert comp.send_bytes(pkt)
    assert wait_for(lambda: v.counters["setpoints_received"] >= 1 + len(raw))
    c = v.counters
    assert c["rejected_nonfinite"] == 3
    assert c["rejected_out_of_range"] == 1
    assert c["rejected_frame_or_mask"] == 5
    assert c["setpoints_applied"] == 1
    assert v.position_local_xy.tolist() == [4.0, 3.0]  # held
    assert v.target_ned == good
    # offset frame and yaw-carrying mask (0x09F8, as MAVSDK sends) are accepted
    comp.send_bytes(enc.set_position_target_local_ned(2, 1, (1.0, 1.0, 0.0), frame=7))
    assert v.wait_for_target((4.0, 5.0, -10.0), 2.0)
    comp.send_bytes(enc.set_position_target_local_ned(2, 1, (6.0, 6.0, -10.0), type_mask=0x09F8))
    assert v.wait_for_target((6.0, 6.0, -10.0), 2.0)


def test_garbage_bytes_are_counted_without_crash(
    fleet: Fleet, links: Callable[..., mav.MavlinkLink]
) -> None:
    v = fleet[0]
    gcs = links(0, gcs=True)
    gcs.wait_vehicle(3.0)
    rng = np.random.default_rng(3)
    good = mav.MavEncoder(9, 191).heartbeat(18, 8, 0, 0, 4)
    truncated = mav.MavEncoder(9, 191).set_position_target_local_ned(1, 1, (1.0, 2.0, -3.0))[:-5]
    bad_crc = bytearray(mav.MavEncoder(9, 191).command_long(1, 1, 400, (1.0,)))
    bad_crc[-1] ^= 0x55
    with socket.create_connection(("127.0.0.1", fleet.servers[0].port), timeout=2.0) as s:
        for _ in range(20):
            s.sendall(bytes(rng.integers(0, 256, 512, dtype=np.uint8)))
            s.sendall(b"\xfd\xff\x00" + bytes(20))
        s.sendall(truncated + bytes(bad_crc) + bytes(300) + good * 3)
        time.sleep(0.3)
    assert wait_for(lambda: v.counters["bad_packets"] > 20)
    assert fleet.loop.errors == 0
    assert not v.armed  # the corrupted ARM never executed
    before = gcs.counters["heartbeats_received"]
    assert wait_for(lambda: gcs.counters["heartbeats_received"] > before, 2.5)
    assert gcs.arm() == mav.MAV_RESULT_ACCEPTED  # still serving commands


def test_link_cut_and_restored_pauses_streaming_until_restarted(
    fleet: Fleet, links: Callable[..., mav.MavlinkLink]
) -> None:
    """After a reconnection the state reads stale until a new heartbeat and the target stream
    pauses until the user restarts it: no target from before the loss reaches a vehicle whose
    state was not read again (the companion restarts it once the vehicle is ready)."""
    v = fleet[1]
    gcs = links(1, gcs=True)
    comp = links(1, reconnect_delay_s=0.1)
    _ready(gcs)
    comp.wait_vehicle(3.0)
    target = comp.send_position_target(7.0, 8.0, -10.0)
    comp.start_target_stream(10.0)
    assert v.wait_for_target(target, 2.0)
    port = fleet.servers[1].port
    fleet.servers[1].close()  # the flight-controller link goes away entirely
    assert wait_for(lambda: not comp.connected, 2.0)
    time.sleep(0.3)
    v.place((0.0, 0.0, -10.0))  # e.g. the vehicle drifted while the link was down
    received = v.counters["setpoints_received"]
    restored = VehicleServer(v, port, loop=fleet.loop)
    restored.start()
    try:
        assert wait_for(lambda: comp.counters.get("reconnects", 0) >= 1, 3.0)
        assert comp.generation == 2 and comp.stream_paused
        assert comp.wait_vehicle(3.0).connected  # a heartbeat of the new connection
        assert wait_for(lambda: comp.state is not None and comp.state.position_ned is not None)
        time.sleep(0.5)
        assert v.counters["setpoints_received"] == received  # nothing stale went out
        comp.start_target_stream(10.0)  # the vehicle re-read: the user resumes
        assert not comp.stream_paused
        assert v.wait_for_target(target, 3.0)
        assert wait_for(lambda: v.counters["setpoints_received"] >= received + 5, 3.0)
    finally:
        restored.close()


def test_several_clients_at_once(fleet: Fleet, links: Callable[..., mav.MavlinkLink]) -> None:
    clients = [links(0, gcs=True), links(0), links(0, source_system=200, source_component=1)]
    for c in clients:
        assert c.wait_vehicle(3.0).sysid == 1
    assert fleet.servers[0].client_count == 3
    assert fleet.servers[1].client_count == 0
    t0 = time.monotonic()
    clients[1].close()
    assert time.monotonic() - t0 < 1.0
    assert wait_for(lambda: fleet.servers[0].client_count == 2)
    assert clients[0].state is not None and clients[0].state.connected


def test_stream_rates_are_settable(fleet: Fleet, links: Callable[..., mav.MavlinkLink]) -> None:
    gcs = links(0, gcs=True, request_streams=False)
    gcs.wait_vehicle(3.0)
    seen: dict[str, int] = {}
    gcs.add_listener(lambda m: seen.__setitem__(m.get_type(), seen.get(m.get_type(), 0) + 1))

    def rates(*names: str, dt: float = 1.0) -> list[float]:
        before = [seen.get(n, 0) for n in names]
        time.sleep(dt)
        return [(seen.get(n, 0) - b) / dt for n, b in zip(names, before, strict=True)]

    def rate(name: str, dt: float = 1.0) -> float:
        return rates(name, dt=dt)[0]

    assert gcs.request_message_interval(mav.MSG_ID_LOCAL_POSITION_NED, 40_000) == 0
    assert 18 <= rate("LOCAL_POSITION_NED") <= 27
    assert "POSITION_TARGET_LOCAL_NED" not in seen  # only on request, as ArduCopter
    assert gcs.request_message_interval(mav.MSG_ID_LOCAL_POSITION_NED, -1) == 0
    time.sleep(0.1)
    assert rate("LOCAL_POSITION_NED", 0.5) == 0
    assert gcs.request_message_interval(9999, 100_000) == mav.MAV_RESULT_FAILED
    gcs.send_bytes(gcs.encoder.request_data_stream(1, 1, 6, 0, False))  # POSITION group off
    time.sleep(0.1)
    assert rate("GLOBAL_POSITION_INT", 0.5) == 0
    gcs.send_bytes(gcs.encoder.request_data_stream(1, 1, 6, 10, True))
    gpi_hz, lpn_hz = rates("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")
    assert 7 <= gpi_hz <= 13
    assert 7 <= lpn_hz <= 13  # the POSITION group includes it
    assert gcs.command_long(mav.MAV_CMD_REQUEST_MESSAGE, 242.0) == 0  # HOME_POSITION
    assert gcs.command_long(mav.MAV_CMD_REQUEST_MESSAGE, 148.0) == 0  # AUTOPILOT_VERSION
    assert wait_for(lambda: seen.get("AUTOPILOT_VERSION", 0) == 1)
    assert seen.get("HOME_POSITION", 0) >= 1
    assert seen.get("SYS_STATUS", 0) >= 1


def test_global_position_follows_the_formation_frame(
    fleet: Fleet, links: Callable[..., mav.MavlinkLink]
) -> None:
    gcs = links(1, gcs=True)
    _ready(gcs)
    comp = links(1)
    comp.wait_vehicle(3.0)
    got: list[object] = []
    gcs.add_listener(lambda m: got.append(m) if m.get_type() == "GLOBAL_POSITION_INT" else None)
    sent = comp.send_position_target(50.0, -20.0, -10.0)
    assert fleet[1].wait_for_target(sent, 2.0)
    got.clear()
    assert wait_for(lambda: got, 2.0)
    m = got[-1]
    lat, lon, _rel = fleet[1].global_position()
    x, y = fleet[1].position_xy  # (80, 50) in the formation frame
    assert (x, y) == pytest.approx((80.0, 50.0))
    assert m.lat == round(lat * 1e7) and m.lon == round(lon * 1e7)
    assert m.relative_alt == 10_000
    north_m = (m.lat / 1e7 - fleet[1].home_lat_deg) * math.pi / 180 * 6_378_137.0
    assert north_m == pytest.approx(50.0, abs=0.02)


def test_ground_station_view_over_udp() -> None:
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    udp.settimeout(0.5)
    f = Fleet([(0.0, 0.0), (0.0, 100.0), (100.0, 0.0)], base_port=free_base_port(3),
              gcs_udp=udp.getsockname())  # fmt: skip
    f.start()
    try:
        parser = mav.FrameParser()
        seen: set[tuple[int, str]] = set()
        want = {
            (s, t) for s in (1, 2, 3) for t in ("HEARTBEAT", "GLOBAL_POSITION_INT", "GPS_RAW_INT")
        }
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and not want <= seen:
            try:
                data = udp.recv(65535)
            except TimeoutError:
                continue
            for m in parser.feed(data):
                if not isinstance(m, mav.BadPacket):
                    seen.add((m.get_srcSystem(), m.get_type()))
        # every vehicle, the full telemetry of a client (the endpoint is two-way: see
        # tests/integration/test_gcs_udp.py)
        assert want <= seen
    finally:
        f.close()
        udp.close()


def test_kinematic_dynamics_limit_speed() -> None:
    v = SimVehicle(0, (0.0, 0.0), dynamics="kinematic", max_speed_mps=20.0, max_accel_mps2=40.0)
    server = VehicleServer(v, free_port())
    server.start()
    try:
        with mav.MavlinkLink(f"tcp:127.0.0.1:{server.port}", source_system=255,
                             source_component=190, is_gcs=True) as gcs:  # fmt: skip
            _ready(gcs, altitude_m=2.0)
            assert v.wait_until(lambda s: s.altitude_m > 1.99, 3.0)
            with mav.MavlinkLink(f"tcp:127.0.0.1:{server.port}", source_system=1) as comp:
                comp.wait_vehicle(3.0)
                t0 = time.monotonic()
                sent = comp.send_position_target(10.0, 0.0, -2.0)
                time.sleep(0.2)
                assert 0.0 < v.position_ned[0] < 20.0 * 0.35
                assert not v.wait_for_target(sent, 0.0)
                assert v.wait_for_target(sent, 3.0)
                elapsed = time.monotonic() - t0
                assert elapsed > 10.0 / 20.0  # cannot beat max speed
                assert v.position_ned.tolist() == list(sent)
    finally:
        server.close()


def test_wait_for_target_times_out_and_wakes_waiters(fleet: Fleet) -> None:
    v = fleet[0]
    assert not v.wait_for_target((1.0, 1.0, -1.0), 0.05)
    result: list[bool] = []
    t = threading.Thread(target=lambda: result.append(v.wait_for_target((2.0, 2.0, -1.0), 2.0)))
    t.start()
    time.sleep(0.05)
    v.arm()
    v.set_mode(mav.COPTER_MODES["GUIDED"])
    assert v.apply_target(1, 0x0DF8, (2.0, 2.0, -1.0)) == "setpoints_applied"
    t.join(2.0)
    assert result == [True]


def test_udp_link_listens_to_the_ground_station_view() -> None:
    port = free_port()
    f = Fleet([(0.0, 0.0), (50.0, 0.0)], base_port=free_base_port(2), gcs_udp=("127.0.0.1", port))
    f.start()
    try:
        with mav.MavlinkLink(f"udp:127.0.0.1:{port}", source_system=254, source_component=190,
                             is_gcs=True, target_system=2, heartbeat_rate_hz=0.0,
                             request_streams=False) as link:  # fmt: skip
            st = link.wait_vehicle(3.0)
            assert (st.sysid, st.vehicle_type, st.autopilot) == (2, 2, 3)
            # FY00's heartbeats arrive on the same port and are set aside
            assert wait_for(lambda: link.counters.get("foreign_heartbeats", 0) >= 1, 2.5)
            assert link.state is not None and link.state.sysid == 2
    finally:
        f.close()
