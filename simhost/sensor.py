"""The simulated direction-finding sensor: bearings from true positions (pure, no I/O).

A real direction finder on a receiver reports, for every signal it hears, a direction in the
receiver's *body* frame, whose heading the drone does not know. This model reproduces that:

* one reading per emitter of the round, on a *track* (a signal slot) whose number is shuffled per
  round (seeded), so the order and the track numbers say nothing about which drone emits;
* ``bearing_rad = wrap_2pi(true direction - heading offset + noise)``, where the heading offset is
  drawn afresh for every observation (uniform in [0, 2*pi)), so only differences between the
  bearings of one observation carry information;
* optional Gaussian noise (``noise_std_rad``) and missed detections (``miss_probability``);
* ``hide_emitter_ids`` withholds the number of every emitter except the known ones (FY00 and FY01),
  so the companion must identify them (paper section 4.2).

Every random draw comes from a generator seeded by ``(seed, round, receiver, seq)``, so a mission is
reproducible and the same observation is measured again identically when asked twice.

The true direction is the one of :func:`protocol.geometry.direction_rad`; the bearing angle of
paper assumption 2 between emitters lo < hi is then ``wrap_2pi(bearing_hi - bearing_lo)``, which
equals :func:`protocol.geometry.bearing_angle` to rounding when there is no noise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from protocol.geometry import TWO_PI, wrap_2pi
from protocol.ids import REFERENCE_IDS

KNOWN_EMITTERS: tuple[int, ...] = REFERENCE_IDS
"""Emitters whose numbers the sensor always gives (the paper's bias-free FY00 and FY01)."""

_TRACK_STREAM = 0x7452  # separates the track-shuffle stream from the per-observation ones
HEADING_STREAM = 0x4EAD  # the drifting heading of a round's snapshots (observe_snapshots)
SNAPSHOT_INTERVAL_S = 0.1  # a round's snapshots are this far apart (--heading-drift-deg-s)


class SensorError(ValueError):
    """An observation that cannot be synthesised (bad receiver, missing or non-finite position)."""


@dataclass(frozen=True)
class Reading:
    """One detected signal: its track, the emitter number (None when withheld), the body bearing."""

    track: int
    emitter: int | None
    bearing_rad: float


@dataclass(frozen=True)
class RoundTracks:
    """Which emitter transmits on which track during one round: ``emitters_by_track[t]``."""

    round: int
    emitters_by_track: tuple[int, ...]

    def track_of(self, emitter: int) -> int:
        try:
            return self.emitters_by_track.index(emitter)
        except ValueError:
            raise SensorError(
                f"emitter {emitter} does not transmit in round {self.round} "
                f"(emitters {sorted(self.emitters_by_track)})"
            ) from None

    @property
    def emitters(self) -> tuple[int, ...]:
        return tuple(sorted(self.emitters_by_track))


@dataclass(frozen=True)
class SensorModel:
    """Parameters of the bearing sensor; see the module docstring.

    ``noise_std_rad`` is the standard deviation of the Gaussian noise added to each bearing,
    ``miss_probability`` the chance that one emitter is not detected in one observation.
    """

    noise_std_rad: float = 0.0
    miss_probability: float = 0.0
    hide_emitter_ids: bool = False
    random_heading: bool = True
    seed: int = 0
    known_emitters: tuple[int, ...] = KNOWN_EMITTERS

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise_std_rad) and self.noise_std_rad >= 0.0):
            raise ValueError(f"noise_std_rad must be finite and >= 0, got {self.noise_std_rad!r}")
        if not (math.isfinite(self.miss_probability) and 0.0 <= self.miss_probability < 1.0):
            raise ValueError(f"miss_probability must be in [0, 1), got {self.miss_probability!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")

    def tracks(self, round_index: int, emitters: Sequence[int]) -> RoundTracks:
        """Shuffle the round's emitters onto tracks 0..n-1, seeded by ``(seed, round)``."""
        ids = [int(e) for e in emitters]
        if len(set(ids)) != len(ids) or not ids:
            raise SensorError(
                f"round {round_index}: emitters must be distinct and non-empty: {ids}"
            )
        rng = np.random.default_rng([self.seed, _TRACK_STREAM, int(round_index)])
        order = rng.permutation(len(ids))
        return RoundTracks(round=int(round_index), emitters_by_track=tuple(ids[i] for i in order))

    def observe(
        self,
        receiver: int,
        receiver_xy: ArrayLike,
        emitter_xy: Mapping[int, ArrayLike],
        tracks: RoundTracks,
        seq: int = 0,
    ) -> tuple[Reading, ...]:
        """The readings of ``receiver`` at ``receiver_xy`` (formation frame), sorted by track.

        ``emitter_xy`` maps each emitter of ``tracks`` to its true position. ``seq`` 0 is the
        round's observation, ``seq >= 1`` probe measurements; each gets its own heading offset.
        """
        if receiver in tracks.emitters_by_track:
            raise SensorError(
                f"receiver {receiver} emits in round {tracks.round}; it cannot listen"
            )
        p = np.asarray(receiver_xy, dtype=float)
        if p.shape != (2,):
            raise SensorError(f"receiver {receiver} position must be 2 finite numbers, got {p!r}")
        px, py = float(p[0]), float(p[1])
        if not (math.isfinite(px) and math.isfinite(py)):
            raise SensorError(f"receiver {receiver} position must be 2 finite numbers, got {p!r}")
        rng = np.random.default_rng([self.seed, int(tracks.round), int(receiver), int(seq)])
        offset_rad = float(rng.uniform(0.0, TWO_PI)) if self.random_heading else 0.0
        readings: list[Reading] = []
        for track, emitter in enumerate(tracks.emitters_by_track):
            if emitter not in emitter_xy:
                raise SensorError(f"round {tracks.round}: no position for emitter {emitter}")
            q = emitter_xy[emitter]
            qx, qy = float(q[0]), float(q[1])
            if not (math.isfinite(qx) and math.isfinite(qy)):
                raise SensorError(f"emitter {emitter} position must be finite, got {q!r}")
            if qx == px and qy == py:
                raise SensorError(f"receiver {receiver} and emitter {emitter} coincide at {p}")
            noise = float(rng.normal(0.0, self.noise_std_rad)) if self.noise_std_rad > 0 else 0.0
            missed = self.miss_probability > 0 and float(rng.random()) < self.miss_probability
            if missed:
                continue
            # direction_rad(p, q) (atan2 of the line p->q), minus the unknown heading, plus noise
            bearing = math.fmod(math.atan2(qy - py, qx - px) - offset_rad + noise, TWO_PI)
            if bearing < 0.0:
                bearing += TWO_PI
            if bearing >= TWO_PI:
                bearing = 0.0
            shown = (
                emitter if (not self.hide_emitter_ids or emitter in self.known_emitters) else None
            )
            readings.append(Reading(track=track, emitter=shown, bearing_rad=bearing))
        return tuple(readings)


def observe_snapshots(
    model: SensorModel,
    receiver: int,
    receiver_xy: ArrayLike,
    emitter_xy: Mapping[int, ArrayLike],
    tracks: RoundTracks,
    snapshots: int,
    heading_drift_rad: float | None = None,
) -> list[tuple[Reading, ...]]:
    """The ``snapshots`` (K) snapshots of one round's observation of ``receiver``.

    Snapshot s is :meth:`SensorModel.observe` with ``seq = s`` (its own noise, misses and, with
    ``model.random_heading``, its own uniform heading). With ``heading_drift_rad`` (use a model
    with ``random_heading=False``) the heading is one uniform draw for the round plus a random
    walk of that std per snapshot, from the generator ``(seed, HEADING_STREAM, round,
    receiver)``, subtracted from every bearing (the result may then be negative: only
    differences matter). The live sensor (:mod:`simhost.sensor_service`) and the planner's noisy
    simulation (:mod:`simhost.planner.noisy`) both measure with this function."""
    if snapshots < 1:
        raise SensorError(f"snapshots must be >= 1, got {snapshots}")
    psi = None
    if heading_drift_rad is not None:
        hr = np.random.default_rng([model.seed, HEADING_STREAM, int(tracks.round), int(receiver)])
        psi = hr.uniform(0.0, TWO_PI) + np.cumsum(
            np.concatenate([[0.0], hr.normal(0.0, heading_drift_rad, snapshots - 1)])
        )
    out = []
    for s in range(snapshots):
        readings = model.observe(receiver, receiver_xy, emitter_xy, tracks, seq=s)
        if psi is not None:
            readings = tuple(
                Reading(rd.track, rd.emitter, rd.bearing_rad - float(psi[s])) for rd in readings
            )
        out.append(readings)
    return out


def bearing_between(readings: Sequence[Reading], lo_track: int, hi_track: int) -> float:
    """Bearing angle (assumption 2) from the reading on ``lo_track`` to the one on ``hi_track``."""
    by_track = {r.track: r.bearing_rad for r in readings}
    for t in (lo_track, hi_track):
        if t not in by_track:
            raise SensorError(f"no reading on track {t} (tracks {sorted(by_track)})")
    return float(wrap_2pi(by_track[hi_track] - by_track[lo_track]))
