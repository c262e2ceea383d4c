"""Parameters of the adaptive discrete neighbourhood search (paper §4.3.2, Table 10)."""

from __future__ import annotations

import math
from dataclasses import dataclass


class InvalidSearchParams(ValueError):
    """A :class:`SearchParams` field outside its allowed range."""

    def __init__(self, field: str, value: object, why: str) -> None:
        self.field = field
        self.value = value
        self.why = why
        super().__init__(f"SearchParams.{field}={value!r}: {why}")


@dataclass(frozen=True)
class SearchParams:
    """ADNS parameters.

    * ``w``, ``h``: grid divisions along x (east) and y (north); the grid has (w+1) x (h+1)
      points centred on the current point. Both must be even so the current point is itself a
      candidate (a round can then never make Eq. 22 worse).
    * ``step0_m``: ΔS0, the initial grid spacing.
    * ``n_inter``: N_inter, refinements per round; ``eta_inter``: η_inter, spacing factor per
      refinement; ``eta_outer``: η_outer, spacing factor per round (k_outer).
    * ``n_adj``: N_adj, rounds (genes) of a complete adjustment scheme.

    Spacing of refinement k_inter in round k_outer: ``step0_m * eta_inter**k_inter *
    eta_outer**k_outer``. Defaults (w = h = 4, ΔS0 = 4 m, N_inter = 10) are justified in
    ``docs/peje.md``: a 5x5 grid reaches ±2 spacings, which with η_inter = 0.5 brackets the
    previous refinement's cell; one round reaches about 4·ΔS0 = 16 m (Table 9's worst start is
    12 m off); the last spacing, 4 · 0.5^9 · 0.8^29 ≈ 1.2e-5 m, sets the final accuracy.
    """

    w: int = 4
    h: int = 4
    step0_m: float = 4.0
    n_inter: int = 10
    eta_inter: float = 0.5
    eta_outer: float = 0.8
    n_adj: int = 30

    def __post_init__(self) -> None:
        for name in ("w", "h"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2 or v % 2:
                raise InvalidSearchParams(name, v, "must be an even integer >= 2")
        for name in ("n_inter", "n_adj"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InvalidSearchParams(name, v, "must be an integer >= 1")
        if not (isinstance(self.step0_m, int | float) and math.isfinite(self.step0_m)):
            raise InvalidSearchParams("step0_m", self.step0_m, "must be a finite number")
        if self.step0_m <= 0:
            raise InvalidSearchParams("step0_m", self.step0_m, "must be > 0")
        for name in ("eta_inter", "eta_outer"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 < v <= 1):
                raise InvalidSearchParams(name, v, "must be in (0, 1]")

    @property
    def n_points(self) -> int:
        """Grid points per refinement, (w+1)(h+1)."""
        return (self.w + 1) * (self.h + 1)

    @property
    def probes_per_round(self) -> int:
        """Measurements a probing receiver makes in one round, N_inter (w+1)(h+1)."""
        return self.n_inter * self.n_points

    def spacing_m(self, k_inter: int, k_outer: int) -> float:
        """Grid spacing ΔS0 · η_inter^k_inter · η_outer^k_outer (Step 2)."""
        return self.step0_m * self.eta_inter**k_inter * self.eta_outer**k_outer
