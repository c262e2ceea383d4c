"""The companion daemon: bearings over Zenoh in, SET_POSITION_TARGET_LOCAL_NED out.

One worker thread does everything after a sample arrives (decode, check, Perceive, Explore, Judge,
Execute, report); Zenoh callbacks only enqueue (see :mod:`companion.bus`). :class:`Companion`
owns its parts and hands each what it needs:

* the Zenoh bus (:class:`companion.bus.Bus`) and the flight controller link
  (:class:`companion.fc.FlightController`);
* :class:`companion.status_report.StatusReporter`: every status it publishes, the last error;
* :class:`companion.vehicle_watch.VehicleWatch`: whether the vehicle takes targets, its hold
  altitude and the current point;
* :class:`companion.round_runner.RoundRunner`: one round top to bottom (Perceive, the explore
  mode, the target gate, the send, the report), with
  :class:`companion.fused_round.FusedRound` when bearings are noisy;
* :class:`companion.slotted.SlottedRunner` in a silent mission (``--timing slotted``): the slot
  clock instead of announcements.

Targets are only sent while the vehicle is armed in its offboard mode (ArduPilot GUIDED, PX4
OFFBOARD), airborne, at the hold altitude of :class:`companion.autopilot.AltitudeRule`
(configured, announced, or settled after the climb; never below ``--min-altitude-m``); otherwise
the status says why it waits. A pilot's mode change stops the targets and keeps the companion's
state; back in the offboard mode it resumes where the vehicle is (no jump). RTL / LAND (and
PX4's AUTO.RTL, AUTO.LAND) make it report ``failsafe``. Bad input is dropped, counted
(``counters`` in every status) and logged with the reason.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from typing import Any

from companion.autopilot import AltitudeRule
from companion.bus import Bus, Inbound
from companion.clock import Clock, SystemClock
from companion.daemon_config import COUNTERS, SLOTTED_COUNTERS, TIMINGS, CompanionConfig
from companion.explore import UnknownExploreMode, get_explore_mode
from companion.fc import FlightController
from companion.fused_round import FusedRound
from companion.link_watch import LinkWatch
from companion.logs import JsonLogger
from companion.round_io import _Stop
from companion.round_logic import RoundBook
from companion.round_runner import RoundRunner
from companion.slotted import SlottedRunner
from companion.status_report import StatusReporter
from companion.vehicle_watch import VehicleWatch
from protocol.errors import ProtocolError
from protocol.messages import (
    BearingObservation,
    CompanionStatus,
    RoundAnnouncement,
    decode,
)

__all__ = ["COUNTERS", "SLOTTED_COUNTERS", "TIMINGS", "Companion", "CompanionConfig", "_Stop"]


class Companion:
    """One drone's companion: its parts, their lifecycle and the worker loop (module
    docstring)."""

    def __init__(
        self, cfg: CompanionConfig, log: JsonLogger | None = None, clock: Clock | None = None
    ) -> None:
        self.cfg = cfg
        self.log = log or JsonLogger(uav=cfg.uav, run=cfg.run)
        self.clock = clock or SystemClock()
        self.book = RoundBook(cfg.run, cfg.uav, cfg.formation.n_drones)
        slotted = cfg.timing == "slotted"
        self.counters: dict[str, int] = dict.fromkeys(
            COUNTERS + (SLOTTED_COUNTERS if slotted else ()), 0
        )
        self.bus = Bus(
            cfg.run,
            cfg.uav,
            list(cfg.zenoh_connect),
            config_file=cfg.zenoh_config,
            onboard=slotted,
            want_brief=cfg.mission is None,
        )
        self.fc = FlightController(
            cfg.mavlink_url,
            cfg.uav,
            autopilot=cfg.autopilot,
            signing_key=cfg.signing_key,
            stream_rate_hz=cfg.stream_rate_hz,
            altitude=AltitudeRule(configured_m=cfg.altitude_m, min_altitude_m=cfg.min_altitude_m),
            hold_trim=cfg.hold_trim,
        )
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        # noisy bearings: predict rounds run the fused estimator
        self.fused = (
            None
            if cfg.noise is None
            else FusedRound(cfg.noise, cfg.formation, cfg.uav, self.fc, self.log)
        )
        self.reporter = StatusReporter(
            cfg.uav, self.bus, self.fc, self.clock, self.log, self.counters, self._estimate
        )
        self.links = LinkWatch(self.fc.link, self.log, self.counters)
        self.watch = VehicleWatch(
            self.fc,
            self.clock,
            self.log,
            self.counters,
            self.reporter,
            cfg.status_period_s,
            links=self.links,
        )
        self.rounds = RoundRunner(
            cfg,
            fc=self.fc,
            bus=self.bus,
            clock=self.clock,
            log=self.log,
            counters=self.counters,
            book=self.book,
            reporter=self.reporter,
            watch=self.watch,
            fused=self.fused,
            stopping=self._stop.is_set,
        )
        self.slotted = (
            SlottedRunner(
                cfg,
                bus=self.bus,
                fc=self.fc,
                clock=self.clock,
                log=self.log,
                counters=self.counters,
                book=self.book,
                reporter=self.reporter,
                watch=self.watch,
                rounds=self.rounds,
            )
            if slotted
            else None
        )

    def _estimate(self) -> dict[str, Any]:
        """The fused estimate fields of every status (none for a noise-free companion)."""
        if self.fused is None:
            return {}
        return self.fused.status_fields(self.watch.current_local_xy)

    @property
    def status(self) -> CompanionStatus:
        return self.reporter.status

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self.log.info(
            "starting",
            mavlink=self.cfg.mavlink_url,
            autopilot=self.cfg.autopilot.name if self.cfg.autopilot else "auto",
            altitude_m=self.cfg.altitude_m,
            min_altitude_m=self.cfg.min_altitude_m,
            zenoh=list(self.cfg.zenoh_connect),
            explore=self.cfg.explore,
            max_offset_m=self.cfg.max_offset_m,
            signing=self.cfg.signing_key is not None,
            timing=self.cfg.timing,
        )
        self.bus.open()
        self.fc.start()
        self.reporter.publish(state="waiting_vehicle", detail="waiting for the vehicle's heartbeat")
        self._worker = threading.Thread(target=self._loop, name="companion-worker", daemon=True)
        self._worker.start()

    def stop(self) -> None:
        self._stop.set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def close(self, timeout_s: float = 1.2) -> None:
        self._stop.set()
        w = self._worker
        if w is not None and w is not threading.current_thread():
            w.join(timeout_s)
        with contextlib.suppress(Exception):
            self.reporter.publish(state="stopped", detail="stopping")
        self.fc.close()
        self.bus.close()
        self.log.info("stopped", counters=self.reporter.all_counters())

    # ------------------------------------------------------------------ worker
    def _loop(self) -> None:
        """The worker: one sample at a time from the bus's queue, the vehicle followed every
        iteration; a silent mission's runner takes the samples and follows its slot clock."""
        slotted = self.slotted
        handle = self._handle if slotted is None else slotted.handle
        while not self._stop.is_set():
            wait_s = 0.05 if slotted is None else slotted.wait_s()
            try:
                item: Inbound | None = self.bus.inbox.get(timeout=wait_s)
            except queue.Empty:
                item = None
            try:
                self.watch.tick()
                self.fc.trim_tick(self.watch.ready)
                if item is not None:
                    handle(item)
                if slotted is not None:
                    slotted.on_clock()
            except _Stop:
                break
            except Exception as exc:  # never let one sample kill the daemon
                self.counters["rounds_failed"] += 1
                self.reporter.error(f"internal: {type(exc).__name__}: {exc}")
                self.log.error("internal_error", error=repr(exc))

    def _handle(self, item: Inbound) -> None:
        """One sample of an announced mission: a round announcement or an observation."""
        n = self.cfg.formation.n_drones
        reject = self.reporter.reject
        if item.kind == "round":
            try:
                ann = decode(item.payload, RoundAnnouncement, n_drones=n)
            except ProtocolError as exc:
                reject("malformed", str(exc), key=item.key, field=exc.field)
                return
            try:
                get_explore_mode(ann.explore)
            except UnknownExploreMode as exc:
                reject("malformed", f"round {ann.round}: {exc}", key=item.key, field="explore")
                return
            v = self.book.on_announcement(ann)
            if not v.accept:
                reject(v.counter or "malformed", v.reason, key=item.key, round=ann.round)
                return
            self.watch.note_altitude(ann)
            self.rounds.announce(ann)
            early = self.book.take_early()
            if early is not None:
                self._on_observation(early)
        elif item.kind == "bearings":
            try:
                obs = decode(item.payload, BearingObservation, n_drones=n)
            except ProtocolError as exc:
                reject("malformed", str(exc), key=item.key, field=exc.field)
                return
            self._on_observation(obs)

    def _on_observation(self, obs: BearingObservation) -> None:
        v = self.book.on_observation(obs)
        if not v.accept:
            self.reporter.reject(v.counter or "malformed", v.reason, round=obs.round, seq=obs.seq)
            return
        ann = self.book.current
        assert ann is not None and ann.round == obs.round
        self.rounds.run(ann, obs)
