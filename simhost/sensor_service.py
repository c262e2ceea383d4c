"""The bearing sensor on Zenoh: round observations and the probe queryable.

* ``emcon/<run>/uav/<k>/bearings``: :meth:`SensorService.publish_round` puts each receiver's
  round observation (seq 0), measured with :class:`simhost.sensor.SensorModel` at the vehicle's
  true position.
  With ``snapshots`` K > 1 the observation carries the round's K snapshots
  (:func:`simhost.sensor.observe_snapshots`: snapshot s drawn as ``seq = s``, each with its own
  heading, or one drifting heading with ``heading_drift_rad``): the first in ``bearings``, the
  others in ``extra_snapshots`` (docs/protocol.md). K = 1 without drift is today's message.
* ``emcon/<run>/uav/<k>/probe``: a queryable per drone. The get's payload is a
  :class:`~protocol.messages.ProbeRequest`; the service waits until vehicle k has applied the
  requested (float32) target (``vehicle.wait_for_target``), then replies with a
  :class:`~protocol.messages.BearingObservation` measured where the vehicle now is, on the same
  tracks as the round. Requests for a foreign receiver, another round, a drone that does not
  listen this round, or a target the vehicle never reaches are answered with an error reply and
  counted.

With ``onboard=True`` (silent missions) the same service is each drone's *own* sensor on its
onboard bus: observations on ``emcon/<run>/uav/<k>/onboard/bearings`` and the probe queryable on
``emcon/<run>/uav/<k>/onboard/probe`` (docs/protocol.md, "Timings"); the slot clock
(:mod:`simhost.silent`) calls :meth:`begin_round` and :meth:`publish_round`.

Hook point: :meth:`SensorService.add_publish_filter` puts a :data:`PublishFilter` between every
round observation and its bearings publisher (fault injection: lose, duplicate, delay, replay).

Probe queries are answered in the queryable callback, which zenoh-python runs on a dispatch thread
of its own per drone (a callback handler each), so a slow vehicle never stalls another drone's
probes nor the session's network threads. A query that arrives before its vehicle has applied the
target (about half of them in a mission: it overtakes the MAVLink packet) waits on the vehicle
there, counted as ``probes_waited_for_vehicle``.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Protocol

import numpy as np
import zenoh

from protocol import keys
from protocol.errors import ProtocolError
from protocol.messages import (
    Bearing,
    BearingObservation,
    ProbeRequest,
    RoundAnnouncement,
    decode,
    encode,
)
from simhost.sensor import Reading, RoundTracks, SensorError, SensorModel, observe_snapshots

log = logging.getLogger(__name__)

PutFn = Callable[[bytes], None]
"""Puts one payload on a key (a publisher's ``put``)."""

PublishFilter = Callable[[int, bytes, PutFn], None]
"""``filter(receiver, payload, put)`` replaces one bearings put: it may call ``put(payload)``
once (pass), never (lose), twice (duplicate), later from a timer (delay) or with other bytes."""


class SensedVehicle(Protocol):
    """What the sensor needs from a simulated vehicle (``simhost.vehicle.SimVehicle``)."""

    @property
    def position_xy(self) -> np.ndarray: ...

    def wait_for_target(self, target_ned: tuple[float, float, float], timeout_s: float) -> bool: ...


def _filtered(f: PublishFilter, k: int, put: PutFn) -> PutFn:
    return lambda payload: f(k, payload, put)


def to_bearings(readings: Iterable[Reading]) -> tuple[Bearing, ...]:
    return tuple(
        Bearing(track=r.track, emitter=r.emitter, bearing_rad=r.bearing_rad) for r in readings
    )


class SensorService:
    """Publishes observations and serves probes for one run; see the module docstring."""

    def __init__(
        self,
        session: zenoh.Session,
        run: str,
        vehicles: Mapping[int, SensedVehicle],
        model: SensorModel,
        *,
        probe_timeout_s: float = 2.0,
        clock: Callable[[], float] = time.monotonic,
        on_event: Callable[[str, dict[str, Any]], None] | None = None,
        onboard: bool = False,
        snapshots: int = 1,
        heading_drift_rad: float | None = None,
    ) -> None:
        if snapshots < 1:
            raise ValueError(f"snapshots must be >= 1, got {snapshots}")
        if heading_drift_rad is not None and model.random_heading:
            raise ValueError("a drifting heading needs a SensorModel with random_heading=False")
        self.snapshots = int(snapshots)
        self.heading_drift_rad = heading_drift_rad
        self._session = session
        self._run = keys.check_run(run)
        self.onboard = onboard
        self._vehicles = dict(vehicles)
        self.model = model
        self._probe_timeout_s = float(probe_timeout_s)
        self._clock = clock
        self._on_event = on_event or (lambda name, fields: None)
        self._lock = threading.Lock()
        self._count_lock = threading.Lock()
        self._round: RoundAnnouncement | None = None
        self._tracks: RoundTracks | None = None
        self.counters: Counter[str] = Counter()
        self.probes_per_uav: Counter[int] = Counter()
        self._publishers: dict[int, Any] = {}
        self._publish_filters: list[PublishFilter] = []
        self._queryables: list[Any] = []
        self._closed = False

    # ---- lifecycle -------------------------------------------------------------------------

    def start(self) -> None:
        bearings_key = keys.onboard_bearings_key if self.onboard else keys.bearings_key
        probe_key = keys.onboard_probe_key if self.onboard else keys.probe_key
        for k in sorted(self._vehicles):
            self._publishers[k] = self._session.declare_publisher(
                bearings_key(self._run, k), encoding=zenoh.Encoding.APPLICATION_JSON
            )
            self._queryables.append(
                self._session.declare_queryable(probe_key(self._run, k), self._on_query(k))
            )

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for qa in self._queryables:
            with contextlib.suppress(Exception):  # the session may be closed already
                qa.undeclare()
        for pub in self._publishers.values():
            with contextlib.suppress(Exception):
                pub.undeclare()

    def __enter__(self) -> SensorService:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add_publish_filter(self, f: PublishFilter) -> None:
        """Route every later bearings put through ``f`` (filters added later run first)."""
        self._publish_filters.append(f)

    def _put_bearings(self, k: int, payload: bytes) -> None:
        put: PutFn = self._publishers[k].put
        for f in self._publish_filters:
            put = _filtered(f, k, put)
        put(payload)

    # ---- rounds ----------------------------------------------------------------------------

    def begin_round(
        self, announcement: RoundAnnouncement, emitters: tuple[int, ...] | None = None
    ) -> RoundTracks:
        """Make ``announcement`` the current round; returns its (seeded, shuffled) tracks.

        ``emitters`` are the round's true emitters when the announcement withholds some of them
        (``hidden_emitters``); by default the announced ones."""
        tracks = self.model.tracks(announcement.round, emitters or announcement.emitters)
        with self._lock:
            self._round = announcement
            self._tracks = tracks
        return tracks

    def end_round(self) -> None:
        with self._lock:
            self._round = None
            self._tracks = None

    def wait_subscribers(self, receivers: Iterable[int], timeout_s: float) -> list[int]:
        """Wait until each receiver's bearings publisher has a matching subscriber.

        Returns the receivers still unmatched at the timeout (empty when all matched).
        """
        pending = set(receivers)
        deadline = self._clock() + timeout_s
        while pending:
            pending = {k for k in pending if not self._publishers[k].matching_status.matching}
            if not pending or self._clock() >= deadline:
                break
            time.sleep(0.005)
        return sorted(pending)

    def measure(self, receiver: int, seq: int) -> BearingObservation | None:
        """Measure ``receiver`` now, in the current round; None when too few signals detected."""
        with self._lock:
            tracks = self._tracks
        if tracks is None:
            raise SensorError("no round in progress")
        emitter_xy = {e: self._vehicles[e].position_xy for e in tracks.emitters_by_track}
        here = self._vehicles[receiver].position_xy
        extra = None
        if seq == 0 and (self.snapshots > 1 or self.heading_drift_rad is not None):
            snaps = observe_snapshots(
                self.model,
                receiver,
                here,
                emitter_xy,
                tracks,
                self.snapshots,
                self.heading_drift_rad,
            )
            # the first snapshot with two bearings carries the message (misses)
            first = next((i for i, rs in enumerate(snaps) if len(rs) >= 2), 0)
            readings = snaps[first]
            if len(snaps) > 1:
                extra = tuple(to_bearings(rs) for i, rs in enumerate(snaps) if i != first)
                self._count("snapshots_published", len(snaps))
        else:
            readings = self.model.observe(receiver, here, emitter_xy, tracks, seq=seq)
        if len(readings) < 2:
            self._count("observations_too_few_signals")
            return None
        self._count("readings_missed", len(tracks.emitters_by_track) - len(readings))
        return BearingObservation(
            receiver=receiver,
            round=tracks.round,
            seq=seq,
            t_s=self._clock(),
            bearings=to_bearings(readings),
            extra_snapshots=extra,
        )

    def publish_round(self, receivers: Iterable[int]) -> list[int]:
        """Publish the round observation (seq 0) of every receiver; returns those published."""
        sent = []
        for k in receivers:
            obs = self.measure(k, 0)
            if obs is None:
                self._on_event("observation_skipped", {"uav": k, "reason": "too few signals"})
                continue
            self._put_bearings(k, encode(obs))
            self._count("observations_published")
            sent.append(k)
        return sent

    # ---- probes ----------------------------------------------------------------------------

    def _on_query(self, k: int) -> Callable[[Any], None]:
        """The queryable callback of drone ``k``: check, wait for the vehicle, answer.

        zenoh-python runs each Python callback handler on its own dispatch thread (the default
        ``indirect`` handlers), so this callback may block while drone ``k``'s vehicle applies
        the target: it delays only drone ``k``'s next query (which its companion sends only after
        this reply), never another drone's probes nor the session's network threads."""

        def on_query(query: Any) -> None:
            try:
                self._answer_probe(k, query)
            except Exception as exc:  # never let one bad query escape into Zenoh
                self._count("probe_errors")
                log.exception("probe for uav %d failed", k)
                self._reply_err(query, f"sensor error: {exc}")
            finally:
                with contextlib.suppress(Exception):
                    query.drop()

        return on_query

    def _count(self, name: str, n: int = 1) -> None:
        # probes are answered on one Zenoh dispatch thread per drone: keep the counts exact
        with self._count_lock:
            self.counters[name] += n

    def _reject(self, query: Any, reason: str, message: str, **fields: Any) -> None:
        self._count(f"probe_rejected_{reason}")
        self._on_event("probe_rejected", {"reason": reason, "message": message, **fields})
        self._reply_err(query, message)

    @staticmethod
    def _reply_err(query: Any, message: str) -> None:
        with contextlib.suppress(Exception):
            query.reply_err(message.encode())

    def _answer_probe(self, k: int, query: Any) -> None:
        """Check, wait for the vehicle and answer one probe query (blocking)."""
        req = self._check_probe(k, query)
        if req is not None:
            self._finish_probe(k, query, req)

    def _check_probe(self, k: int, query: Any) -> ProbeRequest | None:
        """The query's valid :class:`ProbeRequest` for drone ``k`` this round, or None after an
        error reply (counted)."""
        self._count("probe_requests")
        payload = query.payload
        if payload is None:
            self._reject(query, "empty", f"probe for uav {k} without a ProbeRequest payload")
            return None
        try:
            req = decode(payload.to_bytes(), ProbeRequest)
        except ProtocolError as exc:
            self._reject(query, "malformed", f"bad ProbeRequest for uav {k}: {exc}", uav=k)
            return None
        if req.receiver != k:
            self._reject(
                query,
                "foreign_receiver",
                f"ProbeRequest for receiver {req.receiver} on uav {k}'s probe key",
                uav=k,
                receiver=req.receiver,
            )
            return None
        with self._lock:
            current = self._round
        if current is None or req.round != current.round:
            self._reject(
                query,
                "wrong_round",
                f"ProbeRequest for round {req.round}, current round "
                f"{None if current is None else current.round}",
                uav=k,
                round=req.round,
            )
            return None
        if k not in current.receivers:
            self._reject(
                query, "not_receiver", f"uav {k} does not listen in round {req.round}", uav=k
            )
            return None
        return req

    def _finish_probe(self, k: int, query: Any, req: ProbeRequest) -> None:
        """Wait until vehicle ``k`` holds the request's target, then answer."""
        vehicle = self._vehicles[k]
        target = tuple(req.target_ned)
        if not vehicle.wait_for_target(target, 0.0):  # the query overtook the MAVLink target
            self._count("probes_waited_for_vehicle")
            if not vehicle.wait_for_target(target, self._probe_timeout_s):
                self._reject(
                    query,
                    "target_not_reached",
                    f"uav {k} did not reach target {req.target_ned} within "
                    f"{self._probe_timeout_s} s",
                    uav=k,
                )
                return
        self._reply_probe(k, query, req)

    def _reply_probe(self, k: int, query: Any, req: ProbeRequest) -> None:
        """Measure where vehicle ``k`` is now and reply (the target is held)."""
        obs = self.measure(k, req.seq)
        if obs is None:
            self._reject(query, "too_few_signals", f"uav {k}: fewer than 2 signals detected", uav=k)
            return
        query.reply(query.key_expr, encode(obs))
        with self._count_lock:
            self.counters["probe_replies"] += 1
            self.probes_per_uav[k] += 1
