"""The SITL backend's pure parts: ArduPilot's flat earth, homes on the 1e-7 degree grid, the
hold trim, the backend interface, the SITL command line (no process is started here)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.hold_trim import DEADBAND_M, MAX_TRIM_M, HoldTrim
from simhost.backends import backends
from simhost.sitl.backend import VehicleBackend
from simhost.sitl.fleet import SitlFleet, snap_to_e7
from simhost.sitl.geodesy import LOCATION_SCALING_FACTOR, GeoOrigin
from simhost.sitl.process import SitlSpec

pytestmark = pytest.mark.unit


def test_formation_xy_round_trips_through_latlon() -> None:
    geo = GeoOrigin()
    for x, y in [(0.0, 0.0), (100.0, 0.0), (-76.6, 64.3), (12.345, -98.7)]:
        lat, lon = geo.latlon_of_xy(x, y)
        back = geo.xy_of_latlon_e7(lat * 1e7, lon * 1e7)
        assert np.allclose(back, (x, y), atol=1e-6), (x, y, back)


def test_one_degE7_step_north_is_arduPilots_scaling() -> None:
    geo = GeoOrigin()
    e, n = geo.xy_of_latlon_e7(geo.lat_e7 + 1, geo.lon_e7)
    assert e == 0.0 and n == pytest.approx(LOCATION_SCALING_FACTOR)


def test_homes_snap_to_the_degE7_grid_within_a_centimetre() -> None:
    geo = GeoOrigin()
    for xy in [(3.3, 4.4), (100.0, 0.0), (-50.1, 20.2)]:
        s = snap_to_e7(geo, xy)
        assert np.hypot(*(s - np.asarray(xy))) < 0.008
        lat, lon = geo.latlon_of_xy(*s)
        assert abs(lat * 1e7 - round(lat * 1e7)) < 1e-3 and abs(lon * 1e7 - round(lon * 1e7)) < 1e-3


def test_sitl_command_line_ports() -> None:
    spec = SitlSpec(Path("/x/arducopter"), Path("/tmp/w"), 3, 4, 40030, "1,2,3,0", speedup=2)
    cmd = spec.command()
    assert cmd[cmd.index("--base-port") + 1] == "40030"
    assert cmd.index("--base-port") < cmd.index("-I")  # SERIAL0 = B exactly only then
    assert cmd[cmd.index("--rc-in-port") + 1] == "40034"
    assert cmd[cmd.index("--sysid") + 1] == "4" and cmd[cmd.index("--speedup") + 1] == "2"
    assert cmd[cmd.index("--serial0") + 1] == "tcp:0"  # no :wait


def test_hold_trim_moves_the_estimate_onto_the_point_and_stays_bounded() -> None:
    trim, t = HoldTrim(), 0.0
    offset = np.array([0.02, -0.015])  # the autopilot rests this far off what it is sent
    for _ in range(40):
        for _ in range(20):
            t += 0.1
            est = np.array(trim.trim) + offset  # rests at (sent = intended + trim) + offset
            trim.observe(t, float(est[0]), float(est[1]), 0.01)
        trim.step(t, (0.0, 0.0))
    assert np.hypot(*(np.array(trim.trim) + offset)) < DEADBAND_M
    assert np.hypot(*trim.trim) <= MAX_TRIM_M
    moving = HoldTrim()
    for i in range(20):
        moving.observe(i * 0.1, 0.05, 0.0, 0.5)  # not at rest: no step
    assert moving.step(2.0, (0.0, 0.0)) is None


def test_sitl_fleet_implements_the_backend_interface() -> None:
    assert backends()["sitl"] is SitlFleet
    for name in [n for n in dir(VehicleBackend) if not n.startswith("_")] + list(
        VehicleBackend.__annotations__
    ):
        instance_attrs = {"personality", "speedup", "timings", "vehicles", "name"}
        assert hasattr(SitlFleet, name) or name in instance_attrs, name


def _sitl_mission_cfg(tmp_path: Path, *argv: str) -> Any:
    import argparse

    from simhost import mission_cli

    binary = tmp_path / "arducopter"
    binary.write_text("#!/bin/sh\n")
    binary.chmod(0o755)
    p = argparse.ArgumentParser()
    mission_cli.add_arguments(p)
    args = p.parse_args(["--vehicles", "sitl", "--sitl-binary", str(binary), *argv])
    return mission_cli.config_from_args(args)


def test_sitl_predict_companions_fuse_with_the_frame_noise(tmp_path: Path) -> None:
    """On SITL a noise-free predict mission's companions run the fused estimator with the
    frame noise of simhost.sitl.config.FRAME_NOISE; a noisy one keeps its own bearing noise;
    --sitl-predict-step and probe missions keep the plain step (no noise args)."""
    from simhost.mission.noise import companion_noise_args
    from simhost.sitl.config import FRAME_NOISE

    def arg(args: tuple[str, ...], name: str) -> str:
        return args[args.index(name) + 1]

    cfg = _sitl_mission_cfg(tmp_path)
    assert not cfg.noisy
    args = companion_noise_args(cfg)
    assert float(arg(args, "--noise-deg")) == FRAME_NOISE.noise_deg
    assert float(arg(args, "--hover-error-m")) == FRAME_NOISE.hover_m
    assert float(arg(args, "--odometry-drift-m-per-round")) == FRAME_NOISE.drift_m_per_round
    assert cfg.to_dict()["sitl_frame_noise"]["hover_m"] == FRAME_NOISE.hover_m
    noisy = companion_noise_args(_sitl_mission_cfg(tmp_path, "--noise-deg", "0.1"))
    assert float(arg(noisy, "--noise-deg")) == 0.1
    assert float(arg(noisy, "--hover-error-m")) == FRAME_NOISE.hover_m
    assert companion_noise_args(_sitl_mission_cfg(tmp_path, "--sitl-predict-step")) == ()
    probe = _sitl_mission_cfg(tmp_path, "--explore", "probe")
    assert companion_noise_args(probe) == ()


def test_sitl_companions_wait_for_arducopter_to_settle_on_a_probe(tmp_path: Path) -> None:
    from simhost.sitl.config import SITL_PROBE_TIMEOUT_S

    args = _sitl_mission_cfg(tmp_path, "--sitl-speedup", "2").fleet.sitl.companion_args()
    assert float(args[args.index("--probe-timeout-s") + 1]) == SITL_PROBE_TIMEOUT_S / 2


def test_sitl_final_hold_option(tmp_path: Path) -> None:
    assert _sitl_mission_cfg(tmp_path).fleet.sitl.final_hold_s == 0.0
    cfg = _sitl_mission_cfg(tmp_path, "--sitl-final-hold-s", "10")
    assert cfg.fleet.sitl.final_hold_s == 10.0 and cfg.to_dict()["sitl_final_hold_s"] == 10.0
    with pytest.raises(ValueError, match="--sitl-final-hold-s"):
        _sitl_mission_cfg(tmp_path, "--sitl-final-hold-s", "-1")


def test_a_sitl_probe_mission_searches_a_smaller_grid_and_waits_for_its_probes(
    tmp_path: Path,
) -> None:
    """Each probe on ArduCopter is a hop and its settling (SITL_PROBE_S): a SITL probe mission
    takes SITL_PROBE_SEARCH unless told otherwise, and its round timeout covers every probe of a
    round; the built-in vehicles keep the paper's search."""
    import argparse

    from companion.peje.params import SearchParams
    from simhost import mission_cli
    from simhost.sitl.config import SITL_PROBE_S, SITL_PROBE_SEARCH, SITL_ROUND_TIMEOUT_S

    probe = _sitl_mission_cfg(tmp_path, "--explore", "probe", "--sitl-speedup", "3")
    s = SearchParams(**dict(probe.plan.search))
    assert (s.w, s.h, s.n_inter) == (SITL_PROBE_SEARCH.w, SITL_PROBE_SEARCH.h, 3)
    n_probes = s.n_inter * (s.w + 1) * (s.h + 1)
    expected_s = (SITL_ROUND_TIMEOUT_S + n_probes * SITL_PROBE_S) / 3 + 10.0
    assert probe.conductor.round_timeout_s == pytest.approx(expected_s)
    given = _sitl_mission_cfg(tmp_path, "--explore", "probe", "--n-inter", "2", "--grid-w", "4")
    assert dict(given.plan.search) == {"w": 4, "h": 2, "n_inter": 2}
    assert _sitl_mission_cfg(tmp_path).plan.search == ()  # predict: no probes
    p = argparse.ArgumentParser()
    mission_cli.add_arguments(p)
    assert mission_cli.config_from_args(p.parse_args(["--explore", "probe"])).plan.search == ()
    with pytest.raises(ValueError, match="--grid-h 3: must be an even integer"):
        _sitl_mission_cfg(tmp_path, "--grid-h", "3")
