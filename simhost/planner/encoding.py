"""OTS gene encoding (paper §4.3.1, §5.1).

A gene (one-time adjustment scheme, OTS) says which drones other than FY00 and FY01 emit in a
round, at most 2 of them (Eq. 19-21). FY00 and FY01 always emit. Genes are stored as indices into
:attr:`GeneTable.extras`: code 0 is "nobody else", then the singles in drone order, then the pairs
in lexicographic order (37 codes for the paper's 9 circle drones; ``1 + m + m(m-1)/2`` for the m
drones besides FY00 and FY01 of any formation: 19,702 for ``circle:200:400``).

Degenerate emitter sets. Every other drone receives, except one whose fix from the gene's emitters
(all at their desired places) amplifies emitter errors more than
:data:`protocol.conditioning.MAX_FIX_AMPLIFICATION`: it holds in that round (:meth:`GeneTable.
held_rows`), as a companion does when ``companion.peje`` raises ``DegenerateGeometry`` for it. On
the 3x4 grid of ``docs/formations/``, e.g., FY02 holds when FY03 is the only other emitter (FY00,
FY01, FY02, FY03 are on one line). No gene of the paper's formation holds anyone (its largest
amplification is 4.07), so its plans are unchanged.

The held rows are computed on first use of a code (a plan touches a few hundred of the 19,702
codes of ``circle:200:400``), from per-(receiver, emitter) terms computed once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.peje.angles import measure_alpha
from companion.peje.evaluation import eq22_weights
from protocol.conditioning import MAX_FIX_AMPLIFICATION, amplify, angle_gradients, fix_terms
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
    can_receive: NDArray[np.bool_] = field(init=False)  # (n_codes, n_drones): not FY00/01/emitter
    desired_alpha: NDArray[np.float64] = field(init=False)  # (n_drones, n_drones) [k, j]
    _terms: NDArray[np.float64] = field(init=False, repr=False)  # (7, n_drones j, n_drones k)
    _held: NDArray[np.bool_] = field(init=False, repr=False)  # valid where _done
    _done: NDArray[np.bool_] = field(init=False, repr=False)  # (n_codes,)
    _index: dict[tuple[int, ...], int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        f = self.formation
        n_drones = f.n_drones
        others = np.arange(2, n_drones)
        m = others.size
        a, b = np.triu_indices(m, k=1)  # lexicographic pairs, as itertools.combinations
        n = 1 + m + a.size
        slot_emitter = np.ones((n, N_SLOTS), dtype=np.int64)
        slot_emitter[1 : 1 + m, 1] = others
        slot_emitter[1 + m :, 1] = others[a]
        slot_emitter[1 + m :, 2] = others[b]
        slot_weight = np.zeros((n, N_SLOTS))
        slot_weight[0, :1] = eq22_weights(0)
        slot_weight[1 : 1 + m, :2] = eq22_weights(1)
        slot_weight[1 + m :, :3] = eq22_weights(2)
        recv = np.zeros((n, n_drones), dtype=bool)
        recv[:, 2:] = True
        rows = np.arange(n)
        recv[rows[1:], slot_emitter[1:, 1]] = False
        recv[rows[1 + m :], slot_emitter[1 + m :, 2]] = False
        extras: list[tuple[int, ...]] = [()]
        extras += [(int(k),) for k in others]
        extras += list(zip(others[a].tolist(), others[b].tolist(), strict=True))
        des = f.all_desired_xy()
        # desired_alpha[k, j] = bearing_angle(des_k, des_0, des_j); undefined entries (k or j
        # = 0, k = j) are never used and set to 0.
        da = np.zeros((n_drones, n_drones))
        for k in range(1, n_drones):
            js = [j for j in range(1, n_drones) if j != k]
            da[k, js] = measure_alpha(des[k], des[0], des[js])
        # fix terms of angle j at receiver k (desired places), laid out (7, j, k)
        terms = fix_terms(*angle_gradients(des, des[0], np.broadcast_to(des[None], (*da.shape, 2))))
        object.__setattr__(self, "extras", tuple(extras))
        object.__setattr__(self, "slot_emitter", slot_emitter)
        object.__setattr__(self, "slot_weight", slot_weight)
        object.__setattr__(self, "can_receive", recv)
        object.__setattr__(self, "desired_alpha", da)
        object.__setattr__(
            self, "_terms", np.ascontiguousarray(np.moveaxis(terms, -1, 0).swapaxes(1, 2))
        )
        object.__setattr__(self, "_held", np.zeros_like(recv))
        object.__setattr__(self, "_done", np.zeros(n, dtype=bool))
        object.__setattr__(self, "_index", {ex: c for c, ex in enumerate(extras)})

    @property
    def n_codes(self) -> int:
        return len(self.extras)

    def held_rows(self, codes: ArrayLike) -> NDArray[np.bool_]:
        """Receivers each gene holds for a degenerate fix, shape (len(codes), n_drones)."""
        c = np.asarray(codes, dtype=np.int64)
        todo = np.unique(c[~self._done[c]])
        if todo.size:
            se = self.slot_emitter[todo]
            sw = self.slot_weight[todo]
            amp = amplify(
                [self._terms[:, se[:, j], :] for j in range(N_SLOTS)],  # (7, C, N) each
                [sw[:, j, None] for j in range(N_SLOTS)],
            )
            with np.errstate(invalid="ignore"):
                self._held[todo] = self.can_receive[todo] & ~(amp <= MAX_FIX_AMPLIFICATION)
            self._done[todo] = True
        return self._held[c]

    def receivers(self, codes: ArrayLike) -> NDArray[np.bool_]:
        """Who receives and moves under each gene: every drone but FY00, FY01, the gene's
        emitters and the held ones. Shape (len(codes), n_drones)."""
        c = np.asarray(codes, dtype=np.int64)
        return self.can_receive[c] & ~self.held_rows(c)

    @property
    def receiver_mask(self) -> NDArray[np.bool_]:
        """:meth:`receivers` of every code, (n_codes, n_drones) (computes every held row)."""
        return self.receivers(np.arange(self.n_codes))

    @property
    def held(self) -> NDArray[np.bool_]:
        """:meth:`held_rows` of every code, (n_codes, n_drones)."""
        return self.held_rows(np.arange(self.n_codes))

    def fix_amplification(self, code: int) -> NDArray[np.float64]:
        """Amplification of every drone's fix from gene ``code``'s emitters (desired places),
        shape (n_drones,); NaN for drones that cannot receive (FY00, FY01, the emitters)."""
        c = int(code)
        se = self.slot_emitter[c]
        amp = amplify(
            [self._terms[:, se[j], :] for j in range(N_SLOTS)],
            [self.slot_weight[c, j] for j in range(N_SLOTS)],
        )
        return np.where(self.can_receive[c], amp, np.nan)

    def emitters(self, code: int) -> tuple[int, ...]:
        """All emitters of a gene, ascending, including 0 and 1."""
        return (0, 1, *self.extras[int(code)])

    def code_of(self, emitters: tuple[int, ...] | list[int]) -> int:
        """Gene index of a round's emitter tuple (which must include 0 and 1)."""
        s = sorted({int(k) for k in emitters})
        if s[:2] != [0, 1]:
            raise ValueError(f"emitters {tuple(emitters)!r} must include FY00 and FY01")
        code = self._index.get(tuple(s[2:]))
        if code is None:
            raise ValueError(
                f"emitters {tuple(emitters)!r}: at most {MAX_EXTRA_EMITTERS} emitters "
                f"besides FY00 and FY01, all in 2..{self.formation.n_drones - 1}"
            )
        return code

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
