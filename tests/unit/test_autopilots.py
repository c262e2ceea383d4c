"""Autopilot personalities on both sides: the companion's (:mod:`companion.autopilot`) and the
simulated vehicles' (:mod:`simhost.vehicle`). Rules and tables are checked against ArduCopter's
and PX4's documented numbers (and pymavlink's PX4 mode table); the behaviour over real sockets is
in tests/integration."""

from __future__ import annotations

import math

import pytest

from companion.autopilot import (
    AUTOPILOTS,
    PX4,
    ArduPilot,
    Autopilot,
    autopilot_for_heartbeat,
    get_autopilot,
)
from companion.cli import build_parser, config_from_args
from protocol import mavlink as mav
from protocol.autopilot_modes import COPTER_MODES, PX4_MODES, decode_mode_name, px4_custom_mode
from simhost.vehicle import PERSONALITIES, ArduCopter, get_personality
from simhost.vehicle import PX4 as PX4Vehicle

pytestmark = pytest.mark.unit


# ---- companion side ----------------------------------------------------------------------------


def test_registry_names_match_on_both_sides() -> None:
    assert set(AUTOPILOTS) == set(PERSONALITIES) == {"ardupilot", "px4"}
    assert isinstance(get_autopilot("ardupilot"), ArduPilot)
    assert isinstance(get_personality("ardupilot"), ArduCopter)
    assert isinstance(get_autopilot("px4"), PX4)
    assert isinstance(get_personality("px4"), PX4Vehicle)
    for name in AUTOPILOTS:  # the two sides agree on the HEARTBEAT.autopilot of each name
        assert get_autopilot(name).mav_autopilot == get_personality(name).mav_autopilot
    assert isinstance(autopilot_for_heartbeat(3), ArduPilot)
    assert isinstance(autopilot_for_heartbeat(12), PX4)
    assert autopilot_for_heartbeat(0) is None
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
    # narrowed to GUIDED now that PX4 has its own personality
    assert r(True, True, "OFFBOARD", True)[0] == "waiting_guided"
    for mode in ("RTL", "LAND", "SMART_RTL"):
        state, why = r(True, True, mode, True)
        assert state == "failsafe" and mode in why


def test_px4_readiness_wants_armed_offboard_and_stops_on_return_or_land() -> None:
    r = PX4().readiness
    assert r(True, True, "OFFBOARD", True) == ("idle", None)
    assert r(True, True, "GUIDED", True)[0] == "waiting_guided"
    assert r(True, True, "AUTO.LOITER", True) == (
        "waiting_guided",
        "vehicle in mode AUTO.LOITER, targets are sent only in OFFBOARD",
    )
    assert r(True, False, "OFFBOARD", True)[0] == "waiting_guided"
    for mode in ("AUTO.RTL", "AUTO.LAND", "AUTO.PRECLAND", "TERMINATION"):
        state, why = r(True, True, mode, True)
        assert state == "failsafe" and mode in why and "OFFBOARD" in why
    px4 = PX4()
    assert px4.streams_before_offboard and px4.stream_rate_hz > 2.0  # PX4 needs > 2 Hz
    assert px4.mode_number("offboard") == 6 << 16
    assert px4.mode_number("AUTO.LOITER") == 4 << 16 | 3 << 24
    assert px4.mode_name(157, 6 << 16) == "OFFBOARD"
    assert px4.mode_name(157, 4 << 16 | 5 << 24) == "AUTO.RTL"
    with pytest.raises(ValueError, match="unknown px4 mode 'GUIDED'"):
        px4.mode_number("GUIDED")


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
    assert cfg.autopilot is None  # auto: from the vehicle's heartbeat
    assert cfg.stream_rate_hz is None and cfg.min_altitude_m == 2.0
    cfg = config_from_args(build_parser().parse_args([*base, "--autopilot", "ardupilot"]))
    assert isinstance(cfg.autopilot, ArduPilot) and cfg.autopilot.name == "ardupilot"
    cfg = config_from_args(build_parser().parse_args([*base, "--autopilot", "px4"]))
    assert isinstance(cfg.autopilot, PX4)
    cfg = config_from_args(build_parser().parse_args([*base, "--autopilot", "auto"]))
    assert cfg.autopilot is None
    with pytest.raises(SystemExit):
        build_parser().parse_args([*base, "--autopilot", "nope"])
    bad = build_parser().parse_args([*base, "--altitude-m", "1.5"])
    with pytest.raises(ValueError, match="below min_altitude_m"):
        config_from_args(bad)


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
    assert p.mode_params("loiter") == (5, None)
    assert (p.offboard_mode, p.hold_mode, p.rtl_mode, p.land_mode) == (
        "GUIDED", "LOITER", "RTL", "LAND",
    )  # fmt: skip
    assert p.set_mode_ack_command == mav.MSG_ID_SET_MODE
    assert p.landed_state(False, 4) == 1 and p.landed_state(True, 4) == 2


def test_arducopter_streams_and_groups() -> None:
    p = ArduCopter()
    assert p.stream_rates_hz[mav.MSG_ID_LOCAL_POSITION_NED] == 4.0
    assert p.stream_rates_hz[mav.MSG_ID_HEARTBEAT] == 1.0
    assert p.stream_rates_hz[mav.MSG_ID_POSITION_TARGET_LOCAL_NED] == 0.0
    groups = p.data_stream_groups
    assert set(groups[0]) == set().union(*(groups[g] for g in (2, 6, 10, 11, 12)))
    assert set(groups[0]) <= set(p.stream_rates_hz)
    assert mav.MSG_ID_GPS_RAW_INT in groups[2] and groups[11] == (mav.MSG_ID_VFR_HUD,)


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


# ---- PX4 on the simulator side -----------------------------------------------------------------


def test_px4_custom_modes_pack_main_and_sub_mode() -> None:
    assert PX4_MODES["OFFBOARD"] == px4_custom_mode(6) == 0x00060000
    assert PX4_MODES["POSCTL"] == 0x00030000
    for sub, name in ((2, "TAKEOFF"), (3, "LOITER"), (4, "MISSION"), (5, "RTL"), (6, "LAND")):
        assert PX4_MODES[f"AUTO.{name}"] == 4 << 16 | sub << 24
    assert decode_mode_name(12, 157, PX4_MODES["AUTO.TAKEOFF"]) == "AUTO.TAKEOFF"
    assert decode_mode_name(12, 157, 4 << 16 | 77 << 24) == "AUTO.77"
    assert decode_mode_name(12, 157, 42 << 16) == f"PX4_{42 << 16}"


def test_px4_heartbeat_and_acks() -> None:
    p = PX4Vehicle()
    assert (p.mav_type, p.mav_autopilot) == (2, 12)
    assert p.mode_name(p.initial_custom_mode) == "AUTO.LOITER"
    assert p.base_mode(PX4_MODES["OFFBOARD"], armed=True) == 157  # 128 | 29
    assert p.base_mode(PX4_MODES["AUTO.LOITER"], armed=False) == 29
    assert p.base_mode(PX4_MODES["POSCTL"], armed=False) == 89
    assert p.base_mode(PX4_MODES["MANUAL"], armed=True) == 209
    for name, number in PX4_MODES.items():
        assert decode_mode_name(12, p.base_mode(number, True), number) == name
    tr, ok = mav.MAV_RESULT_TEMPORARILY_REJECTED, mav.MAV_RESULT_ACCEPTED
    assert p.check_mode(PX4_MODES["POSCTL"]) == ok
    assert p.check_mode(PX4_MODES["AUTO.READY"]) == tr  # "Unsupported auto mode"
    assert p.check_mode(42 << 16) == tr
    assert p.check_disarm(airborne=True, force=False) == tr
    assert p.check_disarm(airborne=True, force=True) == ok
    kw = {"altitude_m": 10.0, "max_altitude_m": 100.0}
    assert p.check_takeoff(armed=False, custom_mode=PX4_MODES["AUTO.LOITER"], **kw) == tr
    assert p.check_takeoff(armed=True, custom_mode=PX4_MODES["AUTO.LOITER"], **kw) == ok
    assert p.set_mode_ack_command == mav.MAV_CMD_DO_SET_MODE  # SET_MODE becomes DO_SET_MODE
    assert p.data_stream_groups == {}  # REQUEST_DATA_STREAM is ignored


def test_px4_command_parameters() -> None:
    p = PX4Vehicle()
    custom = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert p.mode_of_command((custom, 6, 0, 0, 0, 0, 0)) == PX4_MODES["OFFBOARD"]
    assert p.mode_of_command((custom, 6, 3, 0, 0, 0, 0)) == PX4_MODES["OFFBOARD"]  # sub ignored
    assert p.mode_of_command((custom, 4, 5, 0, 0, 0, 0)) == PX4_MODES["AUTO.RTL"]
    assert p.mode_of_command((custom, 4, 0, 0, 0, 0, 0)) == PX4_MODES["AUTO.MISSION"]
    assert p.mode_of_command((64 | 8, 0, 0, 0, 0, 0, 0)) == PX4_MODES["POSCTL"]  # base mode only
    assert p.mode_of_command((4, 0, 0, 0, 0, 0, 0)) == PX4_MODES["AUTO.MISSION"]
    assert p.mode_of_command((0, 0, 0, 0, 0, 0, 0)) is None
    # NAV_TAKEOFF param7 is AMSL on PX4; NaN: MIS_TAKEOFF_ALT (2.5 m)
    assert p.takeoff_altitude_m((0, 0, 0, 0, 0, 0, 594.0), 584.0) == 10.0
    assert p.takeoff_altitude_m((0, 0, 0, 0, 0, 0, math.nan), 584.0) == 2.5
    assert p.mode_params("offboard") == (6, None)
    assert p.mode_params("AUTO.LOITER") == (4, 3)
    with pytest.raises(ValueError, match="unknown PX4 mode 'GUIDED'"):
        p.mode_params("GUIDED")
    assert p.landed_state(True, PX4_MODES["AUTO.TAKEOFF"]) == 3
    assert p.landed_state(True, PX4_MODES["AUTO.LAND"]) == 4
    assert p.landed_state(True, PX4_MODES["OFFBOARD"]) == 2
    assert p.landed_state(False, PX4_MODES["OFFBOARD"]) == 1


def test_px4_preparation_is_arm_takeoff_hover_offboard() -> None:
    steps = PX4Vehicle().prepare_steps(10.0, 3.0)
    assert [s.what for s in steps] == [
        "arm", "takeoff", "hover", "OFFBOARD (after the companion's setpoints)",
    ]  # fmt: skip
