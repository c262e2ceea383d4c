"""The companion's altitude rule (:class:`companion.autopilot.AltitudeRule`), fed synthetic
EXTENDED_SYS_STATE and LOCAL_POSITION_NED samples of a climb: which altitude it holds, when it
allows a target, and what it refuses."""

from __future__ import annotations

import math

import pytest

from companion.autopilot import AltitudeRule
from companion.autopilot.altitude import AltitudeRefused

pytestmark = pytest.mark.unit

ON_GROUND, IN_AIR, TAKEOFF = 1, 2, 3


def climb(rule: AltitudeRule, t0: float, to_m: float, rate_mps: float, hz: float = 10.0) -> float:
    """Feed a constant-rate climb from the rule's altitude (or 0) to ``to_m``; the end time."""
    alt = rule.altitude_m or 0.0
    t = t0
    while alt < to_m:
        alt = min(to_m, alt + rate_mps / hz)
        t += 1.0 / hz
        rule.on_position(t, -alt, -rate_mps if alt < to_m else 0.0)
    return t


def hover(rule: AltitudeRule, t0: float, alt_m: float, seconds: float, hz: float = 10.0) -> float:
    t = t0
    for _ in range(round(seconds * hz)):
        t += 1.0 / hz
        rule.on_position(t, -alt_m, 0.0)
    return t


def test_started_before_takeoff_waits_through_the_climb_and_takes_the_settled_altitude() -> None:
    rule = AltitudeRule()
    assert "no EXTENDED_SYS_STATE" in (rule.readiness() or "")
    rule.on_landed_state(ON_GROUND)
    t = hover(rule, 0.0, 0.0, 2.0)
    assert "not airborne (landed state ON_GROUND)" in (rule.readiness() or "")
    rule.on_landed_state(IN_AIR)
    t = climb(rule, t, 10.0, 3.0)  # every altitude of the climb would have been the old bug
    assert rule.hold_altitude_m() is None and "settle" in (rule.readiness() or "")
    t = hover(rule, t, 10.0, 0.5)
    assert rule.hold_altitude_m() is None  # not settled for a full second yet
    hover(rule, t, 10.0, 0.6)
    assert rule.hold_altitude_m() == 10.0 and rule.source == "settled"
    assert rule.readiness() is None
    rule.gate(-10.0)


def test_configured_beats_announced_beats_settled() -> None:
    rule = AltitudeRule()
    rule.on_landed_state(IN_AIR)
    hover(rule, 0.0, 9.93, 1.2)
    assert (rule.hold_altitude_m(), rule.source) == (9.93, "settled")
    assert rule.announce(10.0) is None
    assert (rule.hold_altitude_m(), rule.source) == (10.0, "announced")
    rule = AltitudeRule(configured_m=12.0)
    rule.on_landed_state(IN_AIR)
    assert rule.announce(10.0) is None
    assert (rule.hold_altitude_m(), rule.source) == (12.0, "configured")
    assert rule.readiness() is None  # a given altitude needs no settling, only airborne


def test_takeoff_and_landing_states_are_not_airborne() -> None:
    rule = AltitudeRule(configured_m=10.0)
    rule.on_landed_state(TAKEOFF)
    hover(rule, 0.0, 10.0, 2.0)
    assert "landed state TAKEOFF" in (rule.readiness() or "")
    with pytest.raises(AltitudeRefused, match="TAKEOFF"):
        rule.gate(-10.0)
    rule.on_landed_state(4)
    assert "LANDING" in (rule.readiness() or "")


def test_a_climb_that_wobbles_is_not_settled_and_landing_forgets_the_altitude() -> None:
    rule = AltitudeRule()
    rule.on_landed_state(IN_AIR)
    t = 0.0
    for i in range(30):  # +-0.15 m oscillation at zero reported vz: outside the 0.1 m band
        t += 0.1
        rule.on_position(t, -(10.0 + (0.15 if i % 10 < 5 else -0.15)), 0.0)
    assert rule.settled_m is None
    hover(rule, t, 10.0, 1.2)
    assert rule.settled_m == 10.0
    rule.on_landed_state(ON_GROUND)
    assert rule.settled_m is None and rule.hold_altitude_m() is None


def test_the_floor_refuses_low_altitudes_from_every_source() -> None:
    with pytest.raises(AltitudeRefused, match="below the floor of 2 m"):
        AltitudeRule(configured_m=1.5)
    rule = AltitudeRule(min_altitude_m=3.0)
    rule.on_landed_state(IN_AIR)
    assert "below the floor of 3 m" in (rule.announce(2.5) or "")
    assert rule.announced_m is None
    hover(rule, 0.0, 1.0, 1.5)  # a vehicle that settled too low
    assert rule.hold_altitude_m() == 1.0
    assert "below the floor of 3 m" in (rule.readiness() or "")
    rule.announce(10.0)
    rule.gate(-10.0)
    for bad in (-2.9, -0.0, math.nan):
        with pytest.raises(AltitudeRefused):
            rule.gate(bad)


def test_home_is_known_only_after_a_finite_home_position() -> None:
    """PX4's ground is HOME_POSITION.z: until one arrives the rule says so (the companion sends
    no setpoint then), and a non-finite z is not taken."""
    rule = AltitudeRule(configured_m=10.0)
    assert not rule.home_known and rule.ground_down_m == 0.0
    rule.on_home(math.nan)
    assert not rule.home_known and rule.ground_down_m == 0.0
    rule.on_home(-1.286)  # EKF2's origin 1.286 m below the ground
    assert rule.home_known and rule.down_of(10.0) == pytest.approx(-11.286)
