"""The daemon's :class:`companion.explore.RoundIO` (:class:`DaemonRoundIO`): a round's probes
over MAVLink and Zenoh, and :class:`_Stop`, which abandons a round when the daemon stops."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

import numpy as np

from companion.bus import ProbeFailed
from companion.explore import NO_ESTIMATE, Estimate
from companion.perceive import Labelled, alpha_from_reply
from companion.round_logic import check_probe_reply, check_target
from protocol.errors import ProtocolError
from protocol.messages import BearingObservation, ProbeRequest, RoundAnnouncement, decode

if TYPE_CHECKING:
    from companion.bus import Bus
    from companion.daemon_config import CompanionConfig
    from companion.fc import FlightController
    from companion.status_report import StatusReporter


class _Stop(Exception):
    """The daemon is stopping (raised inside a round to abandon it)."""


class RoundBudget(Protocol):
    """The deadline of a round in a silent mission (:class:`companion.slotted.SlotBudget` is
    one): each hook raises :class:`companion.slots.SlotExpired` when too little time is left."""

    def check_start(self, mode: str) -> None: ...

    def check_probe(self, candidate_local_xy: tuple[float, float]) -> None: ...

    def probe_timeout_s(
        self, default_s: float, candidate_local_xy: tuple[float, float]
    ) -> float: ...

    def check_move(self, target_local_xy: tuple[float, float]) -> None: ...

    def settle(self, target_ned: tuple[float, float, float]) -> float | None: ...

    def finish(self, mode: str, sent_ned: tuple[float, float, float]) -> str: ...


class DaemonRoundIO:
    """The daemon's :class:`companion.explore.RoundIO` for one round: each candidate passes the
    target gate, goes to the vehicle over MAVLink, then a probe is asked over Zenoh and its reply
    matched to the round's labels by track. It flies ``fc`` at ``down_m()``, asks on ``bus``,
    counts failed probes in ``counters``, reports progress through ``reporter`` and abandons the
    round (:class:`_Stop`) once ``stopping()``."""

    def __init__(
        self,
        cfg: CompanionConfig,
        fc: FlightController,
        bus: Bus,
        reporter: StatusReporter,
        counters: dict[str, int],
        stopping: Callable[[], bool],
        down_m: Callable[[], float | None],
        ann: RoundAnnouncement,
        lab: Labelled,
        budget: RoundBudget | None = None,
    ) -> None:
        self._cfg = cfg
        self._fc = fc
        self._bus = bus
        self._reporter = reporter
        self._counters = counters
        self._stopping = stopping
        self._down = down_m
        self._ann = ann
        self._lab = lab
        self._budget = budget
        self._seq = 0
        self.estimate: Estimate = NO_ESTIMATE  # the last one reported by progress()

    @property
    def probes(self) -> int:
        """Probes asked so far this round."""
        return self._seq

    def measure_at(self, candidates_local_xy: np.ndarray) -> np.ndarray:
        cfg = self._cfg
        fc = self._fc
        down = self._down()
        assert down is not None
        lab = self._lab
        cand = np.asarray(candidates_local_xy, dtype=float)
        out = np.empty((cand.shape[0], len(lab.emitters)))
        for m in range(cand.shape[0]):
            if self._stopping():
                raise _Stop()
            if not fc.readiness().ready:
                raise ProbeFailed("vehicle left its offboard mode during the probes")
            local = (float(cand[m, 0]), float(cand[m, 1]))
            check_target(local, down, cfg.max_offset_m)
            if self._budget is not None:
                self._budget.check_probe(local)  # SlotExpired: no time left for this probe
            sent = fc.send_target(local, down)
            self._seq += 1
            seq = self._seq
            req = ProbeRequest(receiver=cfg.uav, round=self._ann.round, seq=seq, target_ned=sent)
            # a probe is a flight (kinematic dynamics): its query waits for the hop too
            pos = fc.position_local() if m == 0 else ((cand[m - 1, 0], cand[m - 1, 1]), down)
            here = None if pos is None else (float(pos[0][0]), float(pos[0][1]))
            hop_m = math.dist(here, local) if here is not None else cfg.max_offset_m
            timeout_s = cfg.probe_timeout_s + cfg.move_model.move_s(hop_m)
            if self._budget is not None:  # a silent slot: no probe may outlast the deadline
                timeout_s = self._budget.probe_timeout_s(timeout_s, local)
            try:
                raw = self._bus.probe(req, timeout_s)
                reply = decode(raw, BearingObservation, n_drones=cfg.formation.n_drones)
            except (ProbeFailed, ProtocolError) as exc:
                self._counters["probe_failures"] += 1
                raise ProbeFailed(f"probe {seq}: {exc}") from exc
            v = check_probe_reply(reply, req)
            if not v.accept:
                self._counters["probe_failures"] += 1
                raise ProbeFailed(f"probe {seq}: {v.reason}")
            out[m] = alpha_from_reply(reply, lab.labels, lab.emitters)
        return out

    def progress(self, detail: str, estimate: Estimate) -> None:
        self.estimate = estimate
        self._reporter.publish(
            round=self._ann.round,
            state="busy",
            detail=detail,
            probes=0,
            identification=self._lab.identification,
            position_estimate_xy=estimate.position_xy,
            error_estimate_m=estimate.error_m,
        )
