"""Structured logs: one JSON object per line on stderr, one line per event.

Each line carries ``t`` (unix seconds), ``level``, ``event``, the logger's static fields (e.g.
``uav``, ``run``) and the event's own fields. Non-JSON values are written with ``repr``.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from typing import Any, TextIO

LEVELS = {"debug": 10, "info": 20, "warning": 30, "error": 40}


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    if v is None or isinstance(v, bool | int | float | str):
        return v
    try:
        return float(v)  # numpy scalars
    except (TypeError, ValueError):
        return repr(v)


class JsonLogger:
    def __init__(self, level: str = "info", stream: TextIO | None = None, **static: Any) -> None:
        if level not in LEVELS:
            raise ValueError(f"log level must be one of {sorted(LEVELS)}, got {level!r}")
        self.threshold = LEVELS[level]
        self.stream = stream if stream is not None else sys.stderr
        self.static = static
        self._lock = threading.Lock()

    def event(self, event: str, level: str = "info", **fields: Any) -> None:
        if LEVELS.get(level, 20) < self.threshold:
            return
        record = {"t": round(time.time(), 6), "level": level, "event": event, **self.static}
        record.update({k: _clean(v) for k, v in fields.items()})
        line = json.dumps(record, separators=(",", ":"), default=repr)
        with self._lock:
            try:
                self.stream.write(line + "\n")
                self.stream.flush()
            except (OSError, ValueError):  # closed stderr must not kill the daemon
                pass

    def debug(self, event: str, **f: Any) -> None:
        self.event(event, "debug", **f)

    def info(self, event: str, **f: Any) -> None:
        self.event(event, "info", **f)

    def warning(self, event: str, **f: Any) -> None:
        self.event(event, "warning", **f)

    def error(self, event: str, **f: Any) -> None:
        self.event(event, "error", **f)
