"""What a companion reports: every :class:`~protocol.messages.CompanionStatus` it publishes,
its round reports and its rejection counters (a mixin of :class:`companion.daemon.Companion`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from protocol.errors import ProtocolError
from protocol.messages import CompanionStatus, RoundAnnouncement

if TYPE_CHECKING:
    from companion.bus import Bus
    from companion.clock import Clock
    from companion.daemon_config import CompanionConfig
    from companion.fc import FlightController
    from companion.logs import JsonLogger


class StatusReporter:
    """Status publishing of the daemon (its state lives on :class:`companion.daemon.Companion`)."""

    cfg: CompanionConfig
    log: JsonLogger
    clock: Clock
    bus: Bus
    fc: FlightController
    counters: dict[str, int]
    last_error: str | None
    _seq: int
    _status: CompanionStatus
    _last_status_s: float

    def _all_counters(self) -> dict[str, int]:
        c = dict(self.counters)
        c["queue_overflow"] = self.bus.overflow
        fc = self.fc.counters
        for name in ("sent_setpoints", "rejected_targets", "reconnects", "bad_packets"):
            if name in fc:
                c[f"mavlink_{name}"] = int(fc[name])
        for name in ("stream_rerequests", "refused_altitude"):
            if name in fc:
                c[name] = int(fc[name])
        return c

    @property
    def down_m(self) -> float | None:
        """The NED down of the hold altitude (None while it is not known)."""
        return self.fc.hold_down_m()

    def _publish(self, **changes: Any) -> None:
        self._seq += 1
        base = self._status
        fields: dict[str, Any] = {
            "uav": self.cfg.uav,
            "round": base.round,
            "state": base.state,
            "target_ned": self.fc.current_target,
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
            fields.update(self._current_estimate())
        fields.update(
            seq=self._seq,
            counters=self._all_counters(),
            last_error=self.last_error,
            t_s=self.clock.wall(),
        )
        try:
            self._status = CompanionStatus(**fields)
        except ProtocolError as exc:  # e.g. an identification record too big: report without it
            self.log.error("status_invalid", field=exc.field, error=str(exc))
            fields["identification"] = {"error": f"not reportable: {exc.field}"[:200]}
            fields["last_error"] = str(exc)[:500]
            self._status = CompanionStatus(**fields)
        self._last_status_s = self.clock.monotonic()
        try:
            self.bus.publish_status(self._status)
        except Exception as exc:  # a closed session must not kill the worker
            self.log.warning("status_not_published", error=str(exc))

    def _current_estimate(self) -> dict[str, Any]:
        """``estimate_xy`` / ``covariance_xy`` of the fused estimator at the vehicle's current
        point (every status of a noisy companion carries them), none otherwise."""
        fused = getattr(self, "fused", None)
        here = getattr(self, "current_local_xy", None)
        if fused is None or here is None:
            return {}
        xy, cov = fused.position_xy(here)
        return {"estimate_xy": tuple(map(float, xy)), "covariance_xy": _cov_rows(cov)}

    def _report_round(self, ann: RoundAnnouncement, state: str, **changes: Any) -> None:
        base = {
            "probes": 0,
            "identification": None,
            "position_estimate_xy": None,
            "error_estimate_m": None,
            "detail": None,
        }
        base.update(changes)
        self._publish(round=ann.round, state=state, **base)
        self.log.info(
            "round_report",
            round=ann.round,
            state=state,
            target_ned=self._status.target_ned,
            error_estimate_m=self._status.error_estimate_m,
            detail=self._status.detail,
        )

    def _reject(self, counter: str, reason: str, **fields: Any) -> None:
        self.counters[counter] = self.counters.get(counter, 0) + 1
        if counter != "early":
            self.last_error = f"{counter}: {reason}"[:500]
        self.log.warning("dropped", counter=counter, reason=reason, **fields)

    @property
    def status(self) -> CompanionStatus:
        return self._status


def _cov_rows(cov: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    """A 2x2 covariance as the status carries it (rows, exactly symmetric)."""
    a, b, d = float(cov[0][0]), 0.5 * (float(cov[0][1]) + float(cov[1][0])), float(cov[1][1])
    return ((a, b), (b, d))
