"""A silent companion (``emcon-companion --timing slotted``) as a real child process: real
Zenoh router, real MAVLink TCP vehicle, the test as drone FY03's own sensor on its onboard bus.

The test's sensor thread makes the slot's emitters "radiate" by the true clock: during every
slot in which FY03 listens it puts FY03's observation (measured where the vehicle is, emitters
at their desired places) on ``uav/3/onboard/bearings`` every 0.1 s, and answers probes on
``uav/3/onboard/probe``. A :class:`simhost.radio_tap.RadioTap` in the router session counts
everything else: what would go over the radio.
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from companion.peje import SearchParams
from companion.slots import SlotMission, SlotTiming
from protocol import keys
from protocol.geometry import PAPER_FORMATION
from protocol.messages import (
    Bearing,
    BearingObservation,
    CompanionStatus,
    ProbeRequest,
    decode,
    encode,
)
from protocol.zenoh_security import secure_mission_configs
from simhost.radio_tap import RadioTap
from simhost.sensor import SensorModel
from simhost.vehicle import SimVehicle, VehicleServer
from tests.support.companion_rig import UAV, companion_args
from tests.support.ports import free_port

pytestmark = pytest.mark.integration

RUN = "silent-it"
F = PAPER_FORMATION
SLOT_S = 0.8
# FY03 emits in slot 1; every slot has a different set of emitters, so an observation of the
# wrong slot cannot fit the slot's emitters (the companion would report held_error)
SCHEDULE = ((0, 1, 5, 7), (0, 1, 3, 8), (0, 1, 2, 6), (0, 1, 4, 9), (0, 1, 2, 7))
SMALL_SEARCH = SearchParams(w=2, h=2, n_inter=3, step0_m=4.0, n_adj=len(SCHEDULE))


def _mission(explore: str, t0: float) -> SlotMission:
    return SlotMission(
        run=RUN,
        explore=explore,
        schedule=SCHEDULE,
        formation=F,
        search=SMALL_SEARCH,
        timing=SlotTiming(t0, SLOT_S, len(SCHEDULE)),
    )


class OnboardSensor:
    """FY03's own sensor and status tap, on its onboard bus, driven by the true clock."""

    def __init__(self, session: zenoh.Session, v: SimVehicle) -> None:
        self.session = session
        self.v = v
        self.model = SensorModel(seed=7)
        self.mission: SlotMission | None = None
        self.statuses: list[CompanionStatus] = []
        self.probes: list[ProbeRequest] = []
        self.positions: dict[int, np.ndarray] = {}  # slot -> true position at its end
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.pub = session.declare_publisher(keys.onboard_bearings_key(RUN, UAV))
        self.entities = [
            session.declare_subscriber(keys.onboard_status_key(RUN, UAV), self._on_status),
            session.declare_queryable(keys.onboard_probe_key(RUN, UAV), self._on_probe),
        ]
        self.thread: threading.Thread | None = None

    def _on_status(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.statuses.append(decode(sample.payload.to_bytes(), CompanionStatus))

    def _observe(self, r: int, seq: int) -> BearingObservation:
        assert self.mission is not None
        emitters = self.mission.emitters(r)
        tracks = self.model.tracks(r, emitters)
        em = {k: F.desired_xy(k) for k in emitters}
        readings = self.model.observe(UAV, self.v.position_xy, em, tracks, seq=seq)
        bearings = tuple(Bearing(x.track, x.emitter, x.bearing_rad) for x in readings)
        return BearingObservation(UAV, r, seq, time.time(), bearings)

    def _on_probe(self, query: zenoh.Query) -> None:
        req = decode(query.payload.to_bytes(), ProbeRequest)
        with self.lock:
            self.probes.append(req)
        assert self.mission is not None
        if req.round != self.mission.timing.slot_at(time.time()):
            query.reply_err(b"not this slot")
            return
        assert self.v.wait_for_target(req.target_ned, 2.0)
        query.reply(query.key_expr, encode(self._observe(req.round, req.seq)))

    def run(self, mission: SlotMission) -> None:
        self.mission = mission

        def loop() -> None:
            t = mission.timing
            for r in range(mission.n_slots):
                while time.time() < t.start_s(r) and not self.stop.is_set():
                    time.sleep(0.002)
                while time.time() < t.end_s(r) - 0.01 and not self.stop.is_set():
                    if UAV in mission.receivers(r):
                        self.pub.put(encode(self._observe(r, 0)))
                    time.sleep(0.1)
                while time.time() < t.end_s(r) and not self.stop.is_set():
                    time.sleep(0.001)
                self.positions[r] = self.v.position_xy.copy()

        self.thread = threading.Thread(target=loop, daemon=True)
        self.thread.start()

    def join(self) -> None:
        assert self.thread is not None
        self.thread.join(60)

    def wait_status(self, pred: Any, timeout_s: float = 20.0) -> CompanionStatus:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                for s in reversed(self.statuses):
                    if pred(s):
                        return s
            time.sleep(0.01)
        raise AssertionError(f"no matching onboard status within {timeout_s} s")

    def reports(self) -> dict[int, CompanionStatus]:
        with self.lock:
            out: dict[int, CompanionStatus] = {}
            for s in self.statuses:
                if s.is_round_report:
                    out.setdefault(s.round, s)
            return out

    def close(self) -> None:
        self.stop.set()
        for e in self.entities:
            e.undeclare()
        self.pub.undeclare()


def _args(srv: VehicleServer, endpoint: str, *extra: str) -> tuple[str, ...]:
    return companion_args(
        srv, endpoint, RUN, "--timing", "slotted", "--move-model", "instant", *extra
    )


def _check_mission(sensor: OnboardSensor, v: SimVehicle, mission: SlotMission) -> None:
    reps = sensor.reports()
    assert sorted(reps) == list(range(mission.n_slots)), reps
    start = v.origin_xy
    before = start
    for r in range(mission.n_slots):
        st = reps[r]
        if UAV in mission.emitters(r):
            assert st.state == "emitting"
            assert np.array_equal(sensor.positions[r], before)  # an emitter holds
        else:
            assert st.state == "done", (r, st.state, st.detail)
            assert st.detail is not None and "settled" in st.detail
            # at the end of its slot the vehicle is exactly at the target it reported
            local = np.array([st.target_ned[1], st.target_ned[0]])
            assert np.hypot(*(sensor.positions[r] - (start + local))) < 1e-9
        before = sensor.positions[r]
    # emitters at their desired places and three angles: the first fix brings it home
    assert np.hypot(*(v.position_xy - F.desired_xy(UAV))) < 1e-5


def _no_radio(tap: RadioTap, allowed: dict[str, int] | None = None) -> dict[str, Any]:
    s = tap.summary()
    assert s["before_silence"] == (allowed or {}), s
    assert tap.onboard[UAV] > 0  # the companion's onboard status and probes were seen
    return s


@pytest.mark.exclusive  # slots against the companion's own budget (held_late at load 18)
@pytest.mark.parametrize("explore", ["predict", "probe"])
def test_silent_companion_runs_the_file_mission_on_its_own_clock(
    vehicle, zenoh_router_session, companion_process, tmp_path: Path, explore: str
) -> None:
    v, srv = vehicle
    session, endpoint = zenoh_router_session
    tap = RadioTap(session, RUN)
    tap.start()
    sensor = OnboardSensor(session, v)
    try:
        mission = _mission(explore, time.time() + 6.0)  # the companion starts meanwhile
        path = tmp_path / "mission.json"
        path.write_bytes(encode(mission.to_brief()))
        cp = companion_process(*_args(srv, endpoint, "--mission", str(path)))
        st = sensor.wait_status(lambda s: s.state == "idle", 15.0)
        assert time.time() < mission.timing.t0_unix_s, "companion up only after slot 0"
        assert st.counters["mission_slots"] == len(SCHEDULE)
        sensor.run(mission)
        sensor.join()
        _check_mission(sensor, v, mission)
        if explore == "probe":
            rx = [r for r in range(mission.n_slots) if UAV in mission.receivers(r)]
            assert {p.round for p in sensor.probes} == set(rx)
            assert all(reps.probes > 0 for r, reps in sensor.reports().items() if r in rx)
        else:
            assert not sensor.probes
        sensor.wait_status(lambda s: s.detail is not None and "mission complete" in s.detail, 5)
        assert cp.stop() == 0
        time.sleep(0.2)
        _no_radio(tap)  # nothing off the drone, before, during or after the mission
        events = [e["event"] for e in cp.events()]
        assert "mission" in events and "mission_complete" in events
        assert "slot_missed" not in events and "internal_error" not in events
    finally:
        sensor.close()
        tap.close()


@pytest.mark.parametrize("offset_s", [0.2, -0.2])
def test_pre_mission_brief_and_an_offset_clock(
    vehicle, zenoh_router_session, companion_process, offset_s: float
) -> None:
    """The one pre-mission message briefs the companion; with its clock 0.2 s ahead it waits
    for each slot's observation (the last slot's are unused), 0.2 s behind it keeps the slot's
    first observation (early) until its own slot begins; both still settle in the true slot."""
    v, srv = vehicle
    session, endpoint = zenoh_router_session
    tap = RadioTap(session, RUN)
    tap.start()
    sensor = OnboardSensor(session, v)
    try:
        cp = companion_process(*_args(srv, endpoint, "--clock-offset-s", repr(offset_s)))
        sensor.wait_status(lambda s: s.state == "idle", 15.0)
        mission = _mission("predict", time.time() + 1.0)
        brief = session.declare_publisher(keys.mission_key(RUN))
        deadline = time.monotonic() + 5
        while not brief.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        brief.put(encode(mission.to_brief()))
        st = sensor.wait_status(lambda s: s.counters.get("mission_slots") == len(SCHEDULE), 5)
        assert "received (message)" in (st.detail or "")
        assert time.time() < mission.timing.t0_unix_s
        brief.undeclare()
        sensor.run(mission)
        sensor.join()
        _check_mission(sensor, v, mission)
        last = sensor.wait_status(lambda s: "mission complete" in (s.detail or ""), 5)
        c = last.counters
        assert c["rounds_done"] == 4 and c["rounds_late"] == 0 and c["slots_missed"] == 0
        if offset_s < 0:
            assert c["early"] >= 3  # the slot's observation came before its own slot began
        assert c["observations_unused"] > 0  # the repeats, and (ahead) the last slot's
        # a second brief is refused: the mission is given once
        pub = session.declare_publisher(keys.mission_key(RUN))
        pub.put(encode(replace(mission.to_brief(), slot_s=2.0)))
        pub.undeclare()
        assert cp.stop() == 0
        mission_events = [e for e in cp.events() if e["event"] == "mission"]
        assert len(mission_events) == 1 and mission_events[0]["clock_offset_s"] == offset_s
        assert mission_events[0]["source"] == "message"
        time.sleep(0.2)
        s = _no_radio(tap, {f"put {keys.mission_key(RUN)}": 2})  # only the simhost's briefs
        assert s["during_silence"] == {}
    finally:
        sensor.close()
        tap.close()


def test_silent_acl_lets_a_receiver_publish_only_onboard(tmp_path: Path) -> None:
    """With the slotted ACL of ``--secure-zenoh`` companion 3's session gets through nothing but
    its onboard status and its own sensor's probe; the router-side tap counts the rest: zero."""
    configs = secure_mission_configs(
        RUN, 10, tmp_path, listen_endpoint=f"tcp/127.0.0.1:{free_port()}", timing="slotted"
    )
    router_s = zenoh.open(zenoh.Config.from_file(str(configs.router_config)))
    uav = zenoh.open(zenoh.Config.from_file(str(configs.companion_configs[UAV])))
    tap = RadioTap(router_s, RUN)
    tap.start()
    got: list[str] = []
    sub = router_s.declare_subscriber("**", lambda s: got.append(str(s.key_expr)))
    try:
        forbidden = [
            keys.status_key(RUN, UAV),  # the announced status: over the radio
            keys.round_key(RUN),
            keys.mission_key(RUN),
            keys.bearings_key(RUN, UAV),
            keys.onboard_status_key(RUN, 4),  # another drone's bus
            keys.onboard_bearings_key(RUN, UAV),  # its sensor's key: the sensor's to write
            f"emcon/{RUN}/anything",
            "emcon/other-run/uav/3/onboard/status",
        ]
        token = uav.liveliness().declare_token(keys.alive_key(RUN, UAV))
        for key in forbidden:
            uav.put(key, b"x")
        for key in (keys.probe_key(RUN, UAV), keys.onboard_probe_key(RUN, 4)):
            for _ in uav.get(key, timeout=0.3):
                pass
        marker = keys.onboard_status_key(RUN, UAV)
        uav.put(marker, b"marker")  # allowed, after the forbidden ones on the same link
        for _ in uav.get(keys.onboard_probe_key(RUN, UAV), timeout=0.3):
            pass
        deadline = time.monotonic() + 5
        while marker not in got and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.3)
        assert got == [marker]
        s = tap.summary()
        assert s["before_silence"] == {}, s  # not one radio put, token or query got through
        assert tap.onboard[UAV] == 2  # the status put and the onboard probe query
        token.undeclare()
    finally:
        sub.undeclare()
        tap.close()
        uav.close()
        router_s.close()
