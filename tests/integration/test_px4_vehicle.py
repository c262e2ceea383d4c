"""The simulated PX4 over real loopback MAVLink: HEARTBEAT, COMMAND_ACKs as PX4's Commander gives
them, takeoff through AUTO.TAKEOFF to AUTO.LOITER, OFFBOARD refused until setpoints have
streamed above 2 Hz for 1 s, the offboard-loss failsafe to AUTO.LOITER after 0.5 s without a
setpoint, and the conductor running PX4's preparation with a companion streaming."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator

import pytest
import zenoh

from companion.autopilot import PX4
from companion.fc import FlightController
from protocol import mavlink as mav
from protocol.autopilot_modes import PX4_MODES
from protocol.geometry import PAPER_FORMATION
from simhost.conductor import Conductor
from simhost.sensor import SensorModel
from simhost.sensor_service import SensorService
from simhost.vehicle import PX4 as PX4Vehicle
from simhost.vehicle import Fleet
from tests.support.ports import free_base_port

pytestmark = pytest.mark.integration

OFFBOARD_MAIN = 6


@pytest.fixture
def px4() -> Iterator[tuple[Fleet, mav.MavlinkLink]]:
    fleet = Fleet([(0.0, 0.0)], base_port=free_base_port(1), personality=PX4Vehicle())
    fleet.start()
    gcs = mav.MavlinkLink(fleet.url(0), source_system=255, source_component=190, is_gcs=True)
    gcs.start()
    try:
        gcs.wait_vehicle(3.0)
        yield fleet, gcs
    finally:
        gcs.close()
        fleet.close()


def _stream(link: mav.MavlinkLink, target: tuple[float, float, float], rate_hz: float) -> None:
    link.send_position_target(*target)
    link.start_target_stream(rate_hz)


def _fly(fleet: Fleet, gcs: mav.MavlinkLink, altitude_m: float = 10.0) -> None:
    steps = fleet.personality.prepare_steps(altitude_m, 5.0)
    arm, takeoff, hover, _ = steps
    assert arm.run(gcs) == 0 and takeoff.run(gcs) == 0 and hover.run(gcs) == 0


def test_heartbeat_and_command_acks_are_px4s(px4: tuple[Fleet, mav.MavlinkLink]) -> None:
    fleet, gcs = px4
    st = gcs.state
    assert st is not None
    assert (st.autopilot, st.vehicle_type, st.mode, st.base_mode) == (12, 2, "AUTO.LOITER", 29)
    tr = mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert gcs.set_custom_mode(OFFBOARD_MAIN, timeout_s=2.0) == tr  # no setpoint stream
    assert gcs.set_custom_mode(4, 1, timeout_s=2.0) == tr  # AUTO.READY: unsupported auto mode
    assert gcs.takeoff(10.0) == tr  # PX4 wants AMSL in param7 and an armed vehicle
    assert gcs.command_long(31000, timeout_s=2.0) == mav.MAV_RESULT_UNSUPPORTED
    acks: list[tuple[int, int]] = []
    gcs.add_listener(
        lambda m: acks.append((m.command, m.result)) if m.get_type() == "COMMAND_ACK" else None
    )
    gcs.send_bytes(gcs.encoder.set_mode(1, PX4_MODES["POSCTL"]))  # the SET_MODE message
    assert gcs.wait_state(lambda s: s.mode == "POSCTL", 3.0)
    time.sleep(0.1)
    assert (mav.MAV_CMD_DO_SET_MODE, 0) in acks  # acked as DO_SET_MODE, as PX4 does
    _fly(fleet, gcs)
    v = fleet[0]
    assert v.altitude_m == pytest.approx(10.0) and v.mode == "AUTO.LOITER"
    assert gcs.disarm() == tr  # "Disarming denied: not landed"


def test_takeoff_climbs_in_auto_takeoff_then_loiters(px4: tuple[Fleet, mav.MavlinkLink]) -> None:
    fleet, gcs = px4
    modes: list[str] = []
    landed: list[int] = []

    def on_msg(m: object) -> None:
        t = m.get_type()  # type: ignore[attr-defined]
        if t == "HEARTBEAT" and m.autopilot == 12:  # type: ignore[attr-defined]
            modes.append(mav.decode_mode_name(12, m.base_mode, m.custom_mode))  # type: ignore[attr-defined]
        elif t == "EXTENDED_SYS_STATE":
            landed.append(int(m.landed_state))  # type: ignore[attr-defined]

    # a slow kinematic climb, to see the intermediate states
    v = fleet[0]
    v.dynamics = "kinematic"
    v.max_speed_mps = 4.0
    gcs.add_listener(on_msg)
    assert gcs.arm() == 0
    assert gcs.request_message_interval(mav.MSG_ID_HEARTBEAT, 100_000) == 0
    assert gcs.request_message_interval(mav.MSG_ID_EXTENDED_SYS_STATE, 100_000) == 0
    home = 584.0  # the simulated home altitude (AMSL)
    nan = math.nan
    assert gcs.command_long(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, nan, nan, home + 8.0) == 0
    assert gcs.wait_state(lambda s: s.mode == "AUTO.LOITER" and v.altitude_m > 7.99, 10.0)
    assert v.altitude_m == pytest.approx(8.0)
    assert "AUTO.TAKEOFF" in modes and modes[-1] == "AUTO.LOITER"
    assert 3 in landed  # MAV_LANDED_STATE_TAKEOFF while climbing
    time.sleep(0.25)
    assert landed[-1] == 2  # IN_AIR once loitering


def test_offboard_needs_a_stream_and_falls_back_when_it_stops(
    px4: tuple[Fleet, mav.MavlinkLink],
) -> None:
    fleet, gcs = px4
    _fly(fleet, gcs)
    v = fleet[0]
    with mav.MavlinkLink(fleet.url(0), source_system=1, source_component=191) as comp:
        comp.wait_vehicle(3.0)
        t0 = time.monotonic()
        _stream(comp, (0.0, 0.0, -10.0), 10.0)
        refused = 0
        while gcs.set_custom_mode(OFFBOARD_MAIN) == mav.MAV_RESULT_TEMPORARILY_REJECTED:
            refused += 1
            assert time.monotonic() - t0 < 5.0
            time.sleep(0.1)
        engaged_after_s = time.monotonic() - t0
        assert v.mode == "OFFBOARD" and refused >= 5
        assert 0.95 <= engaged_after_s <= 2.0, engaged_after_s  # 1 s of stream first
        _stream(comp, (3.0, -4.0, -12.0), 10.0)
        assert v.wait_for_target((3.0, -4.0, -12.0), 2.0)  # OFFBOARD follows targets
        # a 2 Hz stream (0.5 s gaps) is not "above 2 Hz" for long: 0.4 s keeps it
        comp.start_target_stream(2.5)
        time.sleep(1.5)
        assert v.mode == "OFFBOARD"
        comp.stop_target_stream()
        assert v.wait_until(lambda s: s.mode != "OFFBOARD", 3.0)
    assert v.mode == "AUTO.LOITER" and v.counters["offboard_lost"] == 1
    st = v.autopilot_state
    silence_s = st["offboard_lost_at_s"] - st["setpoint_last_s"]
    assert 1.0 < silence_s <= 1.1, silence_s  # COM_OF_LOSS_T after the last setpoint (50 Hz ticks)
    assert tuple(v.position_ned) == (3.0, -4.0, -12.0)  # Hold: it stays where it was


def test_conductor_runs_px4_preparation_with_a_streaming_companion(
    zenoh_client: Callable[..., zenoh.Session],
) -> None:
    fleet = Fleet([(0.0, 0.0), (30.0, 0.0)], base_port=free_base_port(2), personality=PX4Vehicle())
    fleet.start()
    vehicles = {v.drone_id: v for v in fleet.vehicles}
    session = zenoh_client()
    sensor = SensorService(session, "px4-prep", vehicles, SensorModel(seed=1))
    c = Conductor(session, "px4-prep", sensor, vehicles, PAPER_FORMATION)
    fcs = [FlightController(fleet.url(k), k, autopilot=PX4()) for k in range(2)]
    stop = threading.Event()

    def companion_ticks() -> None:  # what the daemon's worker does for PX4
        while not stop.is_set():
            for fc in fcs:
                fc.pre_offboard()
            time.sleep(0.05)

    worker = threading.Thread(target=companion_ticks, daemon=True)
    try:
        for fc in fcs:
            fc.start()
        worker.start()
        urls = {k: fleet.url(k) for k in range(2)}
        t0 = time.monotonic()
        c.prepare_vehicles(urls, altitude_m=10.0, timeout_s=10.0, personality=fleet.personality)
        took_s = time.monotonic() - t0
        assert all(v.mode == "OFFBOARD" and v.armed for v in fleet.vehicles)
        assert all(abs(v.altitude_m - 10.0) < 0.05 for v in fleet.vehicles)
        for fc in fcs:  # its next heartbeat says OFFBOARD
            fc.link.wait_state(lambda s: s.mode == "OFFBOARD", 3.0)
        assert all(fc.readiness().ready for fc in fcs)
        assert all(fc.current_target == (0.0, 0.0, -10.0) for fc in fcs)
        assert took_s < 8.0, took_s  # both wait for their streams at once (step by step)
    finally:
        stop.set()
        worker.join(2.0)
        for fc in fcs:
            fc.close()
        c.close()
        sensor.close()
        fleet.close()
