"""Formation specifications: the one parser every CLI uses, and the canonical text of a formation.

Specs (``parse_formation``):

* ``circle:N:R``: FY00 at the centre and FY01..FY(N-1) evenly on a circle of radius R metres,
  FY01 at angle 0; N counts every drone, FY00 included, 5 <= N <= MAX_DRONES (250). The paper's
  formation is ``circle:10:100``, the default (:data:`DEFAULT_FORMATION_SPEC`);
  ``Formation(radius_m=R, n_circle=N - 1)``.
* a JSON file, or the same JSON inline (a spec starting with ``{``)::

      {"desired_xy": [[0, 0], [20, 0], [40, 0], [10, 17.3], ...]}

  metres in the formation frame (x east, y north), row k = FYk; FY00 at exactly (0, 0) and FY01
  on the +x axis (exactly y = 0, x > 0): the two always-on references define the frame. Optional
  ``"name"`` and ``"description"`` strings are allowed, nothing else.

Refused with :class:`~protocol.geometry.InvalidFormation` (a ValueError) naming the entry, e.g.
``desired_xy[3]``: malformed JSON (line and column), a top level that is not an object, unknown
keys, a missing or non-list ``desired_xy``, rows that are not two finite numbers, fewer than 4 or
more than MAX_DRONES drones, FY00 or FY01 misplaced, two places closer than 1e-3 of the
formation's size (duplicates), and a drone that no emitter set can fix (:func:`check_fixable`:
e.g. every drone on the line through FY00 and FY01, where all bearing angles are 0 or pi).

Round trip: :func:`formation_spec` gives the canonical spec of any formation (``circle:N:R``, or
the compact inline JSON) and :func:`formation_json` its file content; ``parse_formation`` of
either gives back an equal :class:`~protocol.geometry.Formation` (floats are written with
``repr``, which round-trips exactly), so a formation can be handed to a companion process on its
command line.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from protocol.conditioning import MAX_FIX_AMPLIFICATION, amplify, angle_gradients, fix_terms
from protocol.geometry import (
    MIN_CIRCLE_DRONES,
    Formation,
    InvalidFormation,
)
from protocol.ids import MAX_DRONES

DEFAULT_FORMATION_SPEC = "circle:10:100"
"""The paper's formation (FY00 and nine drones on a 100 m circle)."""

#: Keys a formation file may have besides ``desired_xy``.
OPTIONAL_KEYS = ("name", "description")

_CIRCLE = re.compile(r"circle:(?P<n>[^:]*):(?P<r>[^:]*)")


def parse_formation(spec: str) -> Formation:
    """A :class:`Formation` from ``circle:N:R``, inline JSON (``{...}``) or a JSON file path;
    :class:`InvalidFormation` naming what was wrong otherwise (see the module docstring)."""
    if not isinstance(spec, str) or not spec.strip():
        raise InvalidFormation(
            "spec", f"must be circle:N:R, a JSON file or inline JSON, got {spec!r}"
        )
    text = spec.strip()
    if text.startswith("circle"):
        return parse_circle(text)
    if text.startswith("{"):
        return formation_from_json_text(text, source="inline formation JSON")
    path = Path(text)
    if not path.exists():
        raise InvalidFormation(
            "spec",
            "is not circle:N:R, inline JSON or an existing file",
            source=text,
        )
    return load_formation_file(path)


def parse_circle(spec: str) -> Formation:
    """``circle:N:R`` (N drones in all, radius R m) as a :class:`Formation`."""
    m = _CIRCLE.fullmatch(spec)
    if m is None:
        raise InvalidFormation("spec", "a circle is circle:N:R (N drones, radius R m)", spec)
    n_text, r_text = m.group("n"), m.group("r")
    if not re.fullmatch(r"[0-9]+", n_text):
        raise InvalidFormation("N", f"must be a whole number of drones, got {n_text!r}", spec)
    n = int(n_text)
    if not MIN_CIRCLE_DRONES <= n <= MAX_DRONES:
        raise InvalidFormation(
            "N",
            f"a circle has {MIN_CIRCLE_DRONES}..{MAX_DRONES} drones (FY00 at the centre and at "
            f"least 4 on the circle; N counts FY00), got {n}",
            spec,
        )
    try:
        r = float(r_text)
    except ValueError:
        raise InvalidFormation("R", f"must be a radius in metres, got {r_text!r}", spec) from None
    if not (math.isfinite(r) and r > 0):
        raise InvalidFormation("R", f"must be finite and > 0, got {r_text!r}", spec)
    return Formation.circle(n, r)


def load_formation_file(path: str | Path) -> Formation:
    """A formation file (``{"desired_xy": [[x, y], ...]}``)."""
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidFormation("file", f"cannot be read: {exc}", str(p)) from exc
    return formation_from_json_text(text, source=str(p))


def formation_from_json_text(text: str, source: str = "formation JSON") -> Formation:
    """Parse formation JSON text; errors name the entry and ``source``."""
    try:
        data = json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as exc:
        raise InvalidFormation(
            "JSON", f"malformed at line {exc.lineno} column {exc.colno}: {exc.msg}", source
        ) from None
    except ValueError as exc:  # NaN / Infinity
        raise InvalidFormation("JSON", str(exc), source) from None
    except RecursionError:
        raise InvalidFormation("JSON", "nested too deeply", source) from None
    return formation_from_dict(data, source)


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number in metres (JSON has no NaN or Infinity)")


def formation_from_dict(data: object, source: str = "formation JSON") -> Formation:
    """A formation from parsed JSON (``{"desired_xy": ...}``), checked as the module says."""
    if not isinstance(data, dict):
        raise InvalidFormation(
            "(top level)",
            f'must be an object {{"desired_xy": [[x, y], ...]}}, got {type(data).__name__}',
            source,
        )
    unknown = sorted(str(k) for k in data if k not in ("desired_xy", *OPTIONAL_KEYS))
    if unknown:
        raise InvalidFormation(
            unknown[0],
            f"unknown key (a formation has desired_xy and optionally {', '.join(OPTIONAL_KEYS)})",
            source,
        )
    for key in OPTIONAL_KEYS:
        if key in data and not isinstance(data[key], str):
            raise InvalidFormation(key, f"must be a string, got {data[key]!r}", source)
    if "desired_xy" not in data:
        raise InvalidFormation("desired_xy", "missing (the list of [x, y] places)", source)
    try:
        formation = Formation.from_points(data["desired_xy"])
        check_fixable(formation)
    except InvalidFormation as exc:
        raise InvalidFormation(exc.entry, exc.reason, source) from None
    return formation


def check_fixable(formation: Formation) -> None:
    """:class:`InvalidFormation` naming the first drone (``desired_xy[k]``) that no emitter set
    of the planner (FY00, FY01 and one or two others, all at their desired places) fixes with an
    amplification within :data:`~protocol.conditioning.MAX_FIX_AMPLIFICATION`: such a drone
    could never be adjusted. Every circle passes."""
    if formation.is_circle:
        return
    des = formation.all_desired_xy()
    n = des.shape[0]
    terms = fix_terms(*angle_gradients(des, des[0], np.broadcast_to(des[None], (n, n, 2))))
    t = np.moveaxis(terms, -1, 0)  # (7, k, j)
    for k in range(2, n):
        others = np.array([j for j in range(2, n) if j != k])
        if _best_single(t, k, others) <= MAX_FIX_AMPLIFICATION:
            continue
        best = _best_pair(t, k, others)
        if best <= MAX_FIX_AMPLIFICATION:
            continue
        raise InvalidFormation(
            f"desired_xy[{k}]",
            f"FY{k:02d} cannot be fixed by bearing angles: with FY00, FY01 and any one or two "
            f"other emitters its fix amplifies emitter errors at least {best:.3g}-fold (limit "
            f"{MAX_FIX_AMPLIFICATION:g}); it lies on a line or circle through FY00 with the "
            "other drones",
        )


def _best_single(t: np.ndarray, k: int, others: np.ndarray) -> float:
    one = np.broadcast_to(t[:, k, 1, None], (7, others.size))
    a = amplify([one, t[:, k, others]], [1.0, 1.0])
    return float(np.min(a))


def _best_pair(t: np.ndarray, k: int, others: np.ndarray) -> float:
    i, j = np.triu_indices(others.size, k=1)
    if i.size == 0:
        return math.inf
    one = np.broadcast_to(t[:, k, 1, None], (7, i.size))
    a = amplify([one, t[:, k, others[i]], t[:, k, others[j]]], [2.0, 1.0, 1.0])
    return float(np.min(a))


# -- canonical text -------------------------------------------------------------------------------


def _num(x: float) -> str:
    """Shortest exact text of a float (integers without ``.0``)."""
    if x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(float(x))


def formation_spec(formation: Formation) -> str:
    """The canonical spec: ``circle:N:R`` for a circle, else compact inline JSON."""
    if formation.is_circle:
        return f"circle:{formation.n_drones}:{_num(formation.radius_m)}"
    rows = ",".join(f"[{_num(x)},{_num(y)}]" for x, y in formation.all_desired_xy().tolist())
    return f'{{"desired_xy":[{rows}]}}'


def formation_json(formation: Formation, name: str | None = None) -> str:
    """Canonical file content ``{"desired_xy": [...]}``, one drone per line (any formation; a
    circle's exact places parse back to the circle)."""
    rows = ",\n".join(f"  [{_num(x)}, {_num(y)}]" for x, y in formation.all_desired_xy().tolist())
    head = f'{{"name": {json.dumps(name)},\n "desired_xy": [\n' if name else '{"desired_xy": [\n'
    return f"{head}{rows}\n]}}\n"


def formation_record(formation: Formation) -> dict[str, Any]:
    """JSON-friendly record for plans and reports: ``{"radius_m", "n_circle"}`` for a circle (as
    plans always had), ``{"desired_xy": [...]}`` otherwise. :func:`formation_from_record` reads
    both back."""
    if formation.is_circle:
        return {"radius_m": formation.radius_m, "n_circle": formation.n_circle}
    return {"desired_xy": formation.all_desired_xy().tolist()}


def formation_from_record(record: object, source: str = "formation record") -> Formation:
    """Inverse of :func:`formation_record`; also accepts ``{"spec": "..."}``. A record without
    any of these keys is the paper's formation (plans and reports made before formations)."""
    if not isinstance(record, dict):
        raise InvalidFormation("formation", f"must be an object, got {record!r}", source)
    if "spec" in record:
        return parse_formation(str(record["spec"]))
    if "desired_xy" in record:
        return formation_from_dict({"desired_xy": record["desired_xy"]}, source)
    try:
        radius = float(record.get("radius_m", 100.0))
        n_circle = int(record.get("n_circle", 9))
    except (TypeError, ValueError) as exc:
        raise InvalidFormation(
            "formation", f"bad circle record {record!r}: {exc}", source
        ) from None
    return Formation(radius_m=radius, n_circle=n_circle)
