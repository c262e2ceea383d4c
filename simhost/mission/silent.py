"""A silent mission (``emcon-simhost mission --timing slotted``): the parts of
:class:`simhost.mission.Mission` that differ from announced rounds.

1. **Set-up**: a :class:`simhost.radio_tap.RadioTap` in the router session counts everything that
   crosses the radio; the sensor serves every drone's onboard bus; the conductor taps the onboard
   statuses; companions get ``--timing slotted`` (and the move model of the fleet's dynamics).
2. **Ready**: the conductor prepares the vehicles (GUIDED, armed, at altitude); every companion
   started with the mission reports ready on its onboard status; the sensor's onboard bearings
   have their subscribers.
3. **Brief** (before the silence): slot 0 is set ``lead_s`` ahead; the brief
   (:class:`~protocol.messages.MissionBrief`) is written to ``DIR/mission.json`` (companions
   started later read it with ``--mission``) and put once on ``emcon/<run>/mission`` (again
   every 0.25 s, for the companions that have not acknowledged it on their onboard status,
   until slot 0 is near); every companion must have it before slot 0.
4. **Slots**: :class:`simhost.silent.SilentRounds` runs the slot clock: the sensor radiates the
   scheduled emitters, the watcher samples, checks and collects; the round hooks run the faults.
5. **Report**: ``timing`` (the slot clock, the documented minimum, how late the sensor's slots
   began), ``radio`` (the tap: before and during the silence), per round ``missed`` and
   ``half_moved``, and in the summary ``slots_missed`` per drone, ``missed_reports``,
   ``half_moves``, ``held_late``, ``radio_during_silence``.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.explore import get_explore_mode
from companion.peje.params import SearchParams
from companion.slots import (
    MAX_CLOCK_OFFSET_S,
    MoveModel,
    SlotMission,
    slot_minimum_s,
)
from protocol import keys
from protocol.formation_spec import formation_spec
from protocol.messages import MissionBrief, encode
from simhost.conductor import RoundResult, round_plans
from simhost.mission.config import MissionError
from simhost.radio_tap import RadioTap
from simhost.silent import SilentRounds

if TYPE_CHECKING:
    from simhost.mission.lifecycle import Mission

BRIEF_REPEAT_S = 0.25


def max_move_m(predicted_xy: np.ndarray) -> float:
    """The largest move of one drone in one round of a plan ((R+1, N, 2) positions)."""
    p = np.asarray(predicted_xy, dtype=float)
    if len(p) < 2:
        return 0.0
    return float(np.max(np.hypot(*np.moveaxis(np.diff(p, axis=0), -1, 0))))


def slot_minimum(
    explore: str,
    dynamics: str,
    predicted_xy: np.ndarray,
    guard_s: float,
    move: MoveModel | None = None,
) -> dict:
    """The documented minimum slot of a plan: the guard, the worst clock offset, the mode's
    measured round work (``ExploreMode.slot_work_s``) and the plan's largest move (flown with
    the fleet's dynamics and seen settled). ``slot_s`` is None when there is no documented
    minimum: a mode whose round work was never measured (``slot_work_s`` None), and a mode that
    probes (``uses_search_step``) with kinematic dynamics, every probe a flight, hundreds a
    round. ``move``: the vehicles' own move model (SITL: their WPNAV limits, simhost.sitl)."""
    mode = get_explore_mode(explore)
    if move is None:
        move = MoveModel(kind="instant" if dynamics == "instant" else "kinematic")
    longest = max_move_m(predicted_xy)
    out: dict[str, Any] = {
        "guard_s": guard_s,
        "max_clock_offset_s": MAX_CLOCK_OFFSET_S,
        "work_s": mode.slot_work_s,
        "max_move_m": longest,
        "move_s": move.move_s(longest),
    }
    if mode.slot_work_s is None or (mode.uses_search_step and dynamics != "instant"):
        out["slot_s"] = None
    else:
        out["slot_s"] = slot_minimum_s(mode.slot_work_s, move.move_s(longest), guard_s)
    return out


class SilentMission:
    """The silent parts of one :class:`~simhost.mission.Mission` (see the module docstring)."""

    def __init__(self, mission: Mission) -> None:
        self.m = mission
        cfg = mission.cfg
        self.tap: RadioTap | None = None
        self.brief: MissionBrief | None = None
        self.brief_file = mission.out / "mission.json"
        self.slots: SlotMission | None = None
        self.rounds: SilentRounds | None = None
        self.unbriefed: list[int] = []
        self.move_args: tuple[str, ...] = ()  # the vehicles' own move model (SITL)
        plan = mission.plan
        assert plan is not None
        if cfg.fleet.sitl is not None:  # known once the vehicles run: set_move_model
            self.minimum: dict[str, Any] = {}
            self.slot_s = float(cfg.timing.slot_s or 0.0)
            return
        self.minimum = slot_minimum(
            cfg.plan.explore, cfg.fleet.dynamics, plan.predicted_xy, cfg.timing.guard_s
        )
        slot_s = cfg.timing.slot_s if cfg.timing.slot_s is not None else self.minimum["slot_s"]
        if slot_s is None:
            raise MissionError(
                f"{cfg.plan.explore} mode with {cfg.fleet.dynamics} dynamics has no documented "
                "minimum slot: give --slot-s"
            )
        self.slot_s = float(slot_s)

    def set_move_model(self, move: MoveModel, info: dict[str, Any], args: tuple[str, ...]) -> None:
        """The vehicles' own move model (real autopilots: simhost.sitl.mission): the minimum slot
        from it, the slot length when ``--slot-s`` was not given, the companions' options."""
        m, cfg = self.m, self.m.cfg
        assert m.plan is not None
        self.minimum = {
            **slot_minimum(
                cfg.plan.explore, "kinematic", m.plan.predicted_xy, cfg.timing.guard_s, move
            ),
            "vehicles": info,
        }
        self.move_args = args
        if cfg.timing.slot_s is None:
            if self.minimum["slot_s"] is None:
                raise MissionError(f"{cfg.plan.explore} mode on SITL has no minimum slot: --slot-s")
            self.slot_s = float(self.minimum["slot_s"])

    # ---- set-up ----------------------------------------------------------------------------

    def start_tap(self) -> None:
        m = self.m
        self.tap = RadioTap(m.session, m.cfg.network.run)
        m._stack.callback(self.tap.close)  # before the session closes
        self.tap.start()

    def companion_args(self, k: int) -> tuple[str, ...]:
        """A silent companion: slotted timing, the fleet's move model, the mission file once
        the brief is made (companions started late read it)."""
        args = [
            "--timing",
            "slotted",
            "--move-model",
            (
                "instant"
                if self.m.cfg.fleet.dynamics == "instant" and self.m.cfg.fleet.sitl is None
                else "kinematic"  # real vehicles fly: their own limits in move_args
            ),
            *self.move_args,
        ]
        if self.brief is not None:
            args += ["--mission", str(self.brief_file)]
        return tuple(args)

    # ---- ready and brief ---------------------------------------------------------------------

    def wait_ready(self) -> None:
        m, cfg = self.m, self.m.cfg
        conductor, n = m.conductor, m.n_drones
        assert conductor is not None and m.companions is not None and m.sensor is not None
        t = time.monotonic()
        urls = {k: cfg.network.vehicle_url(k) for k in range(n)}
        if cfg.fleet.sitl is not None:
            from simhost.sitl.mission import prepare_fleet

            prepare_fleet(m)
        else:
            conductor.prepare_vehicles(
                urls, altitude_m=cfg.fleet.altitude_m, signing_key=m.signing_key
            )
        m.timings["prepare_vehicles_s"] = time.monotonic() - t
        m.say(f"vehicles armed, GUIDED, at {cfg.fleet.altitude_m:g} m")
        t = time.monotonic()
        timeout_s = cfg.companions.timeout_s
        present = [k for k in range(n) if not m.faults.defers_spawn(k)]
        not_ready = conductor.wait_companions_ready(present, timeout_s)
        if not_ready:
            raise MissionError(
                f"companions not ready on their onboard status (uav: last state): {not_ready} "
                f"(exited children: {len(m.companions.exited())}; see {m.out}/companion-K.log)"
            )
        listeners = [k for k in cfg.formation.non_reference_ids if k in present]
        unmatched = m.sensor.wait_subscribers(listeners, timeout_s)
        if unmatched:
            raise MissionError(f"no onboard bearings subscriber for {unmatched}")
        m.timings["wait_companions_s"] = time.monotonic() - t
        m.say(f"{len(present)} companions ready (onboard status)")
        self._brief(present)

    def _make_brief(self, t0_unix_s: float) -> MissionBrief:
        m, cfg = self.m, self.m.cfg
        assert m.plan is not None
        s = SearchParams(**m.plan.info["search_params"])
        return MissionBrief(
            run=cfg.network.run,
            explore=cfg.plan.explore,
            schedule=tuple(tuple(row) for row in m.plan.schedule),
            formation=formation_spec(cfg.formation),
            grid_w=s.w,
            grid_h=s.h,
            step0_m=float(s.step0_m),
            n_inter=s.n_inter,
            eta_inter=float(s.eta_inter),
            eta_outer=float(s.eta_outer),
            t0_unix_s=t0_unix_s,
            slot_s=self.slot_s,
            guard_s=float(cfg.timing.guard_s),
        )

    def _brief(self, present: list[int]) -> None:
        """Set t0, write ``mission.json``, put the brief until every companion has it."""
        m, cfg = self.m, self.m.cfg
        conductor = m.conductor
        assert conductor is not None and m.events is not None
        t0 = time.time() + cfg.timing.lead_s
        self.brief = brief = self._make_brief(t0)
        self.slots = SlotMission.from_brief(brief)
        payload = encode(brief)
        self.brief_file.write_bytes(payload + b"\n")
        n_slots = len(brief.schedule)

        def unbriefed() -> list[int]:
            latest = conductor.latest_status()
            return [
                k
                for k in present
                if k not in latest or latest[k].counters.get("mission_slots") != n_slots
            ]

        pub = m.session.declare_publisher(keys.mission_key(cfg.network.run))
        puts = 0
        try:
            missing = unbriefed()
            while missing and time.time() < t0 - 0.1:
                pub.put(payload)
                puts += 1
                deadline = min(time.time() + BRIEF_REPEAT_S, t0 - 0.1)
                while missing and time.time() < deadline:
                    time.sleep(0.01)
                    missing = unbriefed()
        finally:
            pub.undeclare()
        self.unbriefed = missing
        m.events.log(
            "mission_briefed",
            t0_unix_s=t0,
            slot_s=self.slot_s,
            guard_s=cfg.timing.guard_s,
            slots=n_slots,
            puts=puts,
            unbriefed=missing,
            briefed_in_s=round(time.time() - (t0 - cfg.timing.lead_s), 3),
        )
        if missing:
            raise MissionError(
                f"companions {missing} had not acknowledged the mission brief when slot 0 came "
                f"(lead {cfg.timing.lead_s} s)"
            )
        if m.fault_context is not None:
            m.fault_context.timing = self.slots.timing
        m.say(
            f"briefed {len(present)} companions ({puts} put): {n_slots} slots of "
            f"{self.slot_s:g} s from t0 = {t0:.3f}; silence from now"
        )

    # ---- slots -------------------------------------------------------------------------------

    def run_rounds(self) -> list[RoundResult]:
        m = self.m
        plan, conductor = m.plan, m.conductor
        assert plan is not None and conductor is not None and m.fault_context is not None
        assert self.slots is not None and m.sensor is not None
        t = time.monotonic()
        plans = round_plans(plan.schedule, m.n_drones, list(plan.predicted_xy[1:]))
        if not m.faults.empty:
            m.faults.install(m.fault_context)

        def progress(res: RoundResult) -> None:
            lvp = res.max_live_vs_planned_m
            states = sorted({st.state for st in res.reports.values()})
            m.say(
                f"slot {res.round + 1:2d}/{len(plans)} "
                f"emitters {','.join(map(str, res.emitters)):9s}"
                f" max error {res.max_error_m:.2e} m  live-planned "
                f"{'-' if lvp is None else f'{lvp:.1e}'} m  {'/'.join(states)}"
                + (f"  MISSED {res.missed}" if res.missed else "")
                + (f"  HALF-MOVED {res.half_moved}" if res.half_moved else "")
            )

        self.rounds = SilentRounds(
            self.slots,
            plans,
            conductor,
            m.sensor,
            sense_period_s=m.cfg.timing.sense_period_s,
            events=m.events,
            progress=progress,
        )
        if m.cfg.fleet.sitl is not None:  # real vehicles hover and are read on the 1e-7 grid
            from simhost.sitl.vehicle import HALF_MOVE_TOL_M

            self.rounds.held_tol_m = self.rounds.at_target_tol_m = HALF_MOVE_TOL_M
        results = self.rounds.run()
        m.results.extend(results)
        m.timings["rounds_s"] = time.monotonic() - t
        return results

    # ---- report ------------------------------------------------------------------------------

    def add_to_report(self, rep: dict[str, Any]) -> None:
        m = self.m
        t = self.slots.timing if self.slots is not None else None
        late = self.rounds.lateness_s if self.rounds is not None else []
        rep["timing"] = {
            "mode": "slotted",
            "t0_unix_s": None if t is None else t.t0_unix_s,
            "slot_s": self.slot_s,
            "guard_s": m.cfg.timing.guard_s,
            "sense_period_s": m.cfg.timing.sense_period_s,
            "minimum": self.minimum,
            "below_minimum": self.minimum["slot_s"] is not None
            and self.slot_s < self.minimum["slot_s"],
            "sensor_slot_start_late_s": {
                "max": max(late, default=None),
                "mean": float(np.mean(late)) if late else None,
            },
            "mission_file": str(self.brief_file),
        }
        if self.tap is not None:
            rep["radio"] = self.tap.summary(None if t is None else t.t0_unix_s)
        missed: dict[str, list[int]] = {}
        for r_out, res in zip(rep["rounds"], m.results, strict=False):
            r_out["missed"] = res.missed
            r_out["half_moved"] = res.half_moved
            for k in res.missed:
                missed.setdefault(str(k), []).append(res.round)
        s = rep["summary"]
        s["slots_missed"] = dict(sorted(missed.items(), key=lambda kv: int(kv[0])))
        s["missed_reports"] = sum(len(v) for v in missed.values())
        s["half_moves"] = sum(len(res.half_moved) for res in m.results)
        s["held_late"] = sum(
            1 for res in m.results for st in res.reports.values() if st.state == "held_late"
        )
        radio = rep.get("radio") or {}
        s["radio_during_silence"] = radio.get("during_silence_total")
