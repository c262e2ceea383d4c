"""Autopilot personalities on both sides: the companion's (:mod:`companion.autopilot`) and the
simulated vehicles' (:mod:`simhost.vehicle`). Rules and tables are checked against ArduCopter's
documented numbers; the behaviour over real sockets is in tests/integration."""

from __future__ import annotations

import math

import pytest

from companion.autopilot import AUTOPILOTS, ArduPilot, Autopilot, get_autopilot
from companion.cli import build_parser, config_from_args
from protocol import mavlink as mav
from protocol.autopilot_modes import COPTER_MODES, decode_mode_name
from simhost.vehicle import PERSONALITIES, ArduCopter, get_personality

pytestmark = pytest.mark.unit


# ---- companion side ----------------------------------------------------------------------------


def test_registry_names_match_on_both_sides() -> None:
    assert set(AUTOPILOTS) == set(PERSONALITIES) == {"ardupilot"}
    assert isinstance(get_autopilot("ardupilot"), ArduPilot)
    assert isinstance(get_personality("ardupilot"), ArduCopter)
    with pytest.raises(ValueError, match="ardupilot"):
        get_autopilot("betaflight")
    with pytest.raises(ValueError, match="ardupilot"):
        get_personality("betaflight")


def test_ardupilot_modes_encode_and_decode() -> None:
    ap = ArduPilot()
    assert ap.mode_number("guided") == 4 and ap.mode_number("BRAKE") == 17
    with pytest.raises(ValueError, match="unknown ardupilot mode 'OFFBOARD'"):
        ap.mode_number("OFFBOARD")
    assert ap.mode_name(217, 4) == "GUIDED"
    assert ap.mode_name(81, 0) == "STABILIZE"
    assert ap.mode_name(81, 99) == "MODE_99"
    assert ap.mode_name(0, 4) == "BASE_0"  # custom mode flag not set


def test_ardupilot_readiness_wants_armed_guided_with_a_position() -> None:
    r = ArduPilot().readiness
    assert r(True, True, "GUIDED", True) == ("idle", None)
    assert r(True, True, "LOITER", True) == (
        "waiting_guided",
        "vehicle in mode LOITER, targets are sent only in GUIDED",
    )
    assert r(True, False, "GUIDED", True) == (
        "waiting_guided",
        "vehicle disarmed, targets are sent only while armed in GUIDED",
    )
    assert r(False, True, "GUIDED", True)[0] == "waiting_vehicle"
    assert r(True, True, "GUIDED", False) == (
        "waiting_vehicle",
        "no LOCAL_POSITION_NED from the vehicle yet",
    )
    assert r(True, True, None, True)[0] == "waiting_guided"


def test_altitude_rule_configured_or_the_altitude_when_ready() -> None:
    ap = ArduPilot()
    assert ap.hold_down_m(12.5, -3.0) == -12.5
    assert ap.hold_down_m(None, -3.0) == -3.0


def test_ardupilot_streams_nothing_before_guided() -> None:
    ap = ArduPilot()
    assert ap.streams_before_offboard is False
    assert ap.pre_offboard_target((1.0, 2.0, -3.0), 10.0) is None


class _Prestreaming(ArduPilot):
    """An autopilot that needs setpoints before its offboard mode (as PX4 does)."""

    name = "prestreaming"
    streams_before_offboard = True


def test_pre_offboard_hook_holds_the_position_at_the_hold_altitude() -> None:
    ap: Autopilot = _Prestreaming()
    assert ap.pre_offboard_target((1.0, 2.0, -3.0), 10.0) == (1.0, 2.0, -10.0)
    assert ap.pre_offboard_target((1.0, 2.0, -3.0), None) == (1.0, 2.0, -3.0)
    assert ap.pre_offboard_target(None, 10.0) is None
    assert ap.pre_offboard_target((math.nan, 2.0, -3.0), 10.0) is None


def test_cli_autopilot_choice() -> None:
    base = ["--uav", "3", "--mavlink", "tcp:127.0.0.1:1", "--run", "r", "--zenoh-connect", "x"]
    cfg = config_from_args(build_parser().parse_args(base))
    assert isinstance(cfg.autopilot, ArduPilot)
    cfg = config_from_args(build_parser().parse_args([*base, "--autopilot", "ardupilot"]))
    assert cfg.autopilot.name == "ardupilot"
    with pytest.raises(SystemExit):
        build_parser().parse_args([*base, "--autopilot", "nope"])


# ---- simulator side ----------------------------------------------------------------------------


def test_arducopter_heartbeat_fields() -> None:
    p = ArduCopter()
    assert (p.mav_type, p.mav_autopilot) == (2, 3)
    assert p.initial_custom_mode == 0 and p.mode_name(0) == "STABILIZE"
    assert p.base_mode(COPTER_MODES["STABILIZE"], armed=False) == 81
    assert p.base_mode(COPTER_MODES["GUIDED"], armed=True) == 217
    assert p.base_mode(COPTER_MODES["GUIDED"], armed=False) == 89
    assert p.base_mode(COPTER_MODES["LOITER"], armed=True) == 209
    for m in ("AUTO", "RTL", "LAND", "SMART_RTL"):
        assert p.base_mode(COPTER_MODES[m], armed=False) & mav.MAV_MODE_FLAG_GUIDED_ENABLED
    assert (p.system_status(False), p.system_status(True)) == (3, 4)
    assert p.flight_sw_version == 0x04050000
    # what a client decodes from these fields is the simulator's own name for the mode
    for name, number in COPTER_MODES.items():
        assert decode_mode_name(p.mav_autopilot, p.base_mode(number, True), number) == name


def test_arducopter_rules() -> None:
    p = ArduCopter()
    ok, failed = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_FAILED
    assert p.check_mode(4) == ok and p.check_mode(42) == failed
    assert p.follows_targets(4) and not p.follows_targets(5)
    assert p.accepts_target(4, armed=True) and not p.accepts_target(4, armed=False)
    assert p.check_arm(airborne=False, force=False) == ok
    assert p.check_disarm(airborne=True, force=False) == failed
    assert p.check_disarm(airborne=True, force=True) == ok
    assert p.check_disarm(airborne=False, force=False) == ok
    kw = {"altitude_m": 10.0, "max_altitude_m": 100.0}
    assert p.check_takeoff(armed=True, custom_mode=4, **kw) == ok
    assert p.check_takeoff(armed=False, custom_mode=4, **kw) == failed
    assert p.check_takeoff(armed=True, custom_mode=5, **kw) == failed
    for alt in (0.0, -1.0, 101.0, math.nan, math.inf):
        assert (
            p.check_takeoff(armed=True, custom_mode=4, altitude_m=alt, max_altitude_m=100.0)
            == failed
        )
    assert p.mode_of_command((1.0, 4.0, 0, 0, 0, 0, 0)) == 4
    assert p.mode_of_command((0.0, 4.0, 0, 0, 0, 0, 0)) is None
    assert p.takeoff_altitude_m((0, 0, 0, 0, 0, 0, 12.0), 584.0) == 12.0


def test_arducopter_streams_and_groups() -> None:
    p = ArduCopter()
    assert p.stream_rates_hz[mav.MSG_ID_LOCAL_POSITION_NED] == 4.0
    assert p.stream_rates_hz[mav.MSG_ID_HEARTBEAT] == 1.0
    assert p.stream_rates_hz[mav.MSG_ID_POSITION_TARGET_LOCAL_NED] == 0.0
    groups = p.data_stream_groups
    assert set(groups[0]) == set(groups[2]) | set(groups[6]) | set(groups[10])
    assert set(groups[0]) <= set(p.stream_rates_hz)


class _Recorder:
    """Stands in for the GCS link to see the calls a preparation step makes (pure check)."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[object, ...], dict[str, object]]] = []

    def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
        def call(*args: object, **kw: object) -> int:
            self.calls.append((name, args, kw))
            return 0

        return call


def test_arducopter_preparation_is_guided_arm_takeoff() -> None:
    steps = ArduCopter().prepare_steps(12.0, 3.0)
    assert [s.what for s in steps] == ["GUIDED", "arm", "takeoff"]
    rec = _Recorder()
    assert [s.run(rec) for s in steps] == [0, 0, 0]  # type: ignore[arg-type]
    assert rec.calls == [
        ("set_mode", ("GUIDED",), {"timeout_s": 3.0}),
        ("arm", (), {"timeout_s": 3.0}),
        ("takeoff", (12.0,), {"timeout_s": 3.0}),
    ]
