"""Pure decisions of the companion's round loop (no I/O, no clock, no threads).

* :class:`RoundBook`: which round the companion acts on, and whether an incoming announcement or
  observation is new, duplicated, stale, early or foreign. It is a small mutable record owned by
  the one worker thread of the daemon.
* :func:`check_target`: the last gate before a target reaches the flight controller: finite and
  within ``max_offset_m`` of the vehicle's start (its local origin); the default
  :func:`default_max_offset_m` scales with the formation.
* :func:`target_ned` / :func:`local_xy_of_ned`: vehicle-local xy (east, north) <-> MAVLink NED.

Every rejection is a :class:`Verdict` with a counter name and a reason, so the daemon counts,
logs and reports each one the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from protocol.geometry import Formation
from protocol.messages import BearingObservation, ProbeRequest, RoundAnnouncement


class Role(Enum):
    RECEIVER = "receiver"
    EMITTER = "emitter"
    IDLE = "idle"  # announced round that does not involve this drone


@dataclass(frozen=True)
class Verdict:
    """Accept (``counter`` None) or drop with a counter name and a human-readable reason."""

    accept: bool
    counter: str | None = None
    reason: str = ""

    @staticmethod
    def ok() -> Verdict:
        return Verdict(True)

    @staticmethod
    def drop(counter: str, reason: str) -> Verdict:
        return Verdict(False, counter, reason)


def role_in(ann: RoundAnnouncement, uav: int) -> Role:
    if uav in ann.receivers:
        return Role.RECEIVER
    if uav in ann.emitters or ann.hidden_emitters:
        # With withheld emitter numbers every drone that does not receive emits.
        return Role.EMITTER
    return Role.IDLE


@dataclass
class RoundBook:
    """What the companion knows of the rounds of its run.

    ``current`` is the latest accepted announcement; ``observed`` the rounds whose observation
    (seq 0) was accepted; ``early`` one observation that arrived before its announcement (the two
    come from different publishers, so their order is not guaranteed); it is used when the
    announcement arrives.
    """

    run: str
    uav: int
    n_drones: int
    current: RoundAnnouncement | None = None
    observed: set[int] = field(default_factory=set)
    early: BearingObservation | None = None

    def on_announcement(self, ann: RoundAnnouncement) -> Verdict:
        if ann.run != self.run:
            return Verdict.drop("foreign", f"announcement for run {ann.run!r}, not {self.run!r}")
        bad = [k for k in (*ann.emitters, *ann.receivers) if k >= self.n_drones]
        if bad:
            return Verdict.drop(
                "malformed", f"round {ann.round} names drones {bad} outside 0..{self.n_drones - 1}"
            )
        if self.current is not None:
            if ann.round == self.current.round:
                if ann == self.current:
                    return Verdict.drop("duplicate", f"round {ann.round} announced again")
                return Verdict.drop(
                    "duplicate", f"round {ann.round} announced again with different content"
                )
            if ann.round < self.current.round:
                return Verdict.drop(
                    "stale", f"round {ann.round} is older than round {self.current.round}"
                )
        self.current = ann
        if len(self.observed) > 64:  # keep the set small on long missions
            self.observed = {r for r in self.observed if r >= ann.round - 8}
        return Verdict.ok()

    def on_observation(self, obs: BearingObservation) -> Verdict:
        """Accept the seq-0 observation of the current round once, addressed to this drone."""
        if obs.receiver != self.uav:
            return Verdict.drop("foreign", f"observation for uav {obs.receiver}, not {self.uav}")
        if obs.seq != 0:
            return Verdict.drop(
                "stale", f"observation seq {obs.seq} on the bearings key (only seq 0 belongs there)"
            )
        bad = [
            b.emitter for b in obs.bearings if b.emitter is not None and b.emitter >= self.n_drones
        ]
        if bad:
            return Verdict.drop("malformed", f"emitters {bad} outside 0..{self.n_drones - 1}")
        cur = self.current
        if cur is not None and obs.round < cur.round:
            return Verdict.drop("stale", f"observation of round {obs.round}, now {cur.round}")
        if obs.round in self.observed:
            return Verdict.drop("duplicate", f"observation of round {obs.round} already used")
        if cur is None or obs.round > cur.round:
            if self.early is not None and self.early.round >= obs.round:
                return Verdict.drop("stale", f"early observation of round {obs.round} superseded")
            self.early = obs
            return Verdict.drop(
                "early", f"observation of round {obs.round} before its announcement"
            )
        if role_in(cur, self.uav) is not Role.RECEIVER:
            return Verdict.drop(
                "foreign",
                f"observation of round {obs.round}, where uav {self.uav} does not receive",
            )
        self.observed.add(obs.round)
        return Verdict.ok()

    def release(self, round_: int) -> None:
        """Forget that round ``round_``'s observation was used (the round was skipped, e.g. the
        vehicle was not ready), so a re-sent observation of that round is taken."""
        self.observed.discard(round_)

    def take_early(self) -> BearingObservation | None:
        """The buffered observation if it belongs to the current round (then cleared)."""
        obs = self.early
        if obs is not None and self.current is not None and obs.round <= self.current.round:
            self.early = None
            return obs if obs.round == self.current.round else None
        return None


def check_probe_reply(reply: BearingObservation, request: ProbeRequest) -> Verdict:
    """A probe reply must answer exactly this request (receiver, round and seq)."""
    if reply.receiver != request.receiver:
        return Verdict.drop("foreign", f"probe reply for uav {reply.receiver}")
    if reply.round != request.round:
        return Verdict.drop("stale", f"probe reply of round {reply.round}, asked {request.round}")
    if reply.seq != request.seq:
        return Verdict.drop("stale", f"probe reply seq {reply.seq}, asked {request.seq}")
    return Verdict.ok()


# ---------------------------------------------------------------------------------------------
# the target gate (vehicle readiness is the autopilot's: companion.autopilot)


class RefusedTarget(ValueError):
    """A target the companion refuses to send (non-finite or too far from the start point)."""

    def __init__(self, target: tuple[float, ...], why: str) -> None:
        self.target = target
        self.why = why
        super().__init__(f"refusing target {target!r}: {why}")


DEFAULT_MAX_OFFSET_M = 40.0
"""The smallest default ``--max-offset-m`` (m): the paper formation's (0.4 of its 100 m radius)."""

MAX_OFFSET_FRACTION = 0.4
"""The default ``--max-offset-m`` as a fraction of the formation's baseline ``|FY01 - FY00|``."""


def default_max_offset_m(formation: Formation) -> float:
    """Default ``--max-offset-m`` of a formation: ``max(40 m, 0.4 |FY01 - FY00|)``.

    The farthest a companion sends its vehicle from its start point, and the gate the planner
    simulates (:func:`hold_refused` in ``companion.explore.predict``), so both use this one value.
    Start deviations scale with the baseline (``random:<fraction>:<seed>`` is a fraction of it),
    so the gate does too: 40 m on the paper's 100 m circle (as always), 80 m on ``circle:50:200``,
    160 m on ``circle:200:400``; never below 40 m on small formations."""
    return max(DEFAULT_MAX_OFFSET_M, MAX_OFFSET_FRACTION * float(formation.baseline_m))


def hold_refused(
    target_local_xy: NDArray[np.float64],
    current_local_xy: NDArray[np.float64],
    max_offset_m: float = DEFAULT_MAX_OFFSET_M,
) -> NDArray[np.float64]:
    """Batched :func:`check_target` as the planner simulates it: rows (..., 2) whose target is
    not finite or lies beyond ``max_offset_m`` of the start point keep ``current_local_xy``
    (a companion refuses such a target and holds)."""
    t = np.asarray(target_local_xy, dtype=float)
    with np.errstate(invalid="ignore", over="ignore"):
        ok = np.all(np.isfinite(t), axis=-1) & (np.hypot(t[..., 0], t[..., 1]) <= max_offset_m)
    return np.where(ok[..., None], t, np.asarray(current_local_xy, dtype=float))


def check_target(local_xy: tuple[float, float], down_m: float, max_offset_m: float) -> None:
    """Raise :class:`RefusedTarget` unless finite and within ``max_offset_m`` of the start."""
    vals = (float(local_xy[0]), float(local_xy[1]), float(down_m))
    if not all(math.isfinite(v) for v in vals):
        raise RefusedTarget(vals, "not finite")
    dist = math.hypot(vals[0], vals[1])
    if dist > max_offset_m:
        raise RefusedTarget(
            vals, f"{dist:.3f} m from the start point, more than --max-offset-m {max_offset_m:g}"
        )


def target_ned(local_xy: tuple[float, float], down_m: float) -> tuple[float, float, float]:
    """Vehicle-local (east, north) and down to MAVLink local NED (north, east, down)."""
    return float(local_xy[1]), float(local_xy[0]), float(down_m)


def local_xy_of_ned(ned: tuple[float, float, float]) -> tuple[float, float]:
    """MAVLink local NED (north, east, down) to vehicle-local (east, north)."""
    return float(ned[1]), float(ned[0])
