"""``--fault-observations loss=P,dup=P,delay=P,stale=P,reorder=P[,delay_max_s=S]``.

The bearing observations (and round announcements) the simhost publishes pass through this
fault's filters on the sensor's and the conductor's hook points
(:meth:`simhost.sensor_service.SensorService.add_publish_filter`,
:meth:`simhost.conductor.Conductor.add_announce_filter`): an observation is lost, sent twice,
delayed by U(0.05, ``delay_max_s``) (so it may arrive after the round's re-send or in a later
round), and/or followed by a replay of the receiver's observation of an older round (``stale``);
``reorder`` holds a round's announcement back 0.15 s, until after its observations (they arrive
"early"). Every draw comes from one generator seeded by the mission's seed, in put order.
"""

from __future__ import annotations

import json
import math
import random
import threading
from collections import Counter
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, ClassVar

from protocol.ids import sysid_of
from simhost.evidence import (
    actions_per_round,
    at_most_one_action,
    live_equals_plan,
    tlog_distinct_targets,
)
from simhost.faults.base import Evidence, Fault, FaultContext, FaultSpecError, RowKind

if TYPE_CHECKING:
    from collections.abc import Sequence

    from simhost.evidence import CaseRun
    from simhost.sensor_service import PutFn

REORDER_DELAY_S = 0.15


@dataclass
class ObservationFaults(Fault):
    loss: float = 0.0
    dup: float = 0.0
    delay: float = 0.0
    stale: float = 0.0
    reorder: float = 0.0
    delay_max_s: float = 1.5

    option: ClassVar[str] = "--fault-observations"
    metavar: ClassVar[str] = "loss=P,dup=P,delay=P,stale=P,reorder=P"
    help: ClassVar[str] = "lose, duplicate, delay, replay stale observations; reorder announcements"
    plan_key: ClassVar[str] = "observations"
    rows: ClassVar[dict[str, RowKind]] = {
        "observations": RowKind(
            "bearing observations lost 10 %, duplicated, delayed, stale replays, "
            "announcement reordered"
        ),
    }

    @property
    def active(self) -> bool:
        return any(p > 0 for p in (self.loss, self.dup, self.delay, self.stale, self.reorder))

    @classmethod
    def parse(cls, text: Any) -> ObservationFaults:
        values: dict[str, float] = {}
        names = {f.name for f in fields(cls)}
        for part in filter(None, (p.strip() for p in str(text).split(","))):
            name, eq, value = part.partition("=")
            if not eq or name not in names:
                raise FaultSpecError(
                    f"{cls.option}: expected NAME=VALUE with NAME in {sorted(names)}, got {part!r}"
                )
            try:
                v = float(value)
            except ValueError as exc:
                raise FaultSpecError(f"{cls.option}: {name}={value!r} is not a number") from exc
            limit = 10.0 if name == "delay_max_s" else 1.0
            if not (math.isfinite(v) and 0 <= v <= limit):
                raise FaultSpecError(f"{cls.option}: {name}={v} outside [0, {limit}]")
            values[name] = v
        return cls(**values)

    @classmethod
    def plan_entry(cls, faults: Sequence[Fault]) -> Any:
        return faults[0].report() if faults else cls().report()

    # ---- the filters -----------------------------------------------------------------------

    def __post_init__(self) -> None:
        self.reset(1)

    def install(self, ctx: FaultContext) -> None:
        self.reset(ctx.seed)
        ctx.sensor.add_publish_filter(self.filter_bearings)
        ctx.conductor.add_announce_filter(self.filter_announcement)

    def reset(self, seed: int) -> None:
        """A fresh generator (seeded by ``seed``), no counts, no history, no timers."""
        self.rng = random.Random(f"observation-faults/{seed}")
        self.injected: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._timers: list[threading.Timer] = []
        self._history: dict[int, list[tuple[int, bytes]]] = {}  # receiver -> (round, payload)

    def _count(self, name: str) -> None:
        with self._lock:
            self.injected[name] += 1

    def _later(self, delay_s: float, put: PutFn, payload: bytes, what: str) -> None:
        def fire() -> None:
            try:
                put(payload)
                self._count(f"{what}_delivered")
            except Exception:  # the session may be closing
                self._count(f"{what}_undeliverable")

        t = threading.Timer(delay_s, fire)
        t.daemon = True
        with self._lock:
            self._timers.append(t)
        t.start()

    def filter_announcement(self, payload: bytes, put: PutFn) -> None:
        """A :data:`simhost.conductor.AnnounceFilter`: hold back with probability reorder."""
        with self._lock:
            held = self.rng.random() < self.reorder
        if held:
            self._count("announcements_reordered")
            self._later(REORDER_DELAY_S, put, bytes(payload), "announcement_reordered")
        else:
            put(payload)

    def filter_bearings(self, k: int, payload: bytes, put: PutFn) -> None:
        """A :data:`simhost.sensor_service.PublishFilter`: lose, delay, duplicate, replay."""
        data = bytes(payload)
        try:
            rnd = int(json.loads(data)["round"])
        except (ValueError, KeyError, TypeError):
            rnd = -1
        rng = self.rng
        history = self._history.setdefault(k, [])
        with self._lock:
            lost = rng.random() < self.loss
            dup = rng.random() < self.dup
            delayed = rng.random() < self.delay
            stale = rng.random() < self.stale
            delay_s = rng.uniform(0.05, self.delay_max_s)
            old = [p for r, p in history if r < rnd]
            replay = rng.choice(old) if (stale and old) else None
        if lost:
            self._count("observations_lost")
        elif delayed:
            self._count("observations_delayed")
            self._later(delay_s, put, data, "observation_delayed")
        else:
            put(data)
            self._count("observations_delivered")
            if dup:
                put(data)
                self._count("observations_duplicated")
        if replay is not None:
            put(replay)
            self._count("observations_stale_replayed")
        if rnd >= 0 and (not history or history[-1][0] != rnd):
            history.append((rnd, data))
            del history[:-4]

    def counters(self) -> dict[str, int]:
        with self._lock:
            return dict(self.injected)

    def close(self) -> None:
        with self._lock:
            timers = list(self._timers)
        for t in timers:
            t.cancel()

    # ---- the campaign row ------------------------------------------------------------------

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep, inj = run.rep, run.injected
        multi, total = at_most_one_action(run)
        checks["live = plan every round (no stale or duplicate acted on)"] = live_equals_plan(rep)
        checks["at most one action per (uav, round)"] = multi == 0
        done = sum(1 for r in rep["rounds"] for st in r["states"].values() if st == "done")
        checks["one action per done report"] = total == done
        distinct = tlog_distinct_targets(run.out)
        actions = actions_per_round(run.out)
        checks["tlog distinct targets <= actions"] = all(
            n <= sum(v for (k, _), v in actions.items() if sysid_of(k) == s)
            for s, n in distinct.items()
        )
        comp = run.counters.get("companions", {})
        dropped = sum(int(c.get("duplicate", 0)) + int(c.get("stale", 0)) for c in comp.values())
        faults = {k: v for k, v in inj.items() if k.startswith(("observations_", "announcements_"))}
        faults.pop("observations_delivered", None)
        checks["faults injected"] = sum(faults.values()) > 0
        times = sum(faults.values())
        happened = (
            ", ".join(f"{k.split('_', 1)[1]} {v}" for k, v in sorted(faults.items()))
            + f"; {rep['summary'].get('resends', 0)} round re-sends; companions dropped "
            f"{dropped} duplicate/stale; {total} actions for {done} done reports"
        )
        return Evidence(happened, times, multi + (0 if live_equals_plan(rep) else 1))
