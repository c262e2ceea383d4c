"""OTS gene encoding (paper §4.3.1, §5.1).

A gene (one-time adjustment scheme, OTS) says which circle drones other than FY01 emit in a round,
at most 2 of them (Eq. 19-21). FY00 and FY01 always emit. Genes are stored as indices into
:attr:`GeneTable.codes`: code 0 is "nobody else", then the singles in drone order, then the pairs
in lexicographic order (37 codes for the paper's 9 circle drones).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from companion.peje.angles import measure_alpha
from companion.peje.evaluation import eq22_weights
from protocol.geometry import Formation

MAX_EXTRA_EMITTERS = 2
N_SLOTS = 1 + MAX_EXTRA_EMITTERS  # angles per receiver: FY01 + up to 2 others


@dataclass(frozen=True, eq=False)
class GeneTable:
    """Lookup tables for every valid gene of a formation."""

    formation: Formation
    extras: tuple[tuple[int, ...], ...] = field(init=False)
    slot_emitter: NDArray[np.int64] = field(init=False)  # (n_codes, 3) emitter id per angle slot
    slot_weight: NDArray[np.float64] = field(init=False)  # (n_codes, 3) Eq. 22 weights, 0 = unused
    receiver_mask: NDArray[np.bool_] = field(init=False)  # (n_codes, n_drones)
    desired_alpha: NDArray[np.float64] = field(init=False)  # (n_drones, n_drones) [k, j]

    def __post_init__(self) -> None:
        f = self.formation
        others = list(f.non_reference_ids)
        extras: list[tuple[int, ...]] = [()]
        extras += [(k,) for k in others]
        extras += list(itertools.combinations(others, 2))
        n = len(extras)
        slot_emitter = np.ones((n, N_SLOTS), dtype=np.int64)
        slot_weight = np.zeros((n, N_SLOTS))
        recv = np.zeros((n, f.n_drones), dtype=bool)
        for c, ex in enumerate(extras):
            slot_emitter[c, 1 : 1 + len(ex)] = ex
            slot_weight[c, : 1 + len(ex)] = eq22_weights(len(ex))
            recv[c, 2:] = True
            for k in ex:
                recv[c, k] = False
        des = f.all_desired_xy()
        # desired_alpha[k, j] = bearing_angle(des_k, des_0, des_j); undefined entries (k or j
        # = 0, k = j) are never used and set to 0.
        da = np.zeros((f.n_drones, f.n_drones))
        for k in range(1, f.n_drones):
            js = [j for j in range(1, f.n_drones) if j != k]
            da[k, js] = measure_alpha(des[k], des[0], des[js])
        object.__setattr__(self, "extras", tuple(extras))
        object.__setattr__(self, "slot_emitter", slot_emitter)
        object.__setattr__(self, "slot_weight", slot_weight)
        object.__setattr__(self, "receiver_mask", recv)
        object.__setattr__(self, "desired_alpha", da)

    @property
    def n_codes(self) -> int:
        return len(self.extras)

    def emitters(self, code: int) -> tuple[int, ...]:
        """All emitters of a gene, ascending, including 0 and 1."""
        return (0, 1, *self.extras[int(code)])

    def code_of(self, emitters: tuple[int, ...] | list[int]) -> int:
        """Gene index of a round's emitter tuple (which must include 0 and 1)."""
        s = sorted({int(k) for k in emitters})
        if s[:2] != [0, 1]:
            raise ValueError(f"emitters {tuple(emitters)!r} must include FY00 and FY01")
        ex = tuple(s[2:])
        try:
            return self.extras.index(ex)
        except ValueError:
            raise ValueError(
                f"emitters {tuple(emitters)!r}: at most {MAX_EXTRA_EMITTERS} circle emitters "
                f"besides FY01, all in 2..{self.formation.n_drones - 1}"
            ) from None

    def schedule(self, codes: NDArray[np.int64] | list[int]) -> tuple[tuple[int, ...], ...]:
        return tuple(self.emitters(c) for c in codes)

    def codes(self, schedule: tuple[tuple[int, ...], ...] | list) -> NDArray[np.int64]:
        return np.array([self.code_of(e) for e in schedule], dtype=np.int64)


_TABLES: dict[Formation, GeneTable] = {}


def gene_table(formation: Formation) -> GeneTable:
    """Cached :class:`GeneTable` of a formation."""
    t = _TABLES.get(formation)
    if t is None:
        t = _TABLES[formation] = GeneTable(formation)
    return t
