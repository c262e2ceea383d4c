"""``events.jsonl``: the simhost's event log, one JSON object per line.

The record shape is :mod:`protocol.eventlog`'s, shared with the companions' logs: ``t`` (unix
seconds), ``t_s`` (seconds since the log opened), ``level``, ``event``, the log's source fields
(a mission passes ``run``) and the event's fields. Every record is kept in memory too
(``events``), in the form written.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from protocol.eventlog import JsonLines


class EventLog:
    """Thread-safe JSON-lines event log; keeps the events in memory too (``events``)."""

    def __init__(
        self,
        path: Path | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        **source: Any,
    ) -> None:
        stream = open(path, "w") if path is not None else None  # noqa: SIM115
        self._out = JsonLines(stream, source=source, keep=True, close_stream=True, clock=clock)
        self.events: list[dict[str, Any]] = self._out.records  # type: ignore[assignment]

    def __call__(self, event: str, fields: dict[str, Any] | None = None, /, **kw: Any) -> None:
        self.log(event, **(fields or {}), **kw)

    def log(self, event: str, /, *, level: str = "info", **fields: Any) -> None:
        self._out.write(event, level, **fields)

    def count(self, event: str) -> int:
        return sum(1 for e in list(self.events) if e["event"] == event)

    def close(self) -> None:
        self._out.close()
