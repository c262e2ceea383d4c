"""The :class:`Fault` base class, the :class:`FaultContext` a fault acts through, and
:class:`FaultSet`, which runs a mission's faults on the conductor's round hooks.

A fault is one class (one module under :mod:`simhost.faults`) holding every form it takes:

* its ``emcon-simhost mission`` option (:attr:`Fault.option`, :attr:`Fault.metavar`,
  :attr:`Fault.help`, :attr:`Fault.repeatable`) and :meth:`Fault.parse` (option text -> instance,
  :class:`FaultSpecError` naming the option otherwise);
* :meth:`Fault.check` against the mission (drones, rounds, signing, router);
* its actions: :meth:`Fault.before_prepare` (before the vehicles are prepared: the boot
  order), :meth:`Fault.install` (once, before the first round: filters on the sensor's and the
  conductor's hook points, sessions), :meth:`Fault.before_round` and :meth:`Fault.after_round`,
  :meth:`Fault.close`;
* what it leaves in ``report.json`` (:meth:`Fault.report`, :meth:`Fault.counters`, records
  through :meth:`FaultContext.record`);
* the reliability campaign's checks of its rows (:attr:`Fault.rows`, :meth:`Fault.evaluate`);
* which mission timings it works in (:attr:`Fault.timings`: announced rounds, silent slots) and
  what it changes about the companions it spawns (:meth:`Fault.companion_args`,
  :meth:`Fault.defers_spawn`).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple, Protocol

if TYPE_CHECKING:
    from protocol.geometry import Formation
    from simhost.conductor import Conductor, RoundPlan, RoundResult
    from simhost.events import EventLog
    from simhost.evidence import CaseRun
    from simhost.router import RouterProcess
    from simhost.sensor_service import SensorService
    from simhost.vehicle import Fleet
    from simhost.vehicle.personality import Personality


class _Network(Protocol):
    @property
    def router(self) -> str | None: ...

    @property
    def signing(self) -> bool: ...


class _Companions(Protocol):
    @property
    def spawn(self) -> bool: ...


class _Fleet(Protocol):
    def personality(self) -> Personality: ...


class _Timing(Protocol):
    @property
    def mode(self) -> str: ...


class MissionSettings(Protocol):
    """What a fault may check of the mission it is given to (:meth:`Fault.check`): the parts of
    :class:`simhost.mission.config.MissionConfig` the faults read. The mission owns its faults;
    the faults never import the mission."""

    @property
    def network(self) -> _Network: ...

    @property
    def companions(self) -> _Companions: ...

    @property
    def fleet(self) -> _Fleet: ...

    @property
    def timing(self) -> _Timing: ...

    @property
    def formation(self) -> Formation: ...


class FaultSpecError(ValueError):
    """A fault option that cannot be parsed or does not fit the mission; the message names the
    option and the bad text."""


class CompanionControl(Protocol):
    """What a fault may do to companion child processes (the mission's companion launcher)."""

    def kill(self, k: int) -> int | None:
        """SIGKILL companion ``k``; its pid, or None if it was not running."""
        ...

    def spawn(self, k: int) -> int:
        """Start companion ``k`` (again); the new pid."""
        ...

    def pause(self, k: int) -> int | None:
        """SIGSTOP companion ``k`` (a stall); its pid, or None if it was not running."""
        ...

    def resume(self, k: int) -> int | None:
        """SIGCONT companion ``k``; its pid, or None if it was not running."""
        ...


@dataclass
class FaultContext:
    """The mission parts a fault acts on, and the shared fault records (``report.faults``)."""

    run: str
    formation: Formation
    n_rounds: int
    seed: int
    signing: bool
    zenoh_endpoint: str
    vehicle_host: str
    fleet: Fleet
    conductor: Conductor
    sensor: SensorService
    events: EventLog
    companions: CompanionControl | None = None  # None with --no-spawn
    router: RouterProcess | None = None  # the router child process (--restart-router)
    tlog: Any = None  # protocol.mavlink.TlogWriter
    ready_timeout_s: float = 30.0
    timing: Any = None  # companion.slots.SlotTiming of a silent mission (None: announced rounds)
    records: list[dict[str, Any]] = field(default_factory=list)
    never_back: set[int] = field(default_factory=set)  # companions killed for good

    @property
    def n_drones(self) -> int:
        return self.formation.n_drones

    def present(self, ids: Sequence[int] | None = None) -> list[int]:
        """``ids`` (default: every drone) without the companions killed for good."""
        return [
            k for k in (range(self.n_drones) if ids is None else ids) if k not in self.never_back
        ]

    def local_vehicle_url(self, k: int) -> str:
        """``tcp:HOST:PORT`` of vehicle ``k`` as reached from this host."""
        host = "127.0.0.1" if self.vehicle_host in ("", "0.0.0.0", "::") else self.vehicle_host
        return f"tcp:{host}:{self.fleet.servers[k].port}"

    def record(self, fault: str, **fields: Any) -> None:
        """One ``report.faults.events`` record, also a ``fault`` event in ``events.jsonl``."""
        rec = {"fault": fault, **fields}
        self.records.append(rec)
        self.events.log("fault", **rec)

    @staticmethod
    def wait(pred: Callable[[], bool], timeout_s: float) -> bool:
        """Poll ``pred`` every 10 ms until true (True) or ``timeout_s`` passed (False)."""
        deadline = time.monotonic() + timeout_s
        while not pred():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True


@dataclass(frozen=True)
class RowKind:
    """A reliability-campaign row a fault is checked by (``docs/reliability.md``)."""

    title: str
    final_as_undisturbed: bool = True  # check the final error against the undisturbed plan
    timing: str = "announced"  # the timing of the missions the row is checked on


class Evidence(NamedTuple):
    """What :meth:`Fault.evaluate` found for one row: the ``happened`` text, ``times`` the fault
    or bad input was applied, ``bad_moves`` (drones that acted on it)."""

    happened: str
    times: int
    bad_moves: int


class Fault:
    """One kind of fault; subclasses are dataclasses of the parsed option (see the module
    docstring). Runtime state is (re)set by :meth:`install`."""

    option: ClassVar[str]  # "--kill-companion"
    metavar: ClassVar[str]
    help: ClassVar[str]
    repeatable: ClassVar[bool] = False  # the option may be given several times
    value_type: ClassVar[Callable[[str], Any]] = str  # argparse ``type``
    default: ClassVar[Any] = None  # the option's value when not given
    plan_key: ClassVar[str]  # key of this fault in report.json ``faults.plan``
    rows: ClassVar[Mapping[str, RowKind]] = {}  # reliability rows it is checked by
    needs_router_process: ClassVar[bool] = False  # run the Zenoh router as a child process
    timings: ClassVar[frozenset[str]] = frozenset({"announced"})  # mission timings it works in

    text: Any = ""  # the option value it was parsed from (set by from_value)

    # ---- the option ------------------------------------------------------------------------

    @classmethod
    def dest(cls) -> str:
        """The option's argparse destination and ``MissionConfig.to_dict()`` key."""
        return cls.option.lstrip("-").replace("-", "_")

    @classmethod
    def add_argument(cls, group: argparse._ActionsContainer) -> None:
        group.add_argument(
            cls.option,
            action="append" if cls.repeatable else "store",
            default=[] if cls.repeatable else cls.default,
            type=cls.value_type,
            metavar=cls.metavar,
            help=cls.help,
        )

    @classmethod
    def parse(cls, text: Any) -> Fault:
        """The fault an option value describes; :class:`FaultSpecError` naming the option."""
        raise NotImplementedError

    @classmethod
    def from_value(cls, value: Any) -> list[Fault]:
        """Faults of one option's argparse value (a list when repeatable; the default: none)."""
        values = list(value or ()) if cls.repeatable else [value]
        out = []
        for v in values:
            if v is None or (not cls.repeatable and v == cls.default):
                continue
            fault = cls.parse(v)
            fault.text = v
            out.append(fault)
        return out

    @classmethod
    def config_value(cls, faults: Sequence[Fault]) -> Any:
        """The option as ``MissionConfig.to_dict()`` shows it (the texts given)."""
        if cls.repeatable:
            return [f.text for f in faults]
        return faults[0].text if faults else cls.default

    @classmethod
    def plan_entry(cls, faults: Sequence[Fault]) -> Any:
        """``report.faults.plan[plan_key]`` of this kind's faults in a mission."""
        if cls.repeatable:
            return [f.report() for f in faults]
        return faults[0].report() if faults else None

    @property
    def active(self) -> bool:
        """False for an option value that injects nothing (all probabilities 0)."""
        return True

    # ---- the mission -----------------------------------------------------------------------

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        """Raise :class:`FaultSpecError` when the fault does not fit the mission."""

    def companion_args(self, k: int) -> tuple[str, ...]:
        """Extra command-line arguments for companion ``k`` (e.g. a clock offset)."""
        return ()

    def defers_spawn(self, k: int) -> bool:
        """True when the fault starts companion ``k`` itself, later than the mission's start."""
        return False

    def before_prepare(self, ctx: FaultContext) -> None:
        """Before the ground station prepares the vehicles (arm, takeoff): the companions are
        spawned but may not be up yet."""

    def install(self, ctx: FaultContext) -> None:
        """Before the first round: reset state, put filters on hook points, open sessions."""

    def before_round(self, r: int, ctx: FaultContext) -> None:
        """Just before round ``r`` is announced (outside the round's wall time)."""

    def after_round(self, r: int, ctx: FaultContext) -> None:
        """Just after round ``r``'s result is made."""

    def counters(self) -> dict[str, int]:
        """Injection counts for ``report.faults.injected`` (names unique across faults)."""
        return {}

    def altitude_exempt(self) -> dict[int, int]:
        """Drones this fault sends away from the mission altitude (RTL, LAND): ``{uav: from
        round}``, left out of the report's altitude check from that round on."""
        return {}

    def close(self) -> None:
        """End timers, sessions and processes the fault started (idempotent)."""

    def report(self) -> dict[str, Any]:
        """The fault's parameters for ``report.faults.plan`` (its dataclass fields)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]

    # ---- the reliability campaign ----------------------------------------------------------

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        """Check one of :attr:`rows` on a finished mission; fills ``checks``."""
        raise NotImplementedError(f"{cls.__name__} has no reliability row {row!r}")


class FaultSet:
    """A mission's faults, run on the conductor's round hooks (in the order given)."""

    def __init__(self, faults: Sequence[Fault]) -> None:
        self.faults = tuple(f for f in faults if f.active)
        self.ctx: FaultContext | None = None

    @property
    def empty(self) -> bool:
        return not self.faults

    @property
    def needs_router_process(self) -> bool:
        return any(f.needs_router_process for f in self.faults)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        for f in self.faults:
            if cfg.timing.mode not in f.timings:
                raise FaultSpecError(
                    f"{f.option} works with --timing {' or '.join(sorted(f.timings))}, "
                    f"not {cfg.timing.mode}"
                )
            f.check(n_drones, n_rounds, cfg)

    def companion_args(self, k: int) -> tuple[str, ...]:
        """Every fault's extra arguments for companion ``k``."""
        return tuple(a for f in self.faults for a in f.companion_args(k))

    def defers_spawn(self, k: int) -> bool:
        return any(f.defers_spawn(k) for f in self.faults)

    def before_prepare(self, ctx: FaultContext) -> None:
        for f in self.faults:
            f.before_prepare(ctx)

    def install(self, ctx: FaultContext) -> None:
        """Install every fault and hook the set onto ``ctx.conductor``'s round start and end
        (once: a second call does nothing)."""
        if self.ctx is not None:
            return
        self.ctx = ctx
        for f in self.faults:
            f.install(ctx)
        ctx.conductor.on_round_start(self._round_start)
        ctx.conductor.on_round_end(self._round_end)

    def _round_start(self, plan: RoundPlan) -> None:
        assert self.ctx is not None
        for f in self.faults:
            f.before_round(plan.round, self.ctx)

    def _round_end(self, plan: RoundPlan, result: RoundResult) -> None:
        assert self.ctx is not None
        for f in self.faults:
            f.after_round(plan.round, self.ctx)

    def counters(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for f in self.faults:
            out.update(f.counters())
        return out

    def altitude_exempt(self) -> dict[int, int]:
        out: dict[int, int] = {}
        for f in self.faults:
            for k, r in f.altitude_exempt().items():
                out[k] = min(r, out.get(k, r))
        return out

    def close(self) -> None:
        for f in self.faults:
            f.close()

    def report(self, kinds: Sequence[type[Fault]]) -> dict[str, Any]:
        """``report.json``'s ``faults``: the plan of every kind, injection counts, records."""
        ctx = self.ctx
        return {
            "plan": {
                k.plan_key: k.plan_entry([f for f in self.faults if type(f) is k]) for k in kinds
            },
            "injected": self.counters(),
            "events": list(ctx.records) if ctx else [],
            "never_back": sorted(ctx.never_back) if ctx else [],
        }
