"""Limits of the Zenoh contract and the value checkers every message's ``__post_init__`` uses
(each raises :class:`protocol.errors.ProtocolError` naming the field)."""

from __future__ import annotations

import math
import numbers
import operator

from protocol.errors import ProtocolError
from protocol.keys import MAX_UAV_ID

SCHEMA_VERSION = 1
MAX_PAYLOAD_BYTES = 16 * 1024
MAX_BEARINGS = 16  # bearings in one observation (emitters per round, with room to spare)
MAX_TRACK = 255
MAX_SNAPSHOTS = 64  # snapshots in one round observation (--snapshots K)
MAX_ABS_COVARIANCE_M2 = 1.0e12  # a reported 2x2 covariance entry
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
