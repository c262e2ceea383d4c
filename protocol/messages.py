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
"""

from __future__ import annotations

import json
import math
import numbers
import operator
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from protocol.errors import ProtocolError
from protocol.ids import REFERENCE_IDS
from protocol.keys import MAX_UAV_ID, check_run

if TYPE_CHECKING:
    from protocol.geometry import Formation

SCHEMA_VERSION = 1
MAX_PAYLOAD_BYTES = 16 * 1024
MAX_BEARINGS = 16  # bearings in one observation (emitters per round, with room to spare)
MAX_TRACK = 255
MAX_ABS_BEARING_RAD = 4.0 * math.pi
MAX_ABS_TARGET_M = 1.0e6  # far beyond any formation; float32-safe
MAX_ALTITUDE_M = 10_000.0  # a mission altitude above the start point
MAX_ABS_TIME_S = 1.0e12
MAX_COUNTERS = 64
MAX_TEXT = 512
MAX_JSON_DEPTH = 6
MAX_ROUND = 2**31 - 1
# An explore mode's name: a short lowercase identifier. Which modes exist is the companion's
# business (companion.explore.EXPLORE_MODES); a companion drops a round of a mode it does not know.
MAX_EXPLORE_NAME = 32

# Companion states. ROUND_REPORT_STATES are the ones the conductor takes as "round r is reported".
STATES = (
    "starting",
    "waiting_vehicle",
    "waiting_guided",
    "idle",
    "busy",
    "done",
    "held_ambiguous",
    "held_refused",
    "held_error",
    "emitting",
    "failsafe",
    "stopped",
    "held_late",
)
ROUND_REPORT_STATES = frozenset(
    {"done", "held_ambiguous", "held_refused", "held_error", "emitting", "held_late", "failsafe"}
)
# A silent mission's schedule: at most this many slots (1024 four-emitter slots are about
# 11 KiB, within the payload limit).
MAX_SLOTS = 1024
MAX_SLOT_S = 3600.0


# ---------------------------------------------------------------------------------------------
# value checkers (used by __post_init__; raw JSON type checks happen in _from_obj)


def _int(name: str, v: object, lo: int, hi: int) -> int:
    if type(v) is int and lo <= v <= hi:  # fast path (a bool's type is bool, not int)
        return v
    if isinstance(v, bool):
        raise ProtocolError(name, "must be an integer, not a boolean", v)
    try:
        i = operator.index(v)  # type: ignore[arg-type]
    except TypeError:
        raise ProtocolError(name, "must be an integer", v) from None
    if not lo <= i <= hi:
        raise ProtocolError(name, f"out of range {lo}..{hi}", i)
    return int(i)


def _float(name: str, v: object, lo: float = -math.inf, hi: float = math.inf) -> float:
    if type(v) is float and lo <= v <= hi and v - v == 0.0:  # fast path: finite, in range
        return v
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise ProtocolError(name, "must be a number", v)
    f = float(v)
    if not math.isfinite(f):
        raise ProtocolError(name, "must be finite", v)
    if not lo <= f <= hi:
        raise ProtocolError(name, f"out of range [{lo}, {hi}]", f)
    return f


def _text(name: str, v: object, limit: int = MAX_TEXT) -> str:
    if not isinstance(v, str):
        raise ProtocolError(name, "must be a string", v)
    if len(v) > limit:
        raise ProtocolError(name, f"longer than {limit} characters", len(v))
    return v


def check_explore_name(v: object, name: str = "explore") -> str:
    """``v`` if it is a short lowercase identifier (``[a-z][a-z0-9_]*``, at most
    :data:`MAX_EXPLORE_NAME` characters), else :class:`ProtocolError` naming field ``name``."""
    s = _text(name, v, MAX_EXPLORE_NAME)
    if not (
        s
        and s.isascii()
        and "a" <= s[0] <= "z"
        and all(c == "_" or "a" <= c <= "z" or "0" <= c <= "9" for c in s)
    ):
        raise ProtocolError(name, "must be a lowercase identifier ([a-z][a-z0-9_]*)", v)
    return s


def _ids(name: str, v: object, *, min_len: int, max_len: int) -> tuple[int, ...]:
    if isinstance(v, str | bytes) or not isinstance(v, tuple | list):
        raise ProtocolError(name, "must be a list of integers", v)
    if not min_len <= len(v) <= max_len:
        raise ProtocolError(name, f"must hold {min_len}..{max_len} ids", len(v))
    out = tuple(_int(f"{name}[{i}]", x, 0, MAX_UAV_ID) for i, x in enumerate(v))
    if len(set(out)) != len(out):
        raise ProtocolError(name, "ids must be distinct", out)
    return out


def _vec(name: str, v: object, n: int, bound: float) -> tuple[float, ...]:
    if isinstance(v, str | bytes) or not isinstance(v, tuple | list):
        raise ProtocolError(name, f"must be a list of {n} numbers", v)
    if len(v) != n:
        raise ProtocolError(name, f"must hold exactly {n} numbers", len(v))
    return tuple(_float(f"{name}[{i}]", x, -bound, bound) for i, x in enumerate(v))


def _json_value(name: str, v: object, depth: int) -> object:
    """A bounded JSON value: finite numbers, short strings, bools, None, lists/dicts, depth <= 6."""
    if depth > MAX_JSON_DEPTH:
        raise ProtocolError(name, f"nested deeper than {MAX_JSON_DEPTH}", None)
    if v is None or isinstance(v, bool):
        return v
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, numbers.Real):
        return _float(name, v)
    if isinstance(v, str):
        return _text(name, v)
    if isinstance(v, list | tuple):
        if len(v) > MAX_BEARINGS * 4:
            raise ProtocolError(name, "list too long", len(v))
        return [_json_value(f"{name}[{i}]", x, depth + 1) for i, x in enumerate(v)]
    if isinstance(v, dict):
        if len(v) > MAX_COUNTERS:
            raise ProtocolError(name, "too many entries", len(v))
        out = {}
        for key, x in v.items():
            if not isinstance(key, str) or len(key) > 64:
                raise ProtocolError(name, "keys must be strings of <= 64 characters", key)
            out[key] = _json_value(f"{name}.{key}", x, depth + 1)
        return out
    raise ProtocolError(name, "not a JSON value", v)


# ---------------------------------------------------------------------------------------------
# messages


@dataclass(frozen=True)
class Bearing:
    """One emitter seen by a receiver: ``track`` (signal slot, stable within a round),
    ``emitter`` (its drone number, or None when the sensor withholds it) and ``bearing_rad``
    (its direction in the receiver's body frame, unknown common offset)."""

    track: int
    emitter: int | None
    bearing_rad: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "track", _int("track", self.track, 0, MAX_TRACK))
        if self.emitter is not None:
            object.__setattr__(self, "emitter", _int("emitter", self.emitter, 0, MAX_UAV_ID))
        b = _float("bearing_rad", self.bearing_rad, -MAX_ABS_BEARING_RAD, MAX_ABS_BEARING_RAD)
        object.__setattr__(self, "bearing_rad", b)


@dataclass(frozen=True)
class RoundAnnouncement:
    """Round ``round`` of run ``run``: who emits, who receives, how to explore, the step scale.

    ``k_outer`` is the outer-round index used for the step scale ``eta_outer ** k_outer``;
    ``deadline_s`` is how long (seconds) the conductor waits for the round's reports.
    Emitters include FY00 and FY01; receivers and emitters are disjoint.
    ``hidden_emitters`` counts the further emitters whose numbers the round withholds
    (``--hide-emitter-ids``): then ``emitters`` names only the known ones and each receiver must
    identify the others from its angles alone (paper section 4.2). ``explore`` names the explore
    mode; the protocol checks only its format (:func:`check_explore_name`), a companion counts an
    announcement of a mode it does not know as ``malformed``.
    ``altitude_m`` is the mission altitude above each vehicle's start point (m), the height a
    companion holds unless configured otherwise; it may be absent (None: the companion uses the
    altitude its vehicle settled at), and is then left out of the JSON.
    """

    TYPE: ClassVar[str] = "RoundAnnouncement"
    run: str
    round: int
    emitters: tuple[int, ...]
    receivers: tuple[int, ...]
    explore: str
    k_outer: int
    deadline_s: float
    hidden_emitters: int = 0
    altitude_m: float | None = None

    def __post_init__(self) -> None:
        try:
            check_run(self.run)
        except ValueError as exc:
            raise ProtocolError("run", str(exc), self.run) from None
        object.__setattr__(self, "round", _int("round", self.round, 0, MAX_ROUND))
        em = _ids("emitters", self.emitters, min_len=2, max_len=MAX_BEARINGS)
        if not set(REFERENCE_IDS) <= set(em):
            raise ProtocolError("emitters", "must include FY00 (0) and FY01 (1)", em)
        object.__setattr__(self, "emitters", em)
        rx = _ids("receivers", self.receivers, min_len=0, max_len=MAX_UAV_ID + 1)
        both = set(em) & set(rx)
        if both:
            raise ProtocolError("receivers", "must not include emitters", sorted(both))
        object.__setattr__(self, "receivers", rx)
        check_explore_name(self.explore)
        object.__setattr__(self, "k_outer", _int("k_outer", self.k_outer, 0, MAX_ROUND))
        object.__setattr__(self, "deadline_s", _float("deadline_s", self.deadline_s, 0.0, 86400.0))
        if self.deadline_s <= 0.0:
            raise ProtocolError("deadline_s", "must be > 0", self.deadline_s)
        hidden = _int("hidden_emitters", self.hidden_emitters, 0, MAX_BEARINGS - len(em))
        object.__setattr__(self, "hidden_emitters", hidden)
        if self.altitude_m is not None:
            alt = _float("altitude_m", self.altitude_m, 0.0, MAX_ALTITUDE_M)
            if alt <= 0.0:
                raise ProtocolError("altitude_m", "must be > 0", alt)
            object.__setattr__(self, "altitude_m", alt)

    def check_ids(self, n_drones: int) -> None:
        for name in ("emitters", "receivers"):
            for i, k in enumerate(getattr(self, name)):
                if k >= n_drones:
                    raise ProtocolError(
                        f"{name}[{i}]", f"not a drone of a {n_drones}-drone formation", k
                    )


@dataclass(frozen=True)
class BearingObservation:
    """What receiver ``receiver`` measured in round ``round``: ``seq`` 0 is the round's
    observation, ``seq >= 1`` are probe replies. ``t_s`` is the sensor's time in seconds."""

    TYPE: ClassVar[str] = "BearingObservation"
    receiver: int
    round: int
    seq: int
    t_s: float
    bearings: tuple[Bearing, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "receiver", _int("receiver", self.receiver, 0, MAX_UAV_ID))
        object.__setattr__(self, "round", _int("round", self.round, 0, MAX_ROUND))
        object.__setattr__(self, "seq", _int("seq", self.seq, 0, MAX_ROUND))
        object.__setattr__(self, "t_s", _float("t_s", self.t_s, -MAX_ABS_TIME_S, MAX_ABS_TIME_S))
        bs = self.bearings
        if isinstance(bs, str | bytes) or not isinstance(bs, tuple | list):
            raise ProtocolError("bearings", "must be a list of bearings", bs)
        if not 2 <= len(bs) <= MAX_BEARINGS:
            raise ProtocolError("bearings", f"must hold 2..{MAX_BEARINGS} bearings", len(bs))
        for i, b in enumerate(bs):
            if not isinstance(b, Bearing):
                raise ProtocolError(f"bearings[{i}]", "must be a Bearing", b)
        object.__setattr__(self, "bearings", tuple(bs))
        tracks = [b.track for b in bs]
        if len(set(tracks)) != len(tracks):
            raise ProtocolError("bearings", "tracks must be distinct", tracks)
        known = [b.emitter for b in bs if b.emitter is not None]
        if len(set(known)) != len(known):
            raise ProtocolError("bearings", "emitter ids must be distinct", known)
        if self.receiver in known:
            raise ProtocolError("bearings", "the receiver cannot be its own emitter", self.receiver)

    def check_ids(self, n_drones: int) -> None:
        if self.receiver >= n_drones:
            raise ProtocolError(
                "receiver", f"not a drone of a {n_drones}-drone formation", self.receiver
            )
        for i, b in enumerate(self.bearings):
            if b.emitter is not None and b.emitter >= n_drones:
                raise ProtocolError(
                    f"bearings[{i}].emitter",
                    f"not a drone of a {n_drones}-drone formation",
                    b.emitter,
                )

    def by_track(self) -> dict[int, Bearing]:
        return {b.track: b for b in self.bearings}


@dataclass(frozen=True)
class ProbeRequest:
    """Payload of a ``probe`` get: the float32-exact target (local NED, m) receiver ``receiver``
    just sent over MAVLink for probe ``seq`` (>= 1) of round ``round``."""

    TYPE: ClassVar[str] = "ProbeRequest"
    receiver: int
    round: int
    seq: int
    target_ned: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "receiver", _int("receiver", self.receiver, 0, MAX_UAV_ID))
        object.__setattr__(self, "round", _int("round", self.round, 0, MAX_ROUND))
        object.__setattr__(self, "seq", _int("seq", self.seq, 1, MAX_ROUND))
        object.__setattr__(
            self, "target_ned", _vec("target_ned", self.target_ned, 3, MAX_ABS_TARGET_M)
        )

    def check_ids(self, n_drones: int) -> None:
        if self.receiver >= n_drones:
            raise ProtocolError(
                "receiver", f"not a drone of a {n_drones}-drone formation", self.receiver
            )


@dataclass(frozen=True)
class CompanionStatus:
    """Companion ``uav``'s report. ``round`` is the last round it acted on (-1 before any),
    ``seq`` counts its status messages, ``target_ned`` the target it streams (local NED, m),
    ``position_estimate_xy`` its trilaterated position (formation frame, m),
    ``error_estimate_m`` its estimated distance to its desired place, ``identification`` how
    it labelled the round's emitters, ``probes`` probes taken this round, ``counters`` its
    rejection/refusal counts, ``last_error`` the last problem seen, ``detail`` a short
    human-readable reason for the state (e.g. why it is waiting)."""

    TYPE: ClassVar[str] = "CompanionStatus"
    uav: int
    round: int
    state: str
    seq: int
    target_ned: tuple[float, float, float] | None = None
    position_estimate_xy: tuple[float, float] | None = None
    error_estimate_m: float | None = None
    identification: dict[str, Any] | None = None
    probes: int = 0
    counters: dict[str, int] = field(default_factory=dict)
    last_error: str | None = None
    detail: str | None = None
    t_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "uav", _int("uav", self.uav, 0, MAX_UAV_ID))
        object.__setattr__(self, "round", _int("round", self.round, -1, MAX_ROUND))
        if self.state not in STATES:
            raise ProtocolError("state", f"must be one of {STATES}", self.state)
        object.__setattr__(self, "seq", _int("seq", self.seq, 0, 2**63 - 1))
        if self.target_ned is not None:
            v = _vec("target_ned", self.target_ned, 3, MAX_ABS_TARGET_M)
            object.__setattr__(self, "target_ned", v)
        if self.position_estimate_xy is not None:
            v = _vec("position_estimate_xy", self.position_estimate_xy, 2, MAX_ABS_TARGET_M)
            object.__setattr__(self, "position_estimate_xy", v)
        if self.error_estimate_m is not None:
            e = _float("error_estimate_m", self.error_estimate_m, 0.0, MAX_ABS_TARGET_M)
            object.__setattr__(self, "error_estimate_m", e)
        if self.identification is not None:
            if not isinstance(self.identification, dict):
                raise ProtocolError(
                    "identification", "must be an object or null", self.identification
                )
            ident = _json_value("identification", self.identification, 1)
            object.__setattr__(self, "identification", ident)
        object.__setattr__(self, "probes", _int("probes", self.probes, 0, 2**31 - 1))
        c = self.counters
        if not isinstance(c, dict):
            raise ProtocolError("counters", "must be an object of integers", c)
        if len(c) > MAX_COUNTERS:
            raise ProtocolError("counters", f"more than {MAX_COUNTERS} entries", len(c))
        out: dict[str, int] = {}
        for key, val in c.items():
            if not isinstance(key, str) or not 0 < len(key) <= 64:
                raise ProtocolError("counters", "keys must be strings of 1..64 characters", key)
            out[key] = _int(f"counters.{key}", val, 0, 2**63 - 1)
        object.__setattr__(self, "counters", out)
        if self.last_error is not None:
            object.__setattr__(self, "last_error", _text("last_error", self.last_error))
        if self.detail is not None:
            object.__setattr__(self, "detail", _text("detail", self.detail))
        object.__setattr__(self, "t_s", _float("t_s", self.t_s, -MAX_ABS_TIME_S, MAX_ABS_TIME_S))

    def check_ids(self, n_drones: int) -> None:
        if self.uav >= n_drones:
            raise ProtocolError("uav", f"not a drone of a {n_drones}-drone formation", self.uav)

    @property
    def is_round_report(self) -> bool:
        """True when this status reports its round (done, held_*, emitting)."""
        return self.state in ROUND_REPORT_STATES


MAX_FORMATION_SPEC = 12 * 1024  # inline JSON of MAX_DRONES places fits


def _brief_formation(spec: object) -> Formation:
    """The formation of a brief's spec: ``circle:N:R`` or inline JSON only (a message never names
    a file to read); :class:`ProtocolError` naming the entry otherwise."""
    from protocol.formation_spec import formation_from_json_text, parse_circle
    from protocol.geometry import InvalidFormation

    text = _text("formation", spec, MAX_FORMATION_SPEC)
    try:
        if text.startswith("circle:"):
            return parse_circle(text)
        if text.lstrip().startswith("{"):
            return formation_from_json_text(text, "formation")
    except InvalidFormation as exc:
        raise ProtocolError("formation", str(exc), getattr(exc, "entry", None)) from None
    raise ProtocolError("formation", "must be circle:N:R or inline JSON", text[:64])


@dataclass(frozen=True)
class MissionBrief:
    """A silent mission (``--timing slotted``), given to every companion once before the silence:
    the run, the explore mode, the schedule (emitters of each slot, FY00 and FY01 included), the
    formation (``formation``: a spec, ``circle:N:R`` or inline JSON ``{"desired_xy": ...}``, as
    :func:`protocol.formation_spec.formation_spec` writes it; never a file name), the ADNS search
    parameters the planner simulated
    (``grid_w``, ``grid_h``, ``step0_m``, ``n_inter``, ``eta_inter``, ``eta_outer``) and the slot
    clock: slot r lasts ``[t0_unix_s + r * slot_s, t0_unix_s + (r + 1) * slot_s)`` (unix seconds);
    every move must be settled ``guard_s`` before its slot ends (the clock error the schedule
    tolerates). The receivers of slot r are the drones that do not emit in it.

    Sent as the one pre-mission message on ``emcon/<run>/mission`` or read from a file
    (``emcon-companion --mission FILE``, which also takes ``emcon-simhost plan --json`` output).
    """

    TYPE: ClassVar[str] = "MissionBrief"
    run: str
    explore: str
    schedule: tuple[tuple[int, ...], ...]
    formation: str
    grid_w: int
    grid_h: int
    step0_m: float
    n_inter: int
    eta_inter: float
    eta_outer: float
    t0_unix_s: float
    slot_s: float
    guard_s: float

    def __post_init__(self) -> None:
        try:
            check_run(self.run)
        except ValueError as exc:
            raise ProtocolError("run", str(exc), self.run) from None
        check_explore_name(self.explore)
        sched = self.schedule
        if isinstance(sched, str | bytes) or not isinstance(sched, tuple | list):
            raise ProtocolError("schedule", "must be a list of emitter lists", sched)
        if not 1 <= len(sched) <= MAX_SLOTS:
            raise ProtocolError("schedule", f"must hold 1..{MAX_SLOTS} slots", len(sched))
        rows = []
        for r, row in enumerate(sched):
            em = _ids(f"schedule[{r}]", row, min_len=2, max_len=MAX_BEARINGS)
            if not set(REFERENCE_IDS) <= set(em):
                raise ProtocolError(f"schedule[{r}]", "must include FY00 (0) and FY01 (1)", em)
            rows.append(em)
        object.__setattr__(self, "schedule", tuple(rows))
        n_drones = _brief_formation(self.formation).n_drones
        for name in ("grid_w", "grid_h", "n_inter"):
            object.__setattr__(self, name, _int(name, getattr(self, name), 1, 10_000))
        for name in ("step0_m", "eta_inter", "eta_outer"):
            v = _float(name, getattr(self, name), 0.0, 1.0e4)
            if v <= 0.0:
                raise ProtocolError(name, "must be > 0", v)
            object.__setattr__(self, name, v)
        t0 = _float("t0_unix_s", self.t0_unix_s, 0.0, MAX_ABS_TIME_S)
        object.__setattr__(self, "t0_unix_s", t0)
        slot = _float("slot_s", self.slot_s, 0.0, MAX_SLOT_S)
        if slot <= 0.0:
            raise ProtocolError("slot_s", "must be > 0", slot)
        object.__setattr__(self, "slot_s", slot)
        guard = _float("guard_s", self.guard_s, 0.0, MAX_SLOT_S)
        if not guard < slot / 2:
            raise ProtocolError("guard_s", f"must be below half the slot ({slot / 2:g} s)", guard)
        object.__setattr__(self, "guard_s", guard)
        self.check_ids(n_drones)

    @property
    def desired_formation(self) -> Formation:
        """The :class:`~protocol.geometry.Formation` the ``formation`` spec describes (parsed on
        each call: keep the result)."""
        return _brief_formation(self.formation)

    @property
    def n_drones(self) -> int:
        return self.desired_formation.n_drones

    def check_ids(self, n_drones: int) -> None:
        for r, row in enumerate(self.schedule):
            for i, k in enumerate(row):
                if k >= n_drones:
                    raise ProtocolError(
                        f"schedule[{r}][{i}]", f"not a drone of a {n_drones}-drone formation", k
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
            v = [{"track": b.track, "emitter": b.emitter, "bearing_rad": b.bearing_rad} for b in v]
        elif name == "schedule":
            v = [list(row) for row in v]
        elif isinstance(v, tuple):
            v = list(v)
        obj[name] = v
    return obj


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
    if type(msg) is BearingObservation:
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
_OMITTED_WHEN_NONE = frozenset({"altitude_m"})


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
        elif n in ("target_ned", "position_estimate_xy"):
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
