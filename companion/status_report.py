"""What a companion reports (:class:`StatusReporter`): every
:class:`~protocol.messages.CompanionStatus` it publishes, its round reports, its rejections and
the last error, with the counters of the whole daemon."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from protocol.errors import ProtocolError
from protocol.messages import CompanionStatus, RoundAnnouncement

if TYPE_CHECKING:
    from companion.bus import Bus
    from companion.clock import Clock
    from companion.fc import FlightController
    from companion.logs import JsonLogger


def _no_estimate() -> Mapping[str, Any]:
    return {}


class StatusReporter:
    """The companion's status: it owns the status sequence, the last status, the last error and
    when the last status went out; it publishes on ``bus``, with the setpoint of ``fc`` and the
    ``counters`` the other parts of the daemon count in (shared, one dict). ``estimate`` gives the
    ``estimate_xy`` / ``covariance_xy`` fields of every status (a noisy companion's fused
    estimate at the vehicle's current point; none otherwise)."""

    def __init__(
        self,
        uav: int,
        bus: Bus,
        fc: FlightController,
        clock: Clock,
        log: JsonLogger,
        counters: dict[str, int],
        estimate: Callable[[], Mapping[str, Any]] = _no_estimate,
    ) -> None:
        self._uav = uav
        self._bus = bus
        self._fc = fc
        self._clock = clock
        self._log = log
        self.counters = counters
        self._estimate = estimate
        self.last_error: str | None = None
        self._seq = 0
        self._status = CompanionStatus(uav=uav, round=-1, state="starting", seq=0)
        self.last_status_s = -math.inf  # monotonic time of the last status published

    @property
    def status(self) -> CompanionStatus:
        """The last status published."""
        return self._status

    def error(self, text: str) -> None:
        """Remember ``text`` as the last error (every later status carries it)."""
        self.last_error = text[:500]

    def all_counters(self) -> dict[str, int]:
        """The daemon's counters with the bus's and the MAVLink link's."""
        c = dict(self.counters)
        c["queue_overflow"] = self._bus.overflow
        fc = self._fc.counters
        for name in ("sent_setpoints", "rejected_targets", "reconnects", "bad_packets"):
            if name in fc:
                c[f"mavlink_{name}"] = int(fc[name])
        for name in ("stream_rerequests", "refused_altitude"):
            if name in fc:
                c[name] = int(fc[name])
        return c

    def publish(self, **changes: Any) -> None:
        """Publish the last status with ``changes`` (a closed session is logged, not raised)."""
        self._seq += 1
        base = self._status
        fields: dict[str, Any] = {
            "uav": self._uav,
            "round": base.round,
            "state": base.state,
            "target_ned": self._fc.current_target,
            "position_estimate_xy": base.position_estimate_xy,
            "error_estimate_m": base.error_estimate_m,
            "identification": base.identification,
            "probes": base.probes,
            "detail": base.detail,
            "estimate_xy": base.estimate_xy,
            "covariance_xy": base.covariance_xy,
        }
        fields.update(changes)
        if "estimate_xy" not in changes:
            fields.update(self._estimate())
        fields.update(
            seq=self._seq,
            counters=self.all_counters(),
            last_error=self.last_error,
            t_s=self._clock.wall(),
        )
        try:
            self._status = CompanionStatus(**fields)
        except ProtocolError as exc:  # e.g. an identification record too big: report without it
            self._log.error("status_invalid", field=exc.field, error=str(exc))
            fields["identification"] = {"error": f"not reportable: {exc.field}"[:200]}
            fields["last_error"] = str(exc)[:500]
            self._status = CompanionStatus(**fields)
        self.last_status_s = self._clock.monotonic()
        try:
            self._bus.publish_status(self._status)
        except Exception as exc:  # a closed session must not kill the worker
            self._log.warning("status_not_published", error=str(exc))

    def report_round(self, ann: RoundAnnouncement, state: str, **changes: Any) -> None:
        """Round ``ann``'s report: ``state`` with the round's fields reset unless given."""
        base = {
            "probes": 0,
            "identification": None,
            "position_estimate_xy": None,
            "error_estimate_m": None,
            "detail": None,
        }
        base.update(changes)
        self.publish(round=ann.round, state=state, **base)
        self._log.info(
            "round_report",
            round=ann.round,
            state=state,
            target_ned=self._status.target_ned,
            error_estimate_m=self._status.error_estimate_m,
            detail=self._status.detail,
        )

    def reject(self, counter: str, reason: str, **fields: Any) -> None:
        """A sample dropped: count it under ``counter`` and log why."""
        self.counters[counter] = self.counters.get(counter, 0) + 1
        if counter != "early":
            self.error(f"{counter}: {reason}")
        self._log.warning("dropped", counter=counter, reason=reason, **fields)
