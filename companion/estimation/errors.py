"""Errors of the estimation core. All subclass :class:`ValueError` and carry their context."""

from __future__ import annotations

from typing import Any

from companion.localization.errors import DegenerateGeometry as _LocalizationDegenerate
from companion.peje.predict import DegenerateGeometry


class DegenerateFix(DegenerateGeometry, _LocalizationDegenerate):
    """The snapshots do not fix the origin: too few bearings, rank-deficient information (every
    snapshot on one circle with the emitters, only FY00 and FY01 heard, ...), a receiver on an
    emitter, or a non-finite solution.

    It is both :class:`companion.peje.DegenerateGeometry` and the localization package's
    ``DegenerateGeometry``, so a caller catching either sees it. ``context`` names what was wrong
    (``rank``, ``eigenvalues``, ``n_bearings``...).
    """

    def __init__(self, why: str, **context: Any) -> None:
        self.why = why
        self.context = context
        detail = ", ".join(f"{k}={v!r}" for k, v in context.items())
        ValueError.__init__(
            self, f"degenerate geometry: {why}" + (f" ({detail})" if detail else "")
        )


class InvalidSnapshot(ValueError):
    """A snapshot or emitter belief that cannot be used (non-finite, duplicated, unknown id)."""

    def __init__(self, why: str, **context: Any) -> None:
        self.why = why
        self.context = context
        detail = ", ".join(f"{k}={v!r}" for k, v in context.items())
        super().__init__(why + (f" ({detail})" if detail else ""))
