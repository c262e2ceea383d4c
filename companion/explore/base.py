"""What an explore mode is: :class:`ExploreMode` and the data its hooks exchange (pure).

An explore mode decides how a receiver moves in one round (PEJE's Explore and Judge, paper
§4.3). It is used twice, and one object holds both so that they cannot drift apart:

* **live** (the companion daemon): :meth:`ExploreMode.live_round` gets the labelled observation of
  one receiver (:class:`LiveRound`) and the I/O it may use (:class:`RoundIO`, implemented by the
  daemon over MAVLink and Zenoh; a plain object in a unit test) and returns the target it judged
  best (:class:`LiveOutcome`). The daemon keeps Perceive before it and the target gate, the send
  and the report after it.
* **simulated** (the simhost planner): :meth:`ExploreMode.simulate_round` moves the B receivers
  of one round of C simulated missions at once (:class:`ReceiverBatch`), with exact geometry.

Plus the mode's defaults: ``default_resend_after_s`` (how often a mission re-sends the round while
reports are missing) and ``default_objective`` (the planner's fitness objective, "final" or
"trajectory", see :mod:`simhost.planner.ga`).

A mode is a small subclass that sets the class attributes and overrides the two abstract hooks;
register one instance in :data:`companion.explore.EXPLORE_MODES`. Modes hold no state.

Frames: vehicle-local xy is (east, north) in metres from the vehicle's start point; formation xy
is (x east, y north) with FY00 at the origin (docs/frames.md). Angles are radians.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from companion.peje.params import SearchParams
from companion.perceive import Labelled
from protocol.geometry import Formation

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Estimate:
    """Where the receiver thinks it is (formation frame) and how far that is from its desired
    place; both None when the round gives no fix (e.g. only FY00 and FY01 emit)."""

    position_xy: tuple[float, float] | None = None
    error_m: float | None = None


NO_ESTIMATE = Estimate()


@dataclass(frozen=True, eq=False)
class LiveRound:
    """One receiver's round as the companion runs it, once Perceive has labelled the observation.

    ``start_local_xy`` is the vehicle-local point the round starts from (the current target),
    ``labelled`` the round's observation (angles in ``labelled.emitters`` order, FY01 first),
    ``k_outer`` the announced outer-round index (step scale ``eta_outer ** k_outer``).
    """

    uav: int
    round: int
    k_outer: int
    start_local_xy: tuple[float, float]
    labelled: Labelled
    formation: Formation
    search: SearchParams


class RoundIO(Protocol):
    """What a live round may do besides computing; the daemon implements it.

    Errors raised here pass through :meth:`ExploreMode.live_round` unchanged, and the daemon
    holds the vehicle at the round's start and reports them: ``RefusedTarget`` (a candidate
    failed the target gate), ``ProbeFailed`` (no valid reply, or the vehicle left armed GUIDED),
    ``PerceptionError`` (a reply whose tracks do not match the round's labels).
    """

    def measure_at(self, candidates_local_xy: FloatArray) -> FloatArray:
        """Visit the candidates (M, 2) (vehicle-local xy) one after the other and return the
        angles (M, E) measured at each, in ``LiveRound.labelled.emitters`` order."""
        ...

    def progress(self, detail: str, estimate: Estimate) -> None:
        """Report that the round is under way (status "busy" with ``detail`` and ``estimate``).
        The estimate is also what the daemon reports if the round's target is then refused."""
        ...


@dataclass(frozen=True)
class LiveOutcome:
    """What a live round judged: the target (vehicle-local xy, exactly what the transport
    carries), the probes it took and the receiver's estimate of its own position."""

    target_local_xy: tuple[float, float]
    probes: int = 0
    estimate: Estimate = NO_ESTIMATE


@dataclass(frozen=True, eq=False)
class ReceiverBatch:
    """The receivers of one simulated round: B rows, one per receiver per simulated mission.

    Emitters stay put during a round and receivers measure only emitters, so the rows are
    independent. Positions: ``local_xy`` (B, 2) each receiver's vehicle-local xy before the round,
    ``origin_xy`` (B, 2) its start point (the local origin) in the formation frame, ``fy00_xy``
    (B, 2) and ``emitters_xy`` (B, E, 2) where FY00 and the angle emitters are in that mission
    (formation frame). ``receivers`` (B,) and ``emitters`` (B, E) are drone numbers; the angle
    emitters are FY01 first, then ascending; unused slots repeat FY01 with weight 0.
    ``desired_alpha_rad`` and ``weights`` (B, E) are the Eq. 22 targets and weights. With
    ``float32_transport`` every target (and candidate) must be rounded to float32 per component,
    as MAVLink carries it.
    """

    local_xy: FloatArray
    origin_xy: FloatArray
    fy00_xy: FloatArray
    emitters_xy: FloatArray
    receivers: IntArray
    emitters: IntArray
    desired_alpha_rad: FloatArray
    weights: FloatArray
    k_outer: int
    search: SearchParams
    formation: Formation
    float32_transport: bool

    @property
    def position_xy(self) -> FloatArray:
        """(B, 2) the receivers' formation-frame positions before the round."""
        return self.origin_xy + self.local_xy


class ExploreMode(ABC):
    """An explore mode; subclasses set the class attributes and override the abstract hooks.

    * ``name``: the mode's name on the wire (``RoundAnnouncement.explore``) and on every CLI:
      a short lowercase identifier (``protocol.messages.check_explore_name``).
    * ``default_resend_after_s``: a mission re-sends the announcement and the missing
      observations this often (seconds) while reports are missing; it should exceed the time a
      round of this mode normally takes.
    * ``default_objective``: the planner's default fitness objective, "final" or "trajectory".
    * ``slot_work_s``: what one live round of this mode takes, from its slot's start to its
      target sent (probes included), at most, measured on the project's 2-core machine under
      load; a silent mission's documented minimum slot is built on it
      (:func:`companion.slots.slot_minimum_s`). None (the default): not measured, a silent
      mission of the mode needs an explicit ``--slot-s``.
    * ``uses_search_step``: the mode's moves follow the ADNS grid step of
      :class:`~companion.peje.params.SearchParams`; the standard GA baseline (fixed step) is
      defined only for such modes.
    """

    name: ClassVar[str]
    default_resend_after_s: ClassVar[float]
    default_objective: ClassVar[str]
    slot_work_s: ClassVar[float | None] = None
    uses_search_step: ClassVar[bool] = False

    @abstractmethod
    def live_round(self, rnd: LiveRound, io: RoundIO) -> LiveOutcome:
        """Explore and Judge one live round; I/O only through ``io``."""

    def estimate_after_send(self, rnd: LiveRound, outcome: LiveOutcome) -> Estimate:
        """The estimate the "done" report carries, computed after the target is sent (so work
        not needed to choose the target can wait). Default: ``outcome.estimate``."""
        return outcome.estimate

    @abstractmethod
    def simulate_round(self, batch: ReceiverBatch) -> FloatArray:
        """The receivers' new vehicle-local xy (B, 2) after the round, as the live round
        would move them with exact measurements. ``batch`` is not modified."""

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"
