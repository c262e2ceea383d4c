"""Start configurations (``--start``): Table 9, seeded random deviations, or a JSON file.

* ``random:<fraction>:<seed>``: FY00 and FY01 exactly at their places, every other drone uniform
  in a disk of ``fraction * |FY01 - FY00|`` around its place (``fraction`` of the radius on a
  circle, as before), any formation.
* a JSON file, or the same JSON inline (starting with ``{``), of the formation file's shape: an
  object ``{"xy": [[x, y], ...]}`` (``"start_xy"`` also accepted), one row per drone FY00.. in
  metres, formation frame; or ``{"polar_deg": [[rho_m, theta_deg], ...]}``; or a bare list.
  Errors name the entry (``xy[3]``).
* ``table9``: the paper's Table 9, for its formation ``circle:10:100`` only.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from protocol.formation_spec import formation_spec
from protocol.geometry import PAPER_FORMATION, Formation, check_points, polar_to_xy

FloatArray = NDArray[np.float64]

# Table 9, actual polar coordinates (m, degrees) of FY00..FY09 at the start.
TABLE9_POLAR_DEG: tuple[tuple[float, float], ...] = (
    (0.0, 0.0),
    (100.0, 0.0),
    (98.0, 40.10),
    (112.0, 80.21),
    (105.0, 119.75),
    (98.0, 159.86),
    (112.0, 199.96),
    (105.0, 240.07),
    (98.0, 280.17),
    (112.0, 320.28),
)


#: The start on a formation other than the paper's when ``--start`` is not given.
DEFAULT_RANDOM_START = "random:0.1:0"


def default_start_spec(formation: Formation) -> str:
    """``table9`` on the paper's formation, else :data:`DEFAULT_RANDOM_START` (every CLI's
    default ``--start``)."""
    return "table9" if formation == PAPER_FORMATION else DEFAULT_RANDOM_START


class InvalidStart(ValueError):
    """A start specification that cannot be used (names the spec, the entry and why)."""

    def __init__(self, message: str, entry: str | None = None) -> None:
        self.entry = entry
        super().__init__(message)


def table9_xy() -> FloatArray:
    """Table 9 start positions, formation frame, shape (10, 2)."""
    p = np.array(TABLE9_POLAR_DEG)
    return polar_to_xy(p[:, 0], np.radians(p[:, 1]))


def random_start_xy(fraction: float, seed: int, formation: Formation) -> FloatArray:
    """FY00 and FY01 exact; every FY02.. uniform in a disk of ``fraction * |FY01 - FY00|`` (the
    radius R of a circle) around its place."""
    if not (math.isfinite(fraction) and 0 <= fraction < 1):
        raise InvalidStart(f"random start fraction must be in [0, 1), got {fraction!r}")
    rng = np.random.default_rng(seed)
    xy = formation.all_desired_xy()
    n = formation.n_drones - 2
    r = fraction * formation.baseline_m * np.sqrt(rng.random(n))
    phi = 2 * math.pi * rng.random(n)
    xy[2:] += polar_to_xy(r, phi)
    return xy


def load_start_json(path: Path, formation: Formation) -> FloatArray:
    """A start file (see the module docstring), checked against ``formation``."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidStart(f"cannot read start file {str(path)!r}: {exc}") from exc
    return start_from_json_text(text, formation, str(path))


def start_from_json_text(text: str, formation: Formation, source: str = "start JSON") -> FloatArray:
    """Start positions from JSON text (module docstring); errors name ``source`` and the entry."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidStart(
            f"{source}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}", "JSON"
        ) from None
    except RecursionError:
        raise InvalidStart(f"{source}: JSON nested too deeply", "JSON") from None
    n = formation.n_drones

    def bad(entry: str, reason: str) -> InvalidStart:
        return InvalidStart(f"{source}: {entry}: {reason}", entry)

    if isinstance(data, dict) and "polar_deg" in data:
        p = check_points(data["polar_deg"], "polar_deg", n, bad)
        xy = polar_to_xy(p[:, 0], np.radians(p[:, 1]))
    elif isinstance(data, dict):
        keys = [k for k in ("xy", "start_xy") if k in data]
        if len(keys) != 1:
            raise bad("(top level)", 'needs one of "xy", "start_xy" or "polar_deg"')
        xy = check_points(data[keys[0]], keys[0], n, bad)
    else:
        xy = check_points(data, "xy", n, bad)
    return xy


def start_positions(spec: str, formation: Formation = PAPER_FORMATION) -> FloatArray:
    """``table9`` | ``random:<fraction of |FY01 - FY00|>:<seed>`` | a JSON file path | inline
    JSON. Shape (N, 2), formation frame; :class:`InvalidStart` otherwise."""
    if spec == "table9":
        if formation != PAPER_FORMATION:
            raise InvalidStart(
                "table9 is the paper's start for its formation circle:10:100 only, not "
                f"{_short_spec(formation)}; use random:<fraction>:<seed> or a start file"
            )
        return table9_xy()
    if spec.startswith("random:"):
        parts = spec.split(":")
        if len(parts) != 3:
            raise InvalidStart(f"random start must be random:<fraction>:<seed>, got {spec!r}")
        try:
            fraction, seed = float(parts[1]), int(parts[2])
        except ValueError:
            raise InvalidStart(f"random start {spec!r}: fraction float, seed int") from None
        return random_start_xy(fraction, seed, formation)
    if spec.lstrip().startswith(("{", "[")):
        return start_from_json_text(spec, formation, "inline start JSON")
    p = Path(spec)
    if not p.exists():
        raise InvalidStart(
            f"start {spec!r} is not table9, random:<f>:<seed>, inline JSON or an existing file"
        )
    return load_start_json(p, formation)


def _short_spec(formation: Formation) -> str:
    spec = formation_spec(formation)
    return spec if len(spec) <= 60 else f"a {formation.n_drones}-drone formation of points"
