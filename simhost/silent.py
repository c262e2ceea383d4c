"""The simhost side of a silent mission: the slot clock of the world, not of the formation.

Nothing here talks to a companion. By the simhost's own (true) clock, for every slot r of the
mission (:class:`companion.slots.SlotMission`):

* the **sensor** makes slot r's emitters radiate: from the slot's start until its end, every
  receiver's own sensor measures where the receiver is and puts the observation on its onboard
  bus (``uav/<k>/onboard/bearings``) every ``sense_period_s``, so a receiver whose clock runs
  late, or that starts late, still finds one; probes of slot r are measured by the receiver's
  own sensor (``uav/<k>/onboard/probe``) against slot r's emitters. Every scheduled emitter
  radiates during its slots, companion or not (the radio is modelled as scheduled hardware);
* the **watcher** samples the true positions at every slot boundary (end of slot r = start of
  slot r + 1), compares them with the plan, checks that no receiver ended the slot half way
  (neither where it began nor at the target it reported) and no emitter moved, and collects the
  onboard statuses the conductor tapped: a drone without a report of slot r *missed* it;
* the conductor's round hooks run ``HOOK_LEAD_S`` before each slot starts and once it has ended
  (the timing faults act there), and must not block.

It never announces and never waits for a companion: the slots follow the clock.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from companion.round_logic import local_xy_of_ned
from companion.slots import SlotMission
from simhost.conductor import Conductor, RoundPlan, RoundResult
from simhost.events import EventLog
from simhost.report import max_distance_m
from simhost.sensor_service import SensorService

HOOK_LEAD_S = 0.05  # round-start hooks run this long before the slot starts
REPORT_GRACE_S = 0.3  # reports of the last slot are taken this long after the mission ends
HELD_TOL_M = 1e-6  # "did not move": float64 noise only
AT_TARGET_TOL_M = 1e-5  # "at its reported target": float32 resolution at 100 m


class SilentRounds:
    """Runs the slot clock of one silent mission (see the module docstring)."""

    def __init__(
        self,
        mission: SlotMission,
        plans: Sequence[RoundPlan],
        conductor: Conductor,
        sensor: SensorService,
        *,
        sense_period_s: float = 0.1,
        events: EventLog | None = None,
        clock: Callable[[], float] = time.time,
        sleep: Callable[[float], None] = time.sleep,
        progress: Callable[[RoundResult], None] | None = None,
    ) -> None:
        self.held_tol_m = HELD_TOL_M  # real vehicles (SITL) hover: simhost.sitl sets wider ones
        self.at_target_tol_m = AT_TARGET_TOL_M
        if len(plans) != mission.n_slots:
            raise ValueError(f"{len(plans)} round plans for {mission.n_slots} slots")
        if not (math.isfinite(sense_period_s) and sense_period_s > 0):
            raise ValueError(f"sense_period_s must be > 0, got {sense_period_s!r}")
        self.mission = mission
        self.plans = list(plans)
        self.conductor = conductor
        self.sensor = sensor
        self.sense_period_s = float(sense_period_s)
        self.events = events or EventLog()
        self._clock = clock
        self._sleep = sleep
        self._progress = progress or (lambda res: None)
        self.results: list[RoundResult] = []
        self.published: dict[int, int] = {}  # slot -> observations put
        self.lateness_s: list[float] = []  # how late each slot's first observations went out
        self._begun = -1

    def _sleep_until(self, t: float) -> None:
        while True:
            left = t - self._clock()
            if left <= 0:
                return
            self._sleep(min(left, 0.05))

    def run(self) -> list[RoundResult]:
        """Run every slot (blocks until the mission's end); the per-slot results."""
        t = self.mission.timing
        n = self.mission.n_slots
        self._sleep_until(t.start_s(0) - HOOK_LEAD_S)
        self.conductor.fire_round_start(self.plans[0])
        self._sleep_until(t.start_s(0))
        start_xy = self.conductor.live_xy()
        for r in range(n):
            self._begin(r)
            self._stream(r, t.end_s(r) - (HOOK_LEAD_S if r + 1 < n else 0.0))
            if r + 1 < n:
                self.conductor.fire_round_start(self.plans[r + 1])
            self._sleep_until(t.end_s(r))
            end_xy = self.conductor.live_xy()
            if r + 1 < n:
                self._begin(r + 1)  # the next slot's emitters radiate at once
            res = self._close(r, start_xy, end_xy)
            self.conductor.fire_round_end(self.plans[r], res)
            start_xy = end_xy
        self._sleep(REPORT_GRACE_S)
        self.sensor.end_round()
        # reports that came in after their slot closed (a late one is still a report)
        self.results = [self._with_reports(res) for res in self.results]
        return self.results

    # ---- the sensor ----------------------------------------------------------------------

    def _begin(self, r: int) -> None:
        """Make slot r current at the sensor and put its first observations (idempotent)."""
        if self._begun >= r:
            return
        self._begun = r
        plan = self.plans[r]
        ann = self.mission.announcement(r)  # the slot's description; never published
        self.sensor.begin_round(ann, plan.emitters)
        late = self._clock() - self.mission.timing.start_s(r)
        self.lateness_s.append(late)
        sent = self.sensor.publish_round(plan.receivers)
        self.published[r] = len(sent)
        self.events.log(
            "slot_start",
            round=r,
            emitters=plan.emitters,
            receivers=plan.receivers,
            late_s=round(late, 4),
        )

    def _stream(self, r: int, until_s: float) -> None:
        """Repeat slot r's observations every ``sense_period_s`` until ``until_s``."""
        receivers = self.plans[r].receivers
        next_s = self.mission.timing.start_s(r) + self.sense_period_s
        while True:
            now = self._clock()
            if now >= until_s:
                return
            if now >= next_s:
                self.published[r] += len(self.sensor.publish_round(receivers))
                next_s += self.sense_period_s * max(
                    1, math.ceil((now - next_s) / self.sense_period_s)
                )
            self._sleep(max(0.0, min(next_s, until_s) - self._clock()))

    # ---- the watcher ---------------------------------------------------------------------

    def _close(self, r: int, start_xy: np.ndarray, end_xy: np.ndarray) -> RoundResult:
        plan = self.plans[r]
        reports = self.conductor.reports_of(r)
        vehicles = self.conductor.vehicles
        half: list[int] = []
        for k in sorted(vehicles):
            moved = float(np.hypot(*(end_xy[k] - start_xy[k])))
            if moved <= self.held_tol_m:
                continue
            st = reports.get(k)
            if k in plan.emitters or st is None or st.state != "done" or st.target_ned is None:
                half.append(k)  # an emitter moved, or a receiver moved without a done report
                continue
            target_xy = np.asarray(vehicles[k].origin_xy) + np.asarray(
                local_xy_of_ned(tuple(st.target_ned))
            )
            if float(np.hypot(*(end_xy[k] - target_xy))) > self.at_target_tol_m:
                half.append(k)
        res = self._result(r, reports, start_xy, end_xy, half)
        self.results.append(res)
        self.events.log(
            "slot_end",
            round=r,
            states={k: st.state for k, st in sorted(reports.items())},
            missed=res.missed,
            half_moved=half,
            max_error_m=res.max_error_m,
            max_live_vs_planned_m=res.max_live_vs_planned_m,
        )
        for k in half:
            self.events.log("half_move", round=r, uav=k)
        self._progress(res)
        return res

    def _result(
        self,
        r: int,
        reports: dict[int, Any],
        start_xy: np.ndarray,
        end_xy: np.ndarray,
        half: list[int],
    ) -> RoundResult:
        plan = self.plans[r]
        desired = self.conductor.formation.all_desired_xy()
        lvp = None if plan.predicted_xy is None else max_distance_m(end_xy, plan.predicted_xy)
        ids = sorted(self.conductor.vehicles)
        return RoundResult(
            round=r,
            emitters=plan.emitters,
            receivers=plan.receivers,
            reports={k: st for k, st in reports.items() if k in plan.receivers},
            late=[],
            live_xy=end_xy,
            wall_s=self.mission.timing.slot_s,
            max_live_vs_planned_m=lvp,
            max_error_m=max_distance_m(end_xy, desired),
            published=list(plan.receivers),
            missed=[k for k in ids if k not in reports],
            half_moved=half,
            start_xy=start_xy,
        )

    def _with_reports(self, res: RoundResult) -> RoundResult:
        """``res`` with the reports that arrived after its slot ended: they are ``late``."""
        reports = self.conductor.reports_of(res.round)
        late = [k for k in res.missed if k in reports]
        if not late:
            return res
        res.late = sorted(late)
        res.missed = [k for k in res.missed if k not in reports]
        res.reports = {k: st for k, st in reports.items() if k in res.receivers}
        return res
