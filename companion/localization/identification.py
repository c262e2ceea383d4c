"""Result types and input handling shared by the two emitter-identification methods."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from companion.localization.errors import DuplicateEmitter
from companion.localization.validation import check_angle, check_receiver
from protocol.geometry import Formation, wrap_2pi

Status = Literal["identified", "ambiguous", "inconsistent"]

#: Default assumed maximum deviation of a receiver from its desired place (paper: 20 % of R).
DEFAULT_DEVIATION_M = 20.0


@dataclass(frozen=True)
class Candidate:
    """One labelling hypothesis: ``labels`` are ``(track, emitter id)`` pairs."""

    labels: tuple[tuple[int, int], ...]
    position_xy: tuple[float, float] | None
    residual_rad: float | None = None
    distance_m: float | None = None  # from the receiver's desired place


@dataclass(frozen=True)
class Identification:
    """What an identification method concluded. It never guesses silently:

    * ``identified``: ``labels`` names the emitter of each resolved track and ``position_xy`` is
      the receiver's fix (formation frame) from ``used_tracks`` plus FY00 and FY01;
    * ``ambiguous``: ``candidates`` lists every hypothesis that fits (``labels`` holds only the
      tracks on which all candidates agree, ``position_xy`` is None);
    * ``inconsistent``: no hypothesis fits (receiver outside the assumed deviation, bad data).
    """

    status: Status
    method: str
    receiver: int
    labels: tuple[tuple[int, int], ...]
    position_xy: tuple[float, float] | None
    used_tracks: tuple[int, ...]
    candidates: tuple[Candidate, ...]
    reason: str
    unresolved: tuple[tuple[int, tuple[int, ...]], ...] = field(default=())

    @property
    def identified(self) -> bool:
        return self.status == "identified"

    def label_of(self, track: int) -> int | None:
        for t, k in self.labels:
            if t == track:
                return k
        return None

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (for ``CompanionStatus.identification``)."""
        return {
            "status": self.status,
            "method": self.method,
            "receiver": self.receiver,
            "labels": {str(t): k for t, k in self.labels},
            "position_xy": list(self.position_xy) if self.position_xy else None,
            "used_tracks": list(self.used_tracks),
            "candidates": [
                {
                    "labels": {str(t): k for t, k in c.labels},
                    "position_xy": list(c.position_xy) if c.position_xy else None,
                    "residual_rad": c.residual_rad,
                    "distance_m": c.distance_m,
                }
                for c in self.candidates
            ],
            "reason": self.reason,
        }


@dataclass(frozen=True)
class AngleObservation:
    """Validated input: ``alpha1`` (FY00->FY01) and ``(track, alpha)`` of each unknown emitter."""

    receiver: int
    alpha1_rad: float
    unknown: tuple[tuple[int, float], ...]


def observation_from_alphas(
    formation: Formation, receiver: int, alpha1_rad: float, unknown_alphas_rad: Mapping[int, float]
) -> AngleObservation:
    y = check_receiver(formation, receiver)
    a1 = check_angle("alpha1_rad", alpha1_rad)
    if not unknown_alphas_rad:
        raise ValueError("no unknown-emitter angles given (need at least one track)")
    unknown = []
    for track, a in unknown_alphas_rad.items():
        if isinstance(track, bool) or not isinstance(track, int):
            raise ValueError(f"track must be an int, got {track!r}")
        unknown.append((track, float(wrap_2pi(check_angle(f"alpha of track {track}", a)))))
    n_unknown = len(formation.non_reference_ids) - 1  # every drone but FY00, FY01, the receiver
    if len(unknown) > n_unknown:
        raise DuplicateEmitter(
            [t for t, _ in unknown],
            f"cannot all be distinct: only {n_unknown} unknown emitters exist",
        )
    return AngleObservation(y, float(wrap_2pi(a1)), tuple(unknown))


def observation_from_bearings(
    formation: Formation,
    receiver: int,
    bearing_fy00_rad: float,
    bearing_fy01_rad: float,
    unknown_bearings_rad: Mapping[int, float],
) -> AngleObservation:
    """Body-frame bearings (unknown common offset, counter-clockwise) to bearing angles."""
    b0 = check_angle("bearing_fy00_rad", bearing_fy00_rad)
    b1 = check_angle("bearing_fy01_rad", bearing_fy01_rad)
    alphas = {
        t: float(wrap_2pi(check_angle(f"bearing of track {t}", b) - b0))
        for t, b in unknown_bearings_rad.items()
    }
    return observation_from_alphas(formation, receiver, float(wrap_2pi(b1 - b0)), alphas)


def shared_labels(
    tracks: tuple[int, ...] | list[int], candidates: tuple[Candidate, ...] | list[Candidate]
) -> tuple[tuple[int, int], ...]:
    """The ``(track, emitter)`` labels every candidate agrees on (``candidates[i].labels`` are in
    ``tracks`` order): what an ambiguous identification still settles."""
    common = []
    for i, t in enumerate(tracks):
        values = {c.labels[i][1] for c in candidates}
        if len(values) == 1:
            common.append((t, values.pop()))
    return tuple(common)


def alpha_noise_std(noise_std_rad: float) -> float:
    """Std of a bearing *angle* (difference of two bearings) for a per-bearing noise std."""
    if not (math.isfinite(noise_std_rad) and noise_std_rad >= 0):
        raise ValueError(f"noise_std_rad must be finite and >= 0, got {noise_std_rad!r}")
    return math.sqrt(2.0) * noise_std_rad
