"""Explore modes (pure): how a receiver moves in one round, live and simulated; the one registry.

:data:`EXPLORE_MODES` maps each mode's name to its :class:`ExploreMode` object; every CLI takes
its choices from :func:`explore_mode_names`, and the companion, the planner and the mission look
modes up with :func:`get_explore_mode`. To add a mode: one new module with an ``ExploreMode``
subclass and one line in ``_MODES`` below (docs/peje.md, "Explore modes").
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from companion.explore.base import (
    NO_ESTIMATE,
    Estimate,
    ExploreMode,
    LiveOutcome,
    LiveRound,
    ReceiverBatch,
    RoundIO,
)
from companion.explore.predict import Move, PredictMode, predict_move
from companion.explore.probe import ProbeMode, probe_problem
from protocol.errors import ProtocolError
from protocol.messages import check_explore_name


class UnknownExploreMode(ValueError):
    """An explore mode name that is not registered; ``known`` lists the registered ones."""

    def __init__(self, name: object, known: Iterable[str]) -> None:
        self.name = name
        self.known = tuple(known)
        super().__init__(f"unknown explore mode {name!r} (known: {', '.join(self.known)})")


def make_registry(modes: Iterable[ExploreMode]) -> dict[str, ExploreMode]:
    """``{mode.name: mode}``, checking that every name is valid on the wire and unique and that
    the defaults are usable."""
    out: dict[str, ExploreMode] = {}
    for m in modes:
        try:
            check_explore_name(m.name)
        except ProtocolError as exc:
            raise ValueError(f"explore mode {type(m).__name__}: {exc}") from None
        if m.name in out:
            raise ValueError(f"explore mode {m.name!r} registered twice")
        if not (math.isfinite(m.default_resend_after_s) and m.default_resend_after_s > 0):
            raise ValueError(f"explore mode {m.name!r}: default_resend_after_s must be > 0")
        work = m.slot_work_s
        if work is not None and not (
            isinstance(work, int | float) and math.isfinite(work) and work > 0
        ):
            raise ValueError(f"explore mode {m.name!r}: slot_work_s must be > 0 or None")
        out[m.name] = m
    return out


_MODES: tuple[ExploreMode, ...] = (
    ProbeMode(),
    PredictMode(),
)

EXPLORE_MODES: dict[str, ExploreMode] = make_registry(_MODES)
"""Every explore mode by name (the one registry)."""

# The defaults of the two kinds of run: live missions fly predict (seconds a mission), the
# planner's reproduction of the paper plans probe.
DEFAULT_MISSION_EXPLORE = PredictMode.name
DEFAULT_PLAN_EXPLORE = ProbeMode.name


def explore_mode_names(modes: Mapping[str, ExploreMode] = EXPLORE_MODES) -> tuple[str, ...]:
    """The registered names, in registration order (CLI ``choices``)."""
    return tuple(modes)


def get_explore_mode(
    name: str | ExploreMode, modes: Mapping[str, ExploreMode] = EXPLORE_MODES
) -> ExploreMode:
    """The mode called ``name`` (a mode object is returned as is); raises
    :class:`UnknownExploreMode` naming the known modes."""
    if isinstance(name, ExploreMode):
        return name
    try:
        return modes[name]
    except (KeyError, TypeError):
        raise UnknownExploreMode(name, modes) from None


__all__ = [
    "DEFAULT_MISSION_EXPLORE",
    "DEFAULT_PLAN_EXPLORE",
    "EXPLORE_MODES",
    "NO_ESTIMATE",
    "Estimate",
    "ExploreMode",
    "LiveOutcome",
    "LiveRound",
    "Move",
    "PredictMode",
    "ProbeMode",
    "ReceiverBatch",
    "RoundIO",
    "UnknownExploreMode",
    "explore_mode_names",
    "get_explore_mode",
    "make_registry",
    "predict_move",
    "probe_problem",
]
