"""Strict JSON encoding and decoding of every message type (:func:`encode`, :func:`decode`,
:func:`decode_any`, :func:`to_obj`, :func:`from_obj`)."""

from __future__ import annotations

import json
from dataclasses import fields
from typing import Any, TypeVar

from protocol.errors import ProtocolError
from protocol.keys import MAX_UAV_ID
from protocol.messages.brief import MissionBrief
from protocol.messages.observation import Bearing, BearingObservation, ProbeRequest
from protocol.messages.round import RoundAnnouncement
from protocol.messages.status import CompanionStatus
from protocol.messages.values import (
    MAX_ABS_BEARING_RAD,
    MAX_BEARINGS,
    MAX_PAYLOAD_BYTES,
    MAX_SLOTS,
    MAX_SNAPSHOTS,
    MAX_TRACK,
    SCHEMA_VERSION,
)

Message = RoundAnnouncement | BearingObservation | ProbeRequest | CompanionStatus | MissionBrief
MESSAGE_TYPES: dict[str, type] = {
    t.TYPE: t
    for t in (RoundAnnouncement, BearingObservation, ProbeRequest, CompanionStatus, MissionBrief)
}
M = TypeVar("M", RoundAnnouncement, BearingObservation, ProbeRequest, CompanionStatus, MissionBrief)


# ---------------------------------------------------------------------------------------------
# encode / decode


def to_obj(msg: Message) -> dict[str, Any]:
    """The JSON object of a message (``schema`` and ``type`` first)."""
    if type(msg) not in MESSAGE_TYPES.values():
        raise ProtocolError("type", "not a message", type(msg).__name__)
    obj: dict[str, Any] = {"schema": SCHEMA_VERSION, "type": msg.TYPE}
    for name in _field_names(type(msg))[0]:
        v = getattr(msg, name)
        if v is None and name in _OMITTED_WHEN_NONE:
            continue
        if name == "bearings":
            v = [_bearing_obj(b) for b in v]
        elif name == "extra_snapshots":
            v = [[_bearing_obj(b) for b in snap] for snap in v]
        elif name == "covariance_xy" or name == "schedule":
            v = [list(row) for row in v]
        elif isinstance(v, tuple):
            v = list(v)
        obj[name] = v
    return obj


def _bearing_obj(b: Bearing) -> dict[str, Any]:
    return {"track": b.track, "emitter": b.emitter, "bearing_rad": b.bearing_rad}


# json.dumps(obj, **kw) builds an encoder per call; one shared encoder writes the same bytes.
_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def _observation_json(msg: BearingObservation) -> str:
    """What ``_ENCODER.encode(to_obj(msg))`` writes for a (validated) observation, built directly:
    the JSON encoder writes ints with ``int.__repr__`` and finite floats with ``float.__repr__``,
    and a valid message holds only those (the sensor sends one per probe)."""
    bearings = ",".join(
        f'{{"track":{b.track!r},"emitter":{"null" if b.emitter is None else repr(b.emitter)},'
        f'"bearing_rad":{b.bearing_rad!r}}}'
        for b in msg.bearings
    )
    return (
        f'{{"schema":{SCHEMA_VERSION!r},"type":"BearingObservation","receiver":{msg.receiver!r},'
        f'"round":{msg.round!r},"seq":{msg.seq!r},"t_s":{msg.t_s!r},"bearings":[{bearings}]}}'
    )


def encode(msg: Message) -> bytes:
    """UTF-8 JSON of a (valid) message; raises ProtocolError if it would exceed the size limit."""
    if type(msg) is BearingObservation and msg.extra_snapshots is None:
        data = _observation_json(msg).encode()
    else:
        data = _ENCODER.encode(to_obj(msg)).encode()
    if len(data) > MAX_PAYLOAD_BYTES:
        raise ProtocolError("payload", f"larger than {MAX_PAYLOAD_BYTES} bytes", len(data))
    return data


def _reject_constant(name: str) -> None:
    raise ProtocolError("payload", "NaN and Infinity are not JSON", name)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = dict(pairs)
    if len(out) == len(pairs):
        return out
    out = {}
    for k, v in pairs:
        if k in out:
            raise ProtocolError(k, "duplicate key")
        out[k] = v
    return out


# json.loads(text, **kw) builds a decoder per call; one shared decoder is the same and cheaper.
_DECODER = json.JSONDecoder(parse_constant=_reject_constant, object_pairs_hook=_no_duplicates)


def _parse(payload: object) -> dict[str, Any]:
    if isinstance(payload, memoryview | bytearray):
        payload = bytes(payload)
    if isinstance(payload, str):
        payload = payload.encode("utf-8", "surrogatepass")
    if not isinstance(payload, bytes):
        raise ProtocolError("payload", "must be bytes", type(payload).__name__)
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ProtocolError("payload", f"larger than {MAX_PAYLOAD_BYTES} bytes", len(payload))
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProtocolError("payload", f"not UTF-8 ({exc.reason} at byte {exc.start})") from None
    try:
        obj = _DECODER.decode(text)
    except ProtocolError:
        raise
    except RecursionError:
        raise ProtocolError("payload", "JSON nested too deeply") from None
    except ValueError as exc:  # JSONDecodeError and int-string conversion limits
        raise ProtocolError("payload", f"not JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise ProtocolError("payload", "must be a JSON object", type(obj).__name__)
    return obj


_FLOAT_FIELDS = {
    "t_s",
    "deadline_s",
    "error_estimate_m",
    "bearing_rad",
    "step0_m",
    "eta_inter",
    "eta_outer",
    "t0_unix_s",
    "slot_s",
    "guard_s",
    "altitude_m",
}
_INT_FIELDS = {
    "receiver",
    "round",
    "seq",
    "k_outer",
    "uav",
    "probes",
    "track",
    "hidden_emitters",
    "grid_w",
    "grid_h",
    "n_inter",
}
# Optional fields left out of the JSON when None (added after schema 1 was fixed: payloads
# without them stay byte-identical and decodable).
_OMITTED_WHEN_NONE = frozenset({"altitude_m", "extra_snapshots", "estimate_xy", "covariance_xy"})


def _check_json_type(name: str, v: object, expect: str) -> None:
    """Raw JSON type checks that Python construction would otherwise coerce."""
    t = type(v)
    if t is int or (t is float and expect == "float"):  # fast path
        return
    if expect == "int" and (isinstance(v, bool) or not isinstance(v, int)):
        raise ProtocolError(name, "must be a JSON integer", v)
    if expect == "float" and (isinstance(v, bool) or not isinstance(v, int | float)):
        raise ProtocolError(name, "must be a JSON number", v)


def _check_number_list(name: str, v: object, kind: str) -> None:
    if not isinstance(v, list):
        raise ProtocolError(name, "must be a JSON array", v)
    for i, x in enumerate(v):
        _check_json_type(f"{name}[{i}]", x, kind)


def _new_bearing(track: int, emitter: int | None, bearing_rad: float) -> Bearing:
    """A :class:`Bearing` of values already checked (what ``__post_init__`` would store)."""
    b = object.__new__(Bearing)
    object.__setattr__(b, "track", track)
    object.__setattr__(b, "emitter", emitter)
    object.__setattr__(b, "bearing_rad", bearing_rad)
    return b


def _bearing_from_obj(name: str, raw: object) -> Bearing:
    if not isinstance(raw, dict):
        raise ProtocolError(name, "must be an object", raw)
    if len(raw) == 3 and "track" in raw and "emitter" in raw and "bearing_rad" in raw:
        t, e, b = raw["track"], raw["emitter"], raw["bearing_rad"]
        if (
            type(t) is int
            and (e is None or type(e) is int)
            and type(b) is float
            and 0 <= t <= MAX_TRACK
            and (e is None or 0 <= e <= MAX_UAV_ID)
            and -MAX_ABS_BEARING_RAD <= b <= MAX_ABS_BEARING_RAD
        ):  # fast path: every check of the general path below passes
            return _new_bearing(t, e, b)
    want = {"track", "emitter", "bearing_rad"}
    missing = want - raw.keys()
    if missing:
        raise ProtocolError(f"{name}.{sorted(missing)[0]}", "missing")
    extra = raw.keys() - want
    if extra:
        raise ProtocolError(f"{name}.{sorted(extra)[0]}", "unknown field")
    _check_json_type(f"{name}.track", raw["track"], "int")
    if raw["emitter"] is not None:
        _check_json_type(f"{name}.emitter", raw["emitter"], "int")
    _check_json_type(f"{name}.bearing_rad", raw["bearing_rad"], "float")
    try:
        return Bearing(track=raw["track"], emitter=raw["emitter"], bearing_rad=raw["bearing_rad"])
    except ProtocolError as exc:
        raise ProtocolError(f"{name}.{exc.field}", exc.reason, exc.value) from None


_FIELD_NAMES: dict[type, tuple[tuple[str, ...], frozenset[str]]] = {}


def _field_names(cls: type) -> tuple[tuple[str, ...], frozenset[str]]:
    """The dataclass field names of a message type, and those plus ``schema`` and ``type``."""
    got = _FIELD_NAMES.get(cls)
    if got is None:
        names = tuple(f.name for f in fields(cls))
        got = _FIELD_NAMES[cls] = (names, frozenset((*names, "schema", "type")))
    return got


def from_obj(obj: dict[str, Any], expected_type: type[M], *, n_drones: int | None = None) -> M:
    """Validate a parsed JSON object as ``expected_type`` (see :func:`decode`)."""
    if "schema" not in obj:
        raise ProtocolError("schema", "missing")
    schema = obj["schema"]
    if isinstance(schema, bool) or not isinstance(schema, int) or schema != SCHEMA_VERSION:
        raise ProtocolError("schema", f"unknown schema version (this is {SCHEMA_VERSION})", schema)
    if "type" not in obj:
        raise ProtocolError("type", "missing")
    if obj["type"] != expected_type.TYPE:
        raise ProtocolError("type", f"expected {expected_type.TYPE}", obj["type"])
    names, allowed = _field_names(expected_type)
    absent = 0
    for n in names:
        if n not in obj:
            if n not in _OMITTED_WHEN_NONE:
                raise ProtocolError(n, "missing")
            absent += 1
    if len(obj) != len(allowed) - absent:  # all else present: an extra key is an unknown field
        for k in obj:
            if k not in allowed:
                raise ProtocolError(k, "unknown field")
    kwargs: dict[str, Any] = {}
    for n in names:
        if n not in obj:
            continue
        v = obj[n]
        if v is None and n in _OPTIONAL:
            kwargs[n] = None
            continue
        if n in _INT_FIELDS:
            _check_json_type(n, v, "int")
        elif n in _FLOAT_FIELDS:
            _check_json_type(n, v, "float")
        elif n in ("emitters", "receivers"):
            _check_number_list(n, v, "int")
            v = tuple(v)
        elif n in ("target_ned", "position_estimate_xy", "estimate_xy"):
            _check_number_list(n, v, "float")
            v = tuple(v)
        elif n == "schedule":
            if not isinstance(v, list):
                raise ProtocolError(n, "must be a JSON array of arrays", v)
            if len(v) > MAX_SLOTS:
                raise ProtocolError(n, f"must hold 1..{MAX_SLOTS} slots", len(v))
            for r, row in enumerate(v):
                _check_number_list(f"schedule[{r}]", row, "int")
            v = tuple(tuple(row) for row in v)
        elif n == "covariance_xy":
            if not isinstance(v, list):
                raise ProtocolError(n, "must be a JSON array of 2 arrays", v)
            for i, row in enumerate(v):
                _check_number_list(f"{n}[{i}]", row, "float")
            v = tuple(tuple(row) for row in v)
        elif n == "extra_snapshots":
            if not isinstance(v, list):
                raise ProtocolError(n, "must be a JSON array of arrays", v)
            if len(v) > MAX_SNAPSHOTS:
                raise ProtocolError(n, f"must hold 1..{MAX_SNAPSHOTS - 1} snapshots", len(v))
            snaps = []
            for s_i, snap in enumerate(v):
                if not isinstance(snap, list):
                    raise ProtocolError(f"{n}[{s_i}]", "must be a JSON array", snap)
                if len(snap) > MAX_BEARINGS:
                    raise ProtocolError(
                        f"{n}[{s_i}]", f"must hold 0..{MAX_BEARINGS} bearings", len(snap)
                    )
                snaps.append(
                    tuple(_bearing_from_obj(f"{n}[{s_i}][{i}]", b) for i, b in enumerate(snap))
                )
            v = tuple(snaps)
        elif n == "bearings":
            if not isinstance(v, list):
                raise ProtocolError(n, "must be a JSON array", v)
            if len(v) > MAX_BEARINGS:
                raise ProtocolError(n, f"must hold 2..{MAX_BEARINGS} bearings", len(v))
            v = tuple(_bearing_from_obj(f"bearings[{i}]", b) for i, b in enumerate(v))
        elif n == "counters":
            if not isinstance(v, dict):
                raise ProtocolError(n, "must be a JSON object", v)
            for ck, cv in v.items():
                _check_json_type(f"counters.{ck}", cv, "int")
        elif n == "identification" and not isinstance(v, dict):
            raise ProtocolError(n, "must be a JSON object or null", v)
        kwargs[n] = v
    msg = expected_type(**kwargs)
    if n_drones is not None:
        msg.check_ids(n_drones)
    return msg


_OPTIONAL = {
    "extra_snapshots",
    "estimate_xy",
    "covariance_xy",
    "altitude_m",
    "target_ned",
    "position_estimate_xy",
    "error_estimate_m",
    "identification",
    "last_error",
    "detail",
    "emitter",
}


def decode(payload: bytes, expected_type: type[M], *, n_drones: int | None = None) -> M:
    """Decode and validate ``payload`` as ``expected_type``.

    ``n_drones``, when given, also checks every drone id against the formation size.
    Raises :class:`ProtocolError` (a ValueError) naming the field for every defect.
    """
    if expected_type not in MESSAGE_TYPES.values():
        raise TypeError(f"not a message type: {expected_type!r}")
    return from_obj(_parse(payload), expected_type, n_drones=n_drones)


def decode_any(payload: bytes, *, n_drones: int | None = None) -> Message:
    """Decode a message of any type (dispatching on its ``type`` field)."""
    obj = _parse(payload)
    t = obj.get("type")
    if not isinstance(t, str) or t not in MESSAGE_TYPES:
        raise ProtocolError("type", f"must be one of {sorted(MESSAGE_TYPES)}", t)
    return from_obj(obj, MESSAGE_TYPES[t], n_drones=n_drones)
