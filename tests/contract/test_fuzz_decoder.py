"""Property-based fuzz of the message decoder: every payload decodes or raises ProtocolError."""

from __future__ import annotations

import contextlib
import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.errors import ProtocolError
from protocol.messages import (
    MESSAGE_TYPES,
    Bearing,
    BearingObservation,
    CompanionStatus,
    MissionBrief,
    ProbeRequest,
    RoundAnnouncement,
    decode,
    decode_any,
    encode,
)

pytestmark = pytest.mark.contract

SEEDS = [
    RoundAnnouncement("r", 2, (0, 1, 5), (2, 3, 4), "predict", 1, 3.0),
    BearingObservation(
        4, 2, 0, 1.0, (Bearing(0, 0, 0.1), Bearing(1, None, 2.0), Bearing(2, 1, 6.0))
    ),
    ProbeRequest(4, 2, 1, (0.5, 1.5, -10.0)),
    CompanionStatus(4, 2, "done", 9, (0.5, 1.5, -10.0), (1.0, 2.0), 0.01, {"m": "x"}, 3, {"a": 1}),
    MissionBrief(
        "r", "probe", ((0, 1), (0, 1, 3)), "circle:10:100", 4, 4, 4.0, 10, 0.5, 0.8, 1e9, 3.0, 0.25
    ),
]
SEED_OBJS = [json.loads(encode(m)) for m in SEEDS]
TYPES = list(MESSAGE_TYPES.values())

json_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
)
json_value = st.recursive(
    json_leaf,
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=5)
    ),
    max_leaves=25,
)


def check(payload: bytes, n_drones: int | None = None) -> None:
    for t in TYPES:
        try:
            msg = decode(payload, t, n_drones=n_drones)
        except ProtocolError as exc:
            assert isinstance(exc.field, str) and exc.reason
        else:
            assert isinstance(msg, t)
            assert decode(encode(msg), t) == msg  # anything accepted re-encodes identically
    with contextlib.suppress(ProtocolError):
        decode_any(payload)


def dumps(o: object) -> bytes:
    return json.dumps(o, allow_nan=True).encode("utf-8", "surrogatepass")


FUZZ = settings(max_examples=700, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes(data: bytes) -> None:
    check(data)


@FUZZ
@given(json_value)
def test_random_json(value: object) -> None:
    check(dumps(value))


@st.composite
def mutated(draw: st.DrawFn) -> bytes:
    o = json.loads(json.dumps(draw(st.sampled_from(SEED_OBJS))))
    for _ in range(draw(st.integers(1, 3))):
        action = draw(st.sampled_from(["set", "delete", "add", "nested"]))
        keys = list(o)
        if action == "set":
            o[draw(st.sampled_from(keys))] = draw(json_value)
        elif action == "delete" and keys:
            del o[draw(st.sampled_from(keys))]
        elif action == "add":
            o[draw(st.text(max_size=10))] = draw(json_value)
        elif action == "nested" and isinstance(o.get("bearings"), list) and o["bearings"]:
            b = o["bearings"][draw(st.integers(0, len(o["bearings"]) - 1))]
            if isinstance(b, dict):
                b[draw(st.sampled_from(["track", "emitter", "bearing_rad", "x"]))] = draw(
                    json_value
                )
    return dumps(o)


@FUZZ
@given(mutated(), st.sampled_from([None, 3, 10]))
def test_mutated_valid_payloads(payload: bytes, n_drones: int | None) -> None:
    check(payload, n_drones)


@FUZZ
@given(st.sampled_from(SEEDS), st.data())
def test_byte_mutations(msg: object, data: st.DataObject) -> None:
    raw = bytearray(encode(msg))  # type: ignore[arg-type]
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        op = data.draw(st.sampled_from(["flip", "delete", "insert", "truncate"]))
        if op == "flip":
            raw[i] = data.draw(st.integers(0, 255))
        elif op == "delete":
            del raw[i]
        elif op == "insert":
            raw.insert(i, data.draw(st.sampled_from(b'{}[],:"0123456789.eE-+ntfaNI\\u')))
        else:
            del raw[i:]
        if not raw:
            break
    check(bytes(raw))
