"""Contract tests of every Zenoh message: round trips and each kind of bad field."""

from __future__ import annotations

import json
import math

import pytest

from protocol import keys
from protocol.errors import ProtocolError
from protocol.messages import (
    MAX_PAYLOAD_BYTES,
    ROUND_REPORT_STATES,
    STATES,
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

ROUND = RoundAnnouncement("run-1", 7, (0, 1, 4), (2, 3, 5, 6, 7, 8, 9), "probe", 3, 12.5)
OBS = BearingObservation(
    receiver=3,
    round=7,
    seq=0,
    t_s=12.25,
    bearings=(Bearing(2, 0, 0.25), Bearing(0, 1, 1.5), Bearing(1, None, 5.75)),
)
PROBE = ProbeRequest(receiver=3, round=7, seq=4, target_ned=(1.25, -3.5, -10.0))
STATUS = CompanionStatus(
    uav=3,
    round=7,
    state="done",
    seq=42,
    target_ned=(1.25, -3.5, -10.0),
    position_estimate_xy=(-17.5, 98.0),
    error_estimate_m=0.125,
    identification={"method": "hierarchical", "labels": {"1": 4}, "ambiguous": False},
    probes=25,
    counters={"malformed": 2, "stale": 1},
    last_error="field 'seq': must be a JSON integer",
    detail=None,
    t_s=3.5,
)
BRIEF = MissionBrief(
    run="run-1",
    explore="predict",
    schedule=((0, 1), (0, 1, 2, 5), (0, 1, 8, 9)),
    formation="circle:10:100",
    grid_w=4,
    grid_h=4,
    step0_m=4.0,
    n_inter=10,
    eta_inter=0.5,
    eta_outer=0.8,
    t0_unix_s=1731000000.25,
    slot_s=0.8,
    guard_s=0.25,
)
ALL = [ROUND, OBS, PROBE, STATUS, BRIEF]


def obj(msg: object) -> dict:
    return json.loads(encode(msg))  # type: ignore[arg-type]


def payload(o: object) -> bytes:
    return json.dumps(o).encode()


@pytest.mark.parametrize("msg", ALL, ids=lambda m: type(m).__name__)
def test_round_trip(msg: object) -> None:
    data = encode(msg)  # type: ignore[arg-type]
    assert decode(data, type(msg)) == msg
    assert decode_any(data) == msg
    o = json.loads(data)
    assert o["schema"] == 1 and o["type"] == type(msg).__name__


def test_minimal_status_round_trip() -> None:
    s = CompanionStatus(uav=0, round=-1, state="waiting_vehicle", seq=0)
    assert decode(encode(s), CompanionStatus) == s
    assert not s.is_round_report
    assert STATUS.is_round_report and "held_ambiguous" in ROUND_REPORT_STATES


def test_bearing_with_unknown_emitter_survives() -> None:
    back = decode(encode(OBS), BearingObservation)
    assert back.by_track()[1].emitter is None
    assert back.by_track()[2].emitter == 0


@pytest.mark.parametrize("msg", ALL, ids=lambda m: type(m).__name__)
def test_every_field_missing_is_named(msg: object) -> None:
    base = obj(msg)
    for name in base:
        broken = dict(base)
        del broken[name]
        with pytest.raises(ProtocolError) as info:
            decode(payload(broken), type(msg))
        assert info.value.field == name


@pytest.mark.parametrize("msg", ALL, ids=lambda m: type(m).__name__)
def test_unknown_field_is_named(msg: object) -> None:
    o = obj(msg)
    o["surprise"] = 1
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), type(msg))
    assert info.value.field == "surprise"


@pytest.mark.parametrize("msg", ALL, ids=lambda m: type(m).__name__)
def test_wrong_types_are_named(msg: object) -> None:
    base = obj(msg)
    for name, value in base.items():
        for bad in ("x", [1], {"a": 1}, True, 1.5):
            if bad == value or (name == "identification" and isinstance(bad, dict)):
                continue
            if name == "counters" and bad == {"a": 1}:
                continue
            if isinstance(value, float) and isinstance(bad, float):
                continue
            if name in ("last_error", "detail", "run", "explore") and isinstance(bad, str):
                continue
            broken = dict(base)
            broken[name] = bad
            with pytest.raises(ProtocolError) as info:
                decode(payload(broken), type(msg))
            assert info.value.field.split("[")[0].split(".")[0] == name, (name, bad)


@pytest.mark.parametrize("msg", ALL, ids=lambda m: type(m).__name__)
def test_nan_and_infinity_rejected(msg: object) -> None:
    text = encode(msg).decode()  # type: ignore[arg-type]
    o = json.loads(text)
    for name, value in o.items():
        if isinstance(value, float):
            for bad in ("NaN", "Infinity", "-Infinity", "1e400"):
                broken = text.replace(f'"{name}":{json.dumps(value)}', f'"{name}":{bad}', 1)
                assert broken != text
                with pytest.raises(ProtocolError) as info:
                    decode(broken.encode(), type(msg))
                assert info.value.field in (name, "payload")


def test_nan_inside_nested_fields() -> None:
    text = encode(OBS).decode().replace('"bearing_rad":1.5', '"bearing_rad":1e999')
    with pytest.raises(ProtocolError) as info:
        decode(text.encode(), BearingObservation)
    assert info.value.field == "bearings[1].bearing_rad"
    text = encode(PROBE).decode().replace("-3.5", "NaN")
    with pytest.raises(ProtocolError):
        decode(text.encode(), ProbeRequest)
    with pytest.raises(ProtocolError) as info:
        ProbeRequest(1, 1, 1, (0.0, math.nan, 0.0))
    assert info.value.field == "target_ned[1]"


@pytest.mark.parametrize("msg", ALL, ids=lambda m: type(m).__name__)
def test_unknown_schema_and_type(msg: object) -> None:
    for bad in (0, 2, "1", None, 1.0, True):
        o = obj(msg)
        o["schema"] = bad
        with pytest.raises(ProtocolError) as info:
            decode(payload(o), type(msg))
        assert info.value.field == "schema"
    o = obj(msg)
    o["type"] = "Other"
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), type(msg))
    assert info.value.field == "type"
    other = RoundAnnouncement if not isinstance(msg, RoundAnnouncement) else ProbeRequest
    with pytest.raises(ProtocolError) as info:
        decode(encode(msg), other)  # type: ignore[arg-type]
    assert info.value.field == "type"


def test_oversized_and_non_json_payloads() -> None:
    o = obj(STATUS)
    o["last_error"] = "x" * MAX_PAYLOAD_BYTES
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), CompanionStatus)
    assert info.value.field == "payload"
    for bad in (b"", b"\xff\xfe", b"[1,2]", b"null", b"{", b'"text"', b"[" * 5000):
        with pytest.raises(ProtocolError) as info:
            decode(bad, BearingObservation)
        assert info.value.field == "payload"
    with pytest.raises(ProtocolError) as info:
        decode(b'{"schema":1,"schema":1}', RoundAnnouncement)
    assert info.value.field == "schema" and "duplicate" in info.value.reason
    with pytest.raises(ProtocolError):
        encode(
            CompanionStatus(
                uav=1,
                round=1,
                state="idle",
                seq=1,
                last_error="é" * 500,
                detail="x" * 512,
                identification={f"k{i}": "y" * 500 for i in range(30)},
            )
        )


def test_ids_out_of_range() -> None:
    with pytest.raises(ProtocolError) as info:
        decode(encode(OBS), BearingObservation, n_drones=3)
    assert info.value.field == "receiver"
    o = obj(OBS)
    o["bearings"][0]["emitter"] = 12
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), BearingObservation, n_drones=10)
    assert info.value.field == "bearings[0].emitter"
    o["bearings"][0]["emitter"] = 255
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), BearingObservation)
    assert info.value.field == "bearings[0].emitter"
    with pytest.raises(ProtocolError) as info:
        decode(encode(ROUND), RoundAnnouncement, n_drones=8)
    assert info.value.field.startswith("receivers[")
    for name, value in (("receiver", -1), ("round", -1), ("seq", 0)):
        o = obj(PROBE)
        o[name] = value
        with pytest.raises(ProtocolError) as info:
            decode(payload(o), ProbeRequest)
        assert info.value.field == name


def test_bearing_list_limits_and_consistency() -> None:
    o = obj(OBS)
    o["bearings"] = o["bearings"][:1]
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), BearingObservation)
    assert info.value.field == "bearings"
    o = obj(OBS)
    o["bearings"] = [{"track": i, "emitter": None, "bearing_rad": 0.1} for i in range(17)]
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), BearingObservation)
    assert info.value.field == "bearings"
    o = obj(OBS)
    o["bearings"][1]["track"] = o["bearings"][0]["track"]
    with pytest.raises(ProtocolError, match="tracks"):
        decode(payload(o), BearingObservation)
    o = obj(OBS)
    o["bearings"][2]["emitter"] = 0
    with pytest.raises(ProtocolError, match="emitter ids"):
        decode(payload(o), BearingObservation)
    o = obj(OBS)
    o["bearings"][2]["emitter"] = 3
    with pytest.raises(ProtocolError, match="own emitter"):
        decode(payload(o), BearingObservation)
    o = obj(OBS)
    o["bearings"][0]["extra"] = 1
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), BearingObservation)
    assert info.value.field == "bearings[0].extra"
    o = obj(OBS)
    del o["bearings"][0]["track"]
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), BearingObservation)
    assert info.value.field == "bearings[0].track"
    o = obj(OBS)
    o["bearings"][0]["bearing_rad"] = 100.0
    with pytest.raises(ProtocolError) as info:
        decode(payload(o), BearingObservation)
    assert info.value.field == "bearings[0].bearing_rad"


def test_round_announcement_rules() -> None:
    cases = [
        ("emitters", [0, 4], "FY01"),
        ("emitters", [0, 1, 1], "distinct"),
        ("receivers", [2, 4], "emitters"),
        ("explore", "Probe", "lowercase identifier"),
        ("explore", "", "lowercase identifier"),
        ("explore", "2d", "lowercase identifier"),
        ("explore", "hold-still", "lowercase identifier"),
        ("explore", "x" * 33, "longer than 32"),
        ("explore", 3, "string"),
        ("run", "a/b", "run name"),
        ("run", "", "run name"),
        ("deadline_s", 0, "> 0"),
        ("k_outer", -1, "range"),
    ]
    for name, value, reason in cases:
        o = obj(ROUND)
        o[name] = value
        with pytest.raises(ProtocolError) as info:
            decode(payload(o), RoundAnnouncement)
        assert info.value.field.startswith(name) and reason in str(info.value), (name, value)


def test_round_announcement_explore_is_a_name_the_protocol_does_not_judge() -> None:
    """The protocol checks only the format of ``explore``: which modes exist is the companion's
    registry (an unknown one is dropped there as malformed, tests/unit/test_explore_modes.py)."""
    for name in ("probe", "predict", "hold", "silent_2", "x" * 32):
        o = obj(ROUND)
        o["explore"] = name
        ann = decode(payload(o), RoundAnnouncement)
        assert ann.explore == name
        assert decode(encode(ann), RoundAnnouncement) == ann


def test_status_rules() -> None:
    for name, value in (
        ("state", "flying"),
        ("counters", {"a": -1}),
        ("counters", {"a": 1.0}),
        ("target_ned", [1.0, 2.0]),
        ("position_estimate_xy", [1.0, 2.0, 3.0]),
        ("error_estimate_m", -1.0),
        ("identification", {"deep": [[[[[[[1]]]]]]]}),
        ("probes", -3),
    ):
        o = obj(STATUS)
        o[name] = value
        with pytest.raises(ProtocolError) as info:
            decode(payload(o), CompanionStatus)
        assert info.value.field.split("[")[0].split(".")[0] == name, name


def test_mission_brief_json_and_rules() -> None:
    o = obj(BRIEF)
    assert o["schedule"] == [[0, 1], [0, 1, 2, 5], [0, 1, 8, 9]]
    assert list(o)[:4] == ["schema", "type", "run", "explore"]
    assert BRIEF.n_drones == 10
    for name, value, field in (
        ("schedule", [], "schedule"),
        ("schedule", [[0, 2]], "schedule[0]"),  # FY01 missing
        ("schedule", [[0, 1, 1]], "schedule[0]"),  # not distinct
        ("schedule", [[0, 1, 10]], "schedule[0][2]"),  # outside a 10-drone formation
        ("schedule", [[0, 1, 1.0]], "schedule[0][2]"),
        ("schedule", [[0, 1], 3], "schedule[1]"),
        ("schedule", [[0, 1]] * 1025, "schedule"),
        ("slot_s", 0.0, "slot_s"),
        ("slot_s", 7200.0, "slot_s"),
        ("guard_s", 0.4, "guard_s"),  # not below half the slot
        ("guard_s", -0.1, "guard_s"),
        ("t0_unix_s", -1.0, "t0_unix_s"),
        ("formation", "circle:10:0", "formation"),
        ("formation", "circle:3:100", "formation"),  # fewer than 4 drones
        ("formation", 9.0, "formation"),
        ("formation", "docs/formations/grid3x4.json", "formation"),  # never a file name
        ("formation", '{"desired_xy": [[0, 0], [10, 0], [5, 5], [5, 5]]}', "formation"),
        ("grid_w", 0, "grid_w"),
        ("eta_outer", 0.0, "eta_outer"),
        ("explore", "Probe", "explore"),
        ("run", "a/b", "run"),
    ):
        broken = dict(o)
        broken[name] = value
        with pytest.raises(ProtocolError) as info:
            decode(payload(broken), MissionBrief)
        assert info.value.field == field, (name, value, info.value)
    small = dict(o, formation="circle:5:100", schedule=[[0, 1, 4]])
    assert decode(payload(small), MissionBrief).n_drones == 5
    with pytest.raises(ProtocolError) as info:
        decode(payload(dict(o, formation="circle:5:100")), MissionBrief)  # FY05.. outside 5
    assert info.value.field == "schedule[1][3]"
    # any formation: inline JSON, the form formation_spec writes
    from protocol.formation_spec import formation_spec, load_formation_file

    grid = load_formation_file("docs/formations/grid3x4.json")
    brief = decode(
        payload(dict(o, formation=formation_spec(grid), schedule=[[0, 1]])), MissionBrief
    )
    assert brief.desired_formation == grid and brief.n_drones == 12


def test_held_late_is_a_round_report() -> None:
    assert "held_late" in STATES and "held_late" in ROUND_REPORT_STATES
    st = CompanionStatus(uav=3, round=4, state="held_late", seq=1, detail="slot 4: no time")
    assert st.is_round_report and decode(encode(st), CompanionStatus) == st


def test_protocol_error_is_value_error_and_names_field() -> None:
    err = ProtocolError("bearings[0].track", "must be a JSON integer", 1.5)
    assert isinstance(err, ValueError)
    assert "bearings[0].track" in str(err) and "1.5" in str(err)


def test_keys() -> None:
    assert keys.round_key("r") == "emcon/r/round"
    assert keys.bearings_key("r", 3) == "emcon/r/uav/3/bearings"
    assert keys.probe_key("r", 3) == "emcon/r/uav/3/probe"
    assert keys.status_key("r", 3) == "emcon/r/uav/3/status"
    assert keys.alive_key("r", 3) == "emcon/r/alive/uav/3"
    assert keys.alive_key("r", 3).startswith(keys.alive_prefix("r") + "/")
    assert keys.uav_from_key(keys.status_key("r", 9)) == 9
    assert keys.uav_from_key(keys.alive_key("r", 4)) == 4
    assert keys.uav_from_key("emcon/r/round") is None
    for bad in ("", "a/b", "a*", "x" * 65):
        with pytest.raises(ValueError):
            keys.round_key(bad)
    for bad in (-1, 255, True, 1.0):
        with pytest.raises(ValueError):
            keys.status_key("r", bad)  # type: ignore[arg-type]


def test_onboard_keys() -> None:
    assert keys.mission_key("r") == "emcon/r/mission"
    assert keys.onboard_prefix("r", 3) == "emcon/r/uav/3/onboard"
    assert keys.onboard_bearings_key("r", 3) == "emcon/r/uav/3/onboard/bearings"
    assert keys.onboard_probe_key("r", 3) == "emcon/r/uav/3/onboard/probe"
    assert keys.onboard_status_key("r", 3) == "emcon/r/uav/3/onboard/status"
    assert keys.onboard_status_selector("r") == "emcon/r/uav/*/onboard/status"
    assert keys.onboard_selector("r", 3) == "emcon/r/uav/3/onboard/**"
    assert keys.onboard_selector("r") == "emcon/r/uav/*/onboard/**"
    for key in (keys.onboard_status_key("r", 3), "emcon/r/uav/3/onboard/anything/else"):
        assert keys.onboard_uav(key, "r") == 3
        assert keys.uav_from_key(key) == 3
    for radio in (
        keys.status_key("r", 3),  # the announced status goes over the radio
        keys.bearings_key("r", 3),
        keys.round_key("r"),
        keys.mission_key("r"),
        keys.alive_key("r", 3),
        keys.onboard_status_key("other", 3),  # another run
        "emcon/r/uav/03/onboard/status",  # not the drone's canonical number
        "emcon/r/uav/3/onboard",  # the prefix itself is no key of the bus
        "emcon/r/uav/255/onboard/status",
    ):
        assert keys.onboard_uav(radio, "r") is None, radio
