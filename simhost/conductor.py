"""The mission conductor: the ground station and the round clock of a live mission.

* As ground station (MAVLink GCS 255/190, one :class:`protocol.mavlink.MavlinkLink` per vehicle
  TCP port) it runs the vehicles' personality's preparation (ArduCopter: GUIDED, arm, take off;
  PX4: arm, take off, hover, OFFBOARD once the companion streams) to a common altitude, which
  every round announcement then carries (``altitude_m``).
* It waits until every companion's liveliness token is up.
* Per round of the schedule it publishes the :class:`~protocol.messages.RoundAnnouncement`, has
  the sensor publish every receiver's observation, and waits for each receiver's round report
  (``done``, ``held_*`` ...) until ``round_timeout_s``: a late or missing companion is recorded in
  the round's ``late`` list and logged, never waited for forever.
* After each round it reads the true positions and altitudes and compares them with the
  planner's predicted ones (the float32-transport simulation of the same schedule).

In a silent mission (``timing="slotted"``) the conductor announces nothing and waits for no one:
it prepares the vehicles, taps every companion's onboard status
(``emcon/<run>/uav/*/onboard/status``) and :mod:`simhost.silent` runs the slot clock, calling
the same round hooks (:meth:`Conductor.fire_round_start`, :meth:`Conductor.fire_round_end`).

Hook points (fault injection, later extensions): :meth:`Conductor.add_announce_filter` puts an
:data:`AnnounceFilter` between every round announcement and the round publisher;
:meth:`Conductor.on_round_start` / :meth:`Conductor.on_round_end` register callbacks run before a
round is announced (outside its wall time) and after its result is made.

The pure pieces (:func:`receivers_of`, :func:`round_plans`, :func:`held_receivers`,
:func:`score_identification`, :class:`RoundResult`) live in :mod:`simhost.rounds` (re-exported
here) so they can be tested without sockets. Receivers the
planner holds for a degenerate emitter set (``protocol.conditioning``) are announced as neither
emitters nor receivers: they idle, as planned.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import zenoh

from companion.explore import get_explore_mode
from protocol import keys
from protocol.errors import ProtocolError
from protocol.geometry import Formation
from protocol.ids import GCS_SYSID, gcs_compid_of, sysid_of
from protocol.messages import CompanionStatus, RoundAnnouncement, decode, encode
from simhost.events import EventLog
from simhost.rounds import (  # noqa: F401  (re-exported: the conductor's API)
    RoundPlan,
    RoundResult,
    held_receivers,
    identification_labels,
    max_distance_m,
    receivers_of,
    round_plans,
    run_parallel,
    score_identification,
)
from simhost.sensor_service import PutFn, SensorService

if TYPE_CHECKING:
    from simhost.vehicle.personality import Personality, PrepareStep

#: Vehicles prepared at once by :meth:`Conductor.prepare_vehicles` (threads waiting for acks).
PREPARE_WORKERS = 32

NOT_READY_STATES = frozenset(
    {"starting", "waiting_vehicle", "waiting_guided", "failsafe", "stopped"}
)

AnnounceFilter = Callable[[bytes, PutFn], None]
"""``filter(payload, put)`` replaces one announcement put (it may hold it back, drop it, ...)."""


class ConductorError(RuntimeError):
    """The mission cannot proceed (a vehicle refused a command, companions never came up)."""


class ConductedVehicle(Protocol):
    drone_id: int
    origin_xy: np.ndarray  # formation-frame position of the local NED origin (the start point)

    @property
    def position_xy(self) -> np.ndarray: ...

    @property
    def altitude_m(self) -> float: ...

    def wait_for_target(self, target_ned: tuple[float, float, float], timeout_s: float) -> bool: ...


RoundStartHook = Callable[[RoundPlan], None]
RoundEndHook = Callable[[RoundPlan, RoundResult], None]


def _filtered(f: AnnounceFilter, put: PutFn) -> PutFn:
    return lambda payload: f(payload, put)


class Conductor:
    """Round clock of one run on a Zenoh session; see the module docstring."""

    def __init__(
        self,
        session: zenoh.Session,
        run: str,
        sensor: SensorService,
        vehicles: Mapping[int, ConductedVehicle],
        formation: Formation,
        *,
        explore: str = "predict",
        round_timeout_s: float = 10.0,
        resend_after_s: float | None = None,
        events: EventLog | None = None,
        clock: Callable[[], float] = time.monotonic,
        timing: str = "announced",
        altitude_m: float | None = None,
    ) -> None:
        if timing not in ("announced", "slotted"):
            raise ValueError(f"timing must be announced or slotted, got {timing!r}")
        self.timing = timing
        self._session = session
        self.run_name = keys.check_run(run)
        self.sensor = sensor
        self.vehicles = dict(vehicles)
        self.formation = formation
        self.explore = get_explore_mode(explore).name  # UnknownExploreMode names the known
        self.round_timeout_s = float(round_timeout_s)
        # Re-send the announcement and the missing receivers' observations this often while
        # reports are missing (lost puts, a restarted router); companions drop the copies.
        self.resend_after_s = resend_after_s
        self.events = events or EventLog()
        self._clock = clock
        # the mission altitude, announced with every round (set by prepare_vehicles too)
        self.altitude_m = altitude_m
        self._cond = threading.Condition()
        self._reports: dict[tuple[int, int], CompanionStatus] = {}
        self.report_rx_s: dict[tuple[int, int], float] = {}  # unix time each report came in
        self.latest: dict[int, CompanionStatus] = {}
        self.alive: set[int] = set()
        self._restarted: set[int] = set()
        self.counters: dict[str, int] = {"status_received": 0, "status_rejected": 0}
        self._round_pub: Any = None
        self._announce_filters: list[AnnounceFilter] = []
        self._round_start_hooks: list[RoundStartHook] = []
        self._round_end_hooks: list[RoundEndHook] = []
        self._subs: list[Any] = []
        self._links: dict[int, Any] = {}

    # ---- hook points -----------------------------------------------------------------------

    def add_announce_filter(self, f: AnnounceFilter) -> None:
        """Route every later announcement put through ``f`` (filters added later run first)."""
        self._announce_filters.append(f)

    def on_round_start(self, hook: RoundStartHook) -> None:
        """Call ``hook(plan)`` before each round is announced (not counted in its wall time)."""
        self._round_start_hooks.append(hook)

    def on_round_end(self, hook: RoundEndHook) -> None:
        """Call ``hook(plan, result)`` after each round's result is made."""
        self._round_end_hooks.append(hook)

    def fire_round_start(self, plan: RoundPlan) -> None:
        """Run the round-start hooks (the announced round and the silent slot clock)."""
        for hook in self._round_start_hooks:
            hook(plan)

    def fire_round_end(self, plan: RoundPlan, result: RoundResult) -> None:
        for hook in self._round_end_hooks:
            hook(plan, result)

    def latest_status(self) -> dict[int, CompanionStatus]:
        """A copy of every companion's latest status (taken under the tap's lock)."""
        with self._cond:
            return dict(self.latest)

    def reports_of(self, round_: int) -> dict[int, CompanionStatus]:
        """Every companion's report of round (slot) ``round_`` received so far."""
        with self._cond:
            return {k: st for (r, k), st in self._reports.items() if r == round_}

    def _announce(self, payload: bytes) -> None:
        put: PutFn = self._round_pub.put
        for f in self._announce_filters:
            put = _filtered(f, put)
        put(payload)

    # ---- zenoh side ------------------------------------------------------------------------

    def start(self) -> None:
        if self.timing == "slotted":  # nothing to announce; the onboard status is tapped
            status = keys.onboard_status_selector(self.run_name)
        else:
            self._round_pub = self._session.declare_publisher(
                keys.round_key(self.run_name), encoding=zenoh.Encoding.APPLICATION_JSON
            )
            status = keys.status_selector(self.run_name)
        self._subs.append(self._session.declare_subscriber(status, self._on_status))
        self._subs.append(
            self._session.liveliness().declare_subscriber(
                keys.alive_selector(self.run_name), self._on_alive, history=True
            )
        )

    def _on_status(self, sample: zenoh.Sample) -> None:
        try:
            st = decode(sample.payload.to_bytes(), CompanionStatus, n_drones=len(self.vehicles))
        except ProtocolError as exc:
            with self._cond:
                self.counters["status_rejected"] += 1
            self.events.log("status_rejected", key=str(sample.key_expr), error=str(exc))
            return
        with self._cond:
            self.counters["status_received"] += 1
            prev = self.latest.get(st.uav)
            if prev is None or st.seq >= prev.seq or st.uav in self._restarted:
                self.latest[st.uav] = st
                self._restarted.discard(st.uav)
            if st.is_round_report and st.round >= 0 and (st.round, st.uav) not in self._reports:
                self._reports[(st.round, st.uav)] = st
                self.report_rx_s[(st.round, st.uav)] = time.time()
            self._cond.notify_all()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        k = keys.uav_from_key(str(sample.key_expr))
        if k is None:
            return
        up = sample.kind == zenoh.SampleKind.PUT
        with self._cond:
            if up:
                self.alive.add(k)
            else:
                self.alive.discard(k)
                # A restarted companion counts its status seq from 1 again: its next status
                # replaces the old one's whatever the seq (else the old, higher seq would hide
                # the new companion's state and readiness).
                self._restarted.add(k)
            self._cond.notify_all()
        self.events.log("companion_up" if up else "companion_down", uav=k)

    def wait_companions(
        self,
        ids: Iterable[int],
        timeout_s: float,
        give_up: Callable[[], bool] | None = None,
    ) -> list[int]:
        """Wait until every companion in ``ids`` is alive; returns those still missing (at the
        timeout, or as soon as ``give_up()`` says none of them can still come up)."""
        want = set(ids)
        deadline = self._clock() + timeout_s
        with self._cond:
            while not want <= self.alive:
                left = deadline - self._clock()
                if left <= 0 or (give_up is not None and give_up()):
                    break
                self._cond.wait(min(left, 0.1))
            return sorted(want - self.alive)

    def wait_companions_ready(self, ids: Iterable[int], timeout_s: float) -> dict[int, str]:
        """Wait until every companion in ``ids`` reports a ready state (its vehicle link is up:
        not ``starting`` / ``waiting_vehicle`` / ``waiting_guided``).

        Returns ``{uav: last state}`` of those not ready at the timeout (empty when all are).
        """
        want = set(ids)
        deadline = self._clock() + timeout_s
        with self._cond:
            while True:
                pending = {
                    k: (
                        self.latest[k].state
                        if k in self.latest and k not in self._restarted
                        else "no status"
                    )
                    for k in want
                    if k not in self.latest
                    or k in self._restarted
                    or self.latest[k].state in NOT_READY_STATES
                }
                left = deadline - self._clock()
                if not pending or left <= 0:
                    return dict(sorted(pending.items()))
                self._cond.wait(min(left, 0.1))

    def wait_round_publisher(self, timeout_s: float) -> bool:
        deadline = self._clock() + timeout_s
        while not self._round_pub.matching_status.matching:
            if self._clock() >= deadline:
                return False
            time.sleep(0.005)
        return True

    # ---- MAVLink ground station ------------------------------------------------------------

    def prepare_vehicles(
        self,
        urls: Mapping[int, str],
        *,
        altitude_m: float,
        signing_key: bytes | None = None,
        timeout_s: float = 10.0,
        personality: Personality | None = None,
    ) -> None:
        """Connect as GCS to each vehicle and run its autopilot's preparation steps (ArduCopter,
        the default: set GUIDED, arm, take off to ``altitude_m``; PX4: arm, take off, hover,
        OFFBOARD once the companion streams), then wait for the altitude. Each step runs on
        every vehicle before the next step starts, so steps that wait (PX4's OFFBOARD waits for
        the companion's setpoints) wait for all vehicles at once."""
        from protocol.mavlink import MavlinkLink
        from simhost.vehicle.ardupilot import ArduCopter

        self.altitude_m = altitude_m
        steps = (personality or ArduCopter()).prepare_steps(altitude_m, timeout_s)
        for k, url in sorted(urls.items()):
            link = MavlinkLink(
                url,
                source_system=GCS_SYSID,
                source_component=gcs_compid_of(k),  # one sequence per link (mavloss)
                target_system=sysid_of(k),
                signing_key=signing_key,
                is_gcs=True,
            )
            link.start()
            self._links[k] = link
        links = sorted(self._links.items())
        run_parallel(lambda _k, link: link.wait_vehicle(timeout_s), links, PREPARE_WORKERS)
        for step in steps:
            # Each step on every vehicle at once (each waits for its COMMAND_ACK: one at a time
            # took 0.3 s per vehicle, 15 s for 50), and every vehicle done before the next step
            # (PX4's OFFBOARD step waits for the companions' setpoints, all at once). The first
            # failure in drone order is raised.
            def run(k: int, link: MavlinkLink, step: PrepareStep = step) -> None:
                result = step.run(link)
                if result != 0:
                    raise ConductorError(
                        f"vehicle FY{k:02d} refused {step.what}: COMMAND_ACK {result}"
                    )

            run_parallel(run, links, PREPARE_WORKERS)
        for k, _ in links:
            self.events.log("vehicle_ready", uav=k, altitude_m=altitude_m)
        deadline = self._clock() + timeout_s
        for k, v in sorted(self.vehicles.items()):
            while abs(v.altitude_m - altitude_m) > 0.05:
                if self._clock() > deadline:
                    raise ConductorError(
                        f"vehicle FY{k:02d} at {v.altitude_m:.2f} m, not {altitude_m} m after "
                        f"{timeout_s} s"
                    )
                time.sleep(0.02)

    def adopt_links(self, links: Mapping[int, Any], *, altitude_m: float) -> None:
        """Use ground-station links another part opened and prepared (a real autopilot fleet,
        ``simhost.sitl``) as this conductor's; they are closed with it."""
        self.altitude_m = altitude_m
        self._links.update(links)

    def link_counters(self) -> dict[int, dict[str, int]]:
        return {k: dict(link.counters) for k, link in self._links.items()}

    def gcs_link(self, k: int) -> Any:
        """The ground-station :class:`~protocol.mavlink.MavlinkLink` to vehicle ``k`` (opened by
        :meth:`prepare_vehicles`; faults use it to change modes and stream rates)."""
        try:
            return self._links[k]
        except KeyError:
            raise ConductorError(f"no ground-station link to FY{k:02d} (not prepared)") from None

    # ---- rounds ----------------------------------------------------------------------------

    def live_xy(self) -> np.ndarray:
        return np.stack([self.vehicles[k].position_xy for k in sorted(self.vehicles)])

    def live_alt_m(self) -> np.ndarray:
        return np.array([self.vehicles[k].altitude_m for k in sorted(self.vehicles)])

    def run_round(self, plan: RoundPlan) -> RoundResult:
        if self.timing != "announced":
            raise ConductorError("a silent mission's rounds run on the slot clock (simhost.silent)")
        self.fire_round_start(plan)
        t0 = self._clock()
        # With withheld emitter numbers the announcement names only the known emitters too, so
        # the receivers identify the others from their angles alone (paper section 4.2).
        known = self.sensor.model.known_emitters if self.sensor.model.hide_emitter_ids else None
        named = plan.emitters if known is None else tuple(e for e in plan.emitters if e in known)
        ann = RoundAnnouncement(
            run=self.run_name,
            round=plan.round,
            emitters=named,
            receivers=plan.receivers,
            explore=self.explore,
            k_outer=plan.k_outer,
            deadline_s=self.round_timeout_s,
            hidden_emitters=len(plan.emitters) - len(named),
            altitude_m=self.altitude_m,
        )
        self.sensor.begin_round(ann, plan.emitters)
        self._announce(encode(ann))
        self.events.log(
            "round_start",
            round=plan.round,
            emitters=plan.emitters,
            receivers=plan.receivers,
            **({"held": plan.held} if plan.held else {}),
        )
        published = self.sensor.publish_round(plan.receivers)
        deadline = t0 + self.round_timeout_s
        # A receiver whose liveliness token is down when the round starts (killed, not back
        # yet) is not waited for: it is "absent", not late; its report is taken if it comes.
        with self._cond:
            absent_at_start = {k for k in plan.receivers if k not in self.alive}
        period = self.resend_after_s
        next_resend = t0 + period if period else math.inf
        resends = 0
        while True:
            with self._cond:
                while True:
                    missing = [k for k in plan.receivers if (plan.round, k) not in self._reports]
                    waiting = [k for k in missing if k not in absent_at_start]
                    now = self._clock()
                    if not waiting or now >= deadline or now >= next_resend:
                        break
                    self._cond.wait(min(deadline, next_resend) - now)
            if not waiting or now >= deadline:
                break
            resends += 1
            self.counters["resends"] = self.counters.get("resends", 0) + 1
            self.events.log("round_resend", round=plan.round, missing=missing, n=resends)
            self._announce(encode(ann))
            self.sensor.publish_round(missing)
            next_resend = now + float(period or math.inf)
        with self._cond:
            reports = {
                k: self._reports[(plan.round, k)]
                for k in plan.receivers
                if (plan.round, k) in self._reports
            }
        absent = sorted(absent_at_start - set(reports))
        late = sorted(set(plan.receivers) - set(reports) - absent_at_start)
        for k in absent:
            self.events.log("round_receiver_absent", round=plan.round, uav=k)
        for k in late:
            self.events.log("round_report_missing", round=plan.round, uav=k)
        # Wait for each reported target to be reached (kinematic dynamics take time); not for
        # a vehicle its companion does not command (failsafe: RTL flies it home, a pilot's mode)
        for k, st in reports.items():
            if st.target_ned is not None and st.state not in NOT_READY_STATES:
                left = max(0.0, deadline - self._clock())
                if not self.vehicles[k].wait_for_target(tuple(st.target_ned), max(left, 0.5)):
                    self.events.log("target_not_reached", round=plan.round, uav=k)
        self.sensor.end_round()
        live = self.live_xy()
        live_alt = self.live_alt_m()
        desired = self.formation.all_desired_xy()
        lvp = None if plan.predicted_xy is None else max_distance_m(live, plan.predicted_xy)
        result = RoundResult(
            round=plan.round,
            emitters=plan.emitters,
            receivers=plan.receivers,
            reports=reports,
            late=late,
            live_xy=live,
            wall_s=self._clock() - t0,
            absent=absent,
            resends=resends,
            held=list(plan.held),
            max_live_vs_planned_m=lvp,
            max_error_m=max_distance_m(live, desired),
            published=published,
            live_alt_m=live_alt,
        )
        self.events.log(
            "round_end",
            round=plan.round,
            states={k: st.state for k, st in reports.items()},
            late=late,
            absent=absent,
            resends=resends,
            max_error_m=result.max_error_m,
            max_live_vs_planned_m=lvp,
            wall_s=result.wall_s,
        )
        self.fire_round_end(plan, result)
        return result

    def close(self) -> None:
        for link in self._links.values():
            with contextlib.suppress(Exception):
                link.close()
        self._links.clear()
        for s in self._subs:
            with contextlib.suppress(Exception):
                s.undeclare()
        self._subs.clear()
        if self._round_pub is not None:
            with contextlib.suppress(Exception):
                self._round_pub.undeclare()
            self._round_pub = None
