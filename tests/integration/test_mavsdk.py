"""An independent MAVLink client, MAVSDK-Python (native C++ core), flies a simulated vehicle."""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator, Callable, Iterator
from typing import Any

import pytest

from protocol import mavlink as mav
from simhost.vehicle import Fleet, Personality
from tests.support.ports import free_base_port

pytestmark = pytest.mark.integration

mavsdk_asyncio = pytest.importorskip(
    "mavsdk.asyncio", reason="MAVSDK-Python (pip install mavsdk) cannot be imported"
)
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402


@contextlib.contextmanager
def _prepared(
    prepare: Callable[[mav.MavlinkLink, Fleet], None], personality: Personality | None = None
) -> Iterator[Fleet]:
    """One simulated vehicle at (30, 40) that a ground-station link ran ``prepare`` on."""
    fleet = Fleet([(30.0, 40.0)], base_port=free_base_port(1), personality=personality)
    fleet.start()
    gcs = mav.MavlinkLink(fleet.url(0), source_system=255, source_component=190, is_gcs=True)
    gcs.start()
    try:
        gcs.wait_vehicle(3.0)
        prepare(gcs, fleet)
        yield fleet
    finally:
        gcs.close()
        fleet.close()


@contextlib.asynccontextmanager
async def _autopilot(fleet: Fleet) -> AsyncIterator[Any]:
    """MAVSDK, as a ground station, connected to the fleet's vehicle: its ``System``."""
    cfg = mavsdk_asyncio.Configuration.create_with_component_type(
        mavsdk_asyncio.ComponentType.GROUND_STATION
    )
    async with mavsdk_asyncio.Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(f"tcpout://127.0.0.1:{fleet.servers[0].port}")
        system = await sdk.first_autopilot(timeout_s=10.0)
        assert system is not None, "MAVSDK did not discover the vehicle"
        yield system


def _guided_takeoff(gcs: mav.MavlinkLink, fleet: Fleet) -> None:
    assert gcs.set_mode("GUIDED") == 0
    assert gcs.arm() == 0
    assert gcs.takeoff(10.0) == 0


@pytest.fixture
def guided_vehicle() -> Iterator[Fleet]:
    with _prepared(_guided_takeoff) as fleet:
        yield fleet


async def _fly(fleet: Fleet) -> dict[str, object]:
    vehicle = fleet[0]
    out: dict[str, object] = {}
    async with _autopilot(fleet) as system:
        out["sysid"] = await system.get_system_id()
        telemetry = TelemetryAsync(system)

        async def first_finite() -> object:
            async for pv in telemetry.subscribe_position_velocity_ned():
                if math.isfinite(pv.position.north_m):
                    return pv
            raise AssertionError("telemetry stream ended")

        pv = await asyncio.wait_for(first_finite(), 10.0)
        out["telemetry_ned"] = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
        out["sim_ned"] = tuple(vehicle.position_ned.tolist())

        offboard = OffboardAsync(system)
        await offboard.set_position_ned(PositionNedYaw(3.0, 4.0, -10.0, 0.0))
        await offboard.start()
        await offboard.set_position_ned(PositionNedYaw(-12.5, 7.25, -15.0, 0.0))
        loop = asyncio.get_running_loop()
        out["arrived"] = await loop.run_in_executor(
            None, vehicle.wait_for_target, (-12.5, 7.25, -15.0), 5.0
        )
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5.0:
            pv = await telemetry.position_velocity_ned()
            if abs(pv.position.north_m + 12.5) < 1e-3:
                break
            await asyncio.sleep(0.05)
        out["telemetry_after"] = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
    return out


def test_mavsdk_reads_and_moves_a_simhost_vehicle(guided_vehicle: Fleet) -> None:
    vehicle = guided_vehicle[0]
    out = asyncio.run(asyncio.wait_for(_fly(guided_vehicle), 40.0))
    assert out["sysid"] == 1
    assert out["telemetry_ned"] == pytest.approx(out["sim_ned"], abs=1e-4)
    assert out["telemetry_ned"] == pytest.approx((0.0, 0.0, -10.0), abs=1e-4)
    assert out["arrived"] is True
    assert vehicle.position_ned.tolist() == [-12.5, 7.25, -15.0]
    assert vehicle.position_xy.tolist() == [30.0 + 7.25, 40.0 - 12.5]
    assert out["telemetry_after"] == pytest.approx((-12.5, 7.25, -15.0), abs=1e-4)
    c = vehicle.counters
    assert c["setpoints_applied"] >= 2  # MAVSDK streams its setpoint (20 Hz)
    assert c["rejected_frame_or_mask"] == 0


# ---- PX4: MAVSDK's own offboard flow ----------------------------------------------------------


@pytest.fixture
def px4_hovering() -> Iterator[Fleet]:
    """A simulated PX4 armed and hovering at 10 m in AUTO.LOITER (the GCS ran PX4's arm,
    takeoff and hover steps; OFFBOARD is left to MAVSDK)."""
    from simhost.vehicle import PX4

    def arm_and_hover(gcs: mav.MavlinkLink, fleet: Fleet) -> None:
        arm, takeoff, hover, _offboard = fleet.personality.prepare_steps(10.0, 5.0)
        assert arm.run(gcs) == 0 and takeoff.run(gcs) == 0 and hover.run(gcs) == 0

    with _prepared(arm_and_hover, PX4()) as fleet:
        yield fleet


async def _px4_offboard(fleet: Fleet) -> dict[str, object]:
    from mavsdk.asyncio.plugins.offboard import OffboardError
    from mavsdk.asyncio.plugins.telemetry import FlightMode

    vehicle = fleet[0]
    out: dict[str, object] = {}
    loop = asyncio.get_running_loop()
    async with _autopilot(fleet) as system:
        telemetry = TelemetryAsync(system)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5.0:  # the first value may predate the hover
            out["mode_before"] = await telemetry.flight_mode()
            if out["mode_before"] == FlightMode.HOLD:
                break
            await asyncio.sleep(0.05)
        offboard = OffboardAsync(system)
        # set_position_ned starts MAVSDK's 20 Hz setpoint stream; start() at once is refused
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -10.0, 0.0))
        try:
            await offboard.start()
            out["early_start"] = "accepted"
        except OffboardError as exc:
            out["early_start"] = exc.result.name
        await asyncio.sleep(1.2)  # the stream has run > 1 s
        await offboard.start()
        out["mode_offboard"] = vehicle.mode
        await offboard.set_position_ned(PositionNedYaw(-12.5, 7.25, -15.0, 0.0))
        out["arrived"] = await loop.run_in_executor(
            None, vehicle.wait_for_target, (-12.5, 7.25, -15.0), 5.0
        )
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5.0:
            mode = await telemetry.flight_mode()
            if mode == FlightMode.OFFBOARD:
                break
            await asyncio.sleep(0.05)
        out["telemetry_mode"] = mode
    # MAVSDK gone: its setpoint stream stopped -> PX4's offboard-loss failsafe
    out["left"] = await loop.run_in_executor(
        None, vehicle.wait_until, lambda s: s.mode != "OFFBOARD", 3.0
    )
    return out


def test_mavsdk_offboard_flow_against_px4(px4_hovering: Fleet) -> None:
    from mavsdk.asyncio.plugins.telemetry import FlightMode

    vehicle = px4_hovering[0]
    out = asyncio.run(asyncio.wait_for(_px4_offboard(px4_hovering), 40.0))
    assert out["mode_before"] == FlightMode.HOLD  # MAVSDK decodes AUTO.LOITER as Hold
    assert out["early_start"] != "accepted"  # no stream for 1 s yet: TEMPORARILY_REJECTED
    assert out["mode_offboard"] == "OFFBOARD"
    assert out["arrived"] is True
    assert vehicle.position_ned.tolist() == [-12.5, 7.25, -15.0]
    assert out["telemetry_mode"] == FlightMode.OFFBOARD
    assert out["left"] is True and vehicle.mode == "AUTO.LOITER"
    assert vehicle.counters["offboard_lost"] == 1 and vehicle.counters["offboard_refused"] >= 1
    assert vehicle.position_ned.tolist() == [-12.5, 7.25, -15.0]  # Hold where it was
