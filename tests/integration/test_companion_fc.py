"""The companion's flight-controller adapter against real simulated vehicles over loopback TCP:
started before the takeoff it never sends a target on the ground or during the climb and holds
the settled altitude; a ground station's REQUEST_DATA_STREAM that stops its position stream is
undone within 1 s; mode changes are hand-overs (LOITER) or failsafes (RTL)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest

from companion.autopilot import ArduPilot
from companion.fc import FlightController
from companion.round_logic import RefusedTarget
from protocol import mavlink as mav
from simhost.vehicle import Fleet
from tests.support.ports import free_base_port

pytestmark = pytest.mark.integration


@pytest.fixture
def kinematic() -> Iterator[tuple[Fleet, mav.MavlinkLink, FlightController]]:
    fleet = Fleet([(0.0, 0.0)], base_port=free_base_port(1), dynamics="kinematic")
    fleet.start()
    fc = FlightController(fleet.url(0), 0)  # autopilot from the heartbeat (auto)
    gcs = mav.MavlinkLink(fleet.url(0), source_system=255, source_component=190, is_gcs=True)
    fc.start()
    gcs.start()
    try:
        gcs.wait_vehicle(3.0)
        fc.link.wait_state(lambda s: s.position_ned is not None, 3.0)
        yield fleet, gcs, fc
    finally:
        gcs.close()
        fc.close()
        fleet.close()


def _ticker(fn: object, stop: threading.Event) -> threading.Thread:
    def run() -> None:
        while not stop.is_set():
            fn()  # type: ignore[operator]
            time.sleep(0.05)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_started_before_takeoff_holds_the_settled_altitude(
    kinematic: tuple[Fleet, mav.MavlinkLink, FlightController],
) -> None:
    fleet, gcs, fc = kinematic
    v = fleet[0]
    assert isinstance(fc.autopilot, ArduPilot)
    assert fc.link.wait_state(lambda s: True, 1.0) and fc.readiness().state == "waiting_guided"
    assert gcs.set_mode("GUIDED") == 0 and gcs.arm() == 0
    time.sleep(1.2)  # armed in GUIDED on the ground: the old rule took this altitude (0 m)
    r = fc.readiness()
    assert not r.ready and "not airborne" in (r.why or "")
    with pytest.raises(RefusedTarget, match="not airborne"):
        fc.send_target((0.0, 0.0), -10.0)
    assert gcs.takeoff(10.0) == 0
    seen: list[tuple[float, bool, str | None]] = []
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        r = fc.readiness()
        seen.append((v.altitude_m, r.ready, r.why))
        if r.ready:
            break
        time.sleep(0.02)
    assert seen[-1][1], seen[-1]
    climbing = [s for s in seen if 0.5 < s[0] < 9.99]
    assert climbing and not any(ready for _, ready, _ in climbing)  # never ready mid-climb
    assert any("settle" in (why or "") for _, _, why in climbing)
    assert fc.hold_altitude_m() == 10.0 and fc.altitude.source == "settled"
    assert v.counters["setpoints_received"] == 0  # nothing on the ground or in the climb
    assert fc.send_target((2.0, 1.0), -10.0) == (1.0, 2.0, -10.0)
    with pytest.raises(RefusedTarget, match="below the floor"):
        fc.send_target((2.0, 1.0), -1.5)
    assert v.wait_for_target((1.0, 2.0, -10.0), 5.0)
    time.sleep(0.3)  # the streamed re-sends are of the allowed target only
    assert fc.current_target == (1.0, 2.0, -10.0) and v.target_ned == (1.0, 2.0, -10.0)


def _lpn_times(link: mav.MavlinkLink) -> list[float]:
    times: list[float] = []
    link.add_listener(
        lambda m: times.append(time.monotonic()) if m.get_type() == "LOCAL_POSITION_NED" else None
    )
    return times


def test_a_ground_stations_stream_request_leaves_the_companions_rates(
    kinematic: tuple[Fleet, mav.MavlinkLink, FlightController],
) -> None:
    """Stream rates are per connection (as ArduPilot's per-channel SRn_ rates): a GCS stopping
    the POSITION group stops its own LOCAL_POSITION_NED, never the companion's 10 Hz."""
    _, gcs, fc = kinematic
    times = _lpn_times(fc.link)
    gcs_times = _lpn_times(gcs)
    stop = threading.Event()
    worker = _ticker(fc.watch_streams, stop)  # as the daemon's worker does every tick
    try:
        time.sleep(1.5)
        assert 8.0 <= fc.streams.rate_hz(time.monotonic()) <= 12.0  # the companion's 10 Hz
        st = gcs.state
        assert st is not None
        t0 = time.monotonic()
        gcs.send_bytes(gcs.encoder.request_data_stream(st.sysid, st.compid, 6, 0, False))
        time.sleep(2.0)
    finally:
        stop.set()
        worker.join(1.0)
    after = [t for t in times if t > t0]
    gaps = [b - a for a, b in zip([t0, *after], after, strict=False)]
    assert max(gaps) < 0.2, max(gaps)  # kept: no outage at all
    assert len([t for t in after if t > t0 + 1.0]) >= 8  # 10 Hz throughout
    assert fc.counters.get("stream_rerequests", 0) == 0  # nothing to undo
    assert not [t for t in gcs_times if t > t0 + 0.5]  # the GCS's own stream did stop


def test_a_stream_stop_on_the_companions_own_link_is_undone_within_a_second(
    kinematic: tuple[Fleet, mav.MavlinkLink, FlightController],
) -> None:
    _, _, fc = kinematic
    times = _lpn_times(fc.link)
    stop = threading.Event()
    worker = _ticker(fc.watch_streams, stop)
    try:
        time.sleep(1.5)
        st = fc.link.state
        assert st is not None
        t0 = time.monotonic()
        fc.link.send_bytes(fc.link.encoder.request_data_stream(st.sysid, st.compid, 6, 0, False))
        time.sleep(2.0)
    finally:
        stop.set()
        worker.join(1.0)
    after = [t for t in times if t > t0]
    gaps = [b - a for a, b in zip([t0, *after], after, strict=False)]
    assert 0.2 < max(gaps) < 1.0, max(gaps)  # stopped, noticed and asked for again within 1 s
    assert len([t for t in after if t > t0 + 1.0]) >= 8  # back at 10 Hz in the second second
    assert fc.counters["stream_rerequests"] >= 1


def test_loiter_is_a_hand_over_and_rtl_a_failsafe(
    kinematic: tuple[Fleet, mav.MavlinkLink, FlightController],
) -> None:
    _, gcs, fc = kinematic
    assert gcs.set_mode("GUIDED") == 0 and gcs.arm() == 0 and gcs.takeoff(10.0) == 0

    def state_after(mode: str) -> tuple[str, str | None]:
        assert gcs.set_mode(mode) == 0
        fc.link.wait_state(lambda s: s.mode == mode, 3.0)
        r = fc.readiness()
        return r.state, r.why

    assert fc.link.wait_state(lambda s: s.mode == "GUIDED", 3.0)
    deadline = time.monotonic() + 10.0
    while not fc.readiness().ready and time.monotonic() < deadline:
        time.sleep(0.05)
    assert fc.readiness().ready
    state, why = state_after("LOITER")
    assert state == "waiting_guided" and "LOITER" in (why or "")
    state, why = state_after("RTL")
    assert state == "failsafe" and "RTL" in (why or "")
    state, _ = state_after("GUIDED")
    assert state == "idle"  # back in GUIDED it takes targets again
