"""The noisy-bearings protocol over real Zenoh and real MAVLink (loopback).

* ``SensorService(snapshots=K)`` publishes one round observation per receiver carrying K
  snapshots (``bearings`` + K-1 ``extra_snapshots``), each with its own heading offset and the
  round's tracks; K = 1 publishes today's message (no ``extra_snapshots`` key).
* ``SimVehicle.set_hold_error``: a hovering vehicle reports where it really is over MAVLink
  (LOCAL_POSITION_NED), and the sensor measures from there.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable

import numpy as np
import pytest
import zenoh

from protocol import keys
from protocol.geometry import bearing_angle, wrap_pi
from protocol.mavlink import MavlinkLink
from protocol.messages import BearingObservation, RoundAnnouncement, decode
from simhost.sensor import SensorModel
from simhost.sensor_service import SensorService
from simhost.vehicle import Fleet

pytestmark = pytest.mark.integration

RUN = "snapshots-test"


def _published(
    fleet: Fleet,
    session: zenoh.Session,
    listener: zenoh.Session,
    snapshots: int,
    receiver: int,
    wait_until: Callable[..., object],
) -> tuple[bytes, object]:
    vehicles = {v.drone_id: v for v in fleet.vehicles}
    got: list[bytes] = []
    lock = threading.Lock()

    def on_sample(s: zenoh.Sample) -> None:
        with lock:
            got.append(s.payload.to_bytes())

    sub = listener.declare_subscriber(keys.bearings_key(RUN, receiver), on_sample)
    sensor = SensorService(session, RUN, vehicles, SensorModel(seed=3), snapshots=snapshots)
    sensor.start()
    try:
        assert sensor.wait_subscribers([receiver], 5.0) == []
        ann = RoundAnnouncement(RUN, 2, (0, 1, 4), (receiver,), "predict", 0, 5.0)
        tracks = sensor.begin_round(ann)
        assert sensor.publish_round([receiver]) == [receiver]
        assert wait_until(lambda: len(got) == 1, 5.0)
    finally:
        sensor.close()
        sub.undeclare()
    return got[0], tracks


def test_k_snapshots_arrive_in_one_observation_with_their_own_headings(
    table9_fleet: Fleet,
    zenoh_client: Callable[..., zenoh.Session],
    wait_until: Callable[..., object],
) -> None:
    raw, tracks = _published(table9_fleet, zenoh_client(), zenoh_client(), 5, 6, wait_until)
    obs = decode(raw, BearingObservation, n_drones=10)
    assert obs.seq == 0 and len(obs.snapshots) == 5 and len(obs.extra_snapshots or ()) == 4
    pos = {k: table9_fleet[k].position_xy for k in range(10)}
    first = {}
    for s, snap in enumerate(obs.snapshots):
        by_track = {b.track: b.bearing_rad for b in snap}
        assert sorted(by_track) == [0, 1, 2]  # the round's tracks, none missed (no misses)
        first.setdefault(s, by_track[tracks.track_of(0)])
        for lo, hi in ((0, 1), (0, 4), (1, 4)):  # noise-free: every snapshot's angles exact
            got = by_track[tracks.track_of(hi)] - by_track[tracks.track_of(lo)]
            want = float(bearing_angle(pos[6], pos[lo], pos[hi]))
            assert abs(float(wrap_pi(got - want))) < 1e-12
    assert len({round(v, 9) for v in first.values()}) == 5  # a fresh heading per snapshot


def test_one_snapshot_is_todays_message(
    table9_fleet: Fleet,
    zenoh_client: Callable[..., zenoh.Session],
    wait_until: Callable[..., object],
) -> None:
    raw, _ = _published(table9_fleet, zenoh_client(), zenoh_client(), 1, 3, wait_until)
    obj = json.loads(raw)
    assert "extra_snapshots" not in obj
    assert list(obj) == ["schema", "type", "receiver", "round", "seq", "t_s", "bearings"]


def test_hovering_vehicle_reports_and_is_measured_where_it_is(table9_fleet: Fleet) -> None:
    v = table9_fleet[5]
    before = v.position_xy.copy()
    v.set_hold_error((0.3, -0.2), (0.05, 0.0))
    with MavlinkLink(table9_fleet.url(5), source_system=6, source_component=191) as link:
        link.wait_vehicle(5.0)

        def seen() -> bool:
            st = link.state
            return (
                st is not None
                and st.position_ned is not None
                and (abs(st.position_ned[0] + 0.2) < 1e-6 and abs(st.position_ned[1] - 0.3) < 1e-6)
            )

        deadline = 50
        while not seen() and deadline:
            threading.Event().wait(0.1)
            deadline -= 1
        assert seen(), link.state
    # the truth is the reported position less the odometry drift
    assert np.allclose(v.position_xy - before, [0.3 - 0.05, -0.2], atol=1e-12)
    v.set_hold_error((0.0, 0.0))
    assert np.allclose(v.position_xy, before, atol=1e-12)
