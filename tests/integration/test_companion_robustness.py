"""The companion daemon under bad input, a vehicle that is not ready, signing, stop and restart."""

from __future__ import annotations

import json
import random
import time

import numpy as np
import pytest

from protocol.errors import ProtocolError
from protocol.messages import Bearing, BearingObservation, RoundAnnouncement, decode, encode
from simhost.vehicle import SimVehicle, VehicleServer
from tests.integration.test_companion_daemon import (
    ALT_M,
    RUN,
    UAV,
    F,
    Watcher,
    companion_args,
    observation,
)
from tests.support.companion_rig import start_vehicle

pytestmark = pytest.mark.integration


@pytest.fixture
def vehicle_factory():
    servers: list[VehicleServer] = []

    def make(key: bytes | None = None, ready: bool = True) -> tuple[SimVehicle, VehicleServer]:
        v, srv = start_vehicle(key, ready)
        servers.append(srv)
        return v, srv

    yield make
    for s in servers:
        s.close()


def bad_payloads(rng: random.Random, valid: bytes, n: int, kind: type) -> list[bytes]:
    """``n`` payloads, each one the decoder rejects (checked here, so the count is exact)."""
    return [p for p in _candidates(rng, valid, 3 * n) if _rejected(p, kind)][:n]


def _rejected(payload: bytes, kind: type) -> bool:
    try:
        decode(payload, kind, n_drones=F.n_drones)
    except ProtocolError:
        return True
    return False


def _candidates(rng: random.Random, valid: bytes, n: int) -> list[bytes]:
    out = [b"", b"\xff\x00", b"[]", b"null", b"{" * 3000, b"x" * 20000]
    obj = json.loads(valid)
    for name in list(obj):
        broken = dict(obj)
        del broken[name]
        out.append(json.dumps(broken).encode())
        broken = dict(obj)
        broken[name] = rng.choice(["s", 1.5, None, [], {}, True, -1])
        if broken[name] != obj[name]:
            out.append(json.dumps(broken).encode())
    out.append(valid.replace(b"1.0", b"NaN", 1))
    while len(out) < n:
        raw = bytearray(valid)
        for _ in range(rng.randint(1, 6)):
            raw[rng.randrange(len(raw))] = rng.randrange(256)
        out.append(bytes(raw))
    return out


def test_malformed_foreign_stale_and_duplicate_input_is_counted(
    vehicle_factory, zenoh_router, zenoh_client, companion_process
) -> None:
    v, srv = vehicle_factory()
    w = Watcher(zenoh_client())
    cp = companion_process(*companion_args(srv, zenoh_router, "--explore", "predict"))
    w.ready()
    ann = RoundAnnouncement(RUN, 5, (0, 1, 5), (3,), "predict", 5, 5.0)
    obs = observation(v, ann)
    rng = random.Random(4)
    bad_rounds = bad_payloads(rng, encode(ann), 150, RoundAnnouncement)
    bad_obs = bad_payloads(rng, encode(obs), 150, BearingObservation)
    assert len(bad_rounds) == len(bad_obs) == 150
    for p in bad_rounds:
        w.round_pub.put(p)
    for p in bad_obs:
        w.obs_pub.put(p)
    # well-formed but foreign, wrong-run, out-of-formation
    w.round_pub.put(encode(RoundAnnouncement("other-run", 5, (0, 1, 5), (3,), "predict", 5, 5.0)))
    w.round_pub.put(encode(RoundAnnouncement(RUN, 6, (0, 1, 12), (3,), "predict", 6, 5.0)))
    # well-formed on the wire but of an explore mode this companion does not know: malformed,
    # and not taken as the current round (round 5 below would then be stale)
    w.round_pub.put(encode(RoundAnnouncement(RUN, 6, (0, 1, 5), (3,), "hold", 6, 5.0)))
    foreign = BearingObservation(4, 5, 0, 1.0, obs.bearings)
    w.obs_pub.put(encode(foreign))
    time.sleep(0.3)
    w.round_pub.put(encode(ann))
    # The two publishers race; wait until the announcement is taken so the observation is not
    # held as "early" (a held-back observation is used later, not rejected).
    w.wait_status(lambda s: s.round == 5 and s.state == "busy")
    w.obs_pub.put(encode(obs))
    first = w.wait_status(lambda s: s.round == 5 and s.state == "done")
    # replays: duplicate announcement and observation, then an older round
    w.round_pub.put(encode(ann))
    w.obs_pub.put(encode(obs))
    w.round_pub.put(encode(RoundAnnouncement(RUN, 4, (0, 1, 5), (3,), "predict", 4, 5.0)))
    w.obs_pub.put(encode(BearingObservation(UAV, 4, 0, 1.0, obs.bearings)))
    w.obs_pub.put(encode(BearingObservation(UAV, 5, 3, 1.0, obs.bearings)))  # seq 3 on bearings
    # + the 12-drone announcement and the unknown mode's
    n_malformed_expected = len(bad_rounds) + len(bad_obs) + 2

    def settled(s):
        c = s.counters
        return (
            c["malformed"] >= n_malformed_expected
            and c["duplicate"] >= 2
            and c["stale"] >= 3
            and c["foreign"] >= 2
        )

    st = w.wait_status(settled, 10.0)
    c = st.counters
    assert cp.proc.poll() is None, "the daemon died"
    # every mutated payload is a rejection of some kind; none is lost or crashes the daemon
    total = c["malformed"] + c["foreign"] + c["stale"] + c["duplicate"]
    assert total == n_malformed_expected + 2 + 2 + 3, c
    assert c["early"] == 0, c
    assert c["rounds_done"] == 1 and first.target_ned is not None
    assert st.last_error
    # it still works afterwards
    ann7 = RoundAnnouncement(RUN, 7, (0, 1, 6), (3,), "predict", 7, 5.0)
    w.round_pub.put(encode(ann7))
    w.obs_pub.put(encode(observation(v, ann7)))
    w.wait_status(lambda s: s.round == 7 and s.state == "done")
    events = cp.events()
    assert any(
        e["event"] == "dropped" and e["counter"] == "malformed" and "field" in e["reason"]
        for e in events
    )
    unknown = [
        e["reason"]
        for e in events
        if e["event"] == "dropped" and e["counter"] == "malformed" and "'hold'" in e["reason"]
    ]
    assert len(unknown) == 1 and "probe" in unknown[0] and "predict" in unknown[0], unknown
    assert all(e["event"] != "internal_error" for e in events)
    assert cp.stop() == 0


def test_waits_until_armed_in_guided_and_never_arms(
    vehicle_factory, zenoh_router, zenoh_client, companion_process
) -> None:
    v, srv = vehicle_factory(ready=False)
    w = Watcher(zenoh_client())
    companion_process(*companion_args(srv, zenoh_router))
    assert w.alive.wait(15)
    st = w.wait_status(lambda s: s.state == "waiting_guided")
    assert "GUIDED" in (st.detail or "")
    ann = RoundAnnouncement(RUN, 0, (0, 1, 5), (3,), "predict", 0, 5.0)
    time.sleep(0.3)
    w.round_pub.put(encode(ann))
    w.obs_pub.put(encode(observation(v, ann)))
    st = w.wait_status(lambda s: s.counters.get("rounds_not_ready", 0) == 1)
    assert st.state == "waiting_guided" and st.target_ned is None
    time.sleep(0.5)
    assert not v.armed and v.mode != "GUIDED"
    assert v.counters["setpoints_received"] == 0
    v.set_mode(4)
    st = w.wait_status(lambda s: s.state == "waiting_guided" and "disarmed" in (s.detail or ""))
    v.arm()
    w.wait_status(lambda s: s.state == "idle")
    ann1 = RoundAnnouncement(RUN, 1, (0, 1, 5), (3,), "predict", 1, 5.0)
    w.round_pub.put(encode(ann1))
    w.obs_pub.put(encode(observation(v, ann1)))
    w.wait_status(lambda s: s.round == 1 and s.state == "done")
    assert v.counters["setpoints_applied"] >= 1


def test_emitter_stays_put_and_far_targets_are_refused(
    vehicle_factory, zenoh_router, zenoh_client, companion_process
) -> None:
    v, srv = vehicle_factory()
    w = Watcher(zenoh_client())
    companion_process(*companion_args(srv, zenoh_router, "--max-offset-m", "1.0"))
    w.ready()
    ann = RoundAnnouncement(RUN, 0, (0, 1, 3), (2, 4), "predict", 0, 5.0)
    w.round_pub.put(encode(ann))
    st = w.wait_status(lambda s: s.round == 0 and s.state == "emitting")
    assert st.is_round_report
    ann = RoundAnnouncement(RUN, 1, (0, 1, 5), (3,), "predict", 1, 5.0)
    w.round_pub.put(encode(ann))
    w.obs_pub.put(encode(observation(v, ann)))  # the move is 3.6 m, more than 1 m
    st = w.wait_status(lambda s: s.round == 1 and s.state == "held_refused")
    assert st.counters["refused_targets"] == 1 and "max-offset" in (st.detail or "")
    assert st.target_ned is None
    time.sleep(0.3)
    assert v.counters["setpoints_received"] == 0


def test_signing(tmp_path, vehicle_factory, zenoh_router, zenoh_client, companion_process) -> None:
    key_file = tmp_path / "key.txt"
    key_file.write_text("emcon test passphrase\n")
    from protocol.mavlink import load_signing_key

    key = load_signing_key(key_file)
    # right key: the vehicle verifies and applies the companion's signed packets
    v, srv = vehicle_factory(key=key)
    w = Watcher(zenoh_client())
    cp = companion_process(*companion_args(srv, zenoh_router, "--signing-key", str(key_file)))
    w.ready()
    ann = RoundAnnouncement(RUN, 0, (0, 1, 5), (3,), "predict", 0, 5.0)
    w.round_pub.put(encode(ann))
    w.obs_pub.put(encode(observation(v, ann)))
    st = w.wait_status(lambda s: s.round == 0 and s.state == "done")
    assert v.wait_for_target(st.target_ned, 2.0)
    c = v.counters
    assert c["setpoints_applied"] >= 1
    assert c["bad_signature"] == 0 and c["unsigned_rejected"] == 0
    cp.stop()
    # a vehicle with another key rejects every packet: the companion never sees it ready
    other = bytes(range(32))
    v2, srv2 = vehicle_factory(key=other)
    companion_process(
        "--uav",
        str(UAV),
        "--mavlink",
        f"tcp:127.0.0.1:{srv2.port}",
        "--zenoh-connect",
        zenoh_router,
        "--run",
        "run-b",
        "--signing-key",
        str(key_file),
    )
    deadline = time.monotonic() + 10
    while v2.counters["bad_signature"] < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert v2.counters["bad_signature"] >= 3
    assert v2.counters["setpoints_received"] == 0


def test_sigterm_stops_within_2_s_and_restart_rejoins_next_round(
    vehicle_factory, zenoh_router, zenoh_client, companion_process
) -> None:
    v, srv = vehicle_factory()
    w = Watcher(zenoh_client())
    args = companion_args(srv, zenoh_router, "--explore", "predict")
    cp = companion_process(*args)
    w.ready()
    ann = RoundAnnouncement(RUN, 0, (0, 1, 5), (3,), "predict", 0, 5.0)
    w.round_pub.put(encode(ann))
    w.obs_pub.put(encode(observation(v, ann)))
    first = w.wait_status(lambda s: s.round == 0 and s.state == "done")
    t0 = time.monotonic()
    assert cp.stop(timeout_s=5.0) == 0
    assert time.monotonic() - t0 < 2.0
    assert any(e["event"] == "stopped" for e in cp.events())
    # the vehicle got displaced while the companion was down; a new one rejoins at round 1
    v.place((first.target_ned[0] + 0.5, first.target_ned[1] - 0.25, -ALT_M))
    w.alive.clear()
    w.statuses.clear()
    cp2 = companion_process(*args)
    w.ready()
    ann1 = RoundAnnouncement(RUN, 1, (0, 1, 4, 7), (3,), "predict", 1, 5.0)
    w.round_pub.put(encode(ann1))
    w.obs_pub.put(encode(observation(v, ann1)))
    w.wait_status(lambda s: s.round == 1 and s.state == "done")
    # "done" is said once the setpoint is written; the vehicle's server thread applies it after
    deadline = time.monotonic() + 5.0
    while np.hypot(*(v.position_xy - F.desired_xy(UAV))) >= 1e-4 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert np.hypot(*(v.position_xy - F.desired_xy(UAV))) < 1e-4
    assert cp2.stop() == 0


def test_bearing_count_mismatch_is_held_not_guessed(
    vehicle_factory, zenoh_router, zenoh_client, companion_process
) -> None:
    v, srv = vehicle_factory()
    w = Watcher(zenoh_client())
    companion_process(*companion_args(srv, zenoh_router))
    w.ready()
    ann = RoundAnnouncement(RUN, 0, (0, 1, 4, 7), (3,), "predict", 0, 5.0)
    obs = observation(v, ann, hide=True)
    # the two unnamed tracks swapped with a nonsense bearing: no labelling fits
    b = list(obs.bearings)
    i = next(k for k, x in enumerate(b) if x.emitter is None)
    b[i] = Bearing(b[i].track, None, (b[i].bearing_rad + 1.0) % (2 * np.pi))
    w.round_pub.put(encode(ann))
    w.obs_pub.put(encode(BearingObservation(UAV, 0, 0, 1.0, tuple(b))))
    st = w.wait_status(lambda s: s.round == 0 and s.state == "held_ambiguous")
    assert st.counters["rounds_ambiguous"] == 1 and st.identification["ambiguous"]
    assert v.counters["setpoints_received"] == 0
