"""Message schemas of the Zenoh contract: frozen dataclasses, strict JSON, schema version 1.

Every message is a JSON object ``{"schema": 1, "type": "<ClassName>", ...fields}``. Encoding writes
every field; decoding requires every field, rejects unknown ones, duplicate keys, NaN/Infinity,
wrong JSON types (an int field given 1.0 or true is wrong; a float field accepts an integer),
payloads over :data:`MAX_PAYLOAD_BYTES`, and values out of range. Each defect raises
:class:`protocol.errors.ProtocolError` naming the field (``"bearings[1].emitter"``).

Constructing a message in Python validates it too (``__post_init__``), so an invalid message can
be neither decoded nor encoded. Ids are checked against 0..254 always, and against a formation
size when ``decode(..., n_drones=N)`` or ``msg.check_ids(N)`` is used.

Frames: ``bearing_rad`` is a direction in the receiver's body frame (unknown heading: only
differences between the bearings of one observation carry information). ``target_ned`` is MAVLink
local NED (north, east, down) metres from the vehicle's start. ``position_estimate_xy`` is the
companion's own trilaterated position in the formation frame (x east, y north).

Modules: :mod:`~protocol.messages.values` (limits, value checkers), :mod:`~protocol.messages.round`
(:class:`RoundAnnouncement`), :mod:`~protocol.messages.observation` (:class:`Bearing`,
:class:`BearingObservation`, :class:`ProbeRequest`), :mod:`~protocol.messages.status`
(:class:`CompanionStatus`), :mod:`~protocol.messages.brief` (:class:`MissionBrief`) and
:mod:`~protocol.messages.codec` (encode / decode); everything is re-exported here.
"""

from protocol.messages.brief import MAX_FORMATION_SPEC, MissionBrief, _brief_formation
from protocol.messages.codec import (
    _DECODER,
    _ENCODER,
    _FLOAT_FIELDS,
    _INT_FIELDS,
    _OMITTED_WHEN_NONE,
    _OPTIONAL,
    MESSAGE_TYPES,
    M,
    Message,
    decode,
    decode_any,
    encode,
    from_obj,
    to_obj,
)
from protocol.messages.observation import Bearing, BearingObservation, ProbeRequest
from protocol.messages.round import RoundAnnouncement
from protocol.messages.status import CompanionStatus
from protocol.messages.values import (
    MAX_ABS_BEARING_RAD,
    MAX_ABS_TARGET_M,
    MAX_ABS_TIME_S,
    MAX_ALTITUDE_M,
    MAX_BEARINGS,
    MAX_COUNTERS,
    MAX_EXPLORE_NAME,
    MAX_JSON_DEPTH,
    MAX_PAYLOAD_BYTES,
    MAX_ROUND,
    MAX_SLOT_S,
    MAX_SLOTS,
    MAX_SNAPSHOTS,
    MAX_TEXT,
    MAX_TRACK,
    ROUND_REPORT_STATES,
    SCHEMA_VERSION,
    STATES,
    check_explore_name,
)

__all__ = [
    "MAX_ABS_BEARING_RAD",
    "MAX_ABS_TARGET_M",
    "MAX_ABS_TIME_S",
    "MAX_ALTITUDE_M",
    "MAX_BEARINGS",
    "MAX_COUNTERS",
    "MAX_EXPLORE_NAME",
    "MAX_FORMATION_SPEC",
    "MAX_JSON_DEPTH",
    "MAX_PAYLOAD_BYTES",
    "MAX_ROUND",
    "MAX_SLOTS",
    "MAX_SLOT_S",
    "MAX_SNAPSHOTS",
    "MAX_TEXT",
    "MAX_TRACK",
    "MESSAGE_TYPES",
    "ROUND_REPORT_STATES",
    "SCHEMA_VERSION",
    "STATES",
    "_DECODER",
    "_ENCODER",
    "_FLOAT_FIELDS",
    "_INT_FIELDS",
    "_OMITTED_WHEN_NONE",
    "_OPTIONAL",
    "Bearing",
    "BearingObservation",
    "CompanionStatus",
    "M",
    "Message",
    "MissionBrief",
    "ProbeRequest",
    "RoundAnnouncement",
    "_brief_formation",
    "check_explore_name",
    "decode",
    "decode_any",
    "encode",
    "from_obj",
    "to_obj",
]
