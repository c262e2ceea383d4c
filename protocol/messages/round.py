"""The conductor's :class:`RoundAnnouncement`: who emits, who receives, how to explore."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from protocol.errors import ProtocolError
from protocol.ids import REFERENCE_IDS
from protocol.keys import MAX_UAV_ID, check_run
from protocol.messages.values import (
    MAX_ALTITUDE_M,
    MAX_BEARINGS,
    MAX_ROUND,
    _float,
    _ids,
    _int,
    check_explore_name,
)


@dataclass(frozen=True)
class RoundAnnouncement:
    """Round ``round`` of run ``run``: who emits, who receives, how to explore, the step scale.

    ``k_outer`` is the outer-round index used for the step scale ``eta_outer ** k_outer``;
    ``deadline_s`` is how long (seconds) the conductor waits for the round's reports.
    Emitters include FY00 and FY01; receivers and emitters are disjoint.
    ``hidden_emitters`` counts the further emitters whose numbers the round withholds
    (``--hide-emitter-ids``): then ``emitters`` names only the known ones and each receiver must
    identify the others from its angles alone (paper section 4.2). ``explore`` names the explore
    mode; the protocol checks only its format (:func:`check_explore_name`), a companion counts an
    announcement of a mode it does not know as ``malformed``.
    ``altitude_m`` is the mission altitude above each vehicle's start point (m), the height a
    companion holds unless configured otherwise; it may be absent (None: the companion uses the
    altitude its vehicle settled at), and is then left out of the JSON.
    """

    TYPE: ClassVar[str] = "RoundAnnouncement"
    run: str
    round: int
    emitters: tuple[int, ...]
    receivers: tuple[int, ...]
    explore: str
    k_outer: int
    deadline_s: float
    hidden_emitters: int = 0
    altitude_m: float | None = None

    def __post_init__(self) -> None:
        try:
            check_run(self.run)
        except ValueError as exc:
            raise ProtocolError("run", str(exc), self.run) from None
        object.__setattr__(self, "round", _int("round", self.round, 0, MAX_ROUND))
        em = _ids("emitters", self.emitters, min_len=2, max_len=MAX_BEARINGS)
        if not set(REFERENCE_IDS) <= set(em):
            raise ProtocolError("emitters", "must include FY00 (0) and FY01 (1)", em)
        object.__setattr__(self, "emitters", em)
        rx = _ids("receivers", self.receivers, min_len=0, max_len=MAX_UAV_ID + 1)
        both = set(em) & set(rx)
        if both:
            raise ProtocolError("receivers", "must not include emitters", sorted(both))
        object.__setattr__(self, "receivers", rx)
        check_explore_name(self.explore)
        object.__setattr__(self, "k_outer", _int("k_outer", self.k_outer, 0, MAX_ROUND))
        object.__setattr__(self, "deadline_s", _float("deadline_s", self.deadline_s, 0.0, 86400.0))
        if self.deadline_s <= 0.0:
            raise ProtocolError("deadline_s", "must be > 0", self.deadline_s)
        hidden = _int("hidden_emitters", self.hidden_emitters, 0, MAX_BEARINGS - len(em))
        object.__setattr__(self, "hidden_emitters", hidden)
        if self.altitude_m is not None:
            alt = _float("altitude_m", self.altitude_m, 0.0, MAX_ALTITUDE_M)
            if alt <= 0.0:
                raise ProtocolError("altitude_m", "must be > 0", alt)
            object.__setattr__(self, "altitude_m", alt)

    def check_ids(self, n_drones: int) -> None:
        for name in ("emitters", "receivers"):
            for i, k in enumerate(getattr(self, name)):
                if k >= n_drones:
                    raise ProtocolError(
                        f"{name}[{i}]", f"not a drone of a {n_drones}-drone formation", k
                    )
