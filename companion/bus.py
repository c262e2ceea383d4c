"""Zenoh adapter of the companion: subscriptions into one queue, status, liveliness, probes.

Zenoh callbacks only copy the payload into a bounded queue (``Inbox``); the daemon's single worker
thread decodes and acts on it. A full queue drops the sample and counts ``queue_overflow``.

Two key sets (docs/protocol.md, "Timings"):

* announced (default): subscribes to ``round`` and ``uav/<k>/bearings``, publishes
  ``uav/<k>/status``, declares the liveliness token, probes on ``uav/<k>/probe``;
* ``onboard=True`` (silent missions): only drone k's onboard bus, ``uav/<k>/onboard/...``:
  subscribes to ``bearings``, publishes ``status``, probes on ``probe``; no liveliness token, no
  round subscription. With ``want_brief`` it also listens for the one pre-mission
  ``MissionBrief`` on ``emcon/<run>/mission`` (receiving breaks no silence) until
  :meth:`Bus.stop_brief` once it has one.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from protocol import keys, zenoh_session
from protocol.messages import CompanionStatus, ProbeRequest, encode

INBOX_SIZE = 1024


@dataclass(frozen=True)
class Inbound:
    kind: str  # "round" | "bearings" | "mission"
    key: str
    payload: bytes
    rx_monotonic_s: float


class ProbeFailed(RuntimeError):
    """A probe get returned no usable reply (timeout, error reply, or session closed)."""


class Bus:
    def __init__(
        self,
        run: str,
        uav: int,
        connect: list[str],
        *,
        config_file: str | Path | None = None,
        onboard: bool = False,
        want_brief: bool = False,
    ) -> None:
        self.run = keys.check_run(run)
        self.onboard = onboard
        self.want_brief = want_brief and onboard
        self._brief_sub: object | None = None
        self.uav = keys.check_uav(uav)
        self._now = time.monotonic
        self.inbox: queue.Queue[Inbound] = queue.Queue(maxsize=INBOX_SIZE)
        self.overflow = 0
        self._lock = threading.Lock()
        self._session: zenoh.Session | None = None
        self._entities: list[object] = []
        self._status_pub: zenoh.Publisher | None = None
        self._token: zenoh.LivelinessToken | None = None
        self._queriers: dict[float, zenoh.Querier] = {}  # probe timeout (s) -> querier
        self._connect = connect
        self._config_file = config_file

    def open(self) -> None:
        s = zenoh_session.open_client(self._connect, config_file=self._config_file)
        self._session = s
        if self.onboard:
            self._open_onboard(s)
            return
        self._status_pub = s.declare_publisher(
            keys.status_key(self.run, self.uav), encoding=zenoh.Encoding.APPLICATION_JSON
        )
        self._entities.append(s.declare_subscriber(keys.round_key(self.run), self._on("round")))
        self._entities.append(
            s.declare_subscriber(keys.bearings_key(self.run, self.uav), self._on("bearings"))
        )
        self._token = s.liveliness().declare_token(keys.alive_key(self.run, self.uav))

    def _open_onboard(self, s: zenoh.Session) -> None:
        run, k = self.run, self.uav
        if self.want_brief:
            self._brief_sub = s.declare_subscriber(keys.mission_key(run), self._on("mission"))
        self._status_pub = s.declare_publisher(
            keys.onboard_status_key(run, k), encoding=zenoh.Encoding.APPLICATION_JSON
        )
        self._entities.append(
            s.declare_subscriber(keys.onboard_bearings_key(run, k), self._on("bearings"))
        )

    def stop_brief(self) -> None:
        """Stop listening for the pre-mission brief (the companion has its mission)."""
        sub, self._brief_sub = self._brief_sub, None
        if sub is not None:
            with contextlib.suppress(Exception):
                sub.undeclare()  # type: ignore[attr-defined]

    def _probe_key(self) -> str:
        if self.onboard:
            return keys.onboard_probe_key(self.run, self.uav)
        return keys.probe_key(self.run, self.uav)

    def _on(self, kind: str):
        def callback(sample: zenoh.Sample) -> None:
            try:
                item = Inbound(kind, str(sample.key_expr), sample.payload.to_bytes(), self._now())
                self.inbox.put_nowait(item)
            except queue.Full:
                with self._lock:
                    self.overflow += 1

        return callback

    def publish_status(self, status: CompanionStatus) -> None:
        pub = self._status_pub
        if pub is not None:
            pub.put(encode(status))

    def _querier(self, s: zenoh.Session, timeout_s: float) -> zenoh.Querier:
        """The probe querier (declared once per timeout: a probe round makes hundreds of gets).

        Consolidation off: the one queryable's reply is handed over as soon as it arrives,
        not held until the query's final message."""
        q = self._queriers.get(timeout_s)
        if q is None:
            q = s.declare_querier(
                self._probe_key(),
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=timeout_s,
            )
            self._queriers[timeout_s] = q
        return q

    def probe(self, request: ProbeRequest, timeout_s: float) -> bytes:
        """One probe get; the first OK reply's payload. Raises :class:`ProbeFailed`."""
        s = self._session
        if s is None:
            raise ProbeFailed("session closed")
        try:
            replies = self._querier(s, timeout_s).get(payload=encode(request))
            for reply in replies:
                if reply.ok is not None:
                    return reply.ok.payload.to_bytes()
                err = reply.err
                raise ProbeFailed(
                    f"probe seq {request.seq}: error reply {err.payload.to_bytes()[:200]!r}"
                    if err is not None
                    else "error reply"
                )
        except ProbeFailed:
            raise
        except Exception as exc:  # zenoh errors (closed session, ...)
            raise ProbeFailed(f"probe seq {request.seq}: {exc}") from exc
        raise ProbeFailed(f"probe seq {request.seq}: no reply within {timeout_s:.2f} s")

    def close(self) -> None:
        s, self._session = self._session, None
        if s is None:
            return
        if self._token is not None:
            with contextlib.suppress(Exception):
                self._token.undeclare()
        self.stop_brief()
        queriers, self._queriers = self._queriers, {}
        for q in queriers.values():
            with contextlib.suppress(Exception):
                q.undeclare()
        s.close()
