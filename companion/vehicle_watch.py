"""Watching the vehicle: when it takes targets (armed in its offboard mode, airborne, at the
hold altitude), when it stops (a pilot's mode change, RTL/LAND, disarm, link loss) and the
mission altitude an announcement gives (a mixin of :class:`companion.daemon.Companion`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from companion.fc import Readiness
from companion.link_watch import holds_target

if TYPE_CHECKING:
    from companion.clock import Clock
    from companion.daemon_config import CompanionConfig
    from companion.fc import FlightController
    from companion.link_watch import LinkWatch
    from companion.logs import JsonLogger
    from protocol.messages import CompanionStatus, RoundAnnouncement


class VehicleWatch:
    """The daemon's view of its vehicle's readiness (state: :class:`companion.daemon.Companion`)."""

    cfg: CompanionConfig
    log: JsonLogger
    clock: Clock
    fc: FlightController
    links: LinkWatch
    counters: dict[str, int]
    last_error: str | None
    current_local_xy: tuple[float, float] | None
    _status: CompanionStatus
    _last_status_s: float
    _ready: bool
    _left_guided: bool
    _ready_state: tuple[str, str]
    _ready_mode: str | None
    _left_note: str | None
    _sent_count: int
    _last_sent_s: float | None
    _announced_altitude: float | None

    def _publish(self, **changes: Any) -> None:  # StatusReporter's
        raise NotImplementedError

    @property
    def down_m(self) -> float | None:  # StatusReporter's
        raise NotImplementedError

    def _tick(self) -> None:
        now = self.clock.monotonic()
        sent = int(self.fc.link.counters.get("sent_setpoints", 0))
        if sent != self._sent_count:
            self._sent_count, self._last_sent_s = sent, now
        rerequest = self.fc.watch_streams()
        if rerequest is not None:
            self.log.warning(
                "stream_rerequested",
                reason=rerequest,
                rerequests=self.fc.counters_extra["stream_rerequests"],
            )
        r = self.fc.readiness()
        if self.links.poll() and self._ready:  # a reconnection: read the vehicle again first
            self._on_not_ready(Readiness("waiting_vehicle", "MAVLink link restored", None), now)
        if r.ready and not self._ready:
            self._on_ready(r)
        elif not r.ready and self._ready:
            self._on_not_ready(r, now)
        if not r.ready and r.state in ("waiting_guided", "failsafe"):
            self._left_guided = True  # mode or arming changed: the current point is void
        if not r.ready and r.state != "failsafe" and self.fc.pre_offboard():
            self.log.info("pre_offboard_setpoint", target_ned=self.fc.current_target)
        why = r.why
        if not r.ready and r.state == "waiting_guided" and self._left_note:
            why = f"{self._left_note}; {r.why}"[:500]
        key = (r.state, why)
        if key != self._ready_state:
            self._ready_state = key
            state = r.state
            if r.ready:
                state = (
                    "idle"
                    if self._status.state
                    in ("waiting_vehicle", "waiting_guided", "failsafe", "starting")
                    else self._status.state
                )
            self.log.info(
                "vehicle",
                state=r.state,
                why=why,
                mode=getattr(r.vehicle, "mode", None),
                armed=getattr(r.vehicle, "armed", None),
                hold_altitude_m=self.fc.hold_altitude_m(),
                altitude_source=self.fc.altitude.source,
            )
            self._publish(state=state, detail=why)
        elif self.clock.monotonic() - self._last_status_s >= self.cfg.status_period_s:
            self._publish()

    def _on_not_ready(self, r: Readiness, now: float) -> None:
        """The vehicle stopped taking targets: stop sending, keep the companion's state, and
        say why (a pilot's mode change, RTL/LAND, disarm, link loss, landed)."""
        self._ready = False
        self._left_guided = False
        self.fc.link.stop_target_stream()
        to_mode = getattr(r.vehicle, "mode", None)
        from_mode = self._ready_mode
        age = None if self._last_sent_s is None else round(now - self._last_sent_s, 3)
        if r.state == "failsafe":
            self.counters["failsafes"] += 1
            self.last_error = f"failsafe: {r.why}"[:500]
            self.log.warning("vehicle_failsafe", mode=to_mode, from_mode=from_mode, why=r.why)
        elif r.state == "waiting_guided" and to_mode != from_mode:
            self.counters["mode_handovers"] += 1
            self._left_note = (
                f"vehicle left {from_mode} for {to_mode} (a pilot's or ground station's mode "
                "change, or the autopilot's failsafe): targets stopped"
            )
            self.log.warning(
                "vehicle_left_offboard",
                from_mode=from_mode,
                to_mode=to_mode,
                last_setpoint_sent_s_ago=age,
                stream_rate_hz=self.fc.stream_rate_hz,
            )
        else:
            self.log.warning("vehicle_not_ready", state=r.state, why=r.why)

    def _on_ready(self, r: Readiness) -> None:
        """Armed in the offboard mode (again), airborne, with a hold altitude: the current point
        is where the vehicle is now (a pilot may have moved it: no jump back), kept exactly when
        it has not moved; the altitude is the rule's (``AltitudeRule``)."""
        pos = self.fc.position_local()
        if pos is None:
            return
        self._ready = True
        self._ready_mode = getattr(r.vehicle, "mode", None)
        self._left_note = None
        rate = self.fc.stream_rate_hz
        target = self.fc.current_target
        pos_ned = r.vehicle.position_ned if r.vehicle is not None else None
        held = target is None or pos_ned is None or holds_target(pos_ned, target)
        if target is not None and not self._left_guided and held:
            # Only the link was lost (a cut, a reconnect): the vehicle stayed armed in GUIDED,
            # holding the last target (seen there again); keep it and stream it again.
            self.fc.link.start_target_stream(rate)
            self.log.info("vehicle_ready", resumed_target_ned=target)
            return
        if target is not None and not self._left_guided:  # moved meanwhile: the target is stale
            self.counters["stale_targets_dropped"] = (
                self.counters.get("stale_targets_dropped", 0) + 1
            )
            self.log.warning("stale_target_dropped", target_ned=target, position_ned=pos_ned)
            self.fc.link.clear_target()
        ap = self.fc.autopilot
        if ap is None or not ap.streams_before_offboard:
            self.fc.link.clear_target()  # else the pre-offboard setpoint keeps streaming
        prev = self.current_local_xy
        moved = None if prev is None else math.hypot(pos[0][0] - prev[0], pos[0][1] - prev[1])
        if prev is None or moved is None or moved > 1e-3:
            self.current_local_xy = pos[0]
        self.fc.link.start_target_stream(rate)
        self.log.info(
            "vehicle_ready",
            current_local_xy=self.current_local_xy,
            moved_m=moved,
            mode=self._ready_mode,
            down_m=self.down_m,
            altitude_source=self.fc.altitude.source,
        )

    def _note_altitude(self, ann: RoundAnnouncement) -> None:
        """Take the announcement's mission altitude (once per value; logged)."""
        if ann.altitude_m is None or ann.altitude_m == self._announced_altitude:
            return
        self._announced_altitude = ann.altitude_m
        why = self.fc.announce_altitude(ann.altitude_m)
        if why is not None:
            self.last_error = why[:500]
            self.log.error("altitude_refused", round=ann.round, altitude_m=ann.altitude_m, why=why)
        else:
            self.log.info(
                "altitude_announced",
                round=ann.round,
                altitude_m=ann.altitude_m,
                hold_altitude_m=self.fc.hold_altitude_m(),
                altitude_source=self.fc.altitude.source,
            )
