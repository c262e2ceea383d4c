"""Structured logs: one JSON object per line on stderr, one line per event.

The record shape is :mod:`protocol.eventlog`'s, shared with the simhost's ``events.jsonl``:
``t`` (unix seconds), ``t_s`` (seconds since the logger was made), ``level``, ``event``, the
logger's static fields (e.g. ``uav``, ``run``) and the event's own fields. Non-finite floats are
written as strings, numpy values as numbers and lists, other non-JSON values with ``repr``.
"""

from __future__ import annotations

import sys
from typing import Any, TextIO

from protocol.eventlog import LEVELS, JsonLines

__all__ = ["LEVELS", "JsonLogger"]


class JsonLogger:
    def __init__(self, level: str = "info", stream: TextIO | None = None, **static: Any) -> None:
        self._out = JsonLines(
            stream if stream is not None else sys.stderr, level=level, source=static
        )
        self.threshold = self._out.threshold
        self.stream = self._out.stream
        self.static = static

    def event(self, event: str, level: str = "info", **fields: Any) -> None:
        self._out.write(event, level, **fields)

    def debug(self, event: str, **f: Any) -> None:
        self.event(event, "debug", **f)

    def info(self, event: str, **f: Any) -> None:
        self.event(event, "info", **f)

    def warning(self, event: str, **f: Any) -> None:
        self.event(event, "warning", **f)

    def error(self, event: str, **f: Any) -> None:
        self.event(event, "error", **f)
