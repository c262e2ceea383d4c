"""Observations: one :class:`Bearing`, a receiver's :class:`BearingObservation` (a round's or a
probe's), and the :class:`ProbeRequest` a companion sends for a probe."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from protocol.errors import ProtocolError
from protocol.keys import MAX_UAV_ID
from protocol.messages.values import (
    MAX_ABS_BEARING_RAD,
    MAX_ABS_TARGET_M,
    MAX_ABS_TIME_S,
    MAX_BEARINGS,
    MAX_ROUND,
    MAX_SNAPSHOTS,
    MAX_TRACK,
    _float,
    _int,
    _vec,
)


@dataclass(frozen=True)
class Bearing:
    """One emitter seen by a receiver: ``track`` (signal slot, stable within a round),
    ``emitter`` (its drone number, or None when the sensor withholds it) and ``bearing_rad``
    (its direction in the receiver's body frame, unknown common offset)."""

    track: int
    emitter: int | None
    bearing_rad: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "track", _int("track", self.track, 0, MAX_TRACK))
        if self.emitter is not None:
            object.__setattr__(self, "emitter", _int("emitter", self.emitter, 0, MAX_UAV_ID))
        b = _float("bearing_rad", self.bearing_rad, -MAX_ABS_BEARING_RAD, MAX_ABS_BEARING_RAD)
        object.__setattr__(self, "bearing_rad", b)


@dataclass(frozen=True)
class BearingObservation:
    """What receiver ``receiver`` measured in round ``round``: ``seq`` 0 is the round's
    observation, ``seq >= 1`` are probe replies. ``t_s`` is the sensor's time in seconds.

    ``extra_snapshots`` (round observations only, ``--snapshots K`` > 1): the round's further
    K - 1 snapshots, each a list of 0..16 bearings on the round's tracks (distinct within a
    snapshot; a track names the same emitter in every snapshot), each with its own unknown
    heading offset (a missed signal is just absent).
    None (the default, K = 1) is left out of the JSON, so such payloads are byte-identical to
    the ones before the field existed."""

    TYPE: ClassVar[str] = "BearingObservation"
    receiver: int
    round: int
    seq: int
    t_s: float
    bearings: tuple[Bearing, ...]
    extra_snapshots: tuple[tuple[Bearing, ...], ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "receiver", _int("receiver", self.receiver, 0, MAX_UAV_ID))
        object.__setattr__(self, "round", _int("round", self.round, 0, MAX_ROUND))
        object.__setattr__(self, "seq", _int("seq", self.seq, 0, MAX_ROUND))
        object.__setattr__(self, "t_s", _float("t_s", self.t_s, -MAX_ABS_TIME_S, MAX_ABS_TIME_S))
        bs = self.bearings
        if isinstance(bs, str | bytes) or not isinstance(bs, tuple | list):
            raise ProtocolError("bearings", "must be a list of bearings", bs)
        if not 2 <= len(bs) <= MAX_BEARINGS:
            raise ProtocolError("bearings", f"must hold 2..{MAX_BEARINGS} bearings", len(bs))
        for i, b in enumerate(bs):
            if not isinstance(b, Bearing):
                raise ProtocolError(f"bearings[{i}]", "must be a Bearing", b)
        object.__setattr__(self, "bearings", tuple(bs))
        tracks = [b.track for b in bs]
        if len(set(tracks)) != len(tracks):
            raise ProtocolError("bearings", "tracks must be distinct", tracks)
        known = [b.emitter for b in bs if b.emitter is not None]
        if len(set(known)) != len(known):
            raise ProtocolError("bearings", "emitter ids must be distinct", known)
        if self.receiver in known:
            raise ProtocolError("bearings", "the receiver cannot be its own emitter", self.receiver)
        if self.extra_snapshots is not None:
            object.__setattr__(self, "extra_snapshots", self._check_extra())

    def _check_extra(self) -> tuple[tuple[Bearing, ...], ...]:
        snaps = self.extra_snapshots
        if isinstance(snaps, str | bytes) or not isinstance(snaps, tuple | list):
            raise ProtocolError("extra_snapshots", "must be a list of bearing lists", snaps)
        if self.seq != 0:
            raise ProtocolError("extra_snapshots", "only a round observation (seq 0)", self.seq)
        if not 1 <= len(snaps) <= MAX_SNAPSHOTS - 1:
            raise ProtocolError(
                "extra_snapshots", f"must hold 1..{MAX_SNAPSHOTS - 1} snapshots", len(snaps)
            )
        out = []
        for s, snap in enumerate(snaps):
            name = f"extra_snapshots[{s}]"
            if isinstance(snap, str | bytes) or not isinstance(snap, tuple | list):
                raise ProtocolError(name, "must be a list of bearings", snap)
            if len(snap) > MAX_BEARINGS:
                raise ProtocolError(name, f"must hold 0..{MAX_BEARINGS} bearings", len(snap))
            for i, b in enumerate(snap):
                if not isinstance(b, Bearing):
                    raise ProtocolError(f"{name}[{i}]", "must be a Bearing", b)
            st = [b.track for b in snap]
            if len(set(st)) != len(st):
                raise ProtocolError(name, "tracks must be distinct", st)
            if any(b.emitter == self.receiver for b in snap):
                raise ProtocolError(name, "the receiver cannot be its own emitter", self.receiver)
            out.append(tuple(snap))
        return tuple(out)

    @property
    def snapshots(self) -> tuple[tuple[Bearing, ...], ...]:
        """Every snapshot of the observation: ``bearings`` first, then ``extra_snapshots``."""
        return (self.bearings, *(self.extra_snapshots or ()))

    def check_ids(self, n_drones: int) -> None:
        if self.receiver >= n_drones:
            raise ProtocolError(
                "receiver", f"not a drone of a {n_drones}-drone formation", self.receiver
            )
        by_track = {b.track: b.emitter for b in self.bearings}
        for s, snap in enumerate(self.extra_snapshots or ()):
            for i, b in enumerate(snap):
                if b.emitter != by_track.setdefault(b.track, b.emitter):
                    raise ProtocolError(
                        f"extra_snapshots[{s}][{i}].emitter",
                        "must be the emitter its track has in the other snapshots",
                        b.emitter,
                    )
                if b.emitter is not None and b.emitter >= n_drones:
                    raise ProtocolError(
                        f"extra_snapshots[{s}][{i}].emitter",
                        f"not a drone of a {n_drones}-drone formation",
                        b.emitter,
                    )
        for i, b in enumerate(self.bearings):
            if b.emitter is not None and b.emitter >= n_drones:
                raise ProtocolError(
                    f"bearings[{i}].emitter",
                    f"not a drone of a {n_drones}-drone formation",
                    b.emitter,
                )

    def by_track(self) -> dict[int, Bearing]:
        return {b.track: b for b in self.bearings}


@dataclass(frozen=True)
class ProbeRequest:
    """Payload of a ``probe`` get: the float32-exact target (local NED, m) receiver ``receiver``
    just sent over MAVLink for probe ``seq`` (>= 1) of round ``round``."""

    TYPE: ClassVar[str] = "ProbeRequest"
    receiver: int
    round: int
    seq: int
    target_ned: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "receiver", _int("receiver", self.receiver, 0, MAX_UAV_ID))
        object.__setattr__(self, "round", _int("round", self.round, 0, MAX_ROUND))
        object.__setattr__(self, "seq", _int("seq", self.seq, 1, MAX_ROUND))
        object.__setattr__(
            self, "target_ned", _vec("target_ned", self.target_ned, 3, MAX_ABS_TARGET_M)
        )

    def check_ids(self, n_drones: int) -> None:
        if self.receiver >= n_drones:
            raise ProtocolError(
                "receiver", f"not a drone of a {n_drones}-drone formation", self.receiver
            )
