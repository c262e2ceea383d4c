"""Perceive (pure): one BearingObservation -> labelled angles, identification, position estimate.

Angles (paper §4.3.1, assumption 2): the sensor gives body-frame bearings ``b_j`` with an unknown
common heading offset; the bearing angle of emitter j from FY00 is
``alpha_j = wrap_2pi(b_j - b_FY00)`` (the offset cancels). Angles are returned in
:func:`companion.peje.angle_emitters` order (FY01 first, then ascending), the order PEJE uses.

Identification (paper §4.2): FY00 and FY01 always carry their numbers. When the sensor withholds
the others, the localization package identifies the unnamed tracks (``method`` "consistency",
our all-angles test, or "hierarchical", the paper's) without being told who emits. Its answer is
then checked against the round's announcement, which lists the emitters:

* identified, and every label is an announced emitter: accepted;
* identified with a label the announcement does not list: :class:`Ambiguous` (contradiction);
* ambiguous: the candidates whose labels are all announced emitters are kept; exactly one left
  is accepted (``resolved_by`` "announcement"), otherwise :class:`Ambiguous`;
* inconsistent (no labelling fits): :class:`Ambiguous`.

The drone then holds; it never guesses.

Localization (§4.1 generalised): with two or more angles the receiver fixes its position with
:func:`companion.localization.locate_in_formation` (emitters at their desired places).
With one angle (only FY00 and FY01 emit) there is no fix and ``position_estimate_xy`` is None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.localization import DEFAULT_DEVIATION_M, locate_in_formation
from companion.peje import angle_emitters
from protocol.geometry import TWO_PI, Formation
from protocol.messages import BearingObservation, RoundAnnouncement

FloatArray = NDArray[np.float64]

IDENTIFY_METHODS = ("consistency", "hierarchical")


class PerceptionError(ValueError):
    """The observation does not fit the round (missing, extra or foreign emitters)."""


class Ambiguous(ValueError):
    """The round's emitters cannot be identified unambiguously; ``details`` says why."""

    def __init__(
        self, why: str, details: dict[str, Any], candidates: tuple[dict[int, int], ...] = ()
    ) -> None:
        self.why = why
        self.details = details
        #: the labellings (track -> emitter) that still fit, each with only allowed emitters
        self.candidates = candidates
        super().__init__(why)


@dataclass(frozen=True)
class Perception:
    """What one observation says, in PEJE's terms.

    ``emitters`` are the angle emitters (FY01 first, then ascending), ``alpha_rad`` their angles
    from FY00, ``labels`` track -> emitter for every track of the observation (FY00 included),
    ``identification`` a JSON-ready record for the status, ``position_estimate_xy`` the
    formation-frame fix (None with one angle or a degenerate geometry), ``error_estimate_m`` its
    distance to the desired place.
    """

    emitters: tuple[int, ...]
    alpha_rad: FloatArray
    labels: dict[int, int]
    identification: dict[str, Any]
    position_estimate_xy: tuple[float, float] | None
    error_estimate_m: float | None


def alphas(bearings_by_emitter: dict[int, float], emitters: tuple[int, ...]) -> FloatArray:
    """``alpha_j = wrap_2pi(b_j - b_0)`` for j in ``emitters`` (FY00's bearing is the reference).

    Computed in Python floats (a probe round takes hundreds of these): ``x % 2π`` is the same
    floored remainder as numpy's ``np.mod`` (fmod, then the divisor added to a remainder of the
    other sign), and a result of exactly 2π folds to 0 as in :func:`wrap_2pi`: bit-identical.
    """
    b0 = float(bearings_by_emitter[0])
    out = []
    for j in emitters:
        a = (float(bearings_by_emitter[j]) - b0) % TWO_PI
        out.append(0.0 if a >= TWO_PI else a)
    return np.array(out, dtype=float)


def _fit(
    bearings_by_emitter: dict[int, float], formation: Formation, uav: int
) -> tuple[tuple[float, float], float] | None:
    """Least-squares fix and its RMS residual, or None (one angle / degenerate)."""
    if len(bearings_by_emitter) < 3:
        return None
    try:
        fix = locate_in_formation(
            bearings_by_emitter, formation, receiver=uav, initial_xy=formation.desired_xy(uav)
        )
    except ValueError:  # DegenerateGeometry, InvalidAngle, ... are ValueErrors
        return None
    if not all(math.isfinite(v) for v in fix.xy):
        return None
    return fix.xy, fix.residual_rad


@dataclass(frozen=True)
class Labelled:
    """The angles of an observation with every track labelled (see :func:`label`)."""

    emitters: tuple[int, ...]
    alpha_rad: FloatArray
    labels: dict[int, int]
    bearings_by_emitter: dict[int, float]
    identification: dict[str, Any]


def identify_tracks(
    named: dict[int, float],
    unknown: dict[int, float],
    announced: tuple[int, ...],
    formation: Formation,
    uav: int,
    *,
    method: str = "consistency",
    deviation_m: float = DEFAULT_DEVIATION_M,
    noise_std_rad: float = 0.0,
    hidden: bool = False,
) -> tuple[dict[int, int], dict[str, Any]]:
    """Label the ``unknown`` tracks (track -> bearing) with the localization package, checked
    against the ``announced`` emitters. Returns ``(track -> emitter, record)`` or raises
    :class:`Ambiguous`.

    With ``hidden=True`` the announcement names only FY00 and FY01 (``--hide-emitter-ids``), so
    every circle drone but the receiver and the named ones may carry an unknown track: the labels
    come from the angles alone.
    """
    if not unknown:
        return {}, {"method": "given"}
    # imported here: identification needs scipy (0.4 s), which a round with every number given
    # never needs (see companion.localization)
    if method == "consistency":
        from companion.localization import identify_by_consistency as fn
    else:
        from companion.localization import identify as fn
    try:
        ident = fn(
            uav,
            named[0],
            named[1],
            dict(sorted(unknown.items())),
            formation,
            deviation_m=deviation_m,
            noise_std_rad=noise_std_rad,
        )
    except ValueError as exc:
        raise Ambiguous(f"identification failed: {exc}", {"method": method}) from None
    record = ident.to_dict()
    record.pop("receiver", None)
    record["candidates"] = record["candidates"][:8]
    allowed = (set(formation.circle_ids) - {uav} if hidden else set(announced)) - set(named)
    want = set(unknown)
    if ident.status == "identified":
        labels = dict(ident.labels)
        if set(labels) != want:
            raise Ambiguous("identification left tracks unlabelled", record)
        if not set(labels.values()) <= allowed:
            raise Ambiguous(
                f"identified emitters {sorted(labels.values())} are not all announced "
                f"({sorted(allowed)})",
                record,
            )
        return labels, record
    if ident.status == "ambiguous":
        fits = [dict(c.labels) for c in ident.candidates]
        fits = [c for c in fits if set(c) == want and set(c.values()) <= allowed]
        if len(fits) == 1:
            record["status"] = "identified"
            record["resolved_by"] = "announcement"
            record["labels"] = {str(t): k for t, k in sorted(fits[0].items())}
            return fits[0], record
        raise Ambiguous(
            f"{ident.reason}; {len(fits)} of them fit the announced emitters", record, tuple(fits)
        )
    raise Ambiguous(ident.reason or "no labelling fits", record)


def label(
    obs: BearingObservation,
    ann: RoundAnnouncement,
    uav: int,
    formation: Formation,
    *,
    method: str = "consistency",
    deviation_m: float = DEFAULT_DEVIATION_M,
    noise_std_rad: float = 0.0,
) -> Labelled:
    """Label every track and compute PEJE's angles (the part of Perceive a move needs).

    Raises :class:`PerceptionError` when the observation does not fit the announcement (an
    emitter missing, an extra or foreign one) and :class:`Ambiguous` when labels cannot be told.
    """
    named: dict[int, float] = {}
    unknown: dict[int, float] = {}
    labels: dict[int, int] = {}
    for b in obs.bearings:
        if b.emitter is None:
            unknown[b.track] = b.bearing_rad
        else:
            if b.emitter not in ann.emitters:
                raise PerceptionError(f"emitter {b.emitter} does not emit in round {ann.round}")
            named[b.emitter] = b.bearing_rad
            labels[b.track] = b.emitter
    for k in formation.references:
        if k not in named:
            raise PerceptionError(f"FY0{k} is missing or unnamed in the observation")
    n_expected = len(ann.emitters) + ann.hidden_emitters
    if len(obs.bearings) != n_expected:
        raise PerceptionError(
            f"{len(obs.bearings)} bearings for the {n_expected} emitters of round {ann.round} "
            f"(named {ann.emitters}, withheld {ann.hidden_emitters})"
        )
    found, record = identify_tracks(
        named,
        unknown,
        ann.emitters,
        formation,
        uav,
        method=method,
        deviation_m=deviation_m,
        noise_std_rad=noise_std_rad,
        hidden=ann.hidden_emitters > 0,
    )
    labels.update(found)
    emitters = angle_emitters((*ann.emitters, *found.values()), formation)
    by_emitter = dict(named)
    by_emitter.update({found[t]: unknown[t] for t in found})
    record.setdefault("labels", {})
    record["labels"] = {str(t): e for t, e in sorted(labels.items())}
    return Labelled(emitters, alphas(by_emitter, emitters), labels, by_emitter, record)


def locate_self(
    bearings_by_emitter: dict[int, float], formation: Formation, uav: int
) -> tuple[tuple[float, float] | None, float | None, float | None]:
    """``(position_estimate_xy, error_estimate_m, residual_rad)``; Nones without a fix."""
    fit = _fit(bearings_by_emitter, formation, uav)
    if fit is None:
        return None, None, None
    pos = (float(fit[0][0]), float(fit[0][1]))
    d = formation.desired_xy(uav)
    return pos, float(math.hypot(pos[0] - d[0], pos[1] - d[1])), float(fit[1])


def perceive(
    obs: BearingObservation,
    ann: RoundAnnouncement,
    uav: int,
    formation: Formation,
    **identify_kw: Any,
) -> Perception:
    """:func:`label` plus :func:`locate_self` (see the module docstring)."""
    lab = label(obs, ann, uav, formation, **identify_kw)
    pos, err, resid = locate_self(lab.bearings_by_emitter, formation, uav)
    record = dict(lab.identification)
    if resid is not None:
        record["fix_residual_rad"] = resid
    return Perception(
        emitters=lab.emitters,
        alpha_rad=lab.alpha_rad,
        labels=lab.labels,
        identification=record,
        position_estimate_xy=pos,
        error_estimate_m=err,
    )


def alpha_from_reply(
    reply: BearingObservation, labels: dict[int, int], emitters: tuple[int, ...]
) -> FloatArray:
    """Angles of a probe reply, its bearings matched to the round's labels by track.

    Raises :class:`PerceptionError` if a track is missing or unknown.
    """
    by_track = reply.by_track()
    by_emitter: dict[int, float] = {}
    for track, emitter in labels.items():
        if track not in by_track:
            raise PerceptionError(f"probe reply seq {reply.seq} lacks track {track} (FY0{emitter})")
        by_emitter[emitter] = by_track[track].bearing_rad
    extra = set(by_track) - set(labels)
    if extra:
        raise PerceptionError(f"probe reply seq {reply.seq} has unknown tracks {sorted(extra)}")
    return alphas(by_emitter, emitters)
