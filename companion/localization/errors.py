"""Errors raised by the localization core. All subclass :class:`ValueError` and carry context."""

from __future__ import annotations

from typing import Any

from protocol.geometry import InvalidDroneId


class DegenerateGeometry(ValueError):
    """The angles cannot fix a point (coincident circles, receiver collinear with emitters...).

    ``context`` holds the inputs that led here so a caller can log them.
    """

    def __init__(self, why: str, **context: Any) -> None:
        self.why = why
        self.context = context
        detail = ", ".join(f"{k}={v!r}" for k, v in context.items())
        super().__init__(f"degenerate geometry: {why}" + (f" ({detail})" if detail else ""))


class InvalidAngle(ValueError):
    """An angle or bearing that is NaN, infinite or otherwise unusable."""

    def __init__(self, name: str, value: object) -> None:
        self.name = name
        self.value = value
        super().__init__(f"{name} must be a finite angle in radians, got {value!r}")


class InvalidEmitter(InvalidDroneId):
    """An emitter number in the formation but unusable here (the receiver itself, 0 or 1)."""


class DuplicateEmitter(ValueError):
    """The same emitter (number or position) given twice."""

    def __init__(self, what: object, why: str = "given more than once") -> None:
        self.what = what
        super().__init__(f"emitter {what!r} {why}")
