"""Structured event logs: one JSON object per line, one record shape for every process.

The companion's stderr log (:class:`companion.logs.JsonLogger`) and the simhost's
``events.jsonl`` (:class:`simhost.events.EventLog`) are both written by :class:`JsonLines`, so a
line from either reads the same::

    {"t": <unix s>, "t_s": <s since the log opened>, "level": "info", "event": "<name>",
     <source fields, e.g. "uav", "run">, <the event's own fields>}

An event field of the same name as a source field wins. Values are made JSON-safe by
:func:`clean`: non-finite floats become the strings ``"nan"``, ``"inf"``, ``"-inf"`` (the file
stays strict JSON), numpy arrays lists, numpy scalars Python numbers, tuples and sets lists, dict
keys strings, anything else its ``repr``.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, TextIO

LEVELS = {"debug": 10, "info": 20, "warning": 30, "error": 40}


def clean(v: Any) -> Any:
    """``v`` as a JSON-safe value (see the module docstring)."""
    if isinstance(v, bool) or v is None or isinstance(v, int | str):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else repr(v)
    if isinstance(v, Mapping):
        return {str(k): clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple | set | frozenset):
        return [clean(x) for x in v]
    tolist = getattr(v, "tolist", None)  # numpy arrays and scalars
    if callable(tolist):
        try:
            return clean(tolist())
        except (TypeError, ValueError):
            return repr(v)
    try:
        return clean(float(v))  # other number types
    except (TypeError, ValueError):
        return repr(v)


def check_level(level: str) -> int:
    """The numeric threshold of ``level``; ValueError naming the levels otherwise."""
    if level not in LEVELS:
        raise ValueError(f"log level must be one of {sorted(LEVELS)}, got {level!r}")
    return LEVELS[level]


class JsonLines:
    """Thread-safe JSON-lines writer with static source fields and a level threshold.

    ``stream`` may be None (records only kept in memory when ``keep``). A closed or failing
    stream never raises: a daemon must not die of its log. ``close_stream`` closes ``stream``
    on :meth:`close` (for files the writer opened).
    """

    def __init__(
        self,
        stream: TextIO | None,
        *,
        level: str = "info",
        source: Mapping[str, Any] | None = None,
        keep: bool = False,
        close_stream: bool = False,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.threshold = check_level(level)
        self.stream = stream
        self.source = {str(k): clean(v) for k, v in (source or {}).items()}
        self.records: list[dict[str, Any]] | None = [] if keep else None
        self._close_stream = close_stream
        self._clock = clock
        self._wall = wall_clock
        self._t0 = clock()
        self._lock = threading.Lock()

    def record(self, event: str, level: str = "info", **fields: Any) -> dict[str, Any]:
        """The record of ``event`` now (not written)."""
        rec: dict[str, Any] = {
            "t": round(self._wall(), 6),
            "t_s": round(self._clock() - self._t0, 6),
            "level": level,
            "event": event,
            **self.source,
        }
        rec.update({str(k): clean(v) for k, v in fields.items()})
        return rec

    def write(self, event: str, level: str = "info", **fields: Any) -> dict[str, Any] | None:
        """Write (and keep) the record of ``event``; None when below the level threshold."""
        if LEVELS.get(level, 20) < self.threshold:
            return None
        rec = self.record(event, level, **fields)
        line = json.dumps(rec, separators=(",", ":"), allow_nan=False)
        with self._lock:
            if self.records is not None:
                self.records.append(rec)
            if self.stream is not None:
                try:
                    self.stream.write(line + "\n")
                    self.stream.flush()
                except (OSError, ValueError):  # closed stderr or file
                    pass
        return rec

    def close(self) -> None:
        with self._lock:
            stream, self.stream = self.stream, None
        if stream is not None and self._close_stream:
            stream.close()
