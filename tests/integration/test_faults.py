"""Fault-injection pieces (``simhost/faults.py``) against real parts: fault options parse or fail
clearly, fuzzed payloads are always rejected by the decoder, the observation fault wrapper loses,
duplicates, delays and replays as configured (seeded), and the third-process MAVLink attack is
counted by a real vehicle server without moving the drone."""

from __future__ import annotations

import json
import random
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest

from protocol.errors import ProtocolError
from protocol.mavlink import TlogWriter
from protocol.messages import (
    BearingObservation,
    CompanionStatus,
    RoundAnnouncement,
    decode,
    decode_any,
)
from simhost import faults
from simhost.vehicle import SimVehicle, VehicleServer
from tests.support.ports import free_port

pytestmark = pytest.mark.integration

TYPES = {"round": RoundAnnouncement, "bearings": BearingObservation, "status": CompanionStatus}


def test_fault_options_parse_and_bad_ones_name_the_text() -> None:
    plan = faults.plan_from_options(
        kill_companion=["3@5:restart", "6@2"],
        cut_mavlink=["4@1"],
        attack_mavlink=["2@3:malformed"],
        restart_router="7:0.5",
        fault_observations="loss=0.1,dup=0.2",
    )
    assert plan.kills == (faults.KillSpec(3, 5, True), faults.KillSpec(6, 2, False))
    assert plan.router_restart == faults.RouterRestartSpec(7, 0.5)
    assert plan.observations.loss == 0.1 and plan.observations.dup == 0.2
    assert not plan.empty
    plan.check(10, 8, signing=False)
    for kw, bad in (
        ({"kill_companion": ["3@x"]}, "3@x"),
        ({"kill_companion": ["3@5:later"]}, "later"),
        ({"attack_mavlink": ["3@5:nuke"]}, "nuke"),
        ({"fault_observations": "loss=2"}, "loss=2"),
        ({"fault_observations": "lose=0.1"}, "lose=0.1"),
        ({"restart_router": "soon"}, "soon"),
    ):
        with pytest.raises(faults.FaultSpecError, match=bad):
            faults.plan_from_options(**kw)
    with pytest.raises(faults.FaultSpecError, match="drone 12"):
        faults.plan_from_options(cut_mavlink=["12@1"]).check(10, 8, signing=False)
    with pytest.raises(faults.FaultSpecError, match="needs --signing"):
        faults.plan_from_options(attack_mavlink=["2@1:forged"]).check(10, 8, signing=False)


@pytest.mark.parametrize("kind", ["round", "bearings", "status"])
def test_fuzzed_payloads_are_all_rejected(kind: str) -> None:
    rng = random.Random(7)
    valid = faults._valid_examples("r1", 3)[kind]
    decode_any(valid)  # the template itself is valid
    made = 0
    for _ in range(400):
        p = faults.malformed_payload(kind, valid, rng, 10)
        if p is None:
            continue
        made += 1
        with pytest.raises(ProtocolError):
            decode(p, TYPES[kind], n_drones=10)
    assert made > 300


class _Pub:
    def __init__(self) -> None:
        self.puts: list[tuple[float, bytes]] = []

    def put(self, payload: bytes, **_: object) -> None:
        self.puts.append((time.monotonic(), bytes(payload)))


def test_observation_fault_wrapper_is_seeded_and_counts() -> None:
    def run(seed: int) -> tuple[Counter[str], list[int]]:
        spec = faults.ObservationFaultSpec(loss=0.2, dup=0.2, delay=0.2, stale=0.2, delay_max_s=0.1)
        of = faults.ObservationFaults(spec, seed)
        inner = _Pub()
        pub = of._wrap(inner, "bearings")
        for r in range(60):
            pub.put(json.dumps({"round": r, "x": 1}).encode())
        time.sleep(0.3)
        of.close()
        return of.counters, [json.loads(p)["round"] for _, p in inner.puts]

    c1, rounds1 = run(5)
    c2, rounds2 = run(5)
    assert c1 == c2 and sorted(rounds1) == sorted(rounds2)
    assert c1["observations_lost"] > 0 and c1["observations_duplicated"] > 0
    assert c1["observations_delayed"] == c1["observation_delayed_delivered"] > 0
    # every round is delivered once, plus duplicates and stale replays; lost ones never
    delivered = Counter(rounds1)
    assert len(rounds1) == (
        c1["observations_delivered"]
        + c1["observations_duplicated"]
        + c1["observation_delayed_delivered"]
        + c1["observations_stale_replayed"]
    )
    assert c1["observations_stale_replayed"] > 0
    # nothing lost is delivered: rounds seen are at most those not lost, plus old ones replayed
    assert len(delivered) <= 60 - c1["observations_lost"] + c1["observations_stale_replayed"]


@pytest.fixture
def guided_vehicle(tmp_path: Path) -> Iterator[tuple[SimVehicle, VehicleServer]]:
    v = SimVehicle(3, (10.0, 20.0), altitude_m=0.0)
    assert v.set_mode(4) == 0 and v.arm() == 0 and v.takeoff(10.0) == 0
    tlog = TlogWriter(tmp_path / "t.tlog")
    server = VehicleServer(v, free_port(), tlog=tlog)
    server.start()
    try:
        yield v, server
    finally:
        server.close()
        tlog.close()


def test_malformed_attack_from_a_third_process_is_counted_and_harmless(
    guided_vehicle: tuple[SimVehicle, VehicleServer],
) -> None:
    v, server = guided_vehicle
    start = v.position_ned.copy()
    before = dict(v.counters)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "simhost.faults",
            "attack",
            "--url",
            f"tcp:127.0.0.1:{server.port}",
            "--kind",
            "malformed",
            "--sysid",
            str(v.sysid),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    sent = json.loads(proc.stdout.splitlines()[-1])["sent"]
    expected = faults.expected_vehicle_counts("malformed", sent, signing=False)
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline:
        delta = {k: v.counters.get(k, 0) - before.get(k, 0) for k in expected}
        if all(delta[k] >= n for k, n in expected.items()):
            break
        time.sleep(0.02)
    assert sent["setpoint_nan"] and sent["setpoint_inf"] and sent["setpoint_huge"]
    for k in ("rejected_nonfinite", "rejected_out_of_range", "rejected_frame_or_mask"):
        assert delta[k] == expected[k], (k, delta, sent)
    assert delta["bad_packets"] >= sent["bad_crc"]
    assert v.counters["setpoints_applied"] == before["setpoints_applied"]
    assert (v.position_ned == start).all()
