"""ArduPilot's routing rules between a vehicle's clients, and per-connection stream rates."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from simhost.vehicle.routing import Routes
from simhost.vehicle.streams import StreamSchedule

pytestmark = pytest.mark.unit


@dataclass
class Msg:
    msg_id: int
    src: tuple[int, int]
    target_system: int | None = None
    target_component: int | None = None

    def get_msgId(self) -> int:
        return self.msg_id

    def get_srcSystem(self) -> int:
        return self.src[0]

    def get_srcComponent(self) -> int:
        return self.src[1]


GCS, COMP, OTHER_GCS = 1, 2, 3  # client ids
CLIENTS = [GCS, COMP, OTHER_GCS]


def _routes() -> Routes:
    r = Routes(sysid=4, compid=1)
    r.decide(COMP, Msg(0, (4, 191)), CLIENTS)
    r.decide(OTHER_GCS, Msg(0, (250, 190)), CLIENTS)
    return r


def test_heartbeats_go_to_every_other_client() -> None:
    d = _routes().decide(COMP, Msg(0, (4, 191)), CLIENTS)
    assert d.forward_to == (GCS, OTHER_GCS) and d.local


def test_a_message_for_the_vehicle_stays() -> None:
    d = _routes().decide(GCS, Msg(76, (255, 190), 4, 1), CLIENTS)
    assert d.forward_to == () and d.local


def test_a_broadcast_is_handled_and_forwarded_to_known_routes() -> None:
    d = _routes().decide(GCS, Msg(21, (255, 190), 0, 0), CLIENTS)
    assert d.forward_to == (COMP, OTHER_GCS) and d.local
    d = _routes().decide(GCS, Msg(21, (255, 190), 4, 0), CLIENTS)  # any component of us
    assert d.forward_to == (COMP,) and d.local


def test_a_message_for_the_companion_goes_to_it_only() -> None:
    d = _routes().decide(GCS, Msg(76, (255, 190), 4, 191), CLIENTS)
    assert d.forward_to == (COMP,) and not d.local


def test_a_message_for_an_unknown_system_is_handled_here() -> None:
    # no route: the server's handlers count it as foreign (nothing forwarded)
    d = _routes().decide(GCS, Msg(76, (255, 190), 9, 1), CLIENTS)
    assert d.forward_to == () and not d.local


def test_routes_are_dropped_with_their_client() -> None:
    r = _routes()
    r.drop(COMP)
    assert r.decide(GCS, Msg(76, (255, 190), 4, 191), CLIENTS).forward_to == ()
    assert r.identities(OTHER_GCS) == [(250, 190)]


def test_each_schedule_has_its_own_rates() -> None:
    a, b = StreamSchedule({32: 4.0, 0: 1.0}), StreamSchedule({32: 4.0, 0: 1.0})
    assert a.set_rate(32, 10.0) and not a.set_rate(99, 1.0)
    assert (a.rate_hz(32), b.rate_hz(32)) == (10.0, 4.0)
    assert a.due(32, 100.0) and not a.due(32, 100.05) and a.due(32, 100.1)
    assert b.set_rate(32, 0.0) and not b.due(32, 200.0)
    assert b.set_rate(32, None) and b.rate_hz(32) == 4.0
