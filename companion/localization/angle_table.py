"""The angle database of §4.2.1-4.2.2: Table 7 (deviation-free alpha2) and Table 8 (its range when
the receiver is off its place), with the overlap bands where one angle fits two emitters.

Receiver FY0Y and unknown emitter FY0X on the circle (2 <= X, Y <= n, X != Y). Everything depends
only on the offset ``k = (X - Y) mod n`` (rotating the formation by one spacing maps FY0Y to
FY0(Y+1) and keeps FY00 fixed).

Table 7 / Eq. 14. With ``Delta = k * 2*pi/n`` the central angle from FY0Y to FY0X (counter-
clockwise, in (0, 2*pi)), the chord FY0Y->FY0X points at ``(phi_X + phi_Y)/2 + pi/2`` and the radius
FY0Y->FY00 at ``phi_Y + pi``, so

    alpha2 = Delta/2 - pi/2  (mod 2*pi)   i.e. in turns: k/(2n) - 1/4 (mod 1)

which is Eq. 14's four cases (``5*pi/2 + pi*(X-Y)/9`` for X - Y < -4, ``pi/2 + ...`` for
-4 <= X - Y < 0, ``3*pi/2 + ...`` for 0 < X - Y <= 4, ``-pi/2 + ...`` for X - Y > 4; the printed
text lost the last minus sign). :func:`nominal_alpha2_turns` returns it as an exact fraction.

Table 8. ``alpha2(p) = arg(FY0X - p) - arg(FY00 - p)`` is the imaginary part of a holomorphic
function of p (``log((X - p)/(O - p))``), hence harmonic on the deviation disk as long as the disk
holds neither emitter: by the maximum principle its extremes lie on the boundary circle. We sweep
the boundary densely (deterministic) and polish each extreme with a bounded Brent search.

Circles only. The tables exist because of the circle's rotational symmetry (everything depends on
the offset ``k``); :func:`angle_table` and :func:`deviation_intervals` raise
:class:`protocol.geometry.NotACircle` for any other formation, whose receivers use the
consistency identifier (``companion.localization.identify_by_consistency``) instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from scipy.optimize import minimize_scalar

from protocol.geometry import (
    PAPER_FORMATION,
    TWO_PI,
    Formation,
    NotACircle,
    bearing_angle,
    polar_to_xy,
    wrap_pi,
)

#: Boundary samples of the deviation circle before the Brent polish.
BOUNDARY_SAMPLES = 4096


def require_circle(formation: Formation, what: str) -> None:
    """:class:`NotACircle` unless ``formation`` is a circle (the paper's Tables 7-8 need one)."""
    if not formation.is_circle:
        raise NotACircle(
            f"{what} (the paper's Tables 7-8; use identify_by_consistency on other formations)",
            formation,
        )


def offset_of(formation: Formation, emitter: int, receiver: int) -> int:
    """``k = (X - Y) mod n`` for emitter FY0X and receiver FY0Y on the circle."""
    return (emitter - receiver) % formation.n_circle


def emitter_at_offset(formation: Formation, receiver: int, offset: int) -> int:
    """The circle drone FY0X with ``(X - Y) mod n == offset`` (may be 1, which is FY01)."""
    return (receiver - 1 + offset) % formation.n_circle + 1


def nominal_alpha2_turns(formation: Formation, offset: int) -> Fraction:
    """Eq. 14 exactly, in turns in [0, 1): ``k/(2n) - 1/4 mod 1``."""
    k = offset % formation.n_circle
    if k == 0:
        raise ValueError(f"offset {offset!r} is the receiver itself (X == Y)")
    return (Fraction(k, 2 * formation.n_circle) - Fraction(1, 4)) % 1


def nominal_alpha2_rad(formation: Formation, offset: int) -> float:
    """Eq. 14 in radians, in [0, 2*pi)."""
    return float(nominal_alpha2_turns(formation, offset)) * TWO_PI


@dataclass(frozen=True)
class AngleEntry:
    emitter: int  # X
    receiver: int  # Y
    alpha2_turns: Fraction  # exact
    alpha2_rad: float


@dataclass(frozen=True)
class AngleTable:
    """Table 7: ``alpha2`` at receiver FY0Y for unknown emitter FY0X, formation deviation-free."""

    formation: Formation
    entries: tuple[AngleEntry, ...]

    def alpha2_rad(self, emitter: int, receiver: int) -> float:
        return self._entry(emitter, receiver).alpha2_rad

    def alpha2_turns(self, emitter: int, receiver: int) -> Fraction:
        return self._entry(emitter, receiver).alpha2_turns

    def _entry(self, emitter: int, receiver: int) -> AngleEntry:
        for e in self.entries:
            if e.emitter == emitter and e.receiver == receiver:
                return e
        raise KeyError(f"no Table 7 entry for emitter {emitter!r}, receiver {receiver!r}")

    @property
    def ids(self) -> tuple[int, ...]:
        """Rows (X) and columns (Y): 2..n."""
        return tuple(self.formation.non_reference_ids)


def angle_table(formation: Formation = PAPER_FORMATION) -> AngleTable:
    """Table 7 for any circle (rows X = 2..n, columns Y = 2..n, X != Y); :class:`NotACircle`
    for other formations."""
    require_circle(formation, "angle_table")
    entries = []
    for x in formation.non_reference_ids:
        for y in formation.non_reference_ids:
            if x == y:
                continue
            turns = nominal_alpha2_turns(formation, offset_of(formation, x, y))
            entries.append(AngleEntry(x, y, turns, float(turns) * TWO_PI))
    return AngleTable(formation, tuple(entries))


@dataclass(frozen=True)
class AlphaInterval:
    """Range of alpha2 for one offset when the receiver is within ``deviation_m`` of its place.

    ``lo_rad`` / ``hi_rad`` are unwrapped around ``nominal_rad`` (``lo <= nominal <= hi``; they can
    leave [0, 2*pi) for nominal values near 0). ``argmin_xy`` / ``argmax_xy`` are the extreme
    receiver positions for the representative receiver FY0Y at polar angle 0.
    """

    offset: int
    nominal_rad: float
    lo_rad: float
    hi_rad: float

    def contains(self, alpha_rad: float, tol_rad: float = 0.0) -> bool:
        a = self.nominal_rad + float(wrap_pi(alpha_rad - self.nominal_rad))
        return self.lo_rad - tol_rad <= a <= self.hi_rad + tol_rad


@dataclass(frozen=True)
class OverlapBand:
    """An angle band that two offsets' intervals share (one angle fits two emitters)."""

    lo_rad: float
    hi_rad: float
    offsets: tuple[int, int]


@dataclass(frozen=True)
class DeviationIntervals:
    """Table 8 plus its overlap bands."""

    formation: Formation
    deviation_m: float
    intervals: tuple[AlphaInterval, ...]  # by offset 1..n-1
    overlaps: tuple[OverlapBand, ...]

    def interval(self, offset: int) -> AlphaInterval:
        k = offset % self.formation.n_circle
        for iv in self.intervals:
            if iv.offset == k:
                return iv
        raise KeyError(f"no interval for offset {offset!r}")

    def candidate_offsets(self, alpha_rad: float, tol_rad: float = 0.0) -> tuple[int, ...]:
        """Offsets whose interval holds ``alpha_rad`` (widened by ``tol_rad``)."""
        return tuple(iv.offset for iv in self.intervals if iv.contains(alpha_rad, tol_rad))


def _alpha_on_boundary(
    formation: Formation, offset: int, deviation_m: float, t: np.ndarray
) -> np.ndarray:
    nominal = nominal_alpha2_rad(formation, offset)
    centre = polar_to_xy(formation.radius_m, 0.0)
    emitter = polar_to_xy(formation.radius_m, offset * formation.spacing_rad)
    p = centre + deviation_m * np.stack([np.cos(t), np.sin(t)], axis=-1)
    a = bearing_angle(p, np.zeros(2), emitter)
    return nominal + wrap_pi(a - nominal)


def alpha_interval(formation: Formation, offset: int, deviation_m: float) -> AlphaInterval:
    """Exact (to ~1e-12 rad) min/max of alpha2 over the deviation disk for one offset."""
    k = offset % formation.n_circle
    nominal = nominal_alpha2_rad(formation, k)
    if deviation_m == 0.0:
        return AlphaInterval(k, nominal, nominal, nominal)
    t = np.linspace(0.0, TWO_PI, BOUNDARY_SAMPLES, endpoint=False)
    a = _alpha_on_boundary(formation, k, deviation_m, t)
    dt = TWO_PI / BOUNDARY_SAMPLES
    out = []
    for sign, i in ((1.0, int(np.argmin(a))), (-1.0, int(np.argmax(a)))):
        # minimise sign * alpha: sign = +1 finds the minimum, -1 the maximum

        def f(tt: float, sign: float = sign) -> float:
            return sign * float(_alpha_on_boundary(formation, k, deviation_m, np.array([tt]))[0])

        res = minimize_scalar(
            f, bounds=(t[i] - dt, t[i] + dt), method="bounded", options={"xatol": 1e-13}
        )
        best = min(float(res.fun), sign * float(a[i]))  # the better of Brent and the sweep
        out.append(sign * best)
    return AlphaInterval(k, nominal, min(out[0], nominal), max(out[1], nominal))


def deviation_intervals(
    formation: Formation = PAPER_FORMATION, deviation_m: float = 20.0
) -> DeviationIntervals:
    """Table 8 for any circle: alpha2 range per nominal value, and the overlap bands
    (:class:`NotACircle` for other formations).

    ``deviation_m`` must be finite, >= 0 and smaller than the distance from a receiver's place to
    its nearest possible emitter (the neighbour on the circle, and FY00).
    """
    require_circle(formation, "deviation_intervals")
    if not (isinstance(deviation_m, int | float) and math.isfinite(deviation_m)):
        raise ValueError(f"deviation_m must be a finite number, got {deviation_m!r}")
    chord = 2.0 * formation.radius_m * math.sin(formation.spacing_rad / 2.0)
    limit = min(chord, formation.radius_m)
    if not 0.0 <= deviation_m < limit:
        raise ValueError(
            f"deviation_m must be in [0, {limit:.6g}) m (the nearest emitter's distance) for this "
            f"formation, got {deviation_m!r}"
        )
    ivs = tuple(alpha_interval(formation, k, deviation_m) for k in range(1, formation.n_circle))
    bands = []
    for i, a in enumerate(ivs):
        for b in ivs[i + 1 :]:
            for shift in (-TWO_PI, 0.0, TWO_PI):
                lo = max(a.lo_rad, b.lo_rad + shift)
                hi = min(a.hi_rad, b.hi_rad + shift)
                if lo <= hi:
                    lo_w = lo % TWO_PI
                    bands.append(OverlapBand(lo_w, lo_w + (hi - lo), (a.offset, b.offset)))
    bands.sort(key=lambda band: band.lo_rad)
    return DeviationIntervals(formation, float(deviation_m), ivs, tuple(bands))
