"""Errors of the Zenoh message contract."""

from __future__ import annotations


class ProtocolError(ValueError):
    """A message that breaks the contract: bad JSON, wrong type, missing/unknown field, NaN, ...

    ``field`` names the offending field as a path (``"bearings[2].bearing_rad"``), or a pseudo
    field (``"payload"``, ``"schema"``, ``"type"``) for defects of the message as a whole.
    ``reason`` is a short machine-friendly description used as a counter/log reason.
    """

    def __init__(self, field: str, reason: str, value: object = None) -> None:
        self.field = field if len(field) <= 120 else field[:117] + "..."
        self.reason = reason
        self.value = value
        shown = "" if value is None else f" (got {_short(value)})"
        super().__init__(f"field {self.field!r}: {reason}{shown}")


def _short(value: object, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
