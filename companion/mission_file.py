"""A silent mission from a file (``emcon-companion --timing slotted --mission FILE``).

The file is one JSON object, either

* a :class:`~protocol.messages.MissionBrief` (``"type": "MissionBrief"``, what
  ``emcon-simhost mission --timing slotted`` writes to ``DIR/mission.json``), decoded strictly;
* or what ``emcon-simhost plan --json`` writes, of which only this subset is read (every other
  key is ignored)::

      {"explore": "predict",                       # required
       "schedule": [[0, 1], [0, 1, 2, 5], ...],    # required: the emitters of each slot
       "formation": {"radius_m": 100.0, "n_circle": 9},            # optional
       "config": {"search": {"w": 4, "h": 4, "step0_m": 4.0, "n_inter": 10,
                             "eta_inter": 0.5, "eta_outer": 0.8}},  # optional
       "run": "field1",                                            # optional
       "timing": {"t0_unix_s": 1731000000.0, "slot_s": 1.0, "guard_s": 0.25}}  # optional

  with ``--run``, ``--t0-unix-s``, ``--slot-s`` and ``--guard-s`` filling (and overriding) what
  the file lacks. Missing search parameters and formation take the command line's.

:func:`brief_from_obj` is pure; :func:`load_mission` reads the file.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from companion.peje.params import SearchParams
from companion.slots import DEFAULT_GUARD_S
from protocol.errors import ProtocolError
from protocol.formation_spec import formation_from_record, formation_spec
from protocol.geometry import Formation
from protocol.messages import MissionBrief, from_obj

_SEARCH_KEYS = ("w", "h", "step0_m", "n_inter", "eta_inter", "eta_outer")


class MissionFileError(ValueError):
    """A mission file that cannot be read or does not describe a mission; names the file and
    what is wrong."""


def brief_from_obj(
    obj: Mapping[str, Any],
    *,
    run: str | None = None,
    t0_unix_s: float | None = None,
    slot_s: float | None = None,
    guard_s: float | None = None,
    formation: Formation | None = None,
    search: SearchParams | None = None,
) -> MissionBrief:
    """The :class:`MissionBrief` of a mission file's JSON object (see the module docstring);
    keyword values override the file's (except ``run`` for a brief, which names its own run).
    Raises ValueError (:class:`ProtocolError` naming the
    field, or :class:`MissionFileError`)."""
    if obj.get("type") == MissionBrief.TYPE:
        brief = from_obj(dict(obj), MissionBrief)
        changes = {
            k: v
            for k, v in (("t0_unix_s", t0_unix_s), ("slot_s", slot_s), ("guard_s", guard_s))
            if v is not None
        }
        if not changes:
            return brief
        fields = {**_fields(brief), **changes}
        return MissionBrief(**fields)
    if "schedule" not in obj or "explore" not in obj:
        raise MissionFileError("a mission needs 'schedule' and 'explore' (or a MissionBrief)")
    schedule = obj["schedule"]
    if not (
        isinstance(schedule, list)
        and all(isinstance(r, list) and all(type(e) is int for e in r) for r in schedule)
    ):
        raise MissionFileError("'schedule' must be a list of lists of drone numbers")
    rows = tuple(tuple(sorted({0, 1, *r})) for r in schedule)
    timing = obj.get("timing") or {}
    if not isinstance(timing, Mapping):
        raise MissionFileError("'timing' must be an object")
    f_obj = obj.get("formation") or {}
    if not isinstance(f_obj, Mapping):
        raise MissionFileError("'formation' must be an object")
    try:  # a plan's record: {"radius_m", "n_circle"} for circles, {"desired_xy"} otherwise
        mission_f = formation_from_record(f_obj, "'formation'") if f_obj else None
    except ValueError as exc:
        raise MissionFileError(str(exc)) from None
    base_f = mission_f or formation or Formation()
    s_obj = (obj.get("config") or {}).get("search") or {}
    if not isinstance(s_obj, Mapping):
        raise MissionFileError("'config.search' must be an object")
    base_s = search or SearchParams()
    s = {k: s_obj.get(k, getattr(base_s, k)) for k in _SEARCH_KEYS}
    run_name = obj.get("run") if obj.get("run") is not None else run
    t0 = t0_unix_s if t0_unix_s is not None else timing.get("t0_unix_s")
    slot = slot_s if slot_s is not None else timing.get("slot_s")
    guard = guard_s if guard_s is not None else timing.get("guard_s", DEFAULT_GUARD_S)
    for name, v in (("run", run_name), ("t0_unix_s", t0), ("slot_s", slot)):
        if v is None:
            raise MissionFileError(
                f"the mission has no {name}: give --{name.replace('_', '-')} or put it in the "
                "file" + ("'s 'timing' object" if name != "run" else "")
            )
    return MissionBrief(
        run=run_name,
        explore=obj["explore"],
        schedule=rows,
        formation=formation_spec(base_f),
        grid_w=s["w"],
        grid_h=s["h"],
        step0_m=float(s["step0_m"]),
        n_inter=s["n_inter"],
        eta_inter=float(s["eta_inter"]),
        eta_outer=float(s["eta_outer"]),
        t0_unix_s=float(t0),
        slot_s=float(slot),
        guard_s=float(guard),
    )


def _fields(brief: MissionBrief) -> dict[str, Any]:
    return {f.name: getattr(brief, f.name) for f in dataclasses.fields(brief)}


def load_mission(path: str | Path, **overrides: Any) -> MissionBrief:
    """Read a mission file (see the module docstring); :class:`MissionFileError` names the
    file and the problem."""
    p = Path(path)
    try:
        obj = json.loads(p.read_text(), parse_constant=_no_constant)
    except (OSError, ValueError) as exc:
        raise MissionFileError(f"cannot read mission file {p}: {exc}") from None
    if not isinstance(obj, dict):
        raise MissionFileError(f"mission file {p}: expected a JSON object")
    try:
        return brief_from_obj(obj, **overrides)
    except ProtocolError as exc:
        raise MissionFileError(f"mission file {p}: {exc}") from None
    except (MissionFileError, ValueError) as exc:
        raise MissionFileError(f"mission file {p}: {exc}") from None


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not JSON")
