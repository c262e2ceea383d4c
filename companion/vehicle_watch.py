"""Watching the vehicle (:class:`VehicleWatch`): when it takes targets (armed in its offboard
mode, airborne, at the hold altitude), when it stops (a pilot's mode change, RTL/LAND, disarm,
link loss), the point it holds and the mission altitude an announcement gives."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from companion.fc import Readiness
from companion.link_watch import holds_target
from companion.round_logic import local_xy_of_ned

if TYPE_CHECKING:
    from companion.clock import Clock
    from companion.fc import FlightController
    from companion.link_watch import LinkWatch
    from companion.logs import JsonLogger
    from companion.status_report import StatusReporter
    from protocol.messages import RoundAnnouncement


class VehicleWatch:
    """The companion's view of its vehicle through ``fc``: whether it is ready for targets
    (:attr:`ready`, else :attr:`ready_state` says why), the hold altitude (:attr:`down_m`) and
    the current point (:attr:`current_local_xy`: where the vehicle was found ready, then each
    target sent). Every change is logged and published through ``reporter``, and a status goes
    out at least every ``status_period_s``."""

    def __init__(
        self,
        fc: FlightController,
        clock: Clock,
        log: JsonLogger,
        counters: dict[str, int],
        reporter: StatusReporter,
        status_period_s: float,
        links: LinkWatch,
    ) -> None:
        self._fc = fc
        self._clock = clock
        self._log = log
        self._counters = counters
        self._reporter = reporter
        self._status_period_s = status_period_s
        self._links = links  # link losses and reconnections
        self.ready = False
        self.ready_state = ("waiting_vehicle", "starting")  # (state, why) while not ready
        self.current_local_xy: tuple[float, float] | None = None
        self._left_guided = False  # seen disarmed / not GUIDED since the vehicle was last ready
        self._ready_mode: str | None = None  # the vehicle's mode when it was last ready
        self._left_note: str | None = None  # why the vehicle left the offboard mode, if it did
        self._sent_count = 0
        self._last_sent_s: float | None = None  # when the link last sent a setpoint
        self._announced_altitude: float | None = None
        self._reconnected = False  # the link was reopened since the vehicle was last ready

    @property
    def down_m(self) -> float | None:
        """The NED down of the hold altitude (None while it is not known)."""
        return self._fc.hold_down_m()

    def moved_to(self, sent_ned: tuple[float, float, float]) -> None:
        """A target was sent: it is the current point now."""
        self.current_local_xy = local_xy_of_ned(sent_ned)

    def tick(self) -> None:
        """Follow the vehicle (every worker iteration, before any sample is handled)."""
        now = self._clock.monotonic()
        sent = int(self._fc.link.counters.get("sent_setpoints", 0))
        if sent != self._sent_count:
            self._sent_count, self._last_sent_s = sent, now
        rerequest = self._fc.watch_streams()
        if rerequest is not None:
            self._log.warning(
                "stream_rerequested",
                reason=rerequest,
                rerequests=self._fc.counters_extra["stream_rerequests"],
            )
        r = self._fc.readiness()
        if self._links.poll():  # a reconnection: read the vehicle again first
            self._reconnected = True
            if self.ready:
                self._on_not_ready(Readiness("waiting_vehicle", "MAVLink link restored", None), now)
        if r.ready and not self.ready:
            self._on_ready(r)
        elif not r.ready and self.ready:
            self._on_not_ready(r, now)
        if not r.ready and r.state in ("waiting_guided", "failsafe"):
            self._left_guided = True  # mode or arming changed: the current point is void
        if not r.ready and r.state != "failsafe" and self._fc.pre_offboard():
            self._log.info("pre_offboard_setpoint", target_ned=self._fc.current_target)
        why = r.why
        if not r.ready and r.state == "waiting_guided" and self._left_note:
            why = f"{self._left_note}; {r.why}"[:500]
        key = (r.state, why)
        if key != self.ready_state:
            self.ready_state = key
            state = r.state
            if r.ready:
                state = (
                    "idle"
                    if self._reporter.status.state
                    in ("waiting_vehicle", "waiting_guided", "failsafe", "starting")
                    else self._reporter.status.state
                )
            self._log.info(
                "vehicle",
                state=r.state,
                why=why,
                mode=getattr(r.vehicle, "mode", None),
                armed=getattr(r.vehicle, "armed", None),
                hold_altitude_m=self._fc.hold_altitude_m(),
                altitude_source=self._fc.altitude.source,
            )
            self._reporter.publish(state=state, detail=why)
        elif self._clock.monotonic() - self._reporter.last_status_s >= self._status_period_s:
            self._reporter.publish()

    def _on_not_ready(self, r: Readiness, now: float) -> None:
        """The vehicle stopped taking targets: stop sending, keep the companion's state, and
        say why (a pilot's mode change, RTL/LAND, disarm, link loss, landed)."""
        self.ready = False
        self._left_guided = False
        self._fc.link.stop_target_stream()
        to_mode = getattr(r.vehicle, "mode", None)
        from_mode = self._ready_mode
        age = None if self._last_sent_s is None else round(now - self._last_sent_s, 3)
        if r.state == "failsafe":
            self._counters["failsafes"] += 1
            self._reporter.error(f"failsafe: {r.why}")
            self._log.warning("vehicle_failsafe", mode=to_mode, from_mode=from_mode, why=r.why)
        elif r.state == "waiting_guided" and to_mode != from_mode:
            self._counters["mode_handovers"] += 1
            self._left_note = (
                f"vehicle left {from_mode} for {to_mode} (a pilot's or ground station's mode "
                "change, or the autopilot's failsafe): targets stopped"
            )
            self._log.warning(
                "vehicle_left_offboard",
                from_mode=from_mode,
                to_mode=to_mode,
                last_setpoint_sent_s_ago=age,
                stream_rate_hz=self._fc.stream_rate_hz,
            )
        else:
            self._log.warning("vehicle_not_ready", state=r.state, why=r.why)

    def _on_ready(self, r: Readiness) -> None:
        """Armed in the offboard mode (again), airborne, with a hold altitude: the current point
        is where the vehicle is now (a pilot may have moved it: no jump back), kept exactly when
        it has not moved; the altitude is the rule's (``AltitudeRule``)."""
        pos = self._fc.position_local()
        if pos is None:
            return
        self.ready = True
        self._ready_mode = getattr(r.vehicle, "mode", None)
        self._left_note = None
        rate = self._fc.stream_rate_hz
        target = self._fc.current_target
        pos_ned = r.vehicle.position_ned if r.vehicle is not None else None
        # Only after the link itself was lost and reopened is the last target checked against
        # where the vehicle is: a pilot may have flown it meanwhile. A heartbeat gap on a live
        # link (a loaded machine: the position read may predate the last target) keeps it.
        held = (
            not self._reconnected
            or target is None
            or pos_ned is None
            or holds_target(pos_ned, target)
        )
        self._reconnected = False
        if target is not None and not self._left_guided and held:
            # Only the link was lost (a cut, a reconnect): the vehicle stayed armed in GUIDED,
            # holding the last target (seen there again); keep it and stream it again.
            self._fc.link.start_target_stream(rate)
            self._log.info("vehicle_ready", resumed_target_ned=target)
            return
        if target is not None and not self._left_guided:  # moved meanwhile: the target is stale
            self._counters["stale_targets_dropped"] = (
                self._counters.get("stale_targets_dropped", 0) + 1
            )
            self._log.warning("stale_target_dropped", target_ned=target, position_ned=pos_ned)
            self._fc.link.clear_target()
        ap = self._fc.autopilot
        if ap is None or not ap.streams_before_offboard:
            self._fc.link.clear_target()  # else the pre-offboard setpoint keeps streaming
        prev = self.current_local_xy
        moved = None if prev is None else math.hypot(pos[0][0] - prev[0], pos[0][1] - prev[1])
        if prev is None or moved is None or moved > 1e-3:
            self.current_local_xy = pos[0]
        self._fc.link.start_target_stream(rate)
        self._log.info(
            "vehicle_ready",
            current_local_xy=self.current_local_xy,
            moved_m=moved,
            mode=self._ready_mode,
            down_m=self.down_m,
            altitude_source=self._fc.altitude.source,
        )

    def note_altitude(self, ann: RoundAnnouncement) -> None:
        """Take the announcement's mission altitude (once per value; logged)."""
        if ann.altitude_m is None or ann.altitude_m == self._announced_altitude:
            return
        self._announced_altitude = ann.altitude_m
        why = self._fc.announce_altitude(ann.altitude_m)
        if why is not None:
            self._reporter.error(why)
            self._log.error("altitude_refused", round=ann.round, altitude_m=ann.altitude_m, why=why)
        else:
            self._log.info(
                "altitude_announced",
                round=ann.round,
                altitude_m=ann.altitude_m,
                hold_altitude_m=self._fc.hold_altitude_m(),
                altitude_source=self._fc.altitude.source,
            )
