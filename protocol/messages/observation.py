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
    observation, ``seq >= 1`` are probe replies. ``t_s`` is the sensor's time in seconds."""

    TYPE: ClassVar[str] = "BearingObservation"
    receiver: int
    round: int
    seq: int
    t_s: float
    bearings: tuple[Bearing, ...]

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

    def check_ids(self, n_drones: int) -> None:
        if self.receiver >= n_drones:
            raise ProtocolError(
                "receiver", f"not a drone of a {n_drones}-drone formation", self.receiver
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
