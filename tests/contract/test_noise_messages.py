"""Contract of the noisy-bearings fields (docs/protocol.md): ``BearingObservation``'s
``extra_snapshots`` and ``CompanionStatus``'s ``estimate_xy`` / ``covariance_xy``.

Round trips, byte-identical payloads without them (K = 1, noise-free companions), payloads of
old encoders still decoded, and every malformed value rejected with the field named."""

from __future__ import annotations

import json

import pytest

from protocol.errors import ProtocolError
from protocol.messages import Bearing, BearingObservation, CompanionStatus, decode, encode

pytestmark = pytest.mark.contract

B = (Bearing(0, 0, 1.0), Bearing(1, 1, 2.5), Bearing(2, None, 4.0))


def _obs(**kw: object) -> BearingObservation:
    return BearingObservation(receiver=5, round=3, seq=0, t_s=12.5, bearings=B, **kw)  # type: ignore[arg-type]


def test_snapshots_round_trip_and_k1_payload_unchanged() -> None:
    extra = ((Bearing(0, 0, 0.25), Bearing(2, None, 3.0)), (), (Bearing(1, 1, -0.5),))
    obs = _obs(extra_snapshots=extra)
    back = decode(encode(obs), BearingObservation, n_drones=10)
    assert back == obs and back.snapshots == (B, *extra)
    obj = json.loads(encode(obs))
    assert obj["extra_snapshots"][0][1] == {"track": 2, "emitter": None, "bearing_rad": 3.0}
    one = encode(_obs())
    assert b"extra_snapshots" not in one
    assert one == (
        b'{"schema":1,"type":"BearingObservation","receiver":5,"round":3,"seq":0,"t_s":12.5,'
        b'"bearings":[{"track":0,"emitter":0,"bearing_rad":1.0},{"track":1,"emitter":1,'
        b'"bearing_rad":2.5},{"track":2,"emitter":null,"bearing_rad":4.0}]}'
    )
    assert decode(one, BearingObservation).snapshots == (B,)


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ("x", "extra_snapshots"),
        ((), "extra_snapshots"),  # present means at least one more snapshot
        (((Bearing(7, 5, 1.0),),), "extra_snapshots[0]"),  # the receiver as its own emitter
        (((Bearing(0, 0, 1.0), Bearing(0, 0, 1.1)),), "extra_snapshots[0]"),
        ((("b",),), "extra_snapshots[0][0]"),
    ],
)
def test_bad_snapshots_rejected(extra: object, field: str) -> None:
    with pytest.raises(ProtocolError) as e:
        _obs(extra_snapshots=extra)
    assert e.value.field == field


def test_snapshots_only_on_a_round_observation_and_with_their_tracks_emitters() -> None:
    with pytest.raises(ProtocolError, match="seq 0"):
        BearingObservation(5, 3, 2, 1.0, B, extra_snapshots=((Bearing(0, 0, 1.0),),))
    payload = json.loads(encode(_obs(extra_snapshots=((Bearing(0, 0, 1.0),),))))
    payload["extra_snapshots"][0][0]["emitter"] = 1  # track 0 is FY00's
    ok = _obs(extra_snapshots=((Bearing(7, 4, 1.0),),))  # a track missed in bearings: fine
    assert decode(encode(ok), BearingObservation, n_drones=10) == ok
    with pytest.raises(ProtocolError) as e:
        decode(json.dumps(payload).encode(), BearingObservation, n_drones=10)
    assert e.value.field == "extra_snapshots[0][0].emitter"
    payload["extra_snapshots"] = [[{"track": 0, "emitter": 0, "bearing_rad": "1"}]]
    with pytest.raises(ProtocolError) as e:
        decode(json.dumps(payload).encode(), BearingObservation)
    assert e.value.field == "extra_snapshots[0][0].bearing_rad"


def test_status_estimate_round_trip_and_old_payloads() -> None:
    st = CompanionStatus(
        uav=4,
        round=7,
        state="done",
        seq=9,
        estimate_xy=(-49.9, 86.6),
        covariance_xy=((0.04, -0.01), (-0.01, 0.09)),
    )
    back = decode(encode(st), CompanionStatus, n_drones=10)
    assert back == st
    assert json.loads(encode(st))["covariance_xy"] == [[0.04, -0.01], [-0.01, 0.09]]
    plain = CompanionStatus(uav=4, round=7, state="done", seq=9)
    raw = encode(plain)
    assert b'"estimate_xy"' not in raw and b'"covariance_xy"' not in raw  # old decoders: unchanged
    assert decode(raw, CompanionStatus) == plain
    # an old encoder's explicit nulls are accepted too
    obj = json.loads(raw)
    obj.update(estimate_xy=None, covariance_xy=None)
    assert decode(json.dumps(obj).encode(), CompanionStatus) == plain


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"estimate_xy": (1.0, 2.0)}, "covariance_xy"),  # an estimate needs its covariance
        ({"covariance_xy": ((1.0, 0.5), (0.4, 1.0))}, "covariance_xy"),  # not symmetric
        ({"covariance_xy": ((-1.0, 0.0), (0.0, 1.0))}, "covariance_xy"),  # negative variance
        ({"covariance_xy": ((1.0, 2.0), (2.0, 1.0))}, "covariance_xy"),  # not PSD
        ({"covariance_xy": ((1.0, 0.0),)}, "covariance_xy"),
        ({"covariance_xy": ((1.0, float("nan")), (0.0, 1.0))}, "covariance_xy[0][1]"),
        ({"estimate_xy": (1.0,), "covariance_xy": ((1.0, 0.0), (0.0, 1.0))}, "estimate_xy"),
    ],
)
def test_bad_estimates_rejected(kw: dict[str, object], field: str) -> None:
    with pytest.raises(ProtocolError) as e:
        CompanionStatus(uav=4, round=7, state="done", seq=9, **kw)  # type: ignore[arg-type]
    assert e.value.field == field
