"""The nested mission configuration: built once from the command line, flattened by
``to_dict()`` to the keys report readers know (those of the demo's golden ``events.jsonl``),
with the fault options as given."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from simhost import faults, mission_cli
from simhost.mission import MissionConfig, NetworkConfig, PlanConfig, SensorConfig

pytestmark = pytest.mark.unit

# The keys (in order) of report.json's config / the mission_start event before the redesign,
# then those added since.
FLAT_KEYS = [
    "start",
    "explore",
    "algorithm",
    "schedule_file",
    "rounds",
    "dynamics",
    "noise_deg",
    "miss_probability",
    "hide_emitter_ids",
    "signing",
    "secure_zenoh",
    "spawn",
    "base_port",
    "out_dir",
    "json_path",
    "seed",
    "run",
    "zenoh_listen",
    "router",
    "altitude_m",
    "round_timeout_s",
    "companion_timeout_s",
    "companion_args",
    "gcs_udp",
    "vehicle_host",
    "plan_generations",
    "plan_population",
    "formation",
    "resend_after_s",
    "kill_companion",
    "cut_mavlink",
    "attack_mavlink",
    "restart_router",
    "fault_observations",
    "fuzz_zenoh",
    "clock_offset",
    "short_slot",
    "start_late",
    "miss_slot",
    # added with the autopilot personalities and the flight-controller faults
    "boot_order",
    "gcs_streams",
    "mode_change",
    "rtl",
    "setpoint_loss",
    "autopilot",
]


def _cfg(*argv: str) -> MissionConfig:
    p = argparse.ArgumentParser()
    mission_cli.add_arguments(p)
    return mission_cli.config_from_args(p.parse_args(list(argv)))


def test_cli_config_flattens_to_the_known_keys() -> None:
    cfg = _cfg(
        "--rounds", "8", "--seed", "3", "--signing", "--vehicle-host", "0.0.0.0",
        "--companion-arg=--log-level=debug", "--cut-mavlink", "3@2", "--fuzz-zenoh", "2",
    )  # fmt: skip
    d = cfg.to_dict()
    assert list(d) == FLAT_KEYS
    assert d["rounds"] == 8 and d["seed"] == 3 and d["signing"] is True
    assert d["companion_args"] == ["--log-level=debug"]
    assert d["cut_mavlink"] == ["3@2"] and d["fuzz_zenoh"] == 2 and d["kill_companion"] == []
    assert cfg.network.vehicle_url(3) == "tcp:0.0.0.0:5790"
    assert cfg.sensor.seed == cfg.plan.seed == cfg.faults.seed == 3
    assert [type(f) for f in cfg.faults.faults] == [faults.CutMavlink, faults.ZenohFuzz]
    assert "timing" not in d  # announced missions keep their keys


def test_a_silent_mission_config() -> None:
    cfg = _cfg("--timing", "slotted", "--slot-s", "1.5", "--clock-offset", "3:-0.2")
    d = cfg.to_dict()
    assert list(d) == [*FLAT_KEYS, "timing", "slot_s", "guard_s"]
    assert (d["timing"], d["slot_s"], d["guard_s"]) == ("slotted", 1.5, 0.25)
    assert d["clock_offset"] == ["3:-0.2"] and cfg.timing.slotted
    assert [type(f) for f in cfg.faults.faults] == [faults.ClockOffset]
    assert cfg.faults.faults[0].companion_args(3) == ("--clock-offset-s", "-0.2")
    assert cfg.faults.faults[0].companion_args(4) == ()
    for argv, match in (
        (("--timing", "slotted", "--slot-s", "0.4"), "twice the guard"),
        (("--timing", "slotted", "--guard-s", "-1"), "guard"),
    ):
        with pytest.raises(ValueError, match=match):
            _cfg(*argv)
    with pytest.raises(SystemExit):
        _cfg("--timing", "fast")
    # the timing faults need a silent mission, the others announced rounds
    # (the CLI checks the fault set while it builds the config, before anything starts)
    with pytest.raises(faults.FaultSpecError, match="--timing slotted"):
        _cfg("--clock-offset", "3:0.2")
    with pytest.raises(faults.FaultSpecError, match="--timing announced"):
        _cfg("--timing", "slotted", "--cut-mavlink", "3@2")
    assert list(MissionConfig().to_dict()) == FLAT_KEYS  # the defaults too
    assert d["autopilot"] == "ardupilot" and d["boot_order"] is None and d["rtl"] == []
    px4 = _cfg("--autopilot", "px4", "--rtl", "6@4", "--setpoint-loss", "3@2:0.8")
    assert px4.fleet.autopilot == "px4" and px4.fleet.personality().name == "px4"
    loss = next(f for f in px4.faults.faults if isinstance(f, faults.SetpointLoss))
    assert (loss.uav, loss.round, loss.seconds) == (3, 2, 0.8)


def test_parts_are_frozen_and_differing_seeds_are_shown() -> None:
    cfg = MissionConfig(plan=PlanConfig(seed=2), sensor=SensorConfig(seed=5))
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.network.run = "x"  # type: ignore[misc]
    d = cfg.to_dict()
    assert d["seed"] == 2 and d["sensor_seed"] == 5 and "faults_seed" in d
    assert NetworkConfig(gcs_udp=":14551").gcs_udp_address() == ("127.0.0.1", 14551)


def test_bad_fault_options_name_the_option() -> None:
    with pytest.raises(faults.FaultSpecError, match="--gcs-streams"):
        _cfg("--gcs-streams", "3@2:loud")
    with pytest.raises(faults.FaultSpecError, match="--boot-order"):
        _cfg("--boot-order", "vehicles-first")
    with pytest.raises(faults.FaultSpecError, match="--setpoint-loss"):
        _cfg("--setpoint-loss", "3@2:forever")
    with pytest.raises(faults.FaultSpecError, match="--cut-mavlink"):
        _cfg("--cut-mavlink", "3@2:later")
    with pytest.raises(faults.FaultSpecError, match="--restart-router"):
        _cfg("--restart-router", "2:100")
