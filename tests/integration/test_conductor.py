"""Conductor and sensor service over real Zenoh (loopback router) and real MAVLink vehicles.

The "companions" here are test-side Zenoh clients and MAVLink links (sysid k+1, compid 191), so
each check isolates the simhost's side: probe replies measured where the vehicle moved, rejected
probe requests counted, round reports collected, a late companion reported at the timeout.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
import zenoh

from protocol import keys
from protocol.geometry import PAPER_FORMATION, bearing_angle, wrap_pi
from protocol.mavlink import MavlinkLink
from protocol.messages import (
    BearingObservation,
    CompanionStatus,
    ProbeRequest,
    RoundAnnouncement,
    decode,
    encode,
)
from simhost.conductor import Conductor, round_plans
from simhost.events import EventLog
from simhost.planner import table9_xy
from simhost.sensor import SensorModel
from simhost.sensor_service import SensorService
from simhost.vehicle import Fleet

pytestmark = pytest.mark.integration

RUN = "conductor-test"


@pytest.fixture
def simhost_side(
    table9_fleet: Fleet, zenoh_client: Callable[..., zenoh.Session]
) -> Iterator[tuple[SensorService, Conductor, EventLog]]:
    session = zenoh_client()
    events = EventLog()
    vehicles = {v.drone_id: v for v in table9_fleet.vehicles}
    sensor = SensorService(session, RUN, vehicles, SensorModel(seed=5), on_event=events)
    sensor.start()
    conductor = Conductor(
        session, RUN, sensor, vehicles, PAPER_FORMATION, round_timeout_s=1.0, events=events
    )
    conductor.start()
    try:
        yield sensor, conductor, events
    finally:
        conductor.close()
        sensor.close()


def _ready(conductor: Conductor, fleet: Fleet) -> None:
    conductor.prepare_vehicles(
        {k: fleet.url(k) for k in range(len(fleet))}, altitude_m=10.0, timeout_s=5.0
    )


def _probe(session: zenoh.Session, k: int, req: ProbeRequest) -> tuple[Any, Any]:
    replies = list(session.get(keys.probe_key(RUN, k), payload=encode(req), timeout=5.0))
    assert len(replies) == 1
    r = replies[0]
    return r.ok, r.err


def test_probe_reply_measured_where_vehicle_moved(
    table9_fleet: Fleet,
    simhost_side: tuple[SensorService, Conductor, EventLog],
    zenoh_client: Callable[..., zenoh.Session],
) -> None:
    sensor, conductor, _ = simhost_side
    _ready(conductor, table9_fleet)
    assert all(v.armed and v.mode == "GUIDED" for v in table9_fleet.vehicles)
    assert all(abs(v.altitude_m - 10.0) < 0.05 for v in table9_fleet.vehicles)
    ann = RoundAnnouncement(RUN, 0, (0, 1, 3), (2, 4, 5, 6, 7, 8, 9), "probe", 0, 5.0)
    tracks = sensor.begin_round(ann)
    companion = zenoh_client()
    with MavlinkLink(table9_fleet.url(2), source_system=3, source_component=191) as link:
        link.wait_vehicle(5.0)
        target = link.send_position_target(1.234567, -2.5, -10.0)  # north, east, down
        ok, err = _probe(companion, 2, ProbeRequest(2, 0, 1, target))
    assert err is None
    obs = decode(ok.payload.to_bytes(), BearingObservation)
    assert (obs.receiver, obs.round, obs.seq) == (2, 0, 1)
    v2 = table9_fleet[2]
    local = np.array([np.float32(target[1]), np.float32(target[0])], dtype=float)
    assert np.array_equal(v2.position_xy, v2.origin_xy + local)
    pos = {k: table9_fleet[k].position_xy for k in range(10)}
    by_track = {b.track: b.bearing_rad for b in obs.bearings}
    for lo, hi in ((0, 1), (0, 3), (1, 3)):
        got = by_track[tracks.track_of(hi)] - by_track[tracks.track_of(lo)]
        want = float(bearing_angle(pos[2], pos[lo], pos[hi]))
        assert abs(float(wrap_pi(got - want))) < 1e-12
    assert sensor.counters["probe_replies"] == 1


def test_probe_requests_for_foreign_receiver_or_wrong_round_are_rejected(
    table9_fleet: Fleet,
    simhost_side: tuple[SensorService, Conductor, EventLog],
    zenoh_client: Callable[..., zenoh.Session],
) -> None:
    sensor, conductor, events = simhost_side
    _ready(conductor, table9_fleet)
    sensor.begin_round(RoundAnnouncement(RUN, 4, (0, 1), tuple(range(2, 10)), "probe", 4, 5.0))
    companion = zenoh_client()
    here = tuple(float(x) for x in (0.0, 0.0, -10.0))
    ok, err = _probe(companion, 2, ProbeRequest(5, 4, 1, here))
    assert ok is None and b"receiver 5" in err.payload.to_bytes()
    ok, err = _probe(companion, 3, ProbeRequest(3, 3, 1, here))
    assert ok is None and b"round 3" in err.payload.to_bytes()
    ok, err = _probe(companion, 0, ProbeRequest(0, 4, 1, here))
    assert ok is None and b"does not listen" in err.payload.to_bytes()
    assert sensor.counters["probe_rejected_foreign_receiver"] == 1
    assert sensor.counters["probe_rejected_wrong_round"] == 1
    assert sensor.counters["probe_rejected_not_receiver"] == 1
    assert sensor.counters["probe_replies"] == 0
    assert events.count("probe_rejected") == 3


class FakeCompanions:
    """Test-side companions: liveliness tokens, and a 'done' status for each observation."""

    def __init__(self, session: zenoh.Session, ids: list[int], silent: set[int]) -> None:
        self.session = session
        self.silent = silent
        self.seen: dict[int, list[BearingObservation]] = {k: [] for k in ids}
        self._lock = threading.Lock()
        self.tokens = [session.liveliness().declare_token(keys.alive_key(RUN, k)) for k in ids]
        self.pubs = {k: session.declare_publisher(keys.status_key(RUN, k)) for k in ids}
        self.sub = session.declare_subscriber(keys.bearings_selector(RUN), self._on_obs)

    def _on_obs(self, sample: zenoh.Sample) -> None:
        obs = decode(sample.payload.to_bytes(), BearingObservation)
        if obs.receiver not in self.seen:
            return
        with self._lock:
            self.seen[obs.receiver].append(obs)
            seq = len(self.seen[obs.receiver])
        if obs.receiver not in self.silent:
            st = CompanionStatus(uav=obs.receiver, round=obs.round, state="done", seq=seq)
            self.pubs[obs.receiver].put(encode(st))

    def close(self) -> None:
        self.sub.undeclare()
        for t in self.tokens:
            t.undeclare()


def test_rounds_collect_reports_and_report_a_late_companion(
    table9_fleet: Fleet,
    simhost_side: tuple[SensorService, Conductor, EventLog],
    zenoh_client: Callable[..., zenoh.Session],
) -> None:
    sensor, conductor, events = simhost_side
    companions = FakeCompanions(zenoh_client(), [k for k in range(10) if k != 5], silent={7})
    try:
        assert conductor.wait_companions(range(10), timeout_s=1.0) == [5]
        assert sensor.wait_subscribers(range(2, 10), timeout_s=5.0) == []
        assert conductor.wait_round_publisher(timeout_s=0.3) is False  # nobody subscribes
        plans = round_plans([(0, 1, 4), (0, 1)], 10)
        t0 = time.monotonic()
        res = conductor.run_round(plans[0])
        elapsed = time.monotonic() - t0
        # FY05 has no companion (no liveliness token: absent, not waited for); FY07's never
        # reports although alive: late.
        assert res.late == [7]
        assert res.absent == [5]
        assert sorted(res.reports) == [2, 3, 6, 8, 9]
        assert all(st.state == "done" and st.round == 0 for st in res.reports.values())
        assert 0.9 <= elapsed < 2.0  # waited for the timeout, not forever
        assert events.count("round_report_missing") == 1
        assert events.count("round_receiver_absent") == 1
        res2 = conductor.run_round(plans[1])
        assert set(res2.receivers) == set(range(2, 10))
        assert res2.late == [7] and res2.absent == [5]
        assert sorted(res2.reports) == [2, 3, 4, 6, 8, 9]
        assert len(companions.seen[4]) == 1  # FY04 emitted in round 0, listened in round 1
        assert np.allclose(res2.live_xy, table9_xy())  # nobody moved
    finally:
        companions.close()


def test_hook_points_see_every_put_and_every_round(
    table9_fleet: Fleet,
    simhost_side: tuple[SensorService, Conductor, EventLog],
    zenoh_client: Callable[..., zenoh.Session],
) -> None:
    """The publish and announce filters replace each put (here: FY03's first observation is
    lost, so the conductor re-sends it); round hooks run before the announcement and after the
    result."""
    sensor, conductor, _ = simhost_side
    companions = FakeCompanions(zenoh_client(), list(range(10)), silent=set())
    calls: list[tuple[Any, ...]] = []
    lost: list[int] = []

    def bearings_filter(k: int, payload: bytes, put: Callable[[bytes], None]) -> None:
        calls.append(("bearings", k, decode(payload, BearingObservation).round))
        if k == 3 and not lost:
            lost.append(k)
            return
        put(payload)

    def announce_filter(payload: bytes, put: Callable[[bytes], None]) -> None:
        calls.append(("announce", decode(payload, RoundAnnouncement).round))
        put(payload)

    sensor.add_publish_filter(bearings_filter)
    conductor.add_announce_filter(announce_filter)
    conductor.on_round_start(lambda p: calls.append(("start", p.round)))
    conductor.on_round_end(lambda p, r: calls.append(("end", p.round, sorted(r.reports))))
    conductor.resend_after_s = 0.2
    try:
        assert conductor.wait_companions(range(10), timeout_s=5.0) == []
        assert sensor.wait_subscribers(range(2, 10), timeout_s=5.0) == []
        plan = round_plans([(0, 1, 4)], 10)[0]
        res = conductor.run_round(plan)
    finally:
        companions.close()
    receivers = [2, 3, 5, 6, 7, 8, 9]
    assert res.late == [] and sorted(res.reports) == receivers and res.resends >= 1
    assert calls[:2] == [("start", 0), ("announce", 0)]
    assert calls[2 : 2 + len(receivers)] == [("bearings", k, 0) for k in receivers]
    assert ("bearings", 3, 0) in calls[2 + len(receivers) :]  # the re-send went through it too
    assert calls.count(("announce", 0)) == 1 + res.resends
    assert calls[-1] == ("end", 0, receivers)
    # the lost put never arrived, the re-sent ones did
    assert len(companions.seen[3]) == calls.count(("bearings", 3, 0)) - 1 >= 1
