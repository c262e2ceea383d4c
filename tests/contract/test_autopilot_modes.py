"""The pure mode tables (:mod:`protocol.autopilot_modes`) against the pymavlink dialect's enums,
and the codec's generic ``pack`` entry point."""

from __future__ import annotations

import pytest

from protocol import autopilot_modes as am
from protocol import mavlink as mav
from protocol.autopilot_modes import PX4_MODES, px4_custom_mode
from protocol.mavlink._dialect import mavlink2
from simhost.vehicle import PX4 as PX4Vehicle

pytestmark = pytest.mark.contract


def test_numbers_match_the_dialect() -> None:
    for name in (
        "MAV_AUTOPILOT_ARDUPILOTMEGA",
        "MAV_AUTOPILOT_INVALID",
        "MAV_AUTOPILOT_PX4",
        "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
        "MAV_MODE_FLAG_GUIDED_ENABLED",
        "MAV_MODE_FLAG_STABILIZE_ENABLED",
        "MAV_MODE_FLAG_MANUAL_INPUT_ENABLED",
        "MAV_MODE_FLAG_SAFETY_ARMED",
    ):
        assert getattr(am, name) == getattr(mavlink2, name), name
        assert getattr(mav, name) == getattr(mavlink2, name), name


def test_copter_modes_match_the_dialect() -> None:
    # ardupilotmega.xml's COPTER_MODE enum carries ArduCopter's numbers
    for name, number in am.COPTER_MODES.items():
        assert getattr(mavlink2, f"COPTER_MODE_{name}") == number, name


def test_pack_builds_any_message_and_refuses_unknown_names() -> None:
    enc = mav.MavEncoder(7, 1)
    packet = enc.pack("attitude", time_boot_ms=5, roll=0, pitch=0, yaw=0.5, rollspeed=0,
                      pitchspeed=0, yawspeed=0)  # fmt: skip
    (msg,) = mav.FrameParser().feed(packet)
    assert msg.get_type() == "ATTITUDE" and msg.yaw == 0.5 and msg.get_srcSystem() == 7
    with pytest.raises(ValueError, match="no message 'not_a_message'"):
        enc.pack("not_a_message")
    with pytest.raises(ValueError, match="ATTITUDE"):
        enc.pack("ATTITUDE")


def test_px4_modes_match_pymavlink() -> None:
    """pymavlink's own PX4 table (``mavutil.px4_map``: name -> (base_mode, main, sub)) names the
    same numbers, and the base modes it sends are the flags the simulated PX4 reports."""
    from pymavlink import mavutil

    p = PX4Vehicle()
    auto = ("LOITER", "MISSION", "RTL", "LAND", "TAKEOFF")
    ours = {**{n: f"AUTO.{n}" for n in auto}, "FOLLOWME": "AUTO.FOLLOW_TARGET"}
    for name, (base, main, sub) in mavutil.px4_map.items():
        if name == "RTGS":  # deprecated, not in PX4 any more
            continue
        custom = px4_custom_mode(main, sub)
        assert PX4_MODES[ours.get(name, name)] == custom, name
        flags = p.base_mode(custom, armed=False)
        if name != "POSCTL":  # PX4 reports POSCTL with GUIDED too ("TODO: is POSCTL GUIDED?")
            assert flags == base, (name, flags, base)
