"""RoundAnnouncement's optional ``altitude_m``: left out of the JSON when None (payloads stay
byte-identical to schema 1 without it, and decode), written and decoded when given, refused when
not a positive finite number up to 10 km; an unknown key is still refused when it is absent."""

from __future__ import annotations

import json

import pytest

from protocol.errors import ProtocolError
from protocol.messages import RoundAnnouncement, decode, encode

pytestmark = pytest.mark.contract

OLD = (
    b'{"schema":1,"type":"RoundAnnouncement","run":"demo","round":12,"emitters":[0,1,4,7],'
    b'"receivers":[2,3,5,6,8,9],"explore":"predict","k_outer":12,"deadline_s":5.0,'
    b'"hidden_emitters":0}'
)


def _ann(**kw: object) -> RoundAnnouncement:
    return RoundAnnouncement("demo", 12, (0, 1, 4, 7), (2, 3, 5, 6, 8, 9), "predict", 12, 5.0, **kw)  # type: ignore[arg-type]


def test_without_altitude_the_payload_is_the_old_one() -> None:
    assert encode(_ann()) == OLD
    assert decode(OLD, RoundAnnouncement).altitude_m is None


def test_altitude_round_trips() -> None:
    payload = encode(_ann(altitude_m=10))
    assert json.loads(payload)["altitude_m"] == 10.0
    assert decode(payload, RoundAnnouncement).altitude_m == 10.0
    null = OLD[:-1] + b',"altitude_m":null}'
    assert decode(null, RoundAnnouncement).altitude_m is None


@pytest.mark.parametrize("bad", [0, -1.0, 10_001.0, "10", True])
def test_bad_altitudes_are_refused_naming_the_field(bad: object) -> None:
    payload = OLD[:-1] + b',"altitude_m":' + json.dumps(bad).encode() + b"}"
    with pytest.raises(ProtocolError) as info:
        decode(payload, RoundAnnouncement)
    assert info.value.field == "altitude_m"


def test_an_unknown_key_is_refused_when_altitude_is_absent() -> None:
    with pytest.raises(ProtocolError, match="unknown field") as info:
        decode(OLD[:-1] + b',"altitude":10.0}', RoundAnnouncement)
    assert info.value.field == "altitude"
