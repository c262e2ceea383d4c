"""Start configurations: Table 9, seeded random deviations, or a JSON file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from protocol.geometry import PAPER_FORMATION, Formation, polar_to_xy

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


class InvalidStart(ValueError):
    """A start specification that cannot be used (names the spec and why)."""


def table9_xy() -> FloatArray:
    """Table 9 start positions, formation frame, shape (10, 2)."""
    p = np.array(TABLE9_POLAR_DEG)
    return polar_to_xy(p[:, 0], np.radians(p[:, 1]))


def random_start_xy(fraction: float, seed: int, formation: Formation) -> FloatArray:
    """FY00 and FY01 exact; every FY02.. uniform in a disk of ``fraction * R`` around its place."""
    if not (math.isfinite(fraction) and 0 <= fraction < 1):
        raise InvalidStart(f"random start fraction must be in [0, 1), got {fraction!r}")
    rng = np.random.default_rng(seed)
    xy = formation.all_desired_xy()
    n = formation.n_drones - 2
    r = fraction * formation.radius_m * np.sqrt(rng.random(n))
    phi = 2 * math.pi * rng.random(n)
    xy[2:] += polar_to_xy(r, phi)
    return xy


def load_start_json(path: Path, formation: Formation) -> FloatArray:
    """JSON: ``{"xy": [[x, y], ...]}`` or ``{"polar_deg": [[rho_m, theta_deg], ...]}`` or a bare
    list of ``[x, y]``, one row per drone FY00.."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InvalidStart(f"cannot read start file {str(path)!r}: {exc}") from exc
    if isinstance(data, dict) and "polar_deg" in data:
        p = np.asarray(data["polar_deg"], dtype=float)
        if p.ndim != 2 or p.shape[1] != 2:
            raise InvalidStart(f"{path}: polar_deg must be a list of [rho_m, theta_deg]")
        xy = polar_to_xy(p[:, 0], np.radians(p[:, 1]))
    else:
        raw = data["xy"] if isinstance(data, dict) and "xy" in data else data
        try:
            xy = np.asarray(raw, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidStart(f"{path}: xy must be a list of [x, y] numbers") from exc
    if xy.shape != (formation.n_drones, 2):
        raise InvalidStart(f"{path}: need {formation.n_drones} rows of (x, y), got {xy.shape}")
    if not np.all(np.isfinite(xy)):
        raise InvalidStart(f"{path}: positions must be finite")
    return xy


def start_positions(spec: str, formation: Formation = PAPER_FORMATION) -> FloatArray:
    """``table9`` | ``random:<fraction of R>:<seed>`` | path of a JSON file. Shape (N, 2)."""
    if spec == "table9":
        if formation != PAPER_FORMATION:
            raise InvalidStart(f"table9 is the paper's 9-drone circle, not {formation!r}")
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
    p = Path(spec)
    if not p.exists():
        raise InvalidStart(f"start {spec!r} is not table9, random:<f>:<seed> or an existing file")
    return load_start_json(p, formation)
