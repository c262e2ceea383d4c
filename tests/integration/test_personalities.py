"""Autopilot personalities over real loopback MAVLink: a vehicle speaks its personality (HEARTBEAT
fields, boot mode, stream rates), the conductor runs the personality's preparation steps, and the
companion's pre-offboard hook streams a setpoint before the offboard mode."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import ClassVar

import pytest
import zenoh

from companion.autopilot import PX4, ArduPilot
from companion.fc import FlightController
from protocol import mavlink as mav
from protocol.geometry import PAPER_FORMATION
from simhost.conductor import Conductor, ConductorError
from simhost.sensor import SensorModel
from simhost.sensor_service import SensorService
from simhost.vehicle import ArduCopter, Fleet, PrepareStep, SimVehicle, VehicleServer
from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.integration

RUN = "personality-test"


class _Hexa(ArduCopter):
    """ArduCopter on a hexarotor that boots in LOITER and streams its position at 10 Hz."""

    name: ClassVar[str] = "hexa"
    mav_type: ClassVar[int] = 13  # MAV_TYPE_HEXAROTOR
    initial_mode: ClassVar[str] = "LOITER"
    stream_rates_hz: ClassVar[dict[int, float]] = {
        **ArduCopter.stream_rates_hz,
        mav.MSG_ID_LOCAL_POSITION_NED: 10.0,
    }


class _ArmFirst(ArduCopter):
    """Prepares in another order: arm, GUIDED, takeoff."""

    def prepare_steps(self, altitude_m: float, timeout_s: float) -> list[PrepareStep]:
        guided, arm, takeoff = super().prepare_steps(altitude_m, timeout_s)
        return [arm, guided, takeoff]


class _TakeoffInLoiter(ArduCopter):
    """A preparation ArduCopter refuses: takeoff in LOITER."""

    def prepare_steps(self, altitude_m: float, timeout_s: float) -> list[PrepareStep]:
        return [
            PrepareStep("LOITER", lambda link: link.set_mode("LOITER", timeout_s=timeout_s)),
            PrepareStep("arm", lambda link: link.arm(timeout_s=timeout_s)),
            PrepareStep("takeoff", lambda link: link.takeoff(altitude_m, timeout_s=timeout_s)),
        ]


def test_the_vehicle_speaks_its_personality() -> None:
    with Fleet([(0.0, 0.0)], base_port=free_base_port(1), personality=_Hexa()) as fleet:
        assert fleet[0].personality is fleet.personality
        assert fleet.servers[0].personality is fleet.personality
        seen: list[float] = []
        with mav.MavlinkLink(
            fleet.url(0),
            source_system=255,
            source_component=190,
            is_gcs=True,
            request_streams=False,  # keep the vehicle's default rates
        ) as gcs:
            st = gcs.wait_vehicle(3.0)
            assert (st.vehicle_type, st.autopilot, st.mode, st.custom_mode) == (13, 3, "LOITER", 5)
            gcs.add_listener(
                lambda m: (
                    seen.append(time.monotonic()) if m.get_type() == "LOCAL_POSITION_NED" else None
                )
            )
            time.sleep(1.0)
        assert 6 <= len(seen) <= 14, len(seen)  # 10 Hz, the personality's default (ArduCopter 4)


@pytest.fixture
def conductor(zenoh_client: Callable[..., zenoh.Session]) -> Iterator[tuple[Fleet, Conductor]]:
    fleet = Fleet([(0.0, 0.0), (30.0, 0.0)], base_port=free_base_port(2))
    fleet.start()
    vehicles = {v.drone_id: v for v in fleet.vehicles}
    session = zenoh_client()
    sensor = SensorService(session, RUN, vehicles, SensorModel(seed=1))
    c = Conductor(session, RUN, sensor, vehicles, PAPER_FORMATION)
    try:
        yield fleet, c
    finally:
        c.close()
        fleet.close()


def test_conductor_runs_the_personality_preparation(conductor: tuple[Fleet, Conductor]) -> None:
    fleet, c = conductor
    urls = {k: fleet.url(k) for k in range(len(fleet))}
    c.prepare_vehicles(urls, altitude_m=7.0, timeout_s=5.0, personality=_ArmFirst())
    assert all(v.armed and v.mode == "GUIDED" for v in fleet.vehicles)
    assert all(abs(v.altitude_m - 7.0) < 0.05 for v in fleet.vehicles)


def test_conductor_names_the_refused_step(conductor: tuple[Fleet, Conductor]) -> None:
    fleet, c = conductor
    urls = {k: fleet.url(k) for k in range(len(fleet))}
    with pytest.raises(ConductorError, match="vehicle FY00 refused takeoff: COMMAND_ACK 4"):
        c.prepare_vehicles(urls, altitude_m=7.0, timeout_s=5.0, personality=_TakeoffInLoiter())
    assert fleet[0].mode == "LOITER" and fleet[0].armed and fleet[0].altitude_m == 0.0


@pytest.mark.parametrize("autopilot", [ArduPilot(), PX4()], ids=lambda a: a.name)
def test_pre_offboard_streams_only_airborne_outside_the_offboard_mode(autopilot: ArduPilot) -> None:
    """PX4 (streams before OFFBOARD): nothing while disarmed on the ground; armed, airborne and
    settled in another mode it streams the vehicle's position at the hold altitude (ignored by
    the vehicle there), and follows the vehicle when a pilot moves it; ArduPilot sends nothing."""
    v = SimVehicle(3, (0.0, 0.0), altitude_m=0.0)
    with VehicleServer(v, free_port()) as srv:
        fc = FlightController(f"tcp:127.0.0.1:{srv.port}", 3, autopilot=autopilot)
        fc.start()
        try:
            fc.link.wait_state(lambda s: s.position_ned is not None, 3.0)
            time.sleep(1.2)  # an EXTENDED_SYS_STATE (ON_GROUND) arrived
            assert not fc.readiness().ready and fc.pre_offboard() is False  # landed, disarmed
            v.arm()
            v.place((2.0, -1.0, -10.0))  # airborne, hovering in the boot mode (not offboard)
            deadline = time.monotonic() + 5.0
            sent = False
            while not sent and time.monotonic() < deadline:
                sent = fc.pre_offboard()
                time.sleep(0.05)
            assert fc.pre_offboard() is False  # already streaming this one
            if autopilot.streams_before_offboard:
                v.place((4.0, -1.0, -10.0))  # a pilot moved it: the setpoint follows
                assert fc.link.wait_state(lambda s: s.position_ned[0] == 4.0, 2.0)
                assert fc.pre_offboard() is True
                time.sleep(0.3)
            received = v.counters["setpoints_received"]
        finally:
            fc.close()
    if autopilot.streams_before_offboard:
        assert sent and fc.current_target == (4.0, -1.0, -10.0)
        assert fc.altitude.source == "settled" and fc.hold_altitude_m() == 10.0
        assert received >= 3 and v.counters["setpoints_ignored_not_guided"] == received
    else:
        assert not sent and fc.current_target is None and received == 0
