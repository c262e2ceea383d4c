"""``events.jsonl``: one JSON object per line, ``{"t_s": <since start>, "event": <name>, ...}``."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


class EventLog:
    """Thread-safe JSON-lines event log; keeps the events in memory too (``events``)."""

    def __init__(
        self, path: Path | None = None, *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._clock = clock
        self._t0 = clock()
        self._lock = threading.Lock()
        self._file: IO[str] | None = open(path, "w") if path is not None else None  # noqa: SIM115
        self.events: list[dict[str, Any]] = []

    def __call__(self, event: str, fields: dict[str, Any] | None = None, /, **kw: Any) -> None:
        self.log(event, **(fields or {}), **kw)

    def log(self, event: str, **fields: Any) -> None:
        rec = {"t_s": round(self._clock() - self._t0, 6), "event": event, **fields}
        line = json.dumps(rec, default=_default)
        with self._lock:
            self.events.append(rec)
            if self._file is not None:
                self._file.write(line + "\n")
                self._file.flush()

    def count(self, event: str) -> int:
        with self._lock:
            return sum(1 for e in self.events if e["event"] == event)

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None


def _default(obj: object) -> object:
    if hasattr(obj, "tolist"):
        return obj.tolist()  # type: ignore[no-any-return]
    if isinstance(obj, tuple | set | frozenset):
        return list(obj)
    return repr(obj)
