"""The companion daemon as a real child process: real Zenoh router, real MAVLink TCP vehicle."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import zenoh

from companion.explore import predict_move, probe_problem
from companion.peje import SearchParams, adns_round, angle_emitters, float32_quantize, measure_alpha
from companion.perceive import perceive
from protocol import keys
from protocol.geometry import PAPER_FORMATION
from protocol.messages import (
    Bearing,
    BearingObservation,
    CompanionStatus,
    ProbeRequest,
    RoundAnnouncement,
    decode,
    encode,
)
from simhost.sensor import SensorModel
from simhost.vehicle import SimVehicle, VehicleServer
from tests.support import companion_rig as rig

pytestmark = pytest.mark.integration

RUN = "itest"
UAV, ALT_M = rig.UAV, rig.ALT_M
F = PAPER_FORMATION


class Watcher:
    """Test side of the bus: publishes rounds/observations, collects the companion's status."""

    def __init__(self, session: zenoh.Session, uav: int = UAV) -> None:
        self.session = session
        self.statuses: list[CompanionStatus] = []
        self.lock = threading.Lock()
        self.alive = threading.Event()
        self.subs = [
            session.declare_subscriber(keys.status_key(RUN, uav), self._on_status),
            session.liveliness().declare_subscriber(
                keys.alive_key(RUN, uav), self._on_alive, history=True
            ),
        ]
        # BLOCK, not Zenoh's default DROP: the robustness tests put hundreds of payloads in a
        # burst, and a dropped one would be miscounted as lost by the companion
        block = zenoh.CongestionControl.BLOCK
        self.round_pub = session.declare_publisher(keys.round_key(RUN), congestion_control=block)
        self.obs_pub = session.declare_publisher(
            keys.bearings_key(RUN, uav), congestion_control=block
        )

    def _on_status(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.statuses.append(decode(sample.payload.to_bytes(), CompanionStatus))

    def last(self) -> CompanionStatus | None:
        with self.lock:
            return self.statuses[-1] if self.statuses else None

    def _on_alive(self, sample: zenoh.Sample) -> None:
        # a stopped companion's token going away is a DELETE: not a sign of the next one
        if sample.kind == zenoh.SampleKind.PUT:
            self.alive.set()

    def wait_status(self, pred: Callable[[CompanionStatus], bool], timeout_s: float = 10.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                for s in reversed(self.statuses):
                    if pred(s):
                        return s
            time.sleep(0.01)
        raise AssertionError(f"no matching status within {timeout_s} s; last {self.last()}")

    def ready(self, timeout_s: float = 15.0) -> None:
        assert self.alive.wait(timeout_s), "no liveliness token from the companion"
        for pub in (self.round_pub, self.obs_pub):
            deadline = time.monotonic() + timeout_s
            while not pub.matching_status.matching and time.monotonic() < deadline:
                time.sleep(0.01)
        self.wait_status(lambda s: s.state == "idle", timeout_s)


def observation(
    vehicle: SimVehicle, ann: RoundAnnouncement, hide: bool = False
) -> BearingObservation:
    model = SensorModel(seed=7, hide_emitter_ids=hide)
    tracks = model.tracks(ann.round, ann.emitters)
    em = {k: F.desired_xy(k) for k in ann.emitters}
    readings = model.observe(UAV, vehicle.position_xy, em, tracks)
    return BearingObservation(
        UAV, ann.round, 0, 1.0, tuple(Bearing(r.track, r.emitter, r.bearing_rad) for r in readings)
    )


def companion_args(srv: VehicleServer, router: str, *extra: str) -> tuple[str, ...]:
    return rig.companion_args(srv, router, RUN, *extra)


def expected_predict_target(v: SimVehicle, ann: RoundAnnouncement, obs: BearingObservation) -> Any:
    p = perceive(obs, ann, UAV, F)
    cur = v.position_local_xy
    move = predict_move((float(cur[0]), float(cur[1])), p.alpha_rad, p.emitters, UAV, F)
    return (move.target_local_xy[1], move.target_local_xy[0], -ALT_M), p


@pytest.mark.parametrize("hide", [False, True], ids=["ids-given", "ids-withheld"])
def test_predict_round_sends_the_pure_core_target(
    vehicle, zenoh_router, zenoh_client, companion_process, hide: bool
) -> None:
    v, srv = vehicle
    w = Watcher(zenoh_client())
    cp = companion_process(*companion_args(srv, zenoh_router, "--explore", "predict"))
    w.ready()
    for r, emitters in enumerate([(0, 1, 5), (0, 1, 4, 7), (0, 1, 6)]):
        ann = RoundAnnouncement(RUN, r, emitters, (2, 3), "predict", r, 5.0)
        true_xy = v.position_xy.copy()
        obs = observation(v, ann, hide)
        want, p = expected_predict_target(v, ann, obs)
        w.round_pub.put(encode(ann))
        w.obs_pub.put(encode(obs))
        st = w.wait_status(lambda s, r=r: s.round == r and s.state == "done")
        assert v.wait_for_target(want, 5.0), (v.target_ned, want)
        got = np.array(v.target_ned)
        assert np.all(got == np.asarray(want, dtype=np.float32).astype(float))
        assert st.target_ned == tuple(float(x) for x in got)
        assert st.error_estimate_m is not None
        assert st.position_estimate_xy is not None
        assert np.hypot(*(np.array(st.position_estimate_xy) - true_xy)) < 1e-6
        assert st.identification is not None
        assert st.identification["method"] == ("consistency" if hide else "given")
        labels = {int(t): e for t, e in st.identification["labels"].items()}
        assert sorted(labels.values()) == sorted(emitters)
        assert labels == p.labels
    # the true error shrinks: the vehicle converged towards its desired place
    err = np.hypot(*(v.position_xy - F.desired_xy(UAV)))
    assert err < 0.1, err
    assert cp.stop() == 0


class ProbeResponder:
    """A real Zenoh queryable measuring at the vehicle's true position once it holds the target."""

    def __init__(self, session: zenoh.Session, v: SimVehicle, ann: RoundAnnouncement, hide: bool):
        self.v = v
        self.ann = ann
        self.model = SensorModel(seed=7, hide_emitter_ids=hide)
        self.tracks = self.model.tracks(ann.round, ann.emitters)
        self.requests: list[ProbeRequest] = []
        self.q = session.declare_queryable(keys.probe_key(RUN, UAV), self._on_query)

    def _on_query(self, query: zenoh.Query) -> None:
        req = decode(query.payload.to_bytes(), ProbeRequest)
        self.requests.append(req)
        assert self.v.wait_for_target(req.target_ned, 2.0)
        em = {k: F.desired_xy(k) for k in self.ann.emitters}
        readings = self.model.observe(UAV, self.v.position_xy, em, self.tracks, seq=req.seq)
        reply = BearingObservation(
            UAV,
            req.round,
            req.seq,
            2.0,
            tuple(Bearing(r.track, r.emitter, r.bearing_rad) for r in readings),
        )
        query.reply(query.key_expr, encode(reply))


SMALL_SEARCH = ("--grid-w", "2", "--grid-h", "2", "--n-inter", "3", "--step0-m", "4")


@pytest.mark.parametrize("hide", [False, True], ids=["ids-given", "ids-withheld"])
def test_probe_round_visits_candidates_and_matches_the_planner(
    vehicle, zenoh_router, zenoh_client, companion_process, hide: bool
) -> None:
    v, srv = vehicle
    session = zenoh_client()
    w = Watcher(session)
    companion_process(*companion_args(srv, zenoh_router, "--explore", "probe", *SMALL_SEARCH))
    w.ready()
    params = SearchParams(w=2, h=2, n_inter=3, step0_m=4.0)
    for r, emitters in enumerate([(0, 1, 5), (0, 1, 4, 7)]):
        ann = RoundAnnouncement(RUN, r, emitters, (3,), "probe", r, 10.0)
        responder = ProbeResponder(session, v, ann, hide)
        # the planner's answer: same functions, exact geometry, float32 targets
        start = v.position_local_xy.copy()
        emit = angle_emitters(ann.emitters, F)
        des, wts = probe_problem(UAV, emit, F)
        em_xy = np.array([F.desired_xy(k) for k in emit])

        def measure(c: np.ndarray, em_xy: np.ndarray = em_xy) -> np.ndarray:
            return measure_alpha(c + v.origin_xy, F.desired_xy(0), em_xy[None, None])

        want, n_probes = adns_round(start[None], measure, des, wts, r, params, float32_quantize)
        w.round_pub.put(encode(ann))
        w.obs_pub.put(encode(observation(v, ann, hide)))
        st = w.wait_status(lambda s, r=r: s.round == r and s.state == "done", 20.0)
        responder.q.undeclare()
        assert st.probes == n_probes == len(responder.requests) == 9 * 3
        assert [q.seq for q in responder.requests] == list(range(1, n_probes + 1))
        target = (float(want[0, 1]), float(want[0, 0]), -ALT_M)
        assert st.target_ned == target
        assert v.wait_for_target(target, 2.0)
