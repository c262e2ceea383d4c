"""Fault-injection pieces (``simhost/faults/``) against real parts: fault options parse or fail
clearly, fuzzed payloads are always rejected by the decoder, the observation fault filter loses,
duplicates, delays and replays as configured (seeded), and the third-process MAVLink attack is
counted by a real vehicle server without moving the drone."""

from __future__ import annotations

import argparse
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
from simhost import faults, mission_cli
from simhost.faults import attack, fuzz
from simhost.mission import MissionConfig, NetworkConfig
from simhost.vehicle import SimVehicle, VehicleServer
from tests.support.ports import free_port

pytestmark = pytest.mark.integration

TYPES = {"round": RoundAnnouncement, "bearings": BearingObservation, "status": CompanionStatus}


def _config(signing: bool = False, **net: object) -> MissionConfig:
    return MissionConfig(network=NetworkConfig(signing=signing, **net))  # type: ignore[arg-type]


def test_fault_options_parse_and_bad_ones_name_the_text() -> None:
    parsed = faults.parse_options(
        {
            "kill_companion": ["3@5:restart", "6@2"],
            "cut_mavlink": ["4@1"],
            "attack_mavlink": ["2@3:malformed"],
            "restart_router": "7:0.5",
            "fault_observations": "loss=0.1,dup=0.2",
        }
    )
    kills = [f for f in parsed if isinstance(f, faults.KillCompanion)]
    assert kills == [faults.KillCompanion(3, 5, True), faults.KillCompanion(6, 2, False)]
    assert [f.text for f in kills] == ["3@5:restart", "6@2"]
    assert faults.RestartRouter(7, 0.5) in parsed
    obs = next(f for f in parsed if isinstance(f, faults.ObservationFaults))
    assert obs.loss == 0.1 and obs.dup == 0.2 and obs.active
    fault_set = faults.FaultSet(parsed)
    assert not fault_set.empty and fault_set.needs_router_process
    fault_set.check(10, 8, _config())
    for kw, bad in (
        ({"kill_companion": ["3@x"]}, "3@x"),
        ({"kill_companion": ["3@5:later"]}, "later"),
        ({"attack_mavlink": ["3@5:nuke"]}, "nuke"),
        ({"fault_observations": "loss=2"}, "loss=2"),
        ({"fault_observations": "lose=0.1"}, "lose=0.1"),
        ({"restart_router": "soon"}, "soon"),
    ):
        with pytest.raises(faults.FaultSpecError, match=bad):
            faults.parse_options(kw)
    with pytest.raises(faults.FaultSpecError, match="drone 12"):
        faults.FaultSet(faults.parse_options({"cut_mavlink": ["12@1"]})).check(10, 8, _config())
    with pytest.raises(faults.FaultSpecError, match="needs --signing"):
        attack = faults.parse_options({"attack_mavlink": ["2@1:forged"]})
        faults.FaultSet(attack).check(10, 8, _config())
    faults.FaultSet(attack).check(10, 8, _config(signing=True))
    with pytest.raises(faults.FaultSpecError, match="do not pass --router"):
        restart = faults.parse_options({"restart_router": "2"})
        faults.FaultSet(restart).check(10, 8, _config(router="tcp/127.0.0.1:1"))
    # zero probabilities and --fuzz-zenoh 0 inject nothing
    idle = faults.parse_options({"fault_observations": "delay_max_s=1", "fuzz_zenoh": 0})
    assert faults.FaultSet(idle).empty


def test_the_mission_cli_builds_fault_options_from_the_registry() -> None:
    parser = argparse.ArgumentParser()
    mission_cli.add_arguments(parser)
    args = parser.parse_args(
        ["--kill-companion", "3@5:restart", "--fuzz-zenoh", "4", "--restart-router", "2:0.5"]
    )
    cfg = mission_cli.config_from_args(args)
    d = cfg.to_dict()
    assert d["kill_companion"] == ["3@5:restart"] and d["fuzz_zenoh"] == 4
    assert d["restart_router"] == "2:0.5" and d["cut_mavlink"] == []
    assert d["fault_observations"] is None
    report = faults.FaultSet(cfg.faults.faults).report(faults.FAULTS)
    assert report["plan"] == {
        "kills": [{"uav": 3, "round": 5, "restart": True}],
        "cuts": [],
        "attacks": [],
        "router_restart": {"round": 2, "down_s": 0.5},
        "observations": faults.ObservationFaults().report(),
        "fuzz_zenoh": 4,
        "clock_offsets": [],
        "short_slots": [],
        "late_starts": [],
        "missed_slots": [],
        "boot_order": None,
        "gcs_streams": [],
        "mode_changes": [],
        "rtl": [],
        "setpoint_losses": [],
        "sitl_wind": None,
        "gps_glitch": [],
        "gps_loss": [],
        "mavsdk_handover": [],
    }
    for fault in faults.FAULTS:  # every option is on the command line, in its group
        assert any(fault.option in a.option_strings for a in parser._actions), fault.option


@pytest.mark.parametrize("kind", ["round", "bearings", "status"])
def test_fuzzed_payloads_are_all_rejected(kind: str) -> None:
    rng = random.Random(7)
    valid = fuzz.valid_examples("r1", 3, 10)[kind]
    decode_any(valid)  # the template itself is valid
    made = 0
    for _ in range(400):
        p = fuzz.malformed_payload(kind, valid, rng, 10)
        if p is None:
            continue
        made += 1
        with pytest.raises(ProtocolError):
            decode(p, TYPES[kind], n_drones=10)
    assert made > 300


@pytest.mark.parametrize("n_drones", [3, 5, 50])
def test_fuzz_templates_fit_any_formation_size(n_drones: int) -> None:
    for k in range(n_drones):
        for kind, valid in fuzz.valid_examples("r1", k, n_drones).items():
            decode(valid, TYPES[kind], n_drones=n_drones)  # valid for this formation


class _Pub:
    def __init__(self) -> None:
        self.puts: list[tuple[float, bytes]] = []

    def put(self, payload: bytes, **_: object) -> None:
        self.puts.append((time.monotonic(), bytes(payload)))


def test_observation_fault_filter_is_seeded_and_counts() -> None:
    def run(seed: int) -> tuple[Counter[str], list[int]]:
        of = faults.ObservationFaults(loss=0.2, dup=0.2, delay=0.2, stale=0.2, delay_max_s=0.1)
        of.reset(seed)
        inner = _Pub()
        for r in range(60):
            of.filter_bearings(3, json.dumps({"round": r, "x": 1}).encode(), inner.put)
        time.sleep(0.3)
        of.close()
        return Counter(of.counters()), [json.loads(p)["round"] for _, p in inner.puts]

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


def test_announcement_filter_holds_back_reordered_announcements() -> None:
    of = faults.ObservationFaults(reorder=0.5)
    of.reset(2)
    inner = _Pub()
    t0 = time.monotonic()
    for r in range(40):
        of.filter_announcement(json.dumps({"round": r}).encode(), inner.put)
    time.sleep(0.4)
    of.close()
    c = of.counters()
    assert 0 < c["announcements_reordered"] == c["announcement_reordered_delivered"] < 40
    assert len(inner.puts) == 40  # each once: held ones later
    late = [t - t0 for t, _ in inner.puts[40 - c["announcements_reordered"] :]]
    assert min(late) >= 0.9 * faults.observations.REORDER_DELAY_S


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
    expected = attack.expected_vehicle_counts("malformed", sent, signing=False)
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
