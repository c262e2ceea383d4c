"""The radio tap: everything that crosses the radio in a mission, counted at the router.

A drone's onboard bus is ``emcon/<run>/uav/<k>/onboard/**`` (:func:`protocol.keys.onboard_uav`);
every other key is the radio. The tap sits in the simhost's session, which is the router of an
embedded mission, so it sees every put, delete, liveliness token and query of every client:

* a subscriber on ``**`` (puts and deletes),
* a liveliness subscriber on ``**`` (with history: tokens declared before it),
* a queryable on ``**`` that answers nothing and finishes at once (measured: a probe get beside
  it still gets the sensor's reply, 0.18 ms a get on loopback).

Each radio event is kept with its unix time, key and kind; onboard traffic is only counted per
drone. :meth:`RadioTap.summary` splits the radio events at the silence's start.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import zenoh

from protocol import keys

MAX_KEPT = 10_000  # radio events kept (each is also counted)


class RadioTap:
    """Counts radio and onboard traffic of run ``run`` (and the radio of any other run)."""

    def __init__(
        self, session: zenoh.Session, run: str, clock: Callable[[], float] = time.time
    ) -> None:
        self._session = session
        self.run = keys.check_run(run)
        self._clock = clock
        self._lock = threading.Lock()
        self._entities: list[Any] = []
        self.radio: list[dict[str, Any]] = []  # {"t", "kind", "key"}
        self.radio_count: Counter[str] = Counter()  # kind -> count
        self.onboard: Counter[int] = Counter()  # drone -> puts and queries on its onboard bus

    def start(self) -> None:
        s = self._session
        self._entities.append(s.declare_subscriber("**", self._on_sample))
        self._entities.append(s.liveliness().declare_subscriber("**", self._on_token, history=True))
        self._entities.append(s.declare_queryable("**", self._on_query, complete=False))

    def close(self) -> None:
        for e in self._entities:
            with contextlib.suppress(Exception):
                e.undeclare()
        self._entities.clear()

    def _record(self, kind: str, key: str) -> None:
        k = keys.onboard_uav(key, self.run)
        with self._lock:
            if k is not None:
                self.onboard[k] += 1
                return
            self.radio_count[kind] += 1
            if len(self.radio) < MAX_KEPT:
                self.radio.append({"t": self._clock(), "kind": kind, "key": key})

    def _on_sample(self, sample: zenoh.Sample) -> None:
        kind = "put" if sample.kind == zenoh.SampleKind.PUT else "delete"
        self._record(kind, str(sample.key_expr))

    def _on_token(self, sample: zenoh.Sample) -> None:
        kind = "token" if sample.kind == zenoh.SampleKind.PUT else "token_gone"
        self._record(kind, str(sample.key_expr))

    def _on_query(self, query: Any) -> None:
        try:
            self._record("query", str(query.key_expr))
        finally:
            with contextlib.suppress(Exception):
                query.drop()

    def summary(self, silence_from_s: float | None = None) -> dict[str, Any]:
        """``report.json``'s ``radio``: every radio event before and during the silence (from
        ``silence_from_s``), by kind and key, and the onboard traffic per drone."""
        with self._lock:
            events = list(self.radio)
            onboard = dict(self.onboard)
        t = silence_from_s if silence_from_s is not None else float("inf")
        before = [e for e in events if e["t"] < t]
        during = [e for e in events if e["t"] >= t]

        def by_key(evs: list[dict[str, Any]]) -> dict[str, int]:
            c: Counter[str] = Counter(f"{e['kind']} {e['key']}" for e in evs)
            return dict(sorted(c.items()))

        return {
            "before_silence": by_key(before),
            "during_silence": by_key(during),
            "during_silence_total": len(during),
            "onboard_per_uav": {str(k): v for k, v in sorted(onboard.items())},
        }
