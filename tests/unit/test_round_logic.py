"""Round bookkeeping, readiness and the target gate (pure)."""

from __future__ import annotations

import math

import pytest

from companion.autopilot import ArduPilot
from companion.round_logic import (
    RefusedTarget,
    Role,
    RoundBook,
    check_probe_reply,
    check_target,
    local_xy_of_ned,
    role_in,
    target_ned,
)
from protocol.messages import Bearing, BearingObservation, ProbeRequest, RoundAnnouncement

pytestmark = pytest.mark.unit
readiness = ArduPilot().readiness  # the readiness rule is the autopilot's
BS = (Bearing(0, 0, 0.1), Bearing(1, 1, 0.9), Bearing(2, None, 2.0))


def ann(r: int, receivers=(3, 4), emitters=(0, 1, 5), run="run") -> RoundAnnouncement:
    return RoundAnnouncement(run, r, emitters, receivers, "predict", r, 5.0)


def obs(r: int, receiver: int = 3, seq: int = 0) -> BearingObservation:
    return BearingObservation(receiver, r, seq, 0.0, BS)


def test_roles() -> None:
    a = ann(0)
    assert role_in(a, 3) is Role.RECEIVER
    assert role_in(a, 5) is Role.EMITTER
    assert role_in(a, 7) is Role.IDLE


def test_announcements_new_duplicate_stale_foreign() -> None:
    b = RoundBook("run", 3, 10)
    assert b.on_announcement(ann(2)).accept
    v = b.on_announcement(ann(2))
    assert not v.accept and v.counter == "duplicate"
    v = b.on_announcement(ann(1))
    assert not v.accept and v.counter == "stale"
    v = b.on_announcement(ann(5, run="other"))
    assert not v.accept and v.counter == "foreign"
    v = b.on_announcement(ann(6, receivers=(3, 12)))
    assert not v.accept and v.counter == "malformed"
    assert b.on_announcement(ann(7)).accept and b.current.round == 7  # rounds may skip


def test_restarted_companion_rejoins_at_any_round() -> None:
    b = RoundBook("run", 3, 10)
    assert b.on_announcement(ann(42)).accept
    assert b.on_observation(obs(42)).accept


def test_observations() -> None:
    b = RoundBook("run", 3, 10)
    b.on_announcement(ann(1))
    assert b.on_observation(obs(1)).accept
    for o, counter in [
        (obs(1), "duplicate"),
        (obs(0), "stale"),
        (obs(1, receiver=4), "foreign"),
        (obs(1, seq=2), "stale"),
    ]:
        v = b.on_observation(o)
        assert not v.accept and v.counter == counter, o
    b.on_announcement(ann(2, receivers=(4,)))
    v = b.on_observation(obs(2))
    assert not v.accept and v.counter == "foreign"


def test_early_observation_is_kept_for_its_announcement() -> None:
    b = RoundBook("run", 3, 10)
    b.on_announcement(ann(1))
    v = b.on_observation(obs(2))
    assert not v.accept and v.counter == "early"
    assert b.take_early() is None  # round 2 not announced yet
    b.on_announcement(ann(2))
    early = b.take_early()
    assert early is not None and early.round == 2
    assert b.on_observation(early).accept
    assert b.take_early() is None


def test_probe_reply_must_answer_the_request() -> None:
    req = ProbeRequest(3, 4, 7, (1.0, 2.0, -10.0))
    assert check_probe_reply(BearingObservation(3, 4, 7, 0.0, BS), req).accept
    assert check_probe_reply(BearingObservation(3, 4, 6, 0.0, BS), req).counter == "stale"
    assert check_probe_reply(BearingObservation(3, 3, 7, 0.0, BS), req).counter == "stale"
    assert check_probe_reply(BearingObservation(4, 4, 7, 0.0, BS), req).counter == "foreign"


def test_readiness_reasons() -> None:
    assert readiness(False, True, "GUIDED", True)[0] == "waiting_vehicle"
    s, why = readiness(True, True, "LOITER", True)
    assert s == "waiting_guided" and "LOITER" in why
    s, why = readiness(True, False, "GUIDED", True)
    assert s == "waiting_guided" and "disarmed" in why
    assert readiness(True, True, "GUIDED", False)[0] == "waiting_vehicle"
    assert readiness(True, True, "GUIDED", True) == ("idle", None)


def test_target_gate() -> None:
    check_target((3.0, 4.0), -10.0, 5.0)
    with pytest.raises(RefusedTarget, match="max-offset"):
        check_target((3.0, 4.1), -10.0, 5.0)
    for bad in [(math.nan, 0.0), (0.0, math.inf)]:
        with pytest.raises(RefusedTarget, match="finite"):
            check_target(bad, -10.0, 5.0)
    with pytest.raises(RefusedTarget):
        check_target((0.0, 0.0), math.nan, 5.0)


def test_frames() -> None:
    assert target_ned((1.0, 2.0), -10.0) == (2.0, 1.0, -10.0)
    assert local_xy_of_ned((2.0, 1.0, -10.0)) == (1.0, 2.0)


def test_a_released_round_takes_a_resent_observation() -> None:
    from companion.round_logic import RoundBook
    from protocol.messages import Bearing, BearingObservation, RoundAnnouncement

    book = RoundBook("r", 3, 10)
    ann = RoundAnnouncement("r", 2, (0, 1, 5), (3,), "predict", 2, 5.0)
    assert book.on_announcement(ann).accept
    bearings = (Bearing(0, 0, 0.1), Bearing(1, 1, 0.7), Bearing(2, 5, 1.9))
    obs = BearingObservation(3, 2, 0, 1.0, bearings)
    assert book.on_observation(obs).accept
    assert book.on_observation(obs).counter == "duplicate"
    book.release(2)
    assert book.on_observation(obs).accept
