"""A silent mission's :class:`MissionBrief` (schedule, formation, search parameters, slot clock)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from protocol.errors import ProtocolError
from protocol.ids import REFERENCE_IDS
from protocol.keys import check_run
from protocol.messages.values import (
    MAX_ABS_TIME_S,
    MAX_BEARINGS,
    MAX_SLOT_S,
    MAX_SLOTS,
    _float,
    _ids,
    _int,
    _text,
    check_explore_name,
)

if TYPE_CHECKING:
    from protocol.geometry import Formation


MAX_FORMATION_SPEC = 12 * 1024  # inline JSON of MAX_DRONES places fits


def _brief_formation(spec: object) -> Formation:
    """The formation of a brief's spec: ``circle:N:R`` or inline JSON only (a message never names
    a file to read); :class:`ProtocolError` naming the entry otherwise."""
    from protocol.formation_spec import formation_from_json_text, parse_circle
    from protocol.geometry import InvalidFormation

    text = _text("formation", spec, MAX_FORMATION_SPEC)
    try:
        if text.startswith("circle:"):
            return parse_circle(text)
        if text.lstrip().startswith("{"):
            return formation_from_json_text(text, "formation")
    except InvalidFormation as exc:
        raise ProtocolError("formation", str(exc), getattr(exc, "entry", None)) from None
    raise ProtocolError("formation", "must be circle:N:R or inline JSON", text[:64])


@dataclass(frozen=True)
class MissionBrief:
    """A silent mission (``--timing slotted``), given to every companion once before the silence:
    the run, the explore mode, the schedule (emitters of each slot, FY00 and FY01 included), the
    formation (``formation``: a spec, ``circle:N:R`` or inline JSON ``{"desired_xy": ...}``, as
    :func:`protocol.formation_spec.formation_spec` writes it; never a file name), the ADNS search
    parameters the planner simulated
    (``grid_w``, ``grid_h``, ``step0_m``, ``n_inter``, ``eta_inter``, ``eta_outer``) and the slot
    clock: slot r lasts ``[t0_unix_s + r * slot_s, t0_unix_s + (r + 1) * slot_s)`` (unix seconds);
    every move must be settled ``guard_s`` before its slot ends (the clock error the schedule
    tolerates). The receivers of slot r are the drones that do not emit in it.

    Sent as the one pre-mission message on ``emcon/<run>/mission`` or read from a file
    (``emcon-companion --mission FILE``, which also takes ``emcon-simhost plan --json`` output).
    """

    TYPE: ClassVar[str] = "MissionBrief"
    run: str
    explore: str
    schedule: tuple[tuple[int, ...], ...]
    formation: str
    grid_w: int
    grid_h: int
    step0_m: float
    n_inter: int
    eta_inter: float
    eta_outer: float
    t0_unix_s: float
    slot_s: float
    guard_s: float

    def __post_init__(self) -> None:
        try:
            check_run(self.run)
        except ValueError as exc:
            raise ProtocolError("run", str(exc), self.run) from None
        check_explore_name(self.explore)
        sched = self.schedule
        if isinstance(sched, str | bytes) or not isinstance(sched, tuple | list):
            raise ProtocolError("schedule", "must be a list of emitter lists", sched)
        if not 1 <= len(sched) <= MAX_SLOTS:
            raise ProtocolError("schedule", f"must hold 1..{MAX_SLOTS} slots", len(sched))
        rows = []
        for r, row in enumerate(sched):
            em = _ids(f"schedule[{r}]", row, min_len=2, max_len=MAX_BEARINGS)
            if not set(REFERENCE_IDS) <= set(em):
                raise ProtocolError(f"schedule[{r}]", "must include FY00 (0) and FY01 (1)", em)
            rows.append(em)
        object.__setattr__(self, "schedule", tuple(rows))
        n_drones = _brief_formation(self.formation).n_drones
        for name in ("grid_w", "grid_h", "n_inter"):
            object.__setattr__(self, name, _int(name, getattr(self, name), 1, 10_000))
        for name in ("step0_m", "eta_inter", "eta_outer"):
            v = _float(name, getattr(self, name), 0.0, 1.0e4)
            if v <= 0.0:
                raise ProtocolError(name, "must be > 0", v)
            object.__setattr__(self, name, v)
        t0 = _float("t0_unix_s", self.t0_unix_s, 0.0, MAX_ABS_TIME_S)
        object.__setattr__(self, "t0_unix_s", t0)
        slot = _float("slot_s", self.slot_s, 0.0, MAX_SLOT_S)
        if slot <= 0.0:
            raise ProtocolError("slot_s", "must be > 0", slot)
        object.__setattr__(self, "slot_s", slot)
        guard = _float("guard_s", self.guard_s, 0.0, MAX_SLOT_S)
        if not guard < slot / 2:
            raise ProtocolError("guard_s", f"must be below half the slot ({slot / 2:g} s)", guard)
        object.__setattr__(self, "guard_s", guard)
        self.check_ids(n_drones)

    @property
    def desired_formation(self) -> Formation:
        """The :class:`~protocol.geometry.Formation` the ``formation`` spec describes (parsed on
        each call: keep the result)."""
        return _brief_formation(self.formation)

    @property
    def n_drones(self) -> int:
        return self.desired_formation.n_drones

    def check_ids(self, n_drones: int) -> None:
        for r, row in enumerate(self.schedule):
            for i, k in enumerate(row):
                if k >= n_drones:
                    raise ProtocolError(
                        f"schedule[{r}][{i}]", f"not a drone of a {n_drones}-drone formation", k
                    )
