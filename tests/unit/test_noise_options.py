"""The noisy-mission options of ``emcon-simhost mission`` / ``plan`` / ``emcon-companion``:
what they configure, and the errors that name a wrong one (degrees at the edge, radians in)."""

from __future__ import annotations

import argparse
import math

import pytest

from companion.cli import build_parser as companion_parser
from companion.cli import config_from_args as companion_config
from protocol.geometry import PAPER_FORMATION
from simhost import mission_cli
from simhost.mission.noise import companion_noise_args
from simhost.planner import noise_cli
from simhost.sensor import SNAPSHOT_INTERVAL_S

pytestmark = pytest.mark.unit


def _mission(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    mission_cli.add_arguments(p)
    return p.parse_args(list(argv))


def test_mission_noise_options_reach_sensor_fleet_plan_and_companions() -> None:
    cfg = mission_cli.config_from_args(
        _mission(
            "--noise-deg",
            "0.5",
            "--snapshots",
            "4",
            "--heading-drift-deg-s",
            "2",
            "--hover-error-m",
            "0.05",
            "--odometry-drift-m-per-round",
            "0.01",
            "--seed",
            "7",
        )
    )
    assert cfg.noisy and cfg.sensor.snapshots == 4
    assert cfg.sensor.heading_drift_deg == pytest.approx(2 * SNAPSHOT_INTERVAL_S)
    assert not cfg.sensor.model().random_heading
    spec = cfg.noise_spec()
    assert spec.noise_std_rad == pytest.approx(math.radians(0.5)) and spec.snapshots == 4
    assert spec.hover_std_m == 0.05 and spec.odometry_drift_m == 0.01 and spec.sensor_seed == 7
    args = companion_noise_args(cfg)
    assert args[args.index("--snapshots") + 1] == "4"
    assert args[args.index("--hover-error-m") + 1] == "0.05"
    d = cfg.to_dict()
    assert d["snapshots"] == 4 and d["hover_error_m"] == 0.05


def test_noise_free_mission_keeps_its_config_keys_and_companion_args() -> None:
    cfg = mission_cli.config_from_args(_mission())
    assert not cfg.noisy and cfg.noise_spec() is None and companion_noise_args(cfg) == ()
    assert "snapshots" not in cfg.to_dict() and "hover_error_m" not in cfg.to_dict()
    assert cfg.sensor.model().random_heading


@pytest.mark.parametrize(
    "argv",
    [
        ("--snapshots", "3"),
        ("--hover-error-m", "0.1"),
        ("--odometry-drift-m-per-round", "0.1"),
        ("--noise-deg", "0.1", "--heading-drift-deg", "1", "--heading-drift-deg-s", "1"),
        ("--noise-deg", "0.1", "--hover-error-m", "0.1", "--timing", "slotted"),
    ],
)
def test_bad_noise_options_are_named(argv: tuple[str, ...]) -> None:
    with pytest.raises(ValueError, match="--"):
        mission_cli.config_from_args(_mission(*argv))


def test_plan_takes_the_same_options() -> None:
    p = argparse.ArgumentParser()
    noise_cli.add_noise_arguments(p)
    spec = noise_cli.noise_from_args(
        p.parse_args(
            [
                "--noise-deg",
                "1",
                "--heading-drift-deg-s",
                "0.5",
                "--odometry-drift-m-per-round",
                "0.02",
            ]
        )
    )
    assert spec is not None and spec.odometry_drift_m == 0.02
    assert spec.heading_drift_rad == pytest.approx(math.radians(0.5 * SNAPSHOT_INTERVAL_S))
    assert spec.mission_config(PAPER_FORMATION, True).odometry_drift_m == 0.02
    with pytest.raises(ValueError, match="--odometry-drift-m-per-round"):
        noise_cli.noise_from_args(p.parse_args(["--odometry-drift-m-per-round", "0.02"]))


def test_companion_noise_options() -> None:
    base = ["--uav", "3", "--mavlink", "tcp:127.0.0.1:5790", "--run", "r"]
    base += ["--zenoh-connect", "tcp/127.0.0.1:7447"]
    cfg = companion_config(
        companion_parser().parse_args([*base, "--noise-deg", "0.5", "--snapshots", "2"])
    )
    assert cfg.noise is not None and cfg.noise.snapshots == 2
    assert cfg.bearing_noise_std_rad == pytest.approx(math.radians(0.5))  # identification
    plain = companion_config(companion_parser().parse_args(base))
    assert plain.noise is None and plain.bearing_noise_std_rad == 0.0
    with pytest.raises(ValueError, match="--snapshots"):
        companion_config(companion_parser().parse_args([*base, "--snapshots", "2"]))
