"""Errors of the PEJE functions."""

from __future__ import annotations

from companion.localization.errors import DegenerateGeometry as _LocalizationDegenerate


class DegenerateGeometry(_LocalizationDegenerate):
    """The round's angles cannot fix the receiver: a non-finite least-squares result (e.g. a
    receiver on an emitter), or an emitter set whose fix at the desired places amplifies emitter
    errors beyond :data:`protocol.conditioning.MAX_FIX_AMPLIFICATION` (receiver nearly collinear
    or concyclic with FY00 and its emitters). The companion holds; the planner holds the same
    receivers (``simhost.planner.encoding``). A :class:`companion.localization.DegenerateGeometry`
    (so one ``except`` catches both); ``context`` holds what led here."""
