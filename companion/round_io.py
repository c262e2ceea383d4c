"""The daemon's :class:`companion.explore.RoundIO` (:class:`DaemonRoundIO`): a round's probes
over MAVLink and Zenoh."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from companion.bus import ProbeFailed
from companion.explore import NO_ESTIMATE, Estimate
from companion.perceive import Labelled, alpha_from_reply
from companion.round_logic import check_probe_reply, check_target
from protocol.errors import ProtocolError
from protocol.messages import BearingObservation, ProbeRequest, RoundAnnouncement, decode

if TYPE_CHECKING:
    from companion.daemon import Companion
    from companion.slotted import SlotBudget


class _Stop(Exception):
    """The daemon is stopping (raised inside a round to abandon it)."""


class DaemonRoundIO:
    """The daemon's :class:`companion.explore.RoundIO` for one round: each candidate passes the
    target gate, goes to the vehicle over MAVLink, then a probe is asked over Zenoh and its reply
    matched to the round's labels by track."""

    def __init__(
        self,
        companion: Companion,
        ann: RoundAnnouncement,
        lab: Labelled,
        budget: SlotBudget | None = None,
    ) -> None:
        self._c = companion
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
        c = self._c
        cfg = c.cfg
        down = c.down_m
        assert down is not None
        lab = self._lab
        cand = np.asarray(candidates_local_xy, dtype=float)
        out = np.empty((cand.shape[0], len(lab.emitters)))
        for m in range(cand.shape[0]):
            if c.stopping:
                raise _Stop()
            if not c.fc.readiness().ready:
                raise ProbeFailed("vehicle left its offboard mode during the probes")
            local = (float(cand[m, 0]), float(cand[m, 1]))
            check_target(local, down, cfg.max_offset_m)
            if self._budget is not None:
                self._budget.check_probe(local)  # SlotExpired: no time left for this probe
            sent = c.fc.send_target(local, down)
            self._seq += 1
            seq = self._seq
            req = ProbeRequest(receiver=cfg.uav, round=self._ann.round, seq=seq, target_ned=sent)
            # a probe is a flight (kinematic dynamics): its query waits for the hop too
            pos = c.fc.position_local() if m == 0 else ((cand[m - 1, 0], cand[m - 1, 1]), down)
            here = None if pos is None else (float(pos[0][0]), float(pos[0][1]))
            hop_m = math.dist(here, local) if here is not None else cfg.max_offset_m
            timeout_s = cfg.probe_timeout_s + cfg.move_model.move_s(hop_m)
            if self._budget is not None:  # a silent slot: no probe may outlast the deadline
                timeout_s = self._budget.probe_timeout_s(timeout_s, local)
            try:
                raw = c.bus.probe(req, timeout_s)
                reply = decode(raw, BearingObservation, n_drones=cfg.formation.n_drones)
            except (ProbeFailed, ProtocolError) as exc:
                c.counters["probe_failures"] += 1
                raise ProbeFailed(f"probe {seq}: {exc}") from exc
            v = check_probe_reply(reply, req)
            if not v.accept:
                c.counters["probe_failures"] += 1
                raise ProbeFailed(f"probe {seq}: {v.reason}")
            out[m] = alpha_from_reply(reply, lab.labels, lab.emitters)
        return out

    def progress(self, detail: str, estimate: Estimate) -> None:
        self.estimate = estimate
        self._c._publish(
            round=self._ann.round,
            state="busy",
            detail=detail,
            probes=0,
            identification=self._lab.identification,
            position_estimate_xy=estimate.position_xy,
            error_estimate_m=estimate.error_m,
        )
